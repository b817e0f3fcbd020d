"""Strict priorities: a lower level never changes what a higher level achieves.

At one state, the same controller problem is solved with and without the lower level(s); the
higher level's achieved task velocity A_0 θ̇ must be identical (to :data:`STRICT_TOL`), with no
limit active and with limits made active on purpose — by the higher level itself (a tight
velocity bound, an acceleration bound), by the lower level (it asks for more than the bounds
allow) and by a joint sitting at its position limit. Each scenario runs on every solve path, and
the lower level must have been solved and must have changed θ̇ (else the test proves nothing).

Also: the QPs of a tick can be inspected without a solver (``ctrl.last_result.qps``), a single
level with weights is the weighted least-squares problem it claims to be, and every solver
backend gives the same θ̇ as the reference backend (daqp) on the same controller problems —
prioritised stacks with and without active limits, over a short closed loop with an
acceleration bound — within the per-backend table :data:`BACKEND_TOL`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from conftest import SHORTCUT, SOLVE_PATHS, make_controller

import qpkin
from qpkin import limits, tasks
from qpkin.hierarchy import null_space_basis

#: |A_0 θ̇(with lower levels) − A_0 θ̇(without)| in m/s and rad/s (the issue's requirement: the
#: two solves share the level-0 QP, so only the round-off of A_0 Z ≈ 1e-16 separates them; the
#: iterative backends add their ~1e-9 primal residual on the lower level's constraints, which
#: the final clip to the box can turn into a task-space change of the same order).
STRICT_TOL = 1e-9
#: The lower level must move θ̇ by at least this much (rad/s) for the scenario to mean anything.
MIN_LOWER_EFFECT = 1e-3


@dataclass(frozen=True)
class Scenario:
    id: str
    limits: Callable[[qpkin.Robot], list[qpkin.limits.Limit]]
    #: (q, position target offset (m), posture target, posture gain)
    setup: Callable[[qpkin.Robot], tuple[np.ndarray, np.ndarray, np.ndarray, float]]
    #: Substring that must appear in the active limits of the run with the lower level ("" none).
    active: str


def _home(robot: qpkin.Robot) -> np.ndarray:
    return robot.q_home.copy()


def _near_upper_limit(robot: qpkin.Robot) -> np.ndarray:
    q = robot.q_home.copy()
    q[3] = robot.q_max[3] - 1e-4  # joint4 right at its upper limit
    return q


SCENARIOS = [
    Scenario(
        "no-limit-active",
        lambda r: [limits.JointPositionLimit(), limits.JointVelocityLimit()],
        lambda r: (_home(r), np.array([0.02, 0.01, -0.01]), _home(r) + 0.3, 1.0),
        "",
    ),
    Scenario(
        "velocity-limit-active-at-level-0",
        lambda r: [limits.JointPositionLimit(), limits.JointVelocityLimit(0.05)],
        lambda r: (_home(r), np.array([0.3, 0.1, -0.1]), _home(r) + 0.3, 1.0),
        "joint_velocity",
    ),
    Scenario(
        "velocity-limit-active-by-level-1",
        lambda r: [limits.JointPositionLimit(), limits.JointVelocityLimit(0.5)],
        lambda r: (_home(r), np.array([0.02, 0.01, -0.01]), _home(r) + 2.0, 5.0),
        "joint_velocity",
    ),
    Scenario(
        "acceleration-limit-active",
        lambda r: [limits.JointPositionLimit(), limits.JointVelocityLimit(),
                   limits.JointAccelerationLimit(5.0)],
        lambda r: (_home(r), np.array([0.02, 0.01, -0.01]), _home(r) + 1.0, 5.0),
        "joint_acceleration",
    ),
    Scenario(
        "position-limit-active",
        lambda r: [limits.JointPositionLimit(), limits.JointVelocityLimit()],
        lambda r: (_near_upper_limit(r), np.array([0.02, 0.01, -0.01]),
                   _near_upper_limit(r) + np.array([1.0, 0, 0, 1.0, 0, 0, 0]), 5.0),
        "joint_position",
    ),
    Scenario(
        "position-limit-and-saturated-level-0",
        lambda r: [limits.JointPositionLimit(), limits.JointVelocityLimit()],
        # the position target is the home tcp, 7 cm away from this state: level 0 saturates
        lambda r: (_near_upper_limit(r), r.fk(r.q_home, "tcp")[:3, 3]
                   - r.fk(_near_upper_limit(r), "tcp")[:3, 3] + np.array([0.02, 0.01, -0.01]),
                   _near_upper_limit(r) + np.array([1.0, 0, 0, 1.0, 0, 0, 0]), 5.0),
        "joint_velocity",
    ),
]


def _solve(robot: qpkin.Robot, scenario: Scenario, path: str, lower: bool):
    q, offset, q_rest, gain = scenario.setup(robot)
    ts: list[tasks.Task] = [tasks.PositionTask("tcp", frame="tcp", gain=10.0)]
    if lower:
        ts.append(tasks.PostureTask("posture", gain=gain, priority=1))
    ctrl = make_controller(robot, ts, scenario.limits(robot), solver=path, dt=0.01)
    ctrl.set_target("tcp", position=robot.fk(q, "tcp")[:3, 3] + offset)
    if lower:
        ctrl.set_target("posture", q=q_rest)
    cmd = ctrl.step(q)
    robot.update(q)
    A0 = ctrl.task("tcp").rows(robot, q).A
    return ctrl, cmd, A0


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("scenario", SCENARIOS, ids=[s.id for s in SCENARIOS])
def test_lower_level_never_changes_higher_level(scenario: Scenario, path: str) -> None:
    robot = qpkin.Robot.builtin("panda")
    _, top, A0 = _solve(robot, scenario, path, lower=False)
    ctrl, full, _ = _solve(robot, scenario, path, lower=True)
    if scenario.active:
        assert any(scenario.active in a for a in full.active_limits), (
            f"scenario must make {scenario.active} active; active: {full.active_limits}"
        )
    else:
        assert full.active_limits == () and top.active_limits == ()
    diff = float(np.abs(A0 @ full.qdot - A0 @ top.qdot).max())
    assert diff <= STRICT_TOL, f"{scenario.id}/{path}: |ΔA_0θ̇| = {diff:.2e}"
    # The lower level was solved (no fallback) and it did something.
    assert full.status is not qpkin.Status.FALLBACK, (
        f"{scenario.id}/{path}: {full.message}; level results "
        f"{[(s.solver, s.status.value) for s in ctrl.last_result.solutions]}"
    )
    effect = float(np.abs(full.qdot - top.qdot).max())
    assert effect >= MIN_LOWER_EFFECT, f"the lower level changed θ̇ by only {effect:.1e}"


@pytest.mark.parametrize("path", [SHORTCUT, "daqp", "proxqp"])
def test_three_levels_each_keeps_the_ones_above(path: str) -> None:
    """Position (0) > orientation (1) > posture (2): A_0 θ̇ is unchanged by levels 1-2, and A_1 θ̇
    by level 2 (as far as level 1 is achievable in the null space of level 0)."""
    robot = qpkin.Robot.builtin("iiwa14")
    q = robot.q_home.copy()
    T = robot.fk(q, "tcp")
    R_d = qpkin.se3.so3_exp(np.array([0.02, -0.01, 0.03])) @ T[:3, :3]
    lims = [limits.JointPositionLimit(), limits.JointVelocityLimit()]

    def run(levels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ts: list[tasks.Task] = [tasks.PositionTask("pos", frame="tcp", gain=10.0)]
        if levels > 1:
            ts.append(tasks.OrientationTask("rot", frame="tcp", gain=10.0, priority=1))
        if levels > 2:
            ts.append(tasks.PostureTask("posture", gain=5.0, priority=2))
        ctrl = make_controller(robot, ts, lims, solver=path, dt=0.01)
        ctrl.set_target("pos", position=T[:3, 3] + np.array([0.01, 0.0, -0.005]))
        if levels > 1:
            ctrl.set_target("rot", rotation=R_d)
        if levels > 2:
            ctrl.set_target("posture", q=q + 0.2)
        cmd = ctrl.step(q)
        assert cmd.status is not qpkin.Status.FALLBACK, cmd.message
        robot.update(q)
        A0 = ctrl.task("pos").rows(robot, q).A
        J_w = robot.jacobian(q, "tcp")[3:]
        return cmd.qdot, A0, J_w

    x1, A0, A1 = run(1)
    x2, _, _ = run(2)
    x3, _, _ = run(3)
    assert np.abs(A0 @ x2 - A0 @ x1).max() <= STRICT_TOL
    assert np.abs(A0 @ x3 - A0 @ x1).max() <= STRICT_TOL
    assert np.abs(A1 @ x3 - A1 @ x2).max() <= STRICT_TOL
    assert np.abs(x3 - x2).max() >= MIN_LOWER_EFFECT and np.abs(x2 - x1).max() >= MIN_LOWER_EFFECT


def test_full_rank_top_level_leaves_nothing_below() -> None:
    """ur5e: a 6-D frame task uses every joint; the posture level has no null space to act in."""
    robot = qpkin.Robot.builtin("ur5e")
    q = robot.q_home + 0.1
    T_d = robot.fk(q, "tcp")
    T_d[:3, 3] += [0.01, 0.02, 0.0]
    alone = qpkin.Controller(robot, [tasks.FrameTask("tcp", frame="tcp", gain=5.0)], dt=0.01)
    both = qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=5.0),
         tasks.PostureTask("posture", gain=5.0, priority=1)],
        dt=0.01,
    )
    for c in (alone, both):
        c.set_target("tcp", pose=T_d)
    both.set_target("posture", q=q + 1.0)
    a, b = alone.step(q), both.step(q)
    np.testing.assert_allclose(b.qdot, a.qdot, atol=STRICT_TOL)
    assert b.status is not qpkin.Status.FALLBACK


def test_null_space_basis_is_orthonormal_and_annihilates() -> None:
    rng = np.random.default_rng(0)
    for rows, n in [(3, 7), (6, 7), (6, 6), (2, 3)]:
        A = rng.normal(size=(rows, n))
        Z = null_space_basis(A)
        assert Z.shape == (n, n - rows)
        np.testing.assert_allclose(A @ Z, 0.0, atol=1e-12)
        np.testing.assert_allclose(Z.T @ Z, np.eye(n - rows), atol=1e-12)
    # a rank-deficient A (a repeated row): the basis has the size of the true null space
    A = rng.normal(size=(2, 7))
    A = np.vstack((A, A[0]))
    assert null_space_basis(A).shape == (7, 5)


# --------------------------------------------------------------------------------- the QP itself


def test_level_qp_is_the_weighted_least_squares_problem() -> None:
    """One level, two tasks with weights: H = AᵀW²A + λI, g = −AᵀW²b, box = the limits; the
    solution is (AᵀW²A + λI)⁻¹AᵀW²b when no bound is active."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home + 0.05
    lam = 1e-4
    w_f = np.array([1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
    w_p = 0.1
    ctrl = qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=4.0, weight=w_f),
         tasks.PostureTask("posture", gain=2.0, weight=w_p)],
        [limits.JointVelocityLimit()],
        dt=0.01, damping=lam,
    )
    T_d = robot.fk(q, "tcp")
    T_d[:3, 3] += [0.02, -0.01, 0.03]
    q_rest = q + 0.2
    ctrl.set_target("tcp", pose=T_d)
    ctrl.set_target("posture", q=q_rest)
    cmd = ctrl.step(q)
    assert ctrl.last_result is not None and len(ctrl.last_result.qps) == 1
    qp = ctrl.last_result.qps[0]

    Jb = robot.jacobian(q, "tcp", "body")
    e = qpkin.laws.se3_error(robot.fk(q, "tcp"), T_d)
    A = np.vstack((Jb, np.eye(robot.n)))
    b = np.concatenate((4.0 * e, 2.0 * (q_rest - q)))
    W2 = np.diag(np.concatenate((w_f, np.full(robot.n, w_p))) ** 2)
    H = A.T @ W2 @ A + lam * np.eye(robot.n)
    g = -A.T @ W2 @ b
    np.testing.assert_allclose(qp.H, H, atol=1e-12)
    np.testing.assert_allclose(qp.g, g, atol=1e-12)
    np.testing.assert_array_equal(qp.lb, -robot.v_max)
    np.testing.assert_array_equal(qp.ub, robot.v_max)
    assert cmd.status is qpkin.Status.OK
    np.testing.assert_allclose(cmd.qdot, np.linalg.solve(H, -g), atol=1e-9)


