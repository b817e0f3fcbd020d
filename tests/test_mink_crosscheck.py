"""Cross-check against mink 1.3 on a problem both can state.

Panda (qpkin's own MJCF model, given to ``mink.Configuration``), a frame task on site ``tcp``
plus a posture task at the same level, no feedforward, no limits.

How mink's problem maps onto qpkin's (read from mink/tasks/{task,frame_task,posture_task}.py
and mink/solve_ik.py):

- mink's error of a frame task is ``target.minus(frame) = log(T_b⁻¹ T_t)``, i.e. qpkin's body
  error e_b = log(T_sb⁻¹ T_d), (v, ω) order — checked below to round-off;
- its Jacobian is J_m = −jlog(T_t⁻¹ T_b)·J_b (the exact derivative of that error) where qpkin
  uses the chapter's −J_b: J_m = −M J_b with M = Jr⁻¹(ξ) = I + ½ad_ξ + O(ξ²), ξ = −e;
- the task row is cost ⊙ (J_m Δq + α e) with Δq = v Δt, so with α = K Δt it is
  −Δt · cost ⊙ M (J_b v − K e) (using M e = e, exact since ad_e e = 0): qpkin's weighted row
  w ⊙ (J_b v − K e) with w = cost, multiplied by M and by Δt;
- the posture row is cost ⊙ (Δq + α(q − q*)) = Δt · cost ⊙ (v − K(q* − q)): qpkin's posture row;
- the Hessian is WᵀW + μI in Δq, i.e. Δt²(qpkin's H with λ = μ): same minimiser in v;
- mink returns v = Δq / Δt.

So the two QPs differ only by M in the frame rows. When the frame task is fully achieved (no
competing task) both give J_b v = K e and differ only through the damping (O(λ‖e‖)). With the posture
competing, the frame residual r = J_b v − K e is O(K‖e‖) and M − I = O(‖e‖), so θ̇ differs by
O(K‖e‖²) when θ̇ itself scales with e (posture target = the current q, a pure regulariser): at
‖e‖ = 1e-3 and K = 20/s that is ~1e-5 rad/s (observed ≤ 2.4e-6 with posture weight 0.3).
"""

from __future__ import annotations

import numpy as np
import pytest

import qpkin
from qpkin import se3, tasks

mink = pytest.importorskip("mink")

K = 20.0  # frame gain, 1/s
K_POSTURE = 2.0  # posture gain, 1/s
DT = 0.01  # s; mink gains α = K·Δt
DAMPING = 1e-6  # qpkin's λ = mink's μ (both add to the Hessian diagonal of the same scale)
W_POS, W_ORI = 1.0, 0.5  # qpkin weights = mink position/orientation costs
#: Error size for the comparison (m and rad, ‖ξ‖₂ of the target offset).
E_SIZE = 1e-3
#: |θ̇_qpkin − θ̇_mink| ≤ QUAD_C · K · ‖e‖² (rad/s): the O(‖e‖²) difference of J_b and mink's
#: exact log Jacobian (module docstring), with ≥ 8× margin over the observed values.
QUAD_C = 1.0
#: With no competing task both achieve J_b v = K e; only the damping still sees M: the two
#: damped solutions differ by O(λ‖e‖/σ_min²) ≈ 1e-6·1e-3/0.04 ≈ 3e-8 relative (observed ≤ 4e-10
#: rad/s for |θ̇| ≈ 0.03 rad/s).
EXACT_TOL = 1e-8
#: mink's and qpkin's pose errors are the same formula: round-off only.
ERROR_TOL = 1e-12
N_CONFIGS = 4


def _configs(robot: qpkin.Robot) -> list[np.ndarray]:
    rng = np.random.default_rng(31)
    return [np.clip(robot.q_home + rng.uniform(-0.3, 0.3, robot.n), robot.q_min + 0.1,
                    robot.q_max - 0.1) for _ in range(N_CONFIGS)]


