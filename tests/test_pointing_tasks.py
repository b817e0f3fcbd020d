"""AxisAlignTask and LookAtTask (qpkin.tasks.pointing) against independent truths.

- The error: the rotation vector of the shortest rotation taking the tool axis u onto the wanted
  direction d, computed here with scipy (``Rotation.align_vectors``) from ``robot.fk``, never
  through the task; e = Bᵀ r and ‖e‖ = arccos(u·d).
- The Jacobian and the feedforward: central differences of that error over random
  configurations, axes, directions and points on panda and ur5e (seeded hypothesis).
- The closed loop: ‖e(t)‖ against the analytic θ₀ e^{−K t} (and the vector e(t) against
  e₀ e^{−K t} when d is still), with the explicit-Euler deviation as the stated tolerance.
- Feedforward: a point on a circle and a direction on a cone tracked with a bounded error, and
  ≥ 50× better than the same gain without feedforward.
- The free roll: a posture task in the null space turns the frame about its axis by ≥ 0.5 rad
  while the axis stays aligned to 1e-6 rad.
- Degenerate inputs: InvalidInput naming the field; a point at the frame origin is a zero-row
  tick with status near_singular; the axis exactly opposite the direction still converges.

The measured numbers are printed (``pytest -s``) and repeated in the assertion messages.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from conftest import central_difference, random_config
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import qpkin
from qpkin import limits, tasks
from qpkin.tasks.pointing import MIN_RANGE, tangent_basis

Array = np.ndarray
#: Central-difference step (rad for θ, s for the target's motion).
FD_STEP = 1e-6
#: |FD − analytic| bound relative to max(1, |A|): truncation h²|r'''| ≈ 1e-12·30 (θ ≤ π − 0.2,
#: ranges ≥ 0.2 m) plus round-off eps·|r|/h ≈ 1e-9.5 (observed ≤ 2e-9).
FD_TOL = 2e-8
#: Hypothesis examples per FD test (each draws a robot, q, axis, direction/point).
EXAMPLES = 40
DT = 0.002


def _unit(v: Array) -> Array:
    return np.asarray(v, dtype=float) / np.linalg.norm(v)


def _random_unit(rng: np.random.Generator) -> Array:
    return _unit(rng.normal(size=3))


def _true_r(u: Array, d: Array) -> Array:
    """Rotation vector of the shortest rotation R with R u = d (scipy, independent of qpkin)."""
    R, _ = Rotation.align_vectors(d[None, :], u[None, :])
    return np.asarray(R.as_rotvec())


def _away_from(u: Array, rng: np.random.Generator, lo: float = 0.05, hi: float = np.pi - 0.2) -> Array:
    """A unit vector at a random angle in [lo, hi] from u."""
    angle = rng.uniform(lo, hi)
    perp = _unit(np.cross(u, rng.normal(size=3)))
    return np.cos(angle) * u + np.sin(angle) * perp


def _axis_world(robot: qpkin.Robot, q: Array, frame: str, axis: Array) -> Array:
    return robot.fk(q, frame)[:3, :3] @ axis


seeds = st.integers(min_value=0, max_value=2**32 - 1)
robots = st.sampled_from(["panda", "ur5e"])


# --------------------------------------------------------------------------------- Jacobians
@settings(max_examples=EXAMPLES, suppress_health_check=[HealthCheck.too_slow])
@given(name=robots, seed=seeds)
def test_axis_align_error_and_jacobian_match_scipy_and_finite_differences(name: str, seed: int) -> None:
    """e = Bᵀ r (r from scipy), ‖e‖ = arccos(u·d), and ∂e/∂θ = −A everywhere (B is fixed by d)."""
    rng = np.random.default_rng(seed)
    robot = qpkin.Robot.builtin(name)
    q = random_config(robot, rng, min_sigma=0.0)
    axis = _random_unit(rng)
    u0 = _axis_world(robot, q, "tcp", axis)
    d = _away_from(u0, rng)
    task = tasks.AxisAlignTask("t", frame="tcp", axis=axis, direction=d)
    task.bind(robot)

    def e_of(x: Array) -> Array:
        robot.update(x)
        return task.rows(robot, x).error.copy()

    robot.update(q)
    rows = task.rows(robot, q)
    B = tangent_basis(d)
    r = _true_r(u0, d)
    np.testing.assert_allclose(rows.error, B.T @ r, atol=1e-12)
    assert np.linalg.norm(rows.error) == pytest.approx(np.arccos(np.clip(u0 @ d, -1, 1)), abs=1e-9)
    np.testing.assert_allclose(B @ rows.error, r, atol=1e-12)  # r ⊥ d: two coordinates hold it all
    de_dq = central_difference(e_of, q, FD_STEP)
    err = np.abs(de_dq + rows.A).max()
    assert err <= FD_TOL * max(1.0, np.abs(rows.A).max()), f"|∂e/∂θ + A| = {err:.2e}"


@settings(max_examples=EXAMPLES, suppress_health_check=[HealthCheck.too_slow])
@given(name=robots, seed=seeds)
def test_look_at_jacobian_matches_finite_differences_of_the_true_error(name: str, seed: int) -> None:
    """Away from e = 0: P_d ∂r/∂θ = −B A for the world vector r (B turns with d(θ)); at e = 0
    (the point on the axis): ∂e/∂θ = −A."""
    rng = np.random.default_rng(seed)
    robot = qpkin.Robot.builtin(name)
    q = random_config(robot, rng, min_sigma=0.0)
    axis = _random_unit(rng)
    T = robot.fk(q, "tcp")
    u0 = T[:3, :3] @ axis
    point = T[:3, 3] + rng.uniform(0.2, 1.5) * _away_from(u0, rng)
    task = tasks.LookAtTask("t", frame="tcp", axis=axis, target_point=point)
    task.bind(robot)

    def r_of(x: Array) -> Array:
        Tx = robot.fk(x, "tcp")
        return _true_r(Tx[:3, :3] @ axis, _unit(point - Tx[:3, 3]))

    robot.update(q)
    rows = task.rows(robot, q)
    d = _unit(point - T[:3, 3])
    B = tangent_basis(d)
    np.testing.assert_allclose(rows.error, B.T @ r_of(q), atol=1e-12)
    dr_dq = central_difference(r_of, q, FD_STEP)
    err = np.abs(B.T @ dr_dq + rows.A).max()
    assert err <= FD_TOL * max(1.0, np.abs(rows.A).max()), f"|Bᵀ ∂r/∂θ + A| = {err:.2e}"

    # on target: the point 0.2-1.5 m along the axis, e = 0 and ∂e/∂θ = −A for the task's own e
    task.set_target(position=T[:3, 3] + rng.uniform(0.2, 1.5) * u0)

    def e_of(x: Array) -> Array:
        robot.update(x)
        return task.rows(robot, x).error.copy()

    robot.update(q)
    rows = task.rows(robot, q)
    assert np.abs(rows.error).max() < 1e-7
    err = np.abs(central_difference(e_of, q, FD_STEP) + rows.A).max()
    assert err <= FD_TOL * max(1.0, np.abs(rows.A).max()), f"|∂e/∂θ + A| at e = 0: {err:.2e}"


@settings(max_examples=EXAMPLES, suppress_health_check=[HealthCheck.too_slow])
@given(name=robots, seed=seeds, kind=st.sampled_from(["axis_align", "look_at"]))
def test_feedforward_is_the_rate_of_the_true_error(name: str, seed: int, kind: str) -> None:
    """Robot still, target moving: Bᵀ ∂r/∂t = ẋ_ff (r from scipy), at a random error."""
    rng = np.random.default_rng(seed)
    robot = qpkin.Robot.builtin(name)
    q = random_config(robot, rng, min_sigma=0.0)
    axis = _random_unit(rng)
    T = robot.fk(q, "tcp")
    u = T[:3, :3] @ axis
    task: tasks.Task
    if kind == "axis_align":
        d0, w = _away_from(u, rng), rng.normal(size=3)

        def d_at(t: float) -> Array:
            return np.asarray(Rotation.from_rotvec(t * w).as_matrix()) @ d0

        task = tasks.AxisAlignTask("t", frame="tcp", axis=axis, direction=d0)
        task.bind(robot)
        task.set_target(angular_velocity=w)
    else:
        x0 = T[:3, 3] + rng.uniform(0.2, 1.5) * _away_from(u, rng)
        v = rng.normal(size=3) * 0.5

        def d_at(t: float) -> Array:
            return _unit(x0 + t * v - T[:3, 3])

        task = tasks.LookAtTask("t", frame="tcp", axis=axis, target_point=x0)
        task.bind(robot)
        task.set_target(velocity=v)
    robot.update(q)
    _, _, ff = task.error_jacobian_feedforward(robot, q)
    dr_dt = (_true_r(u, d_at(FD_STEP)) - _true_r(u, d_at(-FD_STEP))) / (2 * FD_STEP)
    expected = tangent_basis(d_at(0.0)).T @ dr_dt
    err = np.abs(expected - ff).max()
    assert err <= FD_TOL * max(1.0, np.abs(ff).max()), f"|Bᵀ ∂r/∂t − ẋ_ff| = {err:.2e}"


def test_the_roll_about_the_axis_is_in_the_null_space_of_the_rows(rng: np.random.Generator) -> None:
    """M u = 0: a joint velocity that turns the frame only about its tool axis (found by least
    squares on the 6-D Jacobian of panda, which is redundant) leaves A θ̇ = 0."""
    robot = qpkin.Robot.builtin("panda")
    q = random_config(robot, rng)
    axis = _unit(np.array([0.3, -0.2, 1.0]))
    T = robot.fk(q, "tcp")
    u = T[:3, :3] @ axis
    J = robot.jacobian(q, "tcp")  # world-aligned (ṗ, ω)
    spin = np.linalg.lstsq(J, np.concatenate((np.zeros(3), u)), rcond=None)[0]
    assert np.abs(J @ spin - np.concatenate((np.zeros(3), u))).max() < 1e-9
    for task in (
        tasks.AxisAlignTask("a", frame="tcp", axis=axis, direction=_away_from(u, rng)),
        # the origin does not move, so the direction to the point does not either
        tasks.LookAtTask("l", frame="tcp", axis=axis, target_point=T[:3, 3] + _away_from(u, rng)),
    ):
        task.bind(robot)
        robot.update(q)
        rows = task.rows(robot, q)
        assert np.linalg.norm(rows.error) > 0.04
        assert np.abs(rows.A @ spin).max() < 1e-9, type(task).__name__


# --------------------------------------------------------------------------------- closed loop
#: Explicit Euler makes the tick map e ← (1 − KΔt) e (plus the curvature of one step, O(Δt²)):
#: |(1 − KΔt)^k − e^{−K t}| ≤ (K²Δt t/2) e^{−K t}. At K = 10/s, Δt = 2 ms over 0.3 s that is
#: 3 %; the bound used is that plus 0.5 % of θ₀ for the O(Δt²) curvature terms (observed 0.1 %).
CURVATURE_SLACK = 0.005


def _decay(kind: str, K: float = 10.0, theta0: float = 0.4) -> tuple[Array, Array]:
    """(t_k, e_k) of a pointing task at the top level, posture at level 1, ideal plant."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    T = robot.fk(q, "tcp")
    axis = np.array([0.0, 0.0, 1.0])
    u = T[:3, :3] @ axis
    rot = np.asarray(Rotation.from_rotvec(theta0 * _unit(np.array([1.0, 0.5, 0.0]))).as_matrix())
    task: tasks.Task
    if kind == "axis_align":
        task = tasks.AxisAlignTask("p", frame="tcp", axis=axis, direction=rot @ u, gain=K)
    else:
        task = tasks.LookAtTask("p", frame="tcp", axis=axis, target_point=T[:3, 3] + 0.5 * (rot @ u), gain=K)
    ctrl = qpkin.Controller(robot, [task, tasks.PostureTask("posture", gain=1.0, priority=1)], dt=DT)
    n = round(3.0 / K / DT)  # three time constants
    e = np.empty((n, 2))
    for k in range(n):
        cmd = ctrl.step(q)
        assert cmd.status is qpkin.Status.OK, cmd.message
        e[k] = cmd.errors["p"]
        q = cmd.q_next
    return np.arange(n) * DT, e


