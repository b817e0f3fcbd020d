"""The QP of one tick equals the chapter's closed-form laws (qpkin.laws) when no limit is active.

Every reduction runs on every builtin robot it applies to, at seeded random configurations away
from singularities (σ_min of the task Jacobian filtered) and from the joint limits, and on every
solve path: each installed backend (forced: the unconstrained shortcut is off) and the
controller's own exact unconstrained shortcut.

Each test also runs with a :class:`qpkin.limits.CollisionAvoidanceLimit` whose pairs are all
outside d_influence (fixture ``_collision_limit_present``): the laws must hold with it too.

The references are computed independently of the task code: e from ``laws.se3_error`` on
``robot.fk``, J from ``robot.jacobian``, the feedforward from the twist by hand (Modern Robotics
eq. 11.16); the task's own rows are also checked against them.

Tolerances. The QP minimises ½‖Aθ̇ − b‖² + ½λ‖θ̇‖²: its exact optimum is damped least squares
DLS_λ, which differs from the pseudo-inverse law by at most (λ/σ_min²)·‖J⁺b‖ ("bias", computed
per case from the actual σ_min; in 2-norm, so it enters the bound as (λ/σ_min²)·‖θ̇_law‖₂). On
top of that each solve path has an accuracy that scales like
c/λ along the weakly penalised directions (the task null space of a redundant arm): round-off
eps·σ_max²/λ for factorisations (shortcut, daqp, quadprog), the dual-residual tolerance eps/λ
for the iterative backends (proxqp, osqp). :data:`SOLVE_TABLE` gives per path the damping used
for the pseudo-inverse laws and the (floor, c) of its accuracy, relative to max(1, |θ̇_law|∞).
Errors are measured as |θ̇ − θ̇_law|∞ / max(1, |θ̇_law|∞) (θ̇ in rad/s), so a bound is

    accuracy(λ) + (λ/σ_min²)·‖θ̇_law‖₂ / max(1, |θ̇_law|∞).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
import pytest
from conftest import (
    ITERATIVE,
    PLANAR_MASK,
    SOLVE_PATHS,
    assert_solved_by,
    make_controller,
    random_config,
    random_pose_offset,
    sigma_min,
)
from conftest import make_controller as _plain_make_controller

import qpkin
from qpkin import laws, se3, tasks


@dataclass(frozen=True)
class PathTol:
    """Damping λ for the pseudo-inverse laws, and accuracy ``floor + c/λ`` of the QP solve."""

    damping: float
    floor: float
    c: float

    def accuracy(self, damping: float) -> float:
        return self.floor + self.c / damping


#: Factorisation-based paths: λ = 1e-9 keeps the bias ≤ 1e-9/0.08² ≈ 2e-7; round-off
#: eps·σ_max²/λ (σ_max² ≤ 4) is observed ≤ 5e-7 at λ = 1e-9, so c = 5e-15 leaves 10× margin.
_DIRECT = PathTol(damping=1e-9, floor=1e-10, c=5e-15)
#: Iterative paths stop on a dual residual of 1e-9, so x is off by up to ~1e-9/λ along directions
#: penalised only by λ (observed 9.6e-4 at λ = 1e-6 for proxqp on panda): λ = 1e-5 balances that
#: (3e-4) against the bias (≤ 1.6e-3 at σ_min = 0.08; typically 1e-4).
_ITERATIVE = PathTol(damping=1e-5, floor=1e-8, c=3e-9)
SOLVE_TABLE: dict[str, PathTol] = {p: (_ITERATIVE if p in ITERATIVE else _DIRECT) for p in SOLVE_PATHS}
#: Unknown qpsolvers backends (not in ITERATIVE) are treated as direct; a failure there means
#: this table needs an entry, with its reason.

#: Random configurations per (robot, path).
N_CONFIGS = 3
#: σ_min filter of the task Jacobian for the sampled configurations.
MIN_SIGMA = 0.08
#: |task's own rows − the independently computed e, J, ẋ_ff|: same formulas, round-off only.
ROWS_TOL = 1e-12
#: Damping of the damped-least-squares reduction (large enough to matter: bias ≫ accuracy).
DLS_DAMPING = 1e-2

FRAME_ROBOTS = ("panda", "iiwa14", "ur5e", "planar3r")


def _with_distant_collision_limit(robot: qpkin.Robot, tasks_: object, limits: object = (), **kw: object):  # type: ignore[no-untyped-def]
    """make_controller with a CollisionAvoidanceLimit (self-collision and one obstacle 10 m
    away, d_influence 1 mm) added: no pair is within d_influence, and every tick checks it."""
    far = np.eye(4)
    far[:3, 3] = (10.0, 0.0, 0.0)
    lim = qpkin.limits.CollisionAvoidanceLimit(obstacles=("far",), d_safe=0.0, d_influence=1e-3)
    ball = qpkin.Obstacle("far", "sphere", [0.1], far)
    ctrl = _plain_make_controller(robot, tasks_, (*limits, lim), obstacles=[ball], **kw)  # type: ignore[arg-type]
    assert lim.pair_names, "the limit monitors no pair"
    step = ctrl.step

    def checked_step(q: object) -> qpkin.Command:
        cmd = step(q)
        assert cmd.distances == {}, cmd.distances
        assert not any(a.startswith("collision:") for a in cmd.active_limits)
        return cmd

    ctrl.step = checked_step  # type: ignore[method-assign]
    return ctrl


@pytest.fixture(autouse=True, params=["no collision limit", "distant collision limit"])
def _collision_limit_present(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every reduction runs twice: as it is, and with a collision limit none of whose pairs is
    within d_influence (the QP must still equal the law)."""
    if request.param == "distant collision limit":
        monkeypatch.setitem(globals(), "make_controller", _with_distant_collision_limit)


