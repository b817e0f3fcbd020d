"""Limits on θ̇: the combined box follows the documented resolution order, braking keeps a joint
inside its range under an acceleration bound, the damper slows the arm before the margin, active
limits are named, and FrameSpeedLimit holds ‖J_p θ̇‖_∞ ≤ v_max.

The documented order (qpkin/limits/combine.py): boxes are intersected in rank order, each clipped
into what the higher ranks allow,

    0 joint velocity  >  1 position range with braking  >  2 acceleration  >  3 damper.

The reference box below is rebuilt from the documented formulas (qpkin/limits/position.py,
velocity.py), not from the code.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SOLVERS, make_controller

import qpkin
from qpkin import limits, tasks
from qpkin.limits import TickState, combine

#: Slack on bounds checked along a closed loop (rad/s, rad): the box is enforced by clipping
#: after the solve, so only round-off of q + θ̇Δt and of the braking square root remains.
BOUND_TOL = 1e-9
#: |combine(...) − reference box| (rad/s): the same closed forms in another order of operations.
BOX_TOL = 1e-9
#: Frame speed: ‖J_p θ̇‖_∞ ≤ v_max + this (m/s). The QP enforces G θ̇ ≤ h to the backend's primal
#: tolerance (≤ 1e-9 for every backend here, and the controller rejects residuals > 1e-6).
FRAME_SPEED_TOL = 1e-8


def _braking(d: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Largest v ≥ 0 with vΔt + v²/(2a) ≤ d (d clipped at 0): v = −aΔt + √((aΔt)² + 2ad)."""
    d = np.maximum(d, 0.0)
    return -a * dt + np.sqrt((a * dt) ** 2 + 2 * a * d)


def _reference_box(robot, q, qdot_prev, dt, v_max, a_max, margin, gamma):
    """The combined box from the documented formulas and order."""
    up, down = robot.q_max - q, q - robot.q_min
    boxes = [(-v_max, v_max)]  # rank 0: velocity
    hub, hlb = up / dt, -down / dt  # rank 1: range, with braking
    if a_max is not None:
        hub = np.minimum(hub, _braking(up, a_max, dt))
        hlb = np.maximum(hlb, -_braking(down, a_max, dt))
    boxes.append((hlb, np.maximum(hub, hlb)))  # outside the range the box points back in
    if a_max is not None:  # rank 2: acceleration
        boxes.append((qdot_prev - a_max * dt, qdot_prev + a_max * dt))
    dlb, dub = -gamma * (down - margin) / dt, gamma * (up - margin) / dt  # rank 3: damper
    if a_max is not None:  # capped by the braking speed to the margin edge, on both sides of it
        x_up, x_down = up - margin, down - margin
        dub = np.sign(x_up) * np.minimum(np.abs(dub), _braking(np.abs(x_up), a_max, dt))
        dlb = -np.sign(x_down) * np.minimum(np.abs(dlb), _braking(np.abs(x_down), a_max, dt))
    boxes.append((dlb, np.maximum(dub, dlb)))
    lb, ub = np.full(robot.n, -np.inf), np.full(robot.n, np.inf)
    for blb, bub in boxes:
        lb, ub = np.clip(blb, lb, ub), np.clip(bub, lb, ub)
    return lb, ub


def _bound(robot, lims):
    lims = tuple(lims)
    for lim in lims:
        lim.bind(robot, lims)
    return lims


@pytest.mark.parametrize("name", ["panda", "ur5e", "planar3r"])
def test_combined_box_follows_the_documented_order(name: str) -> None:
    robot = qpkin.Robot.builtin(name)
    rng = np.random.default_rng(21)
    for trial in range(200):
        dt = float(rng.choice([0.001, 0.002, 0.01, 0.05]))
        margin = float(rng.choice([0.0, 0.05, 0.3]))
        gamma = float(rng.uniform(0.1, 1.0))
        v_max = rng.uniform(0.2, 3.0, robot.n)
        a_max = rng.uniform(1.0, 50.0, robot.n) if trial % 3 else None
        width = robot.q_max - robot.q_min
        # states inside, in the margin band, and up to 5 % of the range outside it
        q = robot.q_min + width * rng.uniform(-0.05, 1.05, robot.n)
        qdot_prev = rng.uniform(-1.2, 1.2, robot.n) * v_max
        lims = [limits.JointVelocityLimit(v_max), limits.JointPositionLimit(margin, gamma)]
        if a_max is not None:
            lims.append(limits.JointAccelerationLimit(a_max))
        rng.shuffle(lims)  # the order the limits are given in must not matter
        bounds = combine(_bound(robot, lims), TickState(robot, q, q, qdot_prev, dt))
        lb, ub = _reference_box(robot, q, qdot_prev, dt, v_max, a_max, margin, gamma)
        np.testing.assert_allclose(bounds.lb, lb, atol=BOX_TOL, rtol=1e-12)
        np.testing.assert_allclose(bounds.ub, ub, atol=BOX_TOL, rtol=1e-12)
        assert np.all(bounds.lb <= bounds.ub + 1e-15)
        assert np.all(np.abs(bounds.lb) <= v_max + 1e-12) and np.all(np.abs(bounds.ub) <= v_max + 1e-12)