@pytest.mark.parametrize("kind", ["axis_align", "look_at"])
def test_the_pointing_error_decays_as_exp_minus_k_t(kind: str) -> None:
    K = 10.0
    t, e = _decay(kind, K)
    theta = np.linalg.norm(e, axis=1)
    analytic = theta[0] * np.exp(-K * t)
    bound = (K * K * DT * t / 2) * analytic + CURVATURE_SLACK * theta[0]
    dev = np.abs(theta - analytic)
    rate = float(-np.polyfit(t, np.log(theta), 1)[0])
    discrete = -np.log(1 - K * DT) / DT
    msg = (f"{kind}: θ₀ = {theta[0]:.3f} rad, max |θ − θ₀e^(−Kt)| = {dev.max() * 1e3:.3f} mrad "
           f"(bound at that tick {bound[dev.argmax()] * 1e3:.3f}); fitted rate {rate:.4f}/s, "
           f"K = {K}, exact discrete {discrete:.4f}/s")
    print(msg)
    assert np.all(dev <= bound), msg
    assert abs(rate - discrete) <= 0.01 * discrete, msg
    if kind == "axis_align":  # d still: e(t) = e₀ e^{−Kt} as a vector, a straight line
        ortho = np.abs(e[:, 0] * e[0, 1] - e[:, 1] * e[0, 0]) / theta[0]
        assert ortho.max() < 1e-3 * theta[0], f"the error left its line by {ortho.max():.2e} rad"


