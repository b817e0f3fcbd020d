"""A task kind, a limit kind and a solver backend defined here, outside qpkin, used from Python,
YAML and a real ``qpkin serve`` process through the Python client, with no change to qpkin.

- ``frame_height`` (:class:`HeightTask`): keep a frame's height z = p_z at z_d(t), with
  feedforward ż_d: e = z_d − p_z, A = (J_p)_z (the z row of the world-aligned Jacobian),
  ẋ_ff = ż_d. Its targets travel as the generic ``values`` wire kind.
- ``half_space`` (:class:`HalfSpaceLimit`): keep a frame's origin in the half-space nᵀp ≤ d
  with a velocity damper, one inequality row nᵀ J_p θ̇ ≤ γ (d − nᵀp)/Δt (γ ∈ (0, 1]). It goes
  through the generic limit path (``constraints``).
- ``checked`` (:class:`CheckedSolver`): a backend that delegates to daqp and records every
  solve, registered with :func:`qpkin.solvers.register`; checked against daqp itself.

The server process learns the kinds the documented way for processes: an entry point in the
``qpkin.kinds`` group (a ``.dist-info`` written into a temporary directory on its PYTHONPATH)
that names this module. References: the task law ė = −K e (its discrete form), the plane
itself (an invariant: the frame never crosses it), and an in-process controller built from the
same YAML (the service must equal it to 1e-9).
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

import qpkin
import qpkin.config as qc
from qpkin import limits, solvers, tasks
from qpkin.qp import QP, Solution
from qpkin.robot import Robot
from qpkin.validation import vector

Array = NDArray[np.float64]
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _number(value: Any, field: str) -> float:
    """A finite number given as a float or as a one-element sequence (how the wire sends it)."""
    return float(vector(np.asarray(value, dtype=np.float64).reshape(-1), 1, field)[0])


@tasks.register
class HeightTask(tasks.Task):
    """Keep the height of a frame's origin (1 axis z, world): e = z_d − p_z, A = (J_p)_z.

    Targets: ``height`` (m, world z) and ``velocity`` (ż_d, m/s).

    Args:
        frame: The frame whose origin height is controlled.
    """

    axes = ("z",)
    kind = "frame_height"
    target_keys = ("height", "velocity")
    target_wire = "values"
    error_parts = (tasks.ErrorPart("height", "m"),)

    def __init__(self, name: str, *, frame: str, **kw: Any) -> None:
        super().__init__(name, **kw)
        self.frame = frame
        self.height: float | None = None
        self.velocity = 0.0
        self._fid = (0, 0)

    def _bind(self, robot: Robot) -> None:
        self._fid = robot.frame_id(self.frame)

    def set_target(self, **target: Any) -> None:
        self._unknown_keys(target)
        h = _number(target["height"], f"{self.name}.height") if "height" in target else None
        v = _number(target["velocity"], f"{self.name}.velocity") if "velocity" in target else None
        if h is not None:
            self.height = h
        if v is not None:
            self.velocity = v

    def init_target(self, robot: Robot, q: Array) -> None:
        if self.height is None:
            self.height = float(robot.pose(self._fid)[2, 3])

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        assert self.height is not None
        z = robot.pose(self._fid)[2, 3]
        J = robot.jac_world_aligned(self._fid)[2:3]
        return np.array([self.height - z]), J, np.array([self.velocity])


@limits.register
class HalfSpaceLimit(limits.Limit):
    """Keep a frame's origin in the half-space nᵀp ≤ d: nᵀ J_p θ̇ ≤ γ (d − nᵀp)/Δt.

    Args:
        frame: The limited frame.
        normal: The outward normal n (3, world; normalised here).
        offset: d in m: the plane is nᵀp = d.
        gain: Damper gain γ in (0, 1]: the fraction of the remaining distance one tick may close.
    """

    kind = "half_space"

    def __init__(self, frame: str, normal: Sequence[float], offset: float, gain: float = 0.5) -> None:
        n = vector(normal, 3, "half_space.normal")
        norm = float(np.linalg.norm(n))
        if norm == 0.0:
            raise qpkin.InvalidInput("half_space.normal", "must not be zero")
        if not (math.isfinite(gain) and 0.0 < gain <= 1.0):
            raise qpkin.InvalidInput("half_space.gain", f"must be in (0, 1], got {gain!r}")
        self.frame, self.normal, self.offset, self.gain = frame, n / norm, float(offset), float(gain)
        self.name = f"half_space[{frame}]"
        self._fid = (0, 0)

    def bind(self, robot: Robot, siblings: tuple[limits.Limit, ...]) -> None:
        self._fid = robot.frame_id(self.frame)

    def constraints(self, state: limits.TickState) -> tuple[limits.Box | limits.Inequalities, ...]:
        robot = state.robot
        p = robot.pose(self._fid)[:3, 3]
        G = (self.normal @ robot.jac_world_aligned(self._fid)[:3]).reshape(1, -1)
        h = np.array([self.gain * (self.offset - self.normal @ p) / state.dt])
        return (limits.Inequalities(self.name, G, h, (self.name,)),)


class CheckedSolver:
    """A backend that delegates to another one (daqp by default) and keeps a record of every
    solve: how many, and the largest primal residual max(0, lb − x, x − ub, Gx − h, |Cx − d|)
    of the points it returned (a monitor for a deployment)."""

    name = "checked"

    def __init__(self, inner: str = "daqp") -> None:
        self.inner = solvers.make(inner)
        self.solves = 0
        self.worst_residual = 0.0

    def reset(self) -> None:
        self.inner.reset()

    def solve(self, qp: QP) -> Solution:
        sol = self.inner.solve(qp)
        self.solves += 1
        if sol.ok:
            self.worst_residual = max(self.worst_residual, qp.primal_residual(sol.x))
        return sol


@pytest.fixture
def checked_solver(monkeypatch: pytest.MonkeyPatch) -> None:
    """``solvers.register("checked", CheckedSolver)`` for one test: a user registers at import
    time; here the registry is restored afterwards so other tests see only qpkin's backends."""
    from qpkin.solvers import registry

    monkeypatch.setattr(registry, "DIRECT", dict(registry.DIRECT))
    solvers.register("checked", CheckedSolver)