# --------------------------------------------------------------------------------- every backend


@dataclass(frozen=True)
class BackendTol:
    """|θ̇_s − θ̇_ref|∞ ≤ floor + c / λ_min(H₀) (rad/s): the solve's accuracy along the least
    penalised direction of the level-0 Hessian (round-off eps·‖H‖ for factorisations, the dual
    residual ~1e-9 for the iterative backends), plus a floor for their stopping tolerances."""

    floor: float
    c: float


#: Per-backend tolerance against the reference backend (daqp, an exact active-set method).
#: Observed worst: factorisations ≤ 5e-11 (ratio ≤ 0.05 of the bound); proxqp/osqp ≤ 6e-4 at
#: λ_min = 1e-6 (a frame task alone on a 7-DoF arm: ratio ≤ 0.2).
BACKEND_TOL: dict[str, BackendTol] = {
    "daqp": BackendTol(1e-10, 1e-15),
    "quadprog": BackendTol(1e-10, 1e-15),
    "qpsolvers:daqp": BackendTol(1e-10, 1e-15),
    "qpsolvers:quadprog": BackendTol(1e-10, 1e-15),
    "proxqp": BackendTol(1e-7, 3e-9),
    "qpsolvers:proxqp": BackendTol(1e-7, 3e-9),
    "osqp": BackendTol(1e-7, 3e-9),
    "qpsolvers:osqp": BackendTol(1e-7, 3e-9),
}
#: Any other installed qpsolvers backend: assumed iterative, with a 10× looser floor.
OTHER_TOL = BackendTol(1e-6, 3e-8)
REFERENCE = "daqp"