def test_velocity_beats_position_outside_the_range() -> None:
    """Measured θ beyond θ_max: the range box asks for more than v_max back; velocity wins."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    q[0] = robot.q_max[0] + 0.5
    lims = _bound(robot, [limits.JointPositionLimit(), limits.JointVelocityLimit()])
    b = combine(lims, TickState(robot, q, q, np.zeros(7), 0.01))
    assert b.lb[0] == b.ub[0] == -robot.v_max[0]
    assert "joint_position" in b.relaxed()
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("p", gain=1.0)], list(lims), dt=0.01)
    ctrl.set_target("p", q=q)  # the posture wants to stay out there
    cmd = ctrl.step(q)
    assert cmd.qdot[0] == pytest.approx(-robot.v_max[0])
    assert "joint_position" in cmd.relaxed_limits
    assert cmd.q_next[0] <= robot.q_max[0]


def test_position_braking_beats_acceleration() -> None:
    """Moving at v_max 1 cm before θ_max with a small θ̈_max: the range wins, acceleration gives way."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    q[0] = robot.q_max[0] - 0.01
    prev = np.zeros(7)
    prev[0] = robot.v_max[0]
    lims = _bound(robot, [limits.JointPositionLimit(), limits.JointVelocityLimit(),
                          limits.JointAccelerationLimit(2.0)])
    dt = 0.01
    b = combine(lims, TickState(robot, q, q, prev, dt))
    brake = _braking(np.array([0.01]), np.array([2.0]), dt)[0]
    assert brake < prev[0] - 2.0 * dt  # the contradiction is real
    assert b.ub[0] == pytest.approx(brake) and b.lb[0] == pytest.approx(brake)
    assert "joint_acceleration" in b.relaxed()