# ----------------------------------------------------------------------------- helpers
DT = 0.002
K = 10.0


def _home_height() -> float:
    robot = Robot.builtin("panda")
    return float(robot.fk(robot.q_home, "tcp")[2, 3])


def _yaml(plane: float, height: float) -> str:
    return textwrap.dedent(
        f"""\
        robot: {{builtin: panda}}
        controller: {{dt: {DT}}}
        tasks:
          - {{name: height, kind: frame_height, frame: tcp, gain: {K}, target: {{height: {height!r}}}}}
          - {{name: posture, kind: posture, gain: 1.0, priority: 1}}
        limits:
          - {{kind: half_space, frame: tcp, normal: [0.0, 0.0, 1.0], offset: {plane!r}, gain: 0.5}}
          - {{kind: joint_velocity}}
        """
    )


def _by_hand(plane: float, height: float) -> qpkin.Controller:
    robot = Robot.builtin("panda")
    ctrl = qpkin.Controller(
        robot,
        tasks=[HeightTask("height", frame="tcp", gain=K), tasks.PostureTask("posture", gain=1.0, priority=1)],
        limits=[HalfSpaceLimit("tcp", [0.0, 0.0, 1.0], plane, 0.5), limits.JointVelocityLimit()],
        dt=DT,
    )
    ctrl.set_target("height", height=height)
    return ctrl


# ----------------------------------------------------------------------------- Python
def test_the_kinds_are_registered_under_their_names() -> None:
    assert tasks.KINDS.get("frame_height") is HeightTask
    assert limits.KINDS.get("half_space") is HalfSpaceLimit


def test_one_step_equals_the_task_law() -> None:
    """Alone and unconstrained: (J_p)_z θ̇ = ż_d + K (z_d − z) (damping 1e-9: rel. 1e-6)."""
    robot = Robot.builtin("panda")
    ctrl = qpkin.Controller(robot, tasks=[HeightTask("h", frame="tcp", gain=K)], dt=DT, damping=1e-9)
    q = robot.q_home.copy()
    z = robot.fk(q, "tcp")[2, 3]
    ctrl.set_target("h", height=z + 0.03, velocity=0.02)
    cmd = ctrl.step(q)
    Jz = robot.jacobian(q, "tcp")[2]
    assert Jz @ cmd.qdot == pytest.approx(0.02 + K * 0.03, rel=1e-6)
    assert cmd.errors["h"] == pytest.approx([0.03], abs=1e-15)


def test_closed_loop_error_decays_at_the_gain() -> None:
    """e_k = (1 − K Δt)^k e_0 to first order in Δt (2 % over 150 ticks, 0.3 s)."""
    robot = Robot.builtin("panda")
    ctrl = qpkin.Controller(
        robot,
        tasks=[HeightTask("h", frame="tcp", gain=K), tasks.PostureTask("p", gain=1.0, priority=1)],
        dt=DT,
    )
    q = robot.q_home.copy()
    z0 = robot.fk(q, "tcp")[2, 3]
    ctrl.set_target("h", height=z0 + 0.02)
    for _ in range(150):
        q = ctrl.step(q).q_next
    e = z0 + 0.02 - robot.fk(q, "tcp")[2, 3]
    assert e == pytest.approx(0.02 * (1 - K * DT) ** 150, rel=0.02)