def _problem(kind: str):
    """(robot name, tasks, limits, damping, q, targets) of one controller problem."""
    lims_v = lambda v=None: [limits.JointPositionLimit(), limits.JointVelocityLimit(v)]  # noqa: E731
    if kind == "frame-alone":  # level 0 only, null space damped by λ = 1e-6 only
        return ("panda", [tasks.FrameTask("tcp", frame="tcp", gain=10.0)], lims_v(), 1e-6,
                None, {"tcp": [0.01, -0.02, 0.01]}, None)
    if kind == "frame+posture-one-level":
        return ("panda", [tasks.FrameTask("tcp", frame="tcp", gain=10.0),
                          tasks.PostureTask("posture", gain=1.0, weight=1e-2)], lims_v(), 1e-6,
                None, {"tcp": [0.01, -0.02, 0.01]}, 0.3)
    if kind == "frame+posture-one-level-saturated":
        return ("panda", [tasks.FrameTask("tcp", frame="tcp", gain=10.0),
                          tasks.PostureTask("posture", gain=1.0, weight=1e-2)], lims_v(0.2), 1e-6,
                None, {"tcp": [0.2, -0.1, 0.1]}, 0.3)
    if kind == "two-levels":
        return ("iiwa14", [tasks.FrameTask("tcp", frame="tcp", gain=10.0),
                           tasks.PostureTask("posture", gain=2.0, priority=1)], lims_v(), 1e-6,
                None, {"tcp": [0.01, 0.01, -0.01]}, 0.5)
    if kind == "two-levels-saturated":
        return ("iiwa14", [tasks.FrameTask("tcp", frame="tcp", gain=10.0),
                           tasks.PostureTask("posture", gain=20.0, priority=1)], lims_v(0.1), 1e-6,
                None, {"tcp": [0.002, 0.002, -0.002]}, 1.5)
    if kind == "frame-speed":
        return ("panda", [tasks.PositionTask("p", frame="tcp", gain=20.0),
                          tasks.PostureTask("posture", gain=1.0, priority=1)],
                [*lims_v(), limits.FrameSpeedLimit("tcp", 0.05)], 1e-6,
                None, {"p": [0.2, 0.0, 0.0]}, 0.2)
    if kind == "ur5e-square":
        return ("ur5e", [tasks.FrameTask("tcp", frame="tcp", gain=5.0)], lims_v(0.3), 1e-6,
                None, {"tcp": [0.1, 0.05, 0.0]}, None)
    raise AssertionError(kind)