def _mask(name: str) -> np.ndarray:
    return np.array(PLANAR_MASK if name == "planar3r" else (True,) * 6)


def _err(x: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(x - ref).max() / max(1.0, np.abs(ref).max()))


def _bias(J: np.ndarray, damping: float, ref: np.ndarray) -> float:
    """Bound of |DLS_λ − J⁺b|∞ / max(1, |J⁺b|∞): ‖DLS_λ − J⁺b‖₂ ≤ (λ/σ_min²)‖J⁺b‖₂ (each
    singular component is scaled by σ²/(σ² + λ) instead of 1)."""
    return damping / sigma_min(J) ** 2 * float(np.linalg.norm(ref)) / max(1.0, np.abs(ref).max())


def _world_twist_to_body(T_d: np.ndarray, V_wa: np.ndarray) -> np.ndarray:
    """The desired frame's body twist from its world-aligned (ṗ_d, ω_d): (R_dᵀ ṗ_d, R_dᵀ ω_d)."""
    R = T_d[:3, :3]
    return np.concatenate((R.T @ V_wa[:3], R.T @ V_wa[3:]))


def _body_ff(T: np.ndarray, T_d: np.ndarray, V_d_body: np.ndarray) -> np.ndarray:
    """Feedforward of a body error: Ad_{T_bd} V_d with T_bd = T⁻¹ T_d (MR eq. 11.16)."""
    return se3.adjoint(np.linalg.inv(T) @ T_d) @ V_d_body


def _space_ff(T_d: np.ndarray, V_wa: np.ndarray) -> np.ndarray:
    """Feedforward of a space error: the desired spatial twist (ṗ_d − ω_d × p_d, ω_d)."""
    v, w = V_wa[:3], V_wa[3:]
    return np.concatenate((v - np.cross(w, T_d[:3, 3]), w))


def _configs(robot: qpkin.Robot, seed: int, rows: np.ndarray | None) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_config(robot, rng, min_sigma=MIN_SIGMA, rows=rows) for _ in range(N_CONFIGS)]


def _check_rows(ctrl: qpkin.Controller, name: str, q: np.ndarray, e, J, ff, K) -> None:
    """The task's own (e, A, b) equal the independent ones (so the law uses the task's e, J, ff)."""
    task = ctrl.task(name)
    ctrl.robot.update(q)
    rows = task.rows(ctrl.robot, q)
    np.testing.assert_allclose(rows.A, J, atol=ROWS_TOL)
    np.testing.assert_allclose(rows.b, ff + K * e, atol=ROWS_TOL)