def test_the_half_space_holds_and_reports_itself() -> None:
    """A target 5 cm above a plane 2 cm above the start: the frame stops at the plane."""
    z0 = _home_height()
    plane = z0 + 0.02
    ctrl = _by_hand(plane, z0 + 0.05)
    q = ctrl.robot.q_home.copy()
    heights, active = [], set()
    for _ in range(600):
        cmd = ctrl.step(q)
        q = cmd.q_next
        heights.append(ctrl.robot.fk(q, "tcp")[2, 3])
        active.update(cmd.active_limits)
    assert max(heights) <= plane + 1e-6  # linearisation error of one tick, ≪ the 2 cm margin
    assert heights[-1] == pytest.approx(plane, abs=1e-4)
    assert "half_space[tcp]" in active
    assert cmd.status is qpkin.Status.CONSTRAINED


def test_the_new_solver_is_reachable_by_name_and_sees_every_backend_call(checked_solver: None) -> None:
    """300 ticks of the half-space run with solver="checked" and with daqp (backend on every
    level, no shortcut): identical commands (the same solver underneath), one solve per level
    per tick, every returned point feasible to 1e-9."""
    assert "checked" in solvers.available()
    z0 = _home_height()
    robot = Robot.builtin("panda")

    def make(solver: str) -> qpkin.Controller:
        ctrl = qpkin.Controller(
            robot,
            tasks=[HeightTask("height", frame="tcp", gain=K), tasks.PostureTask("posture", priority=1)],
            limits=[HalfSpaceLimit("tcp", [0.0, 0.0, 1.0], z0 + 0.02), limits.JointVelocityLimit()],
            dt=DT, solver=solver, shortcut=False,
        )  # fmt: skip
        ctrl.set_target("height", height=z0 + 0.05)
        return ctrl

    mine, ref = make("checked"), make("daqp")
    q = robot.q_home.copy()
    for _ in range(300):
        a, b = mine.step(q), ref.step(q)
        np.testing.assert_array_equal(a.qdot, b.qdot)
        q = b.q_next
    assert "half_space[tcp]" in b.active_limits
    used = [s for s in mine._solvers if isinstance(s, CheckedSolver)]
    assert len(used) == 2 and [s.solves for s in used] == [300, 300]
    assert max(s.worst_residual for s in used) <= 1e-9


# ----------------------------------------------------------------------------- YAML
def test_yaml_builds_the_same_controller_as_python(tmp_path: Path) -> None:
    z0 = _home_height()
    path = tmp_path / "stack.yaml"
    path.write_text(_yaml(z0 + 0.02, z0 + 0.05))
    cfg = qc.load(path)
    assert [t.kind for t in cfg.tasks] == ["frame_height", "posture"]
    from_yaml, by_hand = cfg.build_controller(), _by_hand(z0 + 0.02, z0 + 0.05)
    q = from_yaml.robot.q_home.copy()
    for _ in range(200):
        a, b = from_yaml.step(q), by_hand.step(q)
        np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=1e-12)
        assert a.active_limits == b.active_limits
        q = a.q_next


def test_the_schema_and_the_validation_know_the_new_kinds(checked_solver: None) -> None:
    defs = qc.json_schema()["$defs"]
    assert "HeightTaskSpec" in defs and "HalfSpaceLimitSpec" in defs
    assert set(defs["HalfSpaceLimitSpec"]["properties"]) == {"kind", "frame", "normal", "offset", "gain"}
    assert defs["HeightTaskSpec"]["properties"]["frame"]["description"].startswith("The frame whose")
    text = _yaml(0.5, 0.6)
    with pytest.raises(qpkin.ConfigError) as info:
        qc.loads(text.replace("frame: tcp, gain", "frmae: tcp, gain"))
    assert any("tasks[0].frmae (line 4): unknown key 'frmae'; did you mean 'frame'?" in p
               for p in info.value.problems), info.value.problems
    with pytest.raises(qpkin.ConfigError) as info:
        qc.loads(text.replace("kind: half_space, frame: tcp", "kind: half_space, frame: gripper"))
    assert any(p.startswith("limits[0].frame (line 7): unknown frame 'gripper'") for p in info.value.problems)
    with pytest.raises(qpkin.ConfigError) as info:
        qc.loads(text.replace("gain: 0.5}", "gain: 2.0}"))
    assert info.value.problems == ("limits[0].gain (line 7): must be in (0, 1], got 2.0",)
    assert qc.loads(text.replace(f"dt: {DT}", f"dt: {DT}, solver: checked")).controller.solver == "checked"