# --------------------------------------------------------------------------------- feedforward
#: Required ratio of the max error after the transient without / with feedforward, and the
#: bound with feedforward (rad): the feedforward leaves only the O(Δt) discretisation.
FF_RATIO = 50.0
FF_BOUND = 2e-3


def _moving(kind: str, ff: bool, K: float = 10.0, duration: float = 2.5) -> Array:
    """‖e‖ per tick after one second, a target moving at ≈ 1 rad/s as seen from the frame."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    T = robot.fk(q, "tcp")
    axis = np.array([0.0, 0.0, 1.0])
    omega = np.pi  # rad/s: one revolution in 2 s
    task: tasks.Task
    if kind == "look_at":  # a point on a 0.15 m circle 0.45 m below the tcp: 0.47 m/s
        task = tasks.LookAtTask("p", frame="tcp", axis=axis, gain=K)
        center, radius = T[:3, 3] + np.array([0.0, 0.0, -0.45]), 0.15

        def target(t: float) -> dict[str, Array]:
            c, s = np.cos(omega * t), np.sin(omega * t)
            v = radius * omega * np.array([-s, c, 0.0])
            return {"position": center + radius * np.array([c, s, 0.0]), "velocity": v if ff else 0 * v}
    else:  # a direction on a cone of half-angle 0.3 rad about −z, turning about z
        task = tasks.AxisAlignTask("p", frame="tcp", axis=axis, gain=K)
        w = np.array([0.0, 0.0, omega])

        def target(t: float) -> dict[str, Array]:
            c, s = np.cos(omega * t), np.sin(omega * t)
            d = np.array([np.sin(0.3) * c, np.sin(0.3) * s, -np.cos(0.3)])
            return {"direction": d, "angular_velocity": w if ff else 0 * w}

    ctrl = qpkin.Controller(
        robot, [task, tasks.PostureTask("posture", gain=1.0, priority=1)],
        [limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit()], dt=DT,
    )  # fmt: skip
    n = round(duration / DT)
    out = np.empty(n)
    for k in range(n):
        ctrl.set_target("p", **target(k * DT))
        cmd = ctrl.step(q)
        assert cmd.status in (qpkin.Status.OK, qpkin.Status.CONSTRAINED), cmd.message
        out[k] = np.linalg.norm(cmd.errors["p"])
        q = cmd.q_next
    return out[round(1.0 / DT):]


@pytest.mark.parametrize("kind", ["look_at", "axis_align"])
def test_feedforward_tracks_a_moving_target(kind: str) -> None:
    with_ff, without = _moving(kind, True), _moving(kind, False)
    msg = (f"{kind}: max error after 1 s with feedforward {with_ff.max() * 1e3:.3f} mrad, "
           f"without {without.max() * 1e3:.2f} mrad (ratio {without.max() / with_ff.max():.0f})")
    print(msg)
    assert with_ff.max() <= FF_BOUND, msg
    assert without.max() >= FF_RATIO * with_ff.max(), msg


# --------------------------------------------------------------------------------- the free roll
def _roll(T: Array, axis: Array, ref: Array) -> float:
    """Angle (rad) of the frame's reference vector ``ref`` about the tool axis, measured in a
    world plane ⊥ the axis (the axis stays put, so the plane does too)."""
    u = T[:3, :3] @ axis
    B = tangent_basis(u)
    x = B.T @ (T[:3, :3] @ ref)
    return float(np.arctan2(x[1], x[0]))


@pytest.mark.parametrize("kind", ["axis_align", "look_at"])
def test_a_null_space_posture_turns_the_roll_while_the_axis_stays(kind: str) -> None:
    """Panda: the pointing task at level 0, a posture at level 1 that turns joint7 (the flange
    roll) by +1.2 rad. The roll about the axis changes by ≥ 0.5 rad; the axis error stays ≤ 1e-6."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp")
    axis = np.array([0.0, 0.0, 1.0])
    u0 = T0[:3, :3] @ axis
    task: tasks.Task
    if kind == "axis_align":
        task = tasks.AxisAlignTask("p", frame="tcp", axis=axis, direction=u0, gain=10.0)
    else:
        task = tasks.LookAtTask("p", frame="tcp", axis=axis, target_point=T0[:3, 3] + 0.6 * u0, gain=10.0)
    posture = tasks.PostureTask("posture", gain=5.0, priority=1)
    ctrl = qpkin.Controller(robot, [task, posture], [limits.JointVelocityLimit()], dt=DT)
    goal = q.copy()
    goal[6] += 1.2
    ctrl.set_target("posture", q=goal)
    worst = 0.0
    for _ in range(round(1.5 / DT)):
        cmd = ctrl.step(q)
        q = cmd.q_next
        worst = max(worst, float(np.linalg.norm(cmd.errors["p"])))
    T = robot.fk(q, "tcp")
    if kind == "axis_align":
        final = float(np.arccos(np.clip((T[:3, :3] @ axis) @ u0, -1, 1)))
    else:
        final = float(np.arccos(np.clip((T[:3, :3] @ axis) @ _unit(T0[:3, 3] + 0.6 * u0 - T[:3, 3]), -1, 1)))
    turned = _roll(T, axis, np.array([1.0, 0.0, 0.0])) - _roll(T0, axis, np.array([1.0, 0.0, 0.0]))
    msg = f"{kind}: roll turned {turned:.3f} rad; axis error max {worst:.1e} rad, final {final:.1e} rad"
    print(msg)
    assert abs(turned) >= 0.5, msg
    assert worst <= 1e-6 and final <= 1e-6, msg