# --------------------------------------------------------------------------------- one frame task


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("name", FRAME_ROBOTS)
@pytest.mark.parametrize("twist_frame", ["world", "body"])
def test_frame_task_is_task_motion_control(name: str, path: str, twist_frame: str) -> None:
    """One FrameTask (body error, feedforward): θ̇ = J_b⁺(ẋ_d + K e_b); J_b⁻¹(…) on ur5e."""
    tol = SOLVE_TABLE[path]
    robot = qpkin.Robot.builtin(name)
    mask = _mask(name)
    rng = np.random.default_rng(zlib.crc32(f"{name}/{twist_frame}".encode()))
    K = np.array([8.0, 9.0, 10.0, 5.0, 6.0, 7.0])  # a per-axis (diagonal) gain, 1/s
    for q in _configs(robot, 11, mask):
        T = robot.fk(q, "tcp")
        T_d = T @ random_pose_offset(rng, 0.05, 0.2)
        V = rng.normal(size=6) * 0.2
        task = tasks.FrameTask("tcp", frame="tcp", gain=K, twist_frame=twist_frame,
                               mask=None if mask.all() else tuple(mask))
        ctrl = make_controller(robot, [task], solver=path, dt=0.01, damping=tol.damping,
                               singular_threshold=0.0)
        ctrl.set_target("tcp", pose=T_d, twist=V)
        cmd = ctrl.step(q)
        assert_solved_by(ctrl, path)
        assert cmd.status is qpkin.Status.OK, cmd.message

        V_body = _world_twist_to_body(T_d, V) if twist_frame == "world" else V
        e = laws.se3_error(T, T_d, "body")
        ff = _body_ff(T, T_d, V_body)
        Jb = robot.jacobian(q, "tcp", "body")
        e, ff, Jb, Km = e[mask], ff[mask], Jb[mask], K[mask]
        _check_rows(ctrl, "tcp", q, e, Jb, ff, Km)
        ref = laws.task_motion_control(Jb, ff, e, Km)
        if Jb.shape[0] == robot.n:  # ur5e, masked planar3r: square, nonsingular
            np.testing.assert_allclose(
                laws.square_task_motion_control(Jb, ff, e, Km), ref, rtol=1e-9, atol=1e-12
            )
        err = _err(cmd.qdot, ref)
        bound = tol.accuracy(tol.damping) + _bias(Jb, tol.damping, ref)
        assert err <= bound, f"{name}/{path}: |θ̇ − J⁺(ẋ_d + K e)| = {err:.2e} > {bound:.2e}"
        np.testing.assert_allclose(cmd.errors["tcp"], laws.se3_error(T, T_d), atol=1e-12)


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("name", FRAME_ROBOTS)
def test_space_error_frame_task_uses_space_jacobian_and_error(name: str, path: str) -> None:
    """error="space": θ̇ = J_s⁺(V_d^s + K e_s), e_s = Ad_{T_sb} e_b."""
    tol = SOLVE_TABLE[path]
    robot = qpkin.Robot.builtin(name)
    mask = _mask(name)
    rng = np.random.default_rng(7 + len(name))
    for q in _configs(robot, 12, mask):
        T = robot.fk(q, "tcp")
        T_d = random_pose_offset(rng, 0.05, 0.2) @ T
        V = rng.normal(size=6) * 0.2
        task = tasks.FrameTask("tcp", frame="tcp", gain=6.0, error="space",
                               mask=None if mask.all() else tuple(mask))
        ctrl = make_controller(robot, [task], solver=path, dt=0.01, damping=tol.damping,
                               singular_threshold=0.0)
        ctrl.set_target("tcp", pose=T_d, twist=V)
        cmd = ctrl.step(q)
        assert_solved_by(ctrl, path)
        e_s = laws.se3_error(T, T_d, "space")
        Js = robot.jacobian(q, "tcp", "space")
        ff = _space_ff(T_d, V)
        e_s, Js, ff = e_s[mask], Js[mask], ff[mask]
        _check_rows(ctrl, "tcp", q, e_s, Js, ff, 6.0)
        ref = laws.task_motion_control(Js, ff, e_s, 6.0)
        err = _err(cmd.qdot, ref)
        bound = tol.accuracy(tol.damping) + _bias(Js, tol.damping, ref)
        assert err <= bound, f"{name}/{path}: {err:.2e} > {bound:.2e}"


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("name", ["panda", "ur5e"])
def test_position_task_is_task_motion_control(name: str, path: str) -> None:
    """PositionTask: θ̇ = J_p⁺(ṗ_d + K(p_d − p))."""
    tol = SOLVE_TABLE[path]
    robot = qpkin.Robot.builtin(name)
    rng = np.random.default_rng(3)
    rows = np.array([True] * 3 + [False] * 3)
    for q in _configs(robot, 13, rows):
        p = robot.fk(q, "tcp")[:3, 3]
        p_d, v_d = p + rng.normal(size=3) * 0.03, rng.normal(size=3) * 0.1
        ctrl = make_controller(robot, [tasks.PositionTask("p", frame="tcp", gain=4.0)],
                               solver=path, dt=0.01, damping=tol.damping, singular_threshold=0.0)
        ctrl.set_target("p", position=p_d, velocity=v_d)
        cmd = ctrl.step(q)
        assert_solved_by(ctrl, path)
        Jp = robot.jacobian(q, "tcp", "world_aligned")[:3]
        ref = laws.task_motion_control(Jp, v_d, p_d - p, 4.0)
        err = _err(cmd.qdot, ref)
        bound = tol.accuracy(tol.damping) + _bias(Jp, tol.damping, ref)
        assert err <= bound, f"{name}/{path}: {err:.2e} > {bound:.2e}"