def test_a_run_reports_the_new_task_error(tmp_path: Path) -> None:
    from qpkin.run import runner

    z0 = _home_height()
    cfg = qc.loads(_yaml(z0 + 0.02, z0 + 0.05))
    result = runner.run(cfg, duration=0.4)
    assert result.ok
    assert [c.label for c in result.channels] == ["height height", "posture joint"]
    height = result.metrics["tasks"]["height"]
    assert height["kind"] == "frame_height"
    # the plane stops the frame 3 cm short of the target: the error settles at 30 mm
    assert height["height_max_mm"] == pytest.approx(50.0, abs=0.5)


# ----------------------------------------------------------------------------- the service
def _entry_point_dir(tmp_path: Path) -> Path:
    """A distribution whose only content is an entry point naming this module."""
    dist = tmp_path / "site" / "qpkin_user_kinds_test-0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: qpkin-user-kinds-test\nVersion: 0\n")
    (dist / "entry_points.txt").write_text(f"[qpkin.kinds]\nuser = {Path(__file__).stem}\n")
    return dist.parent


def test_the_new_kinds_through_qpkin_serve_and_the_client(tmp_path: Path) -> None:
    from qpkin.client import Client
    from qpkin.service.process import ServerProcess

    z0 = _home_height()
    plane, goal = z0 + 0.02, z0 + 0.05
    # generous watchdog timeouts: this loop also runs a local controller between ticks
    text = _yaml(plane, z0) + "service: {state_timeout_s: 5.0, target_timeout_s: 5.0}\n"
    path_env = os.pathsep.join([str(ROOT), str(HERE), str(_entry_point_dir(tmp_path))])
    local = qc.loads(text).build_controller()
    robot = local.robot
    uploads = ["--allow-config-upload"]  # the test sends its config as YAML text
    with ServerProcess(env={"PYTHONPATH": path_env}, args=uploads) as server, Client(
        server.address, config_yaml=text, name="user-kinds"
    ) as client:
        info = client.info
        assert info.task_kinds == {"height": "frame_height", "posture": "posture"}
        assert info.target_kinds == {"height": "values", "posture": "posture"}
        assert info.target_keys["height"] == ("height", "velocity")
        q = robot.q_home.copy()
        first = client.tick(q)  # the first tick of a stream holds
        assert first.status is qpkin.Status.OK
        local.step(q)  # the server's first tick initialised its targets at q, as this does
        local.reset()
        worst, heights = 0.0, []
        for k in range(300):
            target = {"height": {"height": goal, "velocity": 0.0}}
            remote = client.tick(q, targets=target)
            local.set_target("height", height=goal, velocity=0.0)
            mine = local.step(q)
            assert remote.status in (qpkin.Status.OK, qpkin.Status.CONSTRAINED), remote.message
            worst = max(worst, float(np.max(np.abs(remote.qdot - mine.qdot))))
            q = remote.q_next
            heights.append(robot.fk(q, "tcp")[2, 3])
            if k == 299:
                assert "half_space[tcp]" in remote.active_limits
        assert worst <= 1e-9
        assert max(heights) <= plane + 1e-6
        with pytest.raises(qpkin.InvalidInput) as exc:
            client.set_targets({"height": {"height": [0.1, 0.2]}})
        assert exc.value.field == "height.height"
        with pytest.raises(qpkin.InvalidInput) as exc:
            client.set_targets({"height": {"altitude": 0.1}})
        assert exc.value.field == "height.altitude"


def test_a_server_without_the_entry_point_does_not_know_the_kinds() -> None:
    """The negative control of the test above: the kinds reach the server only by the entry point."""
    import grpc

    from qpkin.client import Client
    from qpkin.service.process import ServerProcess

    env = {"PYTHONPATH": os.pathsep.join([str(ROOT), str(HERE)])}  # this module importable, not named
    uploads = ["--allow-config-upload"]
    with ServerProcess(env=env, args=uploads) as server, pytest.raises(grpc.RpcError) as info:
        Client(server.address, config_yaml=_yaml(0.5, 0.6), name="no-plugin")
    assert info.value.code() is grpc.StatusCode.INVALID_ARGUMENT
    assert "unknown kind 'frame_height'" in str(info.value.details())