# --------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: tasks.AxisAlignTask("t", frame="tcp", axis=[0, 0, 0]), "t.axis"),
        (lambda: tasks.AxisAlignTask("t", frame="tcp", axis=[0, 0, 1], direction=[0, 0, 0]), "t.direction"),
        (lambda: tasks.AxisAlignTask("t", frame="tcp", axis=[0, np.nan, 1]), "t.axis"),
        (lambda: tasks.AxisAlignTask("t", frame="tcp", axis=[0, 1]), "t.axis"),
        (lambda: tasks.LookAtTask("t", frame="tcp", axis=[1e-12, 0, 0]), "t.axis"),
        (lambda: tasks.LookAtTask("t", frame="tcp", axis=[0, 0, 1], target_point=[0, np.inf, 0]),
         "t.target_point"),
    ],
)
def test_degenerate_constructor_input_names_the_field(make: Callable[[], tasks.Task], field: str) -> None:
    with pytest.raises(qpkin.InvalidInput) as info:
        make()
    assert info.value.field == field


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"gain": [1.0, 2.0]}, "t.gain"),
        ({"weight": [1.0, 0.5]}, "t.weight"),
        ({"mask": [True, False]}, "t.mask"),
    ],
)
def test_anisotropic_rows_are_rejected_at_bind(kw: dict[str, object], field: str) -> None:
    task = tasks.AxisAlignTask("t", frame="tcp", axis=[0, 0, 1], **kw)  # type: ignore[arg-type]
    with pytest.raises(qpkin.InvalidInput) as info:
        task.bind(qpkin.Robot.builtin("panda"))
    assert info.value.field == field