# --------------------------------------------------------------------------------- null space


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("name", FRAME_ROBOTS)
def test_level_one_follow_qdot0_is_the_null_space_projection(name: str, path: str) -> None:
    """Task at level 0, PostureTask(gain=0, qdot=θ̇₀) at level 1: θ̇ = J⁺b + (I − J⁺J)θ̇₀.

    The level-1 problem regularises the level-0 null space with unit weight, so the iterative
    paths are accurate here too: only the bias λ/σ² (level 0) and λ|θ̇₀| (level 1) remain.
    """
    tol = SOLVE_TABLE[path]
    robot = qpkin.Robot.builtin(name)
    mask = _mask(name)
    rng = np.random.default_rng(5)
    for q in _configs(robot, 14, mask):
        T = robot.fk(q, "tcp")
        T_d = T @ random_pose_offset(rng, 0.04, 0.1)
        qdot0 = rng.normal(size=robot.n) * 0.5
        ctrl = make_controller(
            robot,
            [tasks.FrameTask("tcp", frame="tcp", gain=10.0, mask=None if mask.all() else tuple(mask)),
             tasks.PostureTask("follow", gain=0.0, priority=1)],
            solver=path, dt=0.01, damping=tol.damping, singular_threshold=0.0,
        )
        ctrl.set_target("tcp", pose=T_d)
        ctrl.set_target("follow", qdot=qdot0)
        cmd = ctrl.step(q)
        if robot.n > mask.sum():  # a level-1 QP exists only when level 0 leaves a null space
            assert_solved_by(ctrl, path)
        Jb = robot.jacobian(q, "tcp", "body")[mask]
        e = laws.se3_error(T, T_d)[mask]
        ref = laws.task_motion_control(Jb, np.zeros(mask.sum()), e, 10.0, qdot0=qdot0)
        err = _err(cmd.qdot, ref)
        bound = 2 * tol.accuracy(tol.damping) + _bias(Jb, tol.damping, ref) + tol.damping * 2
        assert err <= bound, f"{name}/{path}: {err:.2e} > {bound:.2e}"
        # J θ̇ = b up to the level-0 bias: the lower level did not touch the task.
        b = 10.0 * e
        s_max = float(np.linalg.svd(Jb, compute_uv=False).max())
        atol = (s_max * tol.accuracy(tol.damping) * max(1.0, np.abs(ref).max())
                + tol.damping / sigma_min(Jb) ** 2 * float(np.linalg.norm(b)))
        np.testing.assert_allclose(Jb @ cmd.qdot, b, rtol=0, atol=atol)


