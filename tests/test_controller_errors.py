"""Bad input and solver failure.

- Bad input raises a specific qpkin exception that names the field, before any state changes:
  after a rejected call the next step gives exactly the command it would have given had the call
  never happened (checked against a twin controller fed the same good inputs).
- Every qpkin exception derives from ``qpkin.QpkinError``.
- A solver failure (a fake backend injected into ``ctrl._solvers``, or a QP made infeasible by a
  frame-speed limit against the box) returns status FALLBACK with a finite command inside the
  limits: the documented fallback, damped least squares of the top level clipped to the box.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from conftest import SOLVERS, make_controller

import qpkin
from qpkin import laws, limits, tasks
from qpkin.controller import FALLBACK_DAMPING
from qpkin.qp import QP, Solution, SolveStatus

#: Slack on bounds for fallback commands (rad/s, rad): they are clipped into the box exactly.
BOUND_TOL = 1e-9


def _stack(robot: qpkin.Robot, *, reference: bool = False) -> qpkin.Controller:
    """A controller with every target kind and every limit kind (so all state is exercised)."""
    ts = [
        tasks.FrameTask("tcp", frame="tcp", gain=10.0),
        tasks.OrientationTask("rot", frame="flange", gain=1.0, weight=1e-3),
        tasks.PositionTask("pos", frame="elbow", gain=1.0, weight=1e-3),
        tasks.RelativeFrameTask("rel", frame="tcp", root="link3", gain=1.0, weight=1e-3,
                                priority=1),
        tasks.PostureTask("posture", gain=1.0, weight=1e-2, priority=1),
        tasks.DampingTask("damp", weight=1e-3, priority=1),
    ]
    lims = [limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit(),
            limits.JointAccelerationLimit(20.0)]
    return qpkin.Controller(robot, ts, lims, dt=0.01,
                            integrate_from="reference" if reference else "measured")


def _good_targets(robot: qpkin.Robot, k: int) -> list[tuple[str, dict[str, Any]]]:
    T = robot.fk(robot.q_home, "tcp")
    T[:3, 3] += 0.01 * np.array([np.cos(k), np.sin(k), 0.5])
    return [
        ("tcp", {"pose": T, "twist": np.array([0.01 * k, 0, 0, 0, 0, 0.02])}),
        ("posture", {"q": robot.q_home + 0.01 * k}),
    ]


def _assert_same(a: qpkin.Command, b: qpkin.Command) -> None:
    np.testing.assert_array_equal(a.qdot, b.qdot)
    np.testing.assert_array_equal(a.q_next, b.q_next)
    assert a.status is b.status
    assert a.active_limits == b.active_limits
    assert a.errors.keys() == b.errors.keys()
    for k in a.errors:
        np.testing.assert_array_equal(a.errors[k], b.errors[k])


NOT_ORTHONORMAL = np.diag([1.0, 1.0, 1.001])
REFLECTION = np.diag([1.0, 1.0, -1.0])


def _pose(R: np.ndarray | None = None, p: Any = (0.3, 0.0, 0.5), last: Any = (0, 0, 0, 1)) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    T[3] = last
    return T


NAN3 = np.array([0.0, np.nan, 0.0])

#: (id, the bad call on a controller, exception type, the field it must name)
BAD_CALLS: list[tuple[str, Callable[[qpkin.Controller], Any], type, str]] = [
    ("q-nan", lambda c: c.step(np.full(7, np.nan)), qpkin.InvalidInput, "q_measured"),
    ("q-inf", lambda c: c.step(np.r_[np.zeros(6), np.inf]), qpkin.InvalidInput, "q_measured"),
    ("q-short", lambda c: c.step(np.zeros(6)), qpkin.InvalidInput, "q_measured"),
    ("q-long", lambda c: c.step(np.zeros(8)), qpkin.InvalidInput, "q_measured"),
    ("q-column", lambda c: c.step(np.zeros((7, 1))), qpkin.InvalidInput, "q_measured"),
    ("q-text", lambda c: c.step("home"), qpkin.InvalidInput, "q_measured"),
    ("unknown-task", lambda c: c.set_target("gripper", pose=np.eye(4)), qpkin.UnknownTask, ""),
    ("unknown-key", lambda c: c.set_target("tcp", velocity=np.zeros(3)), qpkin.InvalidInput,
     "tcp.velocity"),
    ("unknown-key-after-good-pose",
     lambda c: c.set_target("tcp", pose=_pose(), posture=np.zeros(7)),
     qpkin.InvalidInput, "tcp.posture"),
    ("pose-not-orthonormal", lambda c: c.set_target("tcp", pose=_pose(NOT_ORTHONORMAL)),
     qpkin.InvalidInput, "tcp.pose"),
    ("pose-reflection", lambda c: c.set_target("tcp", pose=_pose(REFLECTION)), qpkin.InvalidInput,
     "tcp.pose"),
    ("pose-nan", lambda c: c.set_target("tcp", pose=_pose(p=NAN3)), qpkin.InvalidInput, "tcp.pose"),
    ("pose-last-row", lambda c: c.set_target("tcp", pose=_pose(last=(0, 0, 1, 1))),
     qpkin.InvalidInput, "tcp.pose"),
    ("pose-shape", lambda c: c.set_target("tcp", pose=np.eye(3)), qpkin.InvalidInput, "tcp.pose"),
    ("good-pose-bad-twist",
     lambda c: c.set_target("tcp", pose=_pose(), twist=np.r_[np.zeros(5), np.nan]),
     qpkin.InvalidInput, "tcp.twist"),
    ("twist-shape", lambda c: c.set_target("tcp", twist=np.zeros(3)), qpkin.InvalidInput,
     "tcp.twist"),
    ("good-pose-bad-twist-frame",
     lambda c: c.set_target("tcp", pose=_pose(), twist=np.ones(6), twist_frame="tool"),
     qpkin.InvalidInput, "tcp.twist_frame"),
    ("rotation-not-orthonormal", lambda c: c.set_target("rot", rotation=NOT_ORTHONORMAL),
     qpkin.InvalidInput, "rot.rotation"),
    ("good-rotation-bad-omega",
     lambda c: c.set_target("rot", rotation=np.eye(3), angular_velocity=NAN3),
     qpkin.InvalidInput, "rot.angular_velocity"),
    ("position-nan", lambda c: c.set_target("pos", position=NAN3), qpkin.InvalidInput,
     "pos.position"),
    ("good-position-bad-velocity",
     lambda c: c.set_target("pos", position=np.zeros(3), velocity=np.zeros(4)),
     qpkin.InvalidInput, "pos.velocity"),
    ("relative-pose-reflection", lambda c: c.set_target("rel", pose=_pose(REFLECTION)),
     qpkin.InvalidInput, "rel.pose"),
    ("posture-q-short", lambda c: c.set_target("posture", q=np.zeros(6)), qpkin.InvalidInput,
     "posture.q"),
    ("good-q-bad-qdot",
     lambda c: c.set_target("posture", q=np.zeros(7), qdot=np.full(7, np.inf)),
     qpkin.InvalidInput, "posture.qdot"),
    ("damping-takes-no-target", lambda c: c.set_target("damp", q=np.zeros(7)), qpkin.InvalidInput,
     "damp"),
]


@pytest.mark.parametrize("reference", [False, True], ids=["measured", "reference"])
@pytest.mark.parametrize(("bad", "exc", "field"), [b[1:] for b in BAD_CALLS],
                         ids=[b[0] for b in BAD_CALLS])
def test_bad_input_is_rejected_before_any_state_changes(
    bad: Callable[[qpkin.Controller], Any], exc: type, field: str, reference: bool
) -> None:
    robot_a, robot_b = qpkin.Robot.builtin("panda"), qpkin.Robot.builtin("panda")
    a, b = _stack(robot_a, reference=reference), _stack(robot_b, reference=reference)
    q_a = q_b = robot_a.q_home.copy()
    for k in range(4):
        for name, target in _good_targets(robot_a, k):
            a.set_target(name, **target)
            b.set_target(name, **target)
        if k == 2:  # the bad call, mid-run, on `a` only, right before a step
            with pytest.raises(exc) as info:
                bad(a)
            err = info.value
            assert isinstance(err, qpkin.QpkinError)
            if field:
                assert err.field.startswith(field), f"field {err.field!r}, expected {field!r}"
                assert field.split(".")[-1] in str(err)
            else:
                assert "gripper" in str(err) and "tcp" in str(err)  # names what exists
        ca, cb = a.step(q_a), b.step(q_b)
        _assert_same(ca, cb)
        # a slightly lagging plant, so that the reference integration has state to corrupt
        q_a = q_b = ca.q_next - 1e-4 * ca.qdot


@pytest.mark.parametrize(("bad", "exc", "field"), [b[1:] for b in BAD_CALLS[:6]],
                         ids=[b[0] for b in BAD_CALLS[:6]])
def test_bad_first_measurement_leaves_the_controller_fresh(bad, exc, field) -> None:
    """A rejected first step must not latch targets from the bad state (init happens at tick 0)."""
    a, b = _stack(qpkin.Robot.builtin("panda")), _stack(qpkin.Robot.builtin("panda"))
    with pytest.raises(exc):
        bad(a)
    q = a.robot.q_home + 0.05
    _assert_same(a.step(q), b.step(q))


def test_every_exception_derives_from_qpkin_error() -> None:
    for cls in (qpkin.InvalidInput, qpkin.UnknownFrame, qpkin.UnknownTask,
                qpkin.SolverUnavailable, qpkin.ConfigError, qpkin.UnknownRobot):
        assert issubclass(cls, qpkin.QpkinError), cls
    assert issubclass(qpkin.QpkinError, Exception)


@pytest.mark.parametrize(
    ("build", "exc", "field"),
    [
        (lambda r: qpkin.Controller(r, [tasks.PostureTask("p")], dt=0.0), qpkin.InvalidInput, "dt"),
        (lambda r: qpkin.Controller(r, [tasks.PostureTask("p")], dt=float("nan")),
         qpkin.InvalidInput, "dt"),
        (lambda r: qpkin.Controller(r, [tasks.PostureTask("p")], damping=-1.0),
         qpkin.InvalidInput, "damping"),
        (lambda r: qpkin.Controller(r, []), qpkin.InvalidInput, "tasks"),
        (lambda r: qpkin.Controller(r, [tasks.PostureTask("p"), tasks.DampingTask("p")]),
         qpkin.InvalidInput, "tasks"),
        (lambda r: qpkin.Controller(r, [tasks.PostureTask("p")], integrate_from="model"),
         qpkin.InvalidInput, "integrate_from"),
        (lambda r: tasks.PostureTask("p", priority=-1), qpkin.InvalidInput, "p.priority"),
        (lambda r: tasks.FrameTask("t", frame="tcp", error="world"), qpkin.InvalidInput, "t.error"),
        (lambda r: tasks.FrameTask("t", frame="tcp", twist_frame="tool"), qpkin.InvalidInput,
         "t.twist_frame"),
        (lambda r: qpkin.Controller(r, [tasks.FrameTask("t", frame="tcp", gain=-1.0)]),
         qpkin.InvalidInput, "t.gain"),
        (lambda r: qpkin.Controller(r, [tasks.FrameTask("t", frame="tcp", weight=[1.0] * 5)]),
         qpkin.InvalidInput, "t.weight"),
        (lambda r: qpkin.Controller(r, [tasks.FrameTask("t", frame="tcp", mask=[True] * 3)]),
         qpkin.InvalidInput, "t.mask"),
        (lambda r: qpkin.Controller(r, [tasks.FrameTask("t", frame="tcp", mask=[False] * 6)]),
         qpkin.InvalidInput, "t.mask"),
        (lambda r: tasks.RelativeFrameTask("t", frame="tcp", root="tcp"), qpkin.InvalidInput,
         "t.root"),
    ],
)
def test_bad_construction_names_the_field(build, exc, field: str) -> None:
    robot = qpkin.Robot.builtin("panda")
    with pytest.raises(exc) as info:
        build(robot)
    assert info.value.field == field


def test_unknown_frame_or_joint_in_a_task() -> None:
    robot = qpkin.Robot.builtin("panda")
    with pytest.raises(qpkin.UnknownFrame) as info:
        qpkin.Controller(robot, [tasks.FrameTask("t", frame="gripper")])
    assert "gripper" in str(info.value) and "tcp" in str(info.value) and "link3" in str(info.value)
    with pytest.raises(qpkin.UnknownFrame) as info2:
        qpkin.Controller(robot, [tasks.PostureTask("p", joints=["joint1", "finger"])])
    assert "finger" in str(info2.value) and "joint7" in str(info2.value)


def test_unknown_solver_lists_the_installed_ones() -> None:
    robot = qpkin.Robot.builtin("panda")
    with pytest.raises(qpkin.SolverUnavailable) as info:
        qpkin.Controller(robot, [tasks.PostureTask("p")], solver="gurobi-nonexistent")
    for name in qpkin.solvers.available():
        assert name in str(info.value)


def test_unknown_task_in_task_lookup() -> None:
    ctrl = qpkin.Controller(qpkin.Robot.builtin("ur5e"), [tasks.PostureTask("p")])
    with pytest.raises(qpkin.UnknownTask, match="p"):
        ctrl.task("q")


# --------------------------------------------------------------------------------- fallback


class FakeSolver:
    """A backend that fails in a chosen way, counting its calls."""

    def __init__(self, mode: str) -> None:
        self.name = f"fake-{mode}"
        self.mode = mode
        self.calls = 0

    def reset(self) -> None:
        pass

    def solve(self, qp: QP) -> Solution:
        self.calls += 1
        if self.mode == "failed":
            return Solution(np.full(qp.n, np.nan), SolveStatus.FAILED, solver=self.name)
        if self.mode == "infeasible":
            return Solution(np.full(qp.n, np.nan), SolveStatus.INFEASIBLE, solver=self.name)
        if self.mode == "nan-but-solved":
            return Solution(np.full(qp.n, np.nan), SolveStatus.SOLVED, solver=self.name)
        if self.mode == "out-of-bounds":  # claims success with an x far outside the box
            return Solution(np.full(qp.n, 1e3), SolveStatus.SOLVED, solver=self.name)
        raise AssertionError(self.mode)


def _fallback_controller(robot: qpkin.Robot, mode: str, level: int | None = None):
    ts = [tasks.FrameTask("tcp", frame="tcp", gain=10.0),
          tasks.PostureTask("posture", gain=1.0, priority=1)]
    lims = [limits.JointPositionLimit(), limits.JointVelocityLimit(0.3),
            limits.JointAccelerationLimit(30.0)]
    ctrl = make_controller(robot, ts, lims, solver="daqp", dt=0.01, damping=1e-6)
    fakes = [FakeSolver(mode) for _ in ctrl._solvers]
    if level is None:
        ctrl._solvers = list(fakes)
    else:
        ctrl._solvers[level] = fakes[level]
    return ctrl, fakes


@pytest.mark.parametrize("far", [False, True], ids=["limits-inactive", "limits-active"])
@pytest.mark.parametrize("mode", ["failed", "infeasible", "nan-but-solved", "out-of-bounds"])
def test_solver_failure_returns_the_documented_fallback(mode: str, far: bool) -> None:
    robot = qpkin.Robot.builtin("panda")
    ctrl, fakes = _fallback_controller(robot, mode)
    q = robot.q_home.copy()
    T_d = robot.fk(q, "tcp")
    T_d[:3, 3] += [0.3, 0.0, 0.0] if far else [0.002, 0.0, 0.0]
    ctrl.set_target("tcp", pose=T_d)
    prev = np.zeros(robot.n)
    for _ in range(3):
        cmd = ctrl.step(q)
        assert fakes[0].calls >= 1, "the fake backend must have been asked"
        assert cmd.status is qpkin.Status.FALLBACK
        assert "fail" in cmd.message
        assert np.all(np.isfinite(cmd.qdot)) and np.all(np.isfinite(cmd.q_next))
        b = ctrl.last_bounds
        assert b is not None
        assert np.all(cmd.qdot >= b.lb - BOUND_TOL) and np.all(cmd.qdot <= b.ub + BOUND_TOL)
        assert np.all(np.abs(cmd.qdot) <= 0.3 + BOUND_TOL)
        assert np.all(np.abs(cmd.qdot - prev) <= 30.0 * 0.01 + BOUND_TOL)
        assert np.all(cmd.q_next >= robot.q_min) and np.all(cmd.q_next <= robot.q_max)
        # the documented fallback: DLS of the (weighted) top level, λ = max(damping, 1e-3),
        # clipped to the box
        robot.update(q)
        rows = ctrl.task("tcp").rows(robot, q)
        Aw, bw = rows.w[:, None] * rows.A, rows.w * rows.b
        dls = laws.damped_least_squares(Aw, bw, max(1e-6, FALLBACK_DAMPING))
        np.testing.assert_allclose(cmd.qdot, np.clip(dls, b.lb, b.ub), atol=1e-12)
        prev, q = cmd.qdot, cmd.q_next


def test_lower_level_failure_keeps_the_levels_above() -> None:
    robot = qpkin.Robot.builtin("panda")
    ctrl, fakes = _fallback_controller(robot, "failed", level=1)
    top = make_controller(robot, [tasks.FrameTask("tcp", frame="tcp", gain=10.0)],
                          [limits.JointPositionLimit(), limits.JointVelocityLimit(0.3),
                           limits.JointAccelerationLimit(30.0)], solver="daqp", dt=0.01,
                          damping=1e-6)
    q = robot.q_home.copy()
    T_d = robot.fk(q, "tcp")
    T_d[:3, 3] += [0.01, 0.0, 0.0]
    for c in (ctrl, top):
        c.set_target("tcp", pose=T_d)
    cmd, ref = ctrl.step(q), top.step(q)
    assert fakes[1].calls == 1
    assert cmd.status is qpkin.Status.FALLBACK and "level 1" in cmd.message
    np.testing.assert_allclose(cmd.qdot, ref.qdot, atol=1e-12)


@pytest.mark.parametrize("solver", SOLVERS)
def test_frame_speed_against_the_box_is_infeasible_and_falls_back(solver: str) -> None:
    """Every joint measured beyond θ_max: the box pins θ̇ = −v_max on every joint, which moves
    the tcp faster than 1 mm/s: no θ̇ satisfies both. The controller must not raise."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_max + 0.05
    ctrl = make_controller(robot, [tasks.FrameTask("tcp", frame="tcp", gain=1.0)],
                           [limits.JointPositionLimit(), limits.JointVelocityLimit(),
                            limits.FrameSpeedLimit("tcp", 1e-3)], solver=solver, dt=0.002)
    cmd = ctrl.step(q)
    assert cmd.status is qpkin.Status.FALLBACK, (cmd.status, cmd.message)
    assert np.all(np.isfinite(cmd.qdot))
    np.testing.assert_allclose(cmd.qdot, -robot.v_max, atol=BOUND_TOL)  # the only in-box command
    assert np.all(cmd.q_next <= robot.q_max) and np.all(cmd.q_next >= robot.q_min)