PROBLEMS = ["frame-alone", "frame+posture-one-level", "frame+posture-one-level-saturated",
            "two-levels", "two-levels-saturated", "frame-speed", "ur5e-square"]


def _run_problem(kind: str, solver: str, ticks: int = 5):
    """A short closed loop with an acceleration limit; returns per tick (θ̇, λ_min(H₀), active)."""
    name, ts, lims, damping, _, offsets, posture = _problem(kind)
    robot = qpkin.Robot.builtin(name)
    lims = [*lims, limits.JointAccelerationLimit(40.0)]
    ctrl = make_controller(robot, ts, lims, solver=solver, dt=0.01, damping=damping)
    q = robot.q_home.copy()
    for task, off in offsets.items():
        if isinstance(ctrl.task(task), tasks.PositionTask):
            ctrl.set_target(task, position=robot.fk(q, "tcp")[:3, 3] + off)
        else:
            T = robot.fk(q, "tcp")
            T[:3, 3] += off
            ctrl.set_target(task, pose=T)
    if posture is not None:
        ctrl.set_target("posture", q=q + posture)
    out = []
    for _ in range(ticks):
        cmd = ctrl.step(q)
        assert cmd.status is not qpkin.Status.FALLBACK, f"{kind}/{solver}: {cmd.message}"
        H0 = ctrl.last_result.qps[0].H
        out.append((cmd.qdot, float(np.linalg.eigvalsh(H0)[0]), cmd.active_limits))
        q = cmd.q_next
    return out


@pytest.mark.parametrize("solver", [s for s in SOLVE_PATHS if s not in (REFERENCE,)])
@pytest.mark.parametrize("kind", PROBLEMS)
def test_every_backend_gives_the_same_qdot(kind: str, solver: str) -> None:
    ref = _run_problem(kind, REFERENCE)
    got = _run_problem(kind, solver)
    tol = BACKEND_TOL.get(solver, OTHER_TOL) if solver != SHORTCUT else BACKEND_TOL["daqp"]
    if "saturated" in kind or kind in ("frame-speed", "ur5e-square"):
        assert any(r[2] for r in ref), f"{kind}: a limit must be active"
    for k, ((x_ref, lam, _), (x, _, _)) in enumerate(zip(ref, got, strict=True)):
        bound = tol.floor + tol.c / lam
        err = float(np.abs(x - x_ref).max())
        assert err <= bound, f"{kind}/{solver} tick {k}: |θ̇ − θ̇_daqp| = {err:.2e} > {bound:.2e}"