# --------------------------------------------------------------------------------- joint space


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("name", FRAME_ROBOTS)
def test_posture_task_is_joint_motion_control(name: str, path: str) -> None:
    """PostureTask alone: θ̇ = θ̇_d + K(θ_d − θ), K diagonal (H = I + λI: no conditioning issue)."""
    robot = qpkin.Robot.builtin(name)
    rng = np.random.default_rng(6)
    damping = 1e-12
    K = rng.uniform(0.5, 5.0, robot.n)
    for q in _configs(robot, 15, None):
        q_d = q + rng.normal(size=robot.n) * 0.1
        qdot_d = rng.normal(size=robot.n) * 0.2
        ctrl = make_controller(robot, [tasks.PostureTask("posture", gain=K)], solver=path,
                               dt=0.01, damping=damping)
        ctrl.set_target("posture", q=q_d, qdot=qdot_d)
        cmd = ctrl.step(q)
        assert_solved_by(ctrl, path)
        ref = laws.joint_motion_control(q, q_d, qdot_d, K)
        tol = SOLVE_TABLE[path]
        bound = tol.floor + tol.c + damping  # H = (1 + λ) I: condition number 1
        assert _err(cmd.qdot, ref) <= bound, (path, _err(cmd.qdot, ref))


@pytest.mark.parametrize("path", SOLVE_PATHS)
def test_joint_position_control_with_k_one_over_dt_is_dead_beat(path: str) -> None:
    """PostureTask with K = 1/Δt and no feedforward: q_next = θ_d in one tick."""
    robot = qpkin.Robot.builtin("iiwa14")
    dt = 0.005
    q = random_config(robot, np.random.default_rng(1), min_sigma=0.0)
    q_d = q + np.random.default_rng(2).normal(size=robot.n) * 0.002
    ctrl = make_controller(robot, [tasks.PostureTask("posture", gain=1.0 / dt)], solver=path,
                           dt=dt, damping=1e-12)
    ctrl.set_target("posture", q=q_d)
    cmd = ctrl.step(q)
    assert_solved_by(ctrl, path)
    np.testing.assert_allclose(cmd.qdot, laws.joint_position_control(q, q_d, 1.0 / dt),
                               atol=1e-6 * np.abs(cmd.qdot).max())
    np.testing.assert_allclose(cmd.q_next, q_d, atol=1e-8)


