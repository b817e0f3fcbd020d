"""Every task kind's Jacobian A, error e and feedforward ẋ_ff agree with finite differences.

A task contributes A θ̇ ≈ ẋ_ff + K e. For the error to obey ė = −K e, A must be −∂e/∂θ and ẋ_ff
must be ∂e/∂t (the target's own motion, robot held still). Checked per task kind, in ONE
parametrised test over every kind (plus one for the feedforward):

- Frame (body and space error), Position, Orientation, RelativeFrame: ∂e/∂θ = −A at e = 0
  (the log-based errors have ∂e/∂θ = −Jr⁻¹(e)·A, exactly −A at e = 0; the position error is
  exact everywhere, so it is checked away from its target);
- Posture: ∂e/∂θ = −S exactly, anywhere;
- JointLimitCentering: e = (c − θ)(r̄/r)² (its documented formula), so ∂e/∂θ = −diag((r̄/r)²),
  and A = S (a "follow θ̇₀" task);
- Manipulability: the reported e (= ∇m) equals the finite-difference gradient of
  ``task.manipulability(robot)``, and A = S;
- Damping: e ≡ 0 and A = S;
- AxisAlign, LookAt: ∂e/∂θ = −A at e = 0 (target held at q; tests/test_pointing_tasks.py checks
  them away from e = 0 and their feedforward).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from conftest import central_difference, random_config, random_pose_offset
from scipy.spatial.transform import Rotation

import qpkin
from qpkin import tasks

#: Central-difference step (rad, and s for the time derivative of the target).
FD_STEP = 1e-6
#: |∂e/∂θ − (−A)| and |∂e/∂t − ẋ_ff|: FD truncation ~h²·|e'''| ≈ 1e-12 plus round-off
#: ~eps·|e|/h ≈ 1e-10 (observed ≤ 4e-10).
FD_TOL = 5e-9
#: |∇m_fd − e| for the manipulability gradient (m ~ 0.05-0.1, same error terms).
GRAD_TOL = 5e-9


@dataclass(frozen=True)
class Case:
    id: str
    robot: str
    make: Callable[[], tasks.Task]
    #: "jacobian": ∂e/∂θ = −A; "centering", "manipulability", "damping": see the module doc.
    check: str = "jacobian"
    #: Set the target away from the current state (only for errors that are exact everywhere).
    offset_target: bool = False


CASES = [
    Case("frame-body-panda", "panda", lambda: tasks.FrameTask("t", frame="tcp")),
    Case("frame-space-panda", "panda", lambda: tasks.FrameTask("t", frame="tcp", error="space")),
    Case("frame-body-ur5e", "ur5e", lambda: tasks.FrameTask("t", frame="tcp")),
    Case("frame-space-iiwa14-body-frame", "iiwa14",
         lambda: tasks.FrameTask("t", frame="link5", error="space")),
    Case("position-panda", "panda", lambda: tasks.PositionTask("t", frame="tcp"), offset_target=True),
    Case("position-planar3r", "planar3r", lambda: tasks.PositionTask("t", frame="tcp"),
         offset_target=True),
    Case("orientation-iiwa14", "iiwa14", lambda: tasks.OrientationTask("t", frame="tcp")),
    Case("orientation-panda", "panda", lambda: tasks.OrientationTask("t", frame="tcp")),
    Case("relative-panda-tcp-elbow", "panda",
         lambda: tasks.RelativeFrameTask("t", frame="tcp", root="elbow")),
    Case("relative-panda-tcp-link3", "panda",
         lambda: tasks.RelativeFrameTask("t", frame="tcp", root="link3")),
    Case("relative-ur5e-elbow-tcp", "ur5e",
         lambda: tasks.RelativeFrameTask("t", frame="elbow", root="tcp")),
    Case("posture-panda", "panda", lambda: tasks.PostureTask("t"), offset_target=True),
    Case("posture-subset-iiwa14", "iiwa14",
         lambda: tasks.PostureTask("t", joints=["joint2", "joint5"]), offset_target=True),
    Case("centering-panda", "panda", lambda: tasks.JointLimitCenteringTask("t"), "centering"),
    Case("centering-ur5e", "ur5e", lambda: tasks.JointLimitCenteringTask("t"), "centering"),
    Case("manipulability-panda", "panda",
         lambda: tasks.ManipulabilityTask("t", frame="tcp"), "manipulability"),
    Case("manipulability-ur5e", "ur5e",
         lambda: tasks.ManipulabilityTask("t", frame="tcp"), "manipulability"),
    Case("manipulability-planar3r", "planar3r",
         lambda: tasks.ManipulabilityTask("t", frame="tcp"), "manipulability"),
    Case("damping-iiwa14", "iiwa14", lambda: tasks.DampingTask("t"), "damping"),
    Case("axis-align-panda", "panda", lambda: tasks.AxisAlignTask("t", frame="tcp", axis=[0, 0, 1])),
    Case("axis-align-ur5e-elbow", "ur5e",
         lambda: tasks.AxisAlignTask("t", frame="elbow", axis=[0.6, 0.0, 0.8])),
    Case("look-at-panda", "panda", lambda: tasks.LookAtTask("t", frame="tcp", axis=[0, 0, 1])),
    Case("look-at-ur5e", "ur5e", lambda: tasks.LookAtTask("t", frame="tcp", axis=[1, 1, 0])),
]


def _bound(case: Case, rng: np.random.Generator) -> tuple[qpkin.Robot, tasks.Task, np.ndarray]:
    robot = qpkin.Robot.builtin(case.robot)
    task = case.make()
    task.bind(robot)
    q = random_config(robot, rng, min_sigma=0.0)
    if case.offset_target:
        q_t = q + rng.uniform(-0.2, 0.2, robot.n)
        robot.update(q_t)
        task.init_target(robot, q_t)
    else:
        robot.update(q)
        task.init_target(robot, q)
    return robot, task, q


def _error(robot: qpkin.Robot, task: tasks.Task) -> Callable[[np.ndarray], np.ndarray]:
    def e(q: np.ndarray) -> np.ndarray:
        robot.update(q)
        return task.rows(robot, q).error.copy()

    return e


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_task_jacobian_matches_finite_differences(case: Case, rng: np.random.Generator) -> None:
    robot, task, q = _bound(case, rng)
    robot.update(q)
    rows = task.rows(robot, q)
    A, e = rows.A.copy(), rows.error.copy()
    assert A.shape == (task.dim, robot.n)
    de_dq = central_difference(_error(robot, task), q, FD_STEP)
    S = np.eye(robot.n)[task.joint_index] if hasattr(task, "joint_index") else None

    if case.check == "jacobian":
        if not case.offset_target:
            assert np.abs(e).max() < 1e-12, "target set at q: the error must vanish"
        err = np.abs(de_dq + A).max()
        assert err <= FD_TOL, f"|∂e/∂θ + A| = {err:.2e} (A scale {np.abs(A).max():.2f})"
        if isinstance(task, tasks.PostureTask):
            np.testing.assert_array_equal(A, S)
            np.testing.assert_allclose(de_dq, -S, atol=FD_TOL)
    elif case.check == "centering":
        width = robot.q_max - robot.q_min
        scale = (width.mean() / width) ** 2
        center = 0.5 * (robot.q_min + robot.q_max)
        np.testing.assert_allclose(e, (center - q) * scale, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(de_dq, -np.diag(scale), atol=FD_TOL)
        np.testing.assert_array_equal(A, S)
    elif case.check == "manipulability":
        assert isinstance(task, tasks.ManipulabilityTask)

        def m(x: np.ndarray) -> np.ndarray:
            robot.update(x)
            return np.array([task.manipulability(robot)])

        grad = central_difference(m, q, FD_STEP)[0]
        robot.update(q)
        assert task.manipulability(robot) > 1e-3, "pick a configuration away from singularity"
        err = np.abs(grad - e).max()
        assert err <= GRAD_TOL, f"|∇m_fd − e| = {err:.2e}, |∇m| = {np.abs(grad).max():.3f}"
        np.testing.assert_array_equal(A, S)
    elif case.check == "damping":
        np.testing.assert_array_equal(e, np.zeros(robot.n))
        np.testing.assert_array_equal(de_dq, np.zeros((robot.n, robot.n)))
        np.testing.assert_array_equal(A, S)
    else:  # pragma: no cover
        raise AssertionError(case.check)


def test_manipulability_is_yoshikawas_measure() -> None:
    """m = √det(J Jᵀ) for n ≥ 6 (any 6×n Jacobian reference gives the same value)."""
    robot = qpkin.Robot.builtin("panda")
    task = tasks.ManipulabilityTask("m", frame="tcp")
    task.bind(robot)
    q = robot.q_home + 0.1
    robot.update(q)
    J = robot.jacobian(q, "tcp", "body")
    assert task.manipulability(robot) == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)), rel=1e-10)


# --------------------------------------------------------------------------------- feedforward


def _rot(w: np.ndarray) -> np.ndarray:
    return np.asarray(Rotation.from_rotvec(w).as_matrix())


@dataclass(frozen=True)
class FFCase:
    id: str
    robot: str
    make: Callable[[], tasks.Task]
    #: How the target moves: "world"/"body" twist of a pose, or the task's own rate keyword.
    kind: str


FF_CASES = [
    FFCase("frame-body-err-world-twist", "panda", lambda: tasks.FrameTask("t", frame="tcp"), "world"),
    FFCase("frame-body-err-body-twist", "panda",
           lambda: tasks.FrameTask("t", frame="tcp", twist_frame="body"), "body"),
    FFCase("frame-space-err-world-twist", "iiwa14",
           lambda: tasks.FrameTask("t", frame="tcp", error="space"), "world"),
    FFCase("frame-space-err-body-twist", "ur5e",
           lambda: tasks.FrameTask("t", frame="tcp", error="space", twist_frame="body"), "body"),
    FFCase("position", "panda", lambda: tasks.PositionTask("t", frame="tcp"), "position"),
    FFCase("orientation", "iiwa14", lambda: tasks.OrientationTask("t", frame="tcp"), "orientation"),
    FFCase("relative", "panda", lambda: tasks.RelativeFrameTask("t", frame="tcp", root="elbow"),
           "relative"),
    FFCase("posture", "panda", lambda: tasks.PostureTask("t"), "posture"),
]


@pytest.mark.parametrize("case", FF_CASES, ids=[c.id for c in FF_CASES])
def test_feedforward_is_the_time_derivative_of_the_error(
    case: FFCase, rng: np.random.Generator
) -> None:
    """With the robot still and the target moving, ∂e/∂t = ẋ_ff at e = 0 (so ė = −K e)."""
    robot = qpkin.Robot.builtin(case.robot)
    task = case.make()
    task.bind(robot)
    q = random_config(robot, rng, min_sigma=0.0)
    robot.update(q)
    v, w = rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.5
    V = np.concatenate((v, w))
    T0 = robot.fk(q, "tcp")
    qdot_d = rng.normal(size=robot.n)

    def target(t: float) -> dict[str, np.ndarray]:
        if case.kind == "world":  # world-aligned (ṗ_d, ω_d): p_d + t ṗ_d, exp(t ω̂) R_d
            T = np.eye(4)
            T[:3, :3] = _rot(t * w) @ T0[:3, :3]
            T[:3, 3] = T0[:3, 3] + t * v
            return {"pose": T, "twist": V}
        if case.kind == "body":  # the desired frame's body twist: T_d exp(t V̂)
            T = T0 @ _se3_exp(t * V)
            return {"pose": T, "twist": V}
        if case.kind == "position":
            return {"position": T0[:3, 3] + t * v, "velocity": v}
        if case.kind == "orientation":
            return {"rotation": _rot(t * w) @ T0[:3, :3], "angular_velocity": w}
        if case.kind == "relative":
            T_rel = np.linalg.inv(robot.fk(q, "elbow")) @ T0
            return {"pose": T_rel @ _se3_exp(t * V), "twist": V}
        if case.kind == "posture":
            return {"q": q + t * qdot_d, "qdot": qdot_d}
        raise AssertionError(case.kind)

    def e_at(t: float) -> np.ndarray:
        task.set_target(**target(t))
        robot.update(q)
        return task.rows(robot, q).error.copy()

    de_dt = (e_at(FD_STEP) - e_at(-FD_STEP)) / (2 * FD_STEP)
    task.set_target(**target(0.0))
    robot.update(q)
    e, _, ff = task.error_jacobian_feedforward(robot, q)
    assert np.abs(e).max() < 1e-12
    err = np.abs(de_dt - ff).max()
    assert err <= FD_TOL, f"|∂e/∂t − ẋ_ff| = {err:.2e}: ∂e/∂t = {de_dt}, ẋ_ff = {ff}"


def _se3_exp(V: np.ndarray) -> np.ndarray:
    """exp of a twist (v, ω) via the 4×4 matrix exponential (independent of qpkin.se3)."""
    from scipy.linalg import expm

    X = np.zeros((4, 4))
    w = V[3:]
    X[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    X[:3, 3] = V[:3]
    return np.asarray(expm(X))


def test_random_offset_helper_is_a_rigid_motion(rng: np.random.Generator) -> None:
    """Sanity of the helper used by other modules: a proper rotation and the requested sizes."""
    T = random_pose_offset(rng, 0.05, 0.2)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert np.linalg.norm(T[:3, 3]) == pytest.approx(0.05)
    assert np.linalg.norm(Rotation.from_matrix(R).as_rotvec()) == pytest.approx(0.2)