@settings(max_examples=60)
@given(
    value=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=0, max_size=4),
    key=st.sampled_from(["direction", "angular_velocity", "position", "velocity"]),
)
@example(value=[0.0, 0.0, 0.0], key="direction")
@example(value=[0.0, 1.3e308, 1.3e308], key="direction")  # ‖v‖² overflows
@example(value=[0.0, 0.0, 1.34e154], key="position")
@example(value=[1e300, 1e300, 0.0], key="angular_velocity")  # the solver gives up: the fallback
@example(value=[1e308, -1e308, 1e308], key="velocity")
def test_any_target_is_rejected_by_field_or_gives_a_finite_command_within_limits(
    value: list[float], key: str
) -> None:
    """Random user input for either task: an InvalidInput naming ``<task>.<key>`` and nothing
    stored, or a tick whose command is finite and inside the velocity limits."""
    robot = qpkin.Robot.builtin("panda")
    kind = "axis_align" if key in ("direction", "angular_velocity") else "look_at"
    task: tasks.Task = (
        tasks.AxisAlignTask("p", frame="tcp", axis=[0, 0, 1], gain=10.0)
        if kind == "axis_align"
        else tasks.LookAtTask("p", frame="tcp", axis=[0, 0, 1], gain=10.0)
    )
    vel = limits.JointVelocityLimit()
    ctrl = qpkin.Controller(robot, [task, tasks.PostureTask("posture", priority=1)], [vel], dt=DT)
    q = robot.q_home.copy()
    before = ctrl.step(q)
    try:
        ctrl.set_target("p", **{key: value})
    except qpkin.InvalidInput as exc:
        assert exc.field == f"p.{key}"
        after = ctrl.step(q)
        np.testing.assert_array_equal(after.errors["p"], before.errors["p"])  # nothing stored
        return
    cmd = ctrl.step(q)
    assert np.all(np.isfinite(cmd.qdot))
    assert np.all(np.abs(cmd.qdot) <= robot.v_max + 1e-9)