# --------------------------------------------------------------------------------- IK, DLS, RRMC


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("name", FRAME_ROBOTS)
def test_position_control_with_k_one_over_dt_is_one_newton_raphson_step(
    name: str, path: str
) -> None:
    """FrameTask, K = 1/Δt, no feedforward: q_next = θ + J_b⁺ e_b (one laws.newton_raphson_ik
    iteration). The bound is Δt times the θ̇ bound for θ̇_NR = (q_NR − θ)/Δt."""
    tol = SOLVE_TABLE[path]
    robot = qpkin.Robot.builtin(name)
    mask = _mask(name)
    dt = 0.01
    rng = np.random.default_rng(8)
    for q in _configs(robot, 16, mask):
        T = robot.fk(q, "tcp")
        if mask.all():
            T_d = T @ random_pose_offset(rng, 0.03, 0.1)
        else:  # planar: stay in the plane (x, y, rz), so that the masked NR step is the full one
            T_d = T.copy()
            T_d[:2, 3] += rng.normal(size=2) * 0.03
        ctrl = make_controller(
            robot,
            [tasks.FrameTask("tcp", frame="tcp", gain=1.0 / dt, mask=None if mask.all() else tuple(mask))],
            solver=path, dt=dt, damping=tol.damping, singular_threshold=0.0,
        )
        ctrl.set_target("tcp", pose=T_d)
        cmd = ctrl.step(q)
        assert_solved_by(ctrl, path)

        def fk(x: np.ndarray) -> np.ndarray:
            return robot.fk(x, "tcp")

        def jac(x: np.ndarray) -> np.ndarray:
            J = robot.jacobian(x, "tcp", "body")
            return J if mask.all() else np.where(mask[:, None], J, 0.0)

        q_nr, _ = laws.newton_raphson_ik(fk, jac, T_d, q, tol=1e-14, max_iter=1)
        ref = (q_nr - q) / dt  # the θ̇ that one NR update implies
        Jb = robot.jacobian(q, "tcp", "body")[mask]
        err = float(np.abs(cmd.q_next - q_nr).max())
        scale = max(1.0, np.abs(ref).max())
        bound = dt * scale * (tol.accuracy(tol.damping) + _bias(Jb, tol.damping, ref))
        assert err <= bound, f"{name}/{path}: |q_next − q_NR| = {err:.2e} > {bound:.2e}"
        assert np.abs(q_nr - q).max() > 100 * bound  # the step itself is not negligible


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("name", FRAME_ROBOTS)
def test_damping_gives_damped_least_squares(name: str, path: str) -> None:
    """Controller damping λ: θ̇ = Jᵀ(JJᵀ + λI)⁻¹ b with b = ẋ_ff + K e (laws.damped_least_squares)."""
    tol = SOLVE_TABLE[path]
    robot = qpkin.Robot.builtin(name)
    mask = _mask(name)
    rng = np.random.default_rng(9)
    for q in _configs(robot, 17, mask):
        T = robot.fk(q, "tcp")
        T_d = T @ random_pose_offset(rng, 0.05, 0.2)
        task = tasks.FrameTask("tcp", frame="tcp", gain=5.0, mask=None if mask.all() else tuple(mask))
        ctrl = make_controller(robot, [task], solver=path, dt=0.01, damping=DLS_DAMPING,
                               singular_threshold=0.0)
        ctrl.set_target("tcp", pose=T_d)
        cmd = ctrl.step(q)
        assert_solved_by(ctrl, path)
        Jb = robot.jacobian(q, "tcp", "body")[mask]
        b = 5.0 * laws.se3_error(T, T_d)[mask]
        ref = laws.damped_least_squares(Jb, b, DLS_DAMPING)
        err = _err(cmd.qdot, ref)
        assert err <= tol.accuracy(DLS_DAMPING), f"{name}/{path}: {err:.2e}"
        # ... and it is measurably not the undamped law (the test can tell them apart).
        assert _err(laws.task_motion_control(Jb, np.zeros_like(b), b, 1.0), ref) > 10 * err


@pytest.mark.parametrize("path", SOLVE_PATHS)
@pytest.mark.parametrize("name", FRAME_ROBOTS)
@pytest.mark.parametrize("twist_frame", ["world", "body"])
def test_rrmc_is_k_zero_with_twist(name: str, path: str, twist_frame: str) -> None:
    """K = 0, twist only: θ̇ = J⁺ V_d (laws.rrmc) — J_b with a body twist, J_wa with a world one."""
    tol = SOLVE_TABLE[path]
    robot = qpkin.Robot.builtin(name)
    mask = _mask(name)
    rng = np.random.default_rng(10)
    for q in _configs(robot, 18, mask):
        V = rng.normal(size=6) * 0.2
        if not mask.all():
            V = np.where(mask, V, 0.0)
        task = tasks.FrameTask("tcp", frame="tcp", gain=0.0, twist_frame=twist_frame,
                               mask=None if mask.all() else tuple(mask))
        ctrl = make_controller(robot, [task], solver=path, dt=0.01, damping=tol.damping,
                               singular_threshold=0.0)
        ctrl.set_target("tcp", pose=robot.fk(q, "tcp"), twist=V)
        cmd = ctrl.step(q)
        assert_solved_by(ctrl, path)
        ref_frame = "body" if twist_frame == "body" else "world_aligned"
        J = robot.jacobian(q, "tcp", ref_frame)[mask]
        ref = laws.rrmc(J, V[mask])
        err = _err(cmd.qdot, ref)
        bound = tol.accuracy(tol.damping) + _bias(J, tol.damping, ref)
        assert err <= bound, f"{name}/{path}/{twist_frame}: {err:.2e} > {bound:.2e}"