def _both(robot: qpkin.Robot, q: np.ndarray, T_d: np.ndarray, w_posture: float | None,
          q_rest: np.ndarray):
    ts: list[tasks.Task] = [
        tasks.FrameTask("tcp", frame="tcp", gain=K, weight=[W_POS] * 3 + [W_ORI] * 3)
    ]
    if w_posture is not None:
        ts.append(tasks.PostureTask("posture", gain=K_POSTURE, weight=w_posture))
    ctrl = qpkin.Controller(robot, ts, [], dt=DT, damping=DAMPING, singular_threshold=0.0)
    ctrl.set_target("tcp", pose=T_d)
    if w_posture is not None:
        ctrl.set_target("posture", q=q_rest)
    cmd = ctrl.step(q)

    conf = mink.Configuration(robot.model, q=q)
    frame = mink.FrameTask("tcp", "site", position_cost=W_POS, orientation_cost=W_ORI, gain=K * DT)
    frame.set_target(mink.SE3.from_matrix(T_d))
    mtasks = [frame]
    if w_posture is not None:
        posture = mink.PostureTask(robot.model, cost=w_posture, gain=K_POSTURE * DT)
        posture.set_target(q_rest)
        mtasks.append(posture)
    v = mink.solve_ik(conf, mtasks, DT, solver="daqp", damping=DAMPING, limits=[])
    return cmd, np.asarray(v), frame.compute_error(conf)


def _offset(rng: np.random.Generator, size: float) -> np.ndarray:
    xi = rng.normal(size=6)
    return se3.exp(size * xi / np.linalg.norm(xi))


def test_mink_uses_the_body_error_of_qpkin() -> None:
    robot = qpkin.Robot.builtin("panda")
    rng = np.random.default_rng(1)
    for q in _configs(robot):
        T_d = robot.fk(q, "tcp") @ _offset(rng, 0.3)  # a large error: the log must agree too
        cmd, _, e_mink = _both(robot, q, T_d, None, q)
        np.testing.assert_allclose(e_mink, cmd.errors["tcp"], atol=ERROR_TOL)


def test_frame_task_alone_matches_mink_exactly() -> None:
    robot = qpkin.Robot.builtin("panda")
    rng = np.random.default_rng(2)
    for q in _configs(robot):
        T_d = robot.fk(q, "tcp") @ _offset(rng, E_SIZE)
        cmd, v, _ = _both(robot, q, T_d, None, q)
        err = float(np.abs(cmd.qdot - v).max())
        print(f"frame alone: |θ̇_qpkin − θ̇_mink| = {err:.2e} rad/s (|θ̇| {np.abs(v).max():.3f})")
        assert err <= EXACT_TOL, err


@pytest.mark.parametrize("w_posture", [1e-2, 0.3])
def test_frame_and_posture_match_mink_to_second_order(w_posture: float) -> None:
    robot = qpkin.Robot.builtin("panda")
    rng = np.random.default_rng(3)
    for q in _configs(robot):
        xi = _offset(rng, 1.0)
        diffs = {}
        for size in (E_SIZE, 10 * E_SIZE):
            T_d = robot.fk(q, "tcp") @ se3.exp(size * se3.log(xi))
            cmd, v, e = _both(robot, q, T_d, w_posture, q)
            diffs[size] = float(np.abs(cmd.qdot - v).max())
            assert np.linalg.norm(e) == pytest.approx(size, rel=1e-9)
        bound = QUAD_C * K * E_SIZE**2
        msg = (f"posture weight {w_posture}: |Δθ̇| = {diffs[E_SIZE]:.2e} at ‖e‖ = {E_SIZE}, "
               f"{diffs[10 * E_SIZE]:.2e} at {10 * E_SIZE} (bound {bound:.1e})")
        print(msg)
        assert diffs[E_SIZE] <= bound, msg
        # second order: ten times the error, (about) a hundred times the difference; a wrong gain
        # mapping (α ≠ KΔt) or weight scaling would make it first order (×10)
        assert diffs[10 * E_SIZE] >= 30 * diffs[E_SIZE], msg