def test_a_point_at_the_frame_origin_is_a_zero_row_tick_with_status_near_singular() -> None:
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    look = tasks.LookAtTask("look", frame="tcp", axis=[0, 0, 1], gain=10.0)
    ctrl = qpkin.Controller(robot, [look, tasks.PostureTask("posture", priority=1)], dt=DT)
    p = robot.fk(q, "tcp")[:3, 3]
    ctrl.set_target("look", position=p + np.array([0.0, 0.0, 0.5 * MIN_RANGE]))
    cmd = ctrl.step(q)
    assert cmd.status is qpkin.Status.NEAR_SINGULAR
    np.testing.assert_array_equal(cmd.errors["look"], np.zeros(2))
    np.testing.assert_allclose(cmd.qdot, 0.0, atol=1e-12)  # the posture holds q: nothing moves
    ctrl.set_target("look", position=p + np.array([0.0, 0.2, -0.5]))  # a real point: back to work
    cmd = ctrl.step(q)
    assert cmd.status is qpkin.Status.OK and np.linalg.norm(cmd.errors["look"]) > 0.3


@pytest.mark.parametrize("kind", ["axis_align", "look_at"])
def test_the_axis_exactly_opposite_still_converges(kind: str) -> None:
    """θ₀ = π (u = −d): a finite command, and the error falls below 1 mrad in 3 s at K = 5 (the
    velocity limits hold the first second: K θ₀ = 16 rad/s is asked for)."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    T = robot.fk(q, "tcp")
    axis = np.array([0.0, 0.0, 1.0])
    u = T[:3, :3] @ axis
    task: tasks.Task = (
        tasks.AxisAlignTask("p", frame="tcp", axis=axis, direction=-u, gain=5.0)
        if kind == "axis_align"
        else tasks.LookAtTask("p", frame="tcp", axis=axis, target_point=T[:3, 3] - 0.5 * u, gain=5.0)
    )
    ctrl = qpkin.Controller(
        robot, [task, tasks.PostureTask("posture", priority=1)],
        [limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit()], dt=DT,
    )  # fmt: skip
    first = ctrl.step(q)
    assert np.linalg.norm(first.errors["p"]) == pytest.approx(np.pi, abs=1e-9)
    assert np.all(np.isfinite(first.qdot)) and np.abs(first.qdot).max() > 0.0
    for _ in range(round(3.0 / DT)):
        cmd = ctrl.step(q)
        assert np.all(np.isfinite(cmd.qdot))
        q = cmd.q_next
    print(f"{kind}: from θ₀ = π, ‖e‖ after 3 s = {np.linalg.norm(cmd.errors['p']):.2e} rad")
    assert np.linalg.norm(cmd.errors["p"]) < 1e-3, cmd.errors["p"]


@settings(max_examples=EXAMPLES)
@given(seed=seeds)
def test_the_documented_formulas_of_m_and_n_as_written(seed: int) -> None:
    """M = −[P_u + (θ cot θ − 1) t̂ᵤt̂ᵤᵀ − θ u t̂ᵤᵀ], N = P_d + (θ cot θ − 1) t̂_d t̂_dᵀ − θ d t̂_dᵀ
    with t̂ᵤ = (d − c u)/s, t̂_d = (u − c d)/s (qpkin.tasks.pointing, docs/derivations.md §12),
    evaluated here with numpy, equal the kernel's; r = θ (u × d)/s."""
    from qpkin.tasks.pointing import pointing_error

    rng = np.random.default_rng(seed)
    u = _random_unit(rng)
    d = _away_from(u, rng, 1e-3, np.pi - 0.01)
    s, c = np.linalg.norm(np.cross(u, d)), u @ d
    theta = np.arctan2(s, c)
    t_u, t_d = (d - c * u) / s, (u - c * d) / s
    k = theta / np.tan(theta) - 1.0
    M = -(np.eye(3) - np.outer(u, u) + k * np.outer(t_u, t_u) - theta * np.outer(u, t_u))
    N = np.eye(3) - np.outer(d, d) + k * np.outer(t_d, t_d) - theta * np.outer(d, t_d)
    r, M_k, N_k = pointing_error(u, d)
    np.testing.assert_allclose(r, theta * np.cross(u, d) / s, atol=1e-13)
    np.testing.assert_allclose(M_k, M, atol=1e-11 * max(1.0, abs(k)))
    np.testing.assert_allclose(N_k, N, atol=1e-11 * max(1.0, abs(k)))