def test_acceleration_beats_the_damper() -> None:
    """Inside the margin band and still moving outwards: the damper asks to reverse at once, the
    acceleration bound only allows slowing by θ̈_max Δt — acceleration wins."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    q[0] = robot.q_max[0] - 0.05  # inside a 0.2 rad margin band
    prev = np.zeros(7)
    prev[0] = 0.5
    dt, a = 0.01, 10.0
    lims = _bound(robot, [limits.JointPositionLimit(margin=0.2, gain=0.5),
                          limits.JointVelocityLimit(), limits.JointAccelerationLimit(a)])
    b = combine(lims, TickState(robot, q, q, prev, dt))
    assert b.lb[0] == pytest.approx(0.5 - a * dt) and b.ub[0] == pytest.approx(0.5 - a * dt)
    assert "joint_position_damper" in b.relaxed()
    assert "joint_acceleration" not in b.relaxed()


# --------------------------------------------------------------------------------- closed loops


def _push_joint(robot, j, lims, dt, ticks, q0, target_offset=2.0, gain=50.0):
    """Posture task pulling joint j beyond θ_max (others held); ideal plant. Returns the run."""
    q = q0.copy()
    q_t = q0.copy()
    q_t[j] = robot.q_max[j] + target_offset
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("p", gain=gain)], lims, dt=dt)
    ctrl.set_target("p", q=q_t)
    qs, qdots, cmds = [q.copy()], [np.zeros(robot.n)], []
    for _ in range(ticks):
        cmd = ctrl.step(q)
        cmds.append(cmd)
        q = cmd.q_next
        qs.append(q.copy())
        qdots.append(cmd.qdot.copy())
    return np.array(qs), np.array(qdots), cmds


@pytest.mark.parametrize(("a_max", "dt"), [(5.0, 0.002), (20.0, 0.01), (3.0, 0.001)])
def test_braking_stops_inside_the_range_from_full_speed(a_max: float, dt: float) -> None:
    robot = qpkin.Robot.builtin("panda")
    j = 0
    q0 = robot.q_home.copy()
    q0[j] = robot.q_min[j] + 0.5
    lims = [limits.JointPositionLimit(), limits.JointVelocityLimit(),
            limits.JointAccelerationLimit(a_max)]
    v = robot.v_max[j]
    travel = robot.q_max[j] - q0[j]
    ticks = round((travel / v + 2 * v / a_max + 0.5) / dt)
    qs, qdots, cmds = _push_joint(robot, j, lims, dt, ticks, q0)
    reached = np.flatnonzero(qdots[:, j] >= v - 1e-9)
    assert reached.size, "the joint must reach v_max on the way (the state the test is about)"
    assert np.all(qs[:, j] <= robot.q_max[j] + BOUND_TOL), f"overshoot {qs[:, j].max() - robot.q_max[j]:.2e}"
    assert np.all(np.abs(np.diff(qdots[:, j])) <= a_max * dt + BOUND_TOL), "acceleration bound broken"
    assert not any("joint_acceleration" in c.relaxed_limits for c in cmds), "braking came too late"
    assert abs(qdots[-1, j]) < 1e-6, f"the joint must have stopped, θ̇ = {qdots[-1, j]:.2e}"
    stop = qs[-1, j]
    assert robot.q_max[j] - 0.01 < stop <= robot.q_max[j], (
        f"stopped {robot.q_max[j] - stop:.3f} rad before the limit"
    )
    # braking started from full speed, where it had to: distance v²/(2a) before the limit
    first_brake = reached[-1]
    dist = robot.q_max[j] - qs[first_brake + 1, j]
    assert dist == pytest.approx(v**2 / (2 * a_max), abs=2 * v * dt + 1e-6)


def test_damper_slows_the_arm_before_the_margin() -> None:
    robot = qpkin.Robot.builtin("panda")
    j, dt, margin, gamma = 0, 0.01, 0.2, 0.5
    q0 = robot.q_home.copy()
    q0[j] = robot.q_max[j] - 1.0
    band = robot.q_max[j] - margin
    v = robot.v_max[j]
    lims = [limits.JointPositionLimit(margin=margin, gain=gamma), limits.JointVelocityLimit()]
    qs, qdots, cmds = _push_joint(robot, j, lims, dt, 60, q0)
    d = band - qs[:-1, j]  # distance to the margin band at each tick
    # never enters the band, and at every tick θ̇ ≤ γ d / Δt (the damper), so the speed falls
    # geometrically (d_{k+1} = (1 − γ) d_k) once γ d/Δt < v_max, before the band is reached
    assert np.all(qs[:, j] <= band + BOUND_TOL)
    assert np.all(qdots[1:, j] <= gamma * d / dt + BOUND_TOL)
    slow = np.flatnonzero(qdots[1:, j] < v - 1e-6)
    assert slow.size and d[slow[0]] > v * dt, "the slowdown starts before the last full-speed tick"
    assert d[slow[0]] == pytest.approx(v * dt / gamma, rel=0.5)
    assert any("joint_position_damper" in a for a in cmds[slow[0]].active_limits)
    # without the damper (γ = 1, no margin) the joint arrives at the range end at full speed
    qs2, qdots2, _ = _push_joint(robot, j, [limits.JointPositionLimit(0.0, 1.0),
                                            limits.JointVelocityLimit()], dt, 60, q0)
    last_full = np.flatnonzero(qdots2[:, j] >= v - 1e-9)[-1]
    assert robot.q_max[j] - qs2[last_full, j] < v * dt + 1e-9
    assert np.all(qs2[:, j] <= robot.q_max[j] + BOUND_TOL)


def test_active_limits_are_named() -> None:
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    # velocity: posture wants 5 rad/s on joint3 upwards, joint5 downwards
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("p", gain=10.0)],
                            [limits.JointVelocityLimit()], dt=0.01)
    t = q.copy()
    t[2] += 0.5
    t[4] -= 0.5
    ctrl.set_target("p", q=t)
    cmd = ctrl.step(q)
    assert set(cmd.active_limits) == {"joint_velocity:joint3:upper", "joint_velocity:joint5:lower"}
    assert cmd.status is qpkin.Status.CONSTRAINED
    # position range: joint4 0.001 rad below its upper limit, pushed up
    q2 = q.copy()
    q2[3] = robot.q_max[3] - 1e-3
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("p", gain=10.0)],
                            [limits.JointPositionLimit(margin=0.0, gain=1.0),
                             limits.JointVelocityLimit()], dt=0.01)
    t = q2.copy()
    t[3] += 0.5
    ctrl.set_target("p", q=t)
    cmd = ctrl.step(q2)
    assert "joint_position:joint4:upper" in cmd.active_limits, cmd.active_limits
    # damper
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("p", gain=10.0)],
                            [limits.JointPositionLimit(margin=0.1, gain=0.5)], dt=0.01)
    q3 = q.copy()
    q3[3] = robot.q_max[3] - 0.12
    ctrl.set_target("p", q=q3 + np.eye(7)[3])
    cmd = ctrl.step(q3)
    assert cmd.active_limits == ("joint_position_damper:joint4:upper",), cmd.active_limits
    assert cmd.qdot[3] == pytest.approx(0.5 * 0.02 / 0.01)
    # acceleration (from rest)
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("p", gain=10.0)],
                            [limits.JointAccelerationLimit(1.0)], dt=0.01)
    t = q.copy()
    t[1] -= 0.5
    ctrl.set_target("p", q=t)
    cmd = ctrl.step(q)
    assert cmd.active_limits == ("joint_acceleration:joint2:lower",), cmd.active_limits
    assert cmd.qdot[1] == pytest.approx(-0.01)
    # frame speed: tcp pulled 0.5 m along +x at 10/s, limited to 0.05 m/s
    ctrl = qpkin.Controller(robot, [tasks.PositionTask("p", frame="tcp", gain=10.0)],
                            [limits.FrameSpeedLimit("tcp", 0.05)], dt=0.01)
    ctrl.set_target("p", position=robot.fk(q, "tcp")[:3, 3] + [0.5, 0.0, 0.0])
    cmd = ctrl.step(q)
    assert "frame_speed[tcp]:+x" in cmd.active_limits, cmd.active_limits
    assert cmd.status is qpkin.Status.CONSTRAINED
    # nothing active: nothing named
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("p", gain=1.0)],
                            [limits.JointPositionLimit(), limits.JointVelocityLimit(),
                             limits.JointAccelerationLimit(100.0)], dt=0.01)
    ctrl.set_target("p", q=q + 0.001)
    cmd = ctrl.step(q)
    assert cmd.active_limits == () and cmd.status is qpkin.Status.OK


@pytest.mark.parametrize("solver", SOLVERS)
def test_frame_speed_limit_holds_along_a_run(solver: str) -> None:
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    v_max, dt = 0.1, 0.01
    p0 = robot.fk(q, "tcp")[:3, 3]
    target = p0 + np.array([0.15, -0.1, 0.05])
    ctrl = make_controller(robot, [tasks.PositionTask("p", frame="tcp", gain=20.0),
                                   tasks.PostureTask("posture", gain=1.0, priority=1)],
                           [limits.JointPositionLimit(), limits.JointVelocityLimit(),
                            limits.FrameSpeedLimit("tcp", v_max)], solver=solver, dt=dt)
    ctrl.set_target("p", position=target)
    worst, active = 0.0, 0
    for _ in range(250):
        cmd = ctrl.step(q)
        assert cmd.status is not qpkin.Status.FALLBACK, cmd.message
        Jp = robot.jacobian(q, "tcp")[:3]
        worst = max(worst, float(np.abs(Jp @ cmd.qdot).max()))
        active += any(a.startswith("frame_speed[tcp]") for a in cmd.active_limits)
        q = cmd.q_next
    assert worst <= v_max + FRAME_SPEED_TOL, f"‖J_p θ̇‖∞ reached {worst:.6f} > {v_max}"
    assert active >= 10, "the limit must have been active for a while"
    assert np.linalg.norm(robot.fk(q, "tcp")[:3, 3] - target) < 1e-3, "and the target reached"


# --------------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: limits.JointPositionLimit(margin=-0.1), "joint_position.margin"),
        (lambda: limits.JointPositionLimit(margin=float("nan")), "joint_position.margin"),
        (lambda: limits.JointPositionLimit(gain=0.0), "joint_position.gain"),
        (lambda: limits.JointPositionLimit(gain=1.5), "joint_position.gain"),
        (lambda: limits.JointAccelerationLimit(None), "joint_acceleration.a_max"),  # type: ignore[arg-type]
        (lambda: limits.FrameSpeedLimit("tcp", 0.0), "frame_speed[tcp].v_max"),
    ],
)
def test_invalid_limit_parameters_name_the_field(make, field: str) -> None:
    with pytest.raises(qpkin.InvalidInput) as info:
        make()
    assert info.value.field == field


@pytest.mark.parametrize(
    ("lim", "field"),
    [
        (limits.JointVelocityLimit([1.0] * 3), "joint_velocity.v_max"),
        (limits.JointVelocityLimit(0.0), "joint_velocity.v_max"),
        (limits.JointAccelerationLimit(-1.0), "joint_acceleration.a_max"),
        (limits.JointPositionLimit(margin=3.0), "joint_position.margin"),
    ],
)
def test_limits_that_do_not_fit_the_robot_are_rejected(lim, field: str) -> None:
    robot = qpkin.Robot.builtin("panda")
    with pytest.raises(qpkin.InvalidInput) as info:
        qpkin.Controller(robot, [tasks.PostureTask("p")], [lim])
    assert info.value.field == field


def test_frame_speed_limit_on_an_unknown_frame() -> None:
    robot = qpkin.Robot.builtin("panda")
    with pytest.raises(qpkin.UnknownFrame, match="tcp"):
        qpkin.Controller(robot, [tasks.PostureTask("p")], [limits.FrameSpeedLimit("gripper", 0.1)])