def test_controller_recovers_after_a_fallback() -> None:
    """Once the backend works again, the next tick is an ordinary solve (no latched state)."""
    robot = qpkin.Robot.builtin("iiwa14")
    ctrl, _ = _fallback_controller(robot, "failed")
    twin = make_controller(robot, [tasks.FrameTask("tcp", frame="tcp", gain=10.0),
                                   tasks.PostureTask("posture", gain=1.0, priority=1)],
                           [limits.JointPositionLimit(), limits.JointVelocityLimit(0.3),
                            limits.JointAccelerationLimit(30.0)], solver="daqp", dt=0.01,
                           damping=1e-6)
    q = robot.q_home.copy()
    T_d = robot.fk(q, "tcp")
    T_d[:3, 3] += [0.002, 0.0, 0.0]
    for c in (ctrl, twin):
        c.set_target("tcp", pose=T_d)
        c.set_target("posture", q=q)
    bad = ctrl.step(q)
    assert bad.status is qpkin.Status.FALLBACK
    ctrl._solvers = [qpkin.solvers.make("daqp") for _ in ctrl._solvers]
    twin.qdot_prev = bad.qdot.copy()  # same history as the controller that fell back: its
    twin._residual = list(ctrl._residual)  # command, and its tasks' residuals (residual damping)
    q = bad.q_next
    _assert_same(ctrl.step(q), twin.step(q))
