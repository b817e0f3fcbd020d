"""Each law of :mod:`qpkin.laws` against an independent truth, plus its docstring formula.

Randomness is seeded (``np.random.default_rng(seed)``) and the seeds are parametrized.
"""

from __future__ import annotations

import inspect
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

from qpkin import laws, se3
from qpkin.errors import InvalidInput

Array = NDArray[np.float64]

#: Absolute tolerances, scaled where noted.
TOL: dict[str, float] = {
    "linear_algebra": 1e-10,  # pinv / solve / normal equations on well-conditioned problems
    "docstring": 1e-12,  # a law against its docstring formula evaluated as written
    "closed_loop": 1e-12,  # discrete closed-loop error recursions
    "ik": 1e-8,  # residual of a converged IK
    "finite_diff": 1e-7,  # the hand-written test Jacobian, h = 1e-6
}

SEEDS = list(range(8))


def random_matrix(rng: np.random.Generator, r: int, n: int, rank: int | None = None) -> Array:
    """A random r×n matrix with singular values in [0.5, 2] (or given rank)."""
    U, _ = np.linalg.qr(rng.normal(size=(r, r)))
    V, _ = np.linalg.qr(rng.normal(size=(n, n)))
    k = min(r, n) if rank is None else rank
    s = np.zeros((r, n))
    s[range(k), range(k)] = rng.uniform(0.5, 2.0, k)
    return np.asarray(U @ s @ V.T)


def null_space(J: Array) -> Array:
    """Orthonormal basis of null(J) from the SVD (independent of pinv)."""
    _, s, Vt = np.linalg.svd(J)
    rank = int(np.sum(s > 1e-10 * s.max()))
    return np.asarray(Vt[rank:].T)


def spd(rng: np.random.Generator, d: int) -> Array:
    A = rng.normal(size=(d, d))
    return np.asarray(A @ A.T + np.eye(d))


def close(a: ArrayLike, b: ArrayLike, tol: float) -> bool:
    return bool(np.allclose(a, b, rtol=0.0, atol=tol))


# ---------------------------------------------------------------------------------------------
# gains
# ---------------------------------------------------------------------------------------------


def test_scalar_vector_and_matrix_gains_agree() -> None:
    rng = np.random.default_rng(0)
    e = rng.normal(size=6)
    k = 2.5
    expected = k * e
    for K in (k, np.float64(k), np.full(6, k), k * np.eye(6)):
        assert close(laws.apply_gain(K, e), expected, 1e-15)
    d = rng.uniform(1.0, 5.0, 6)
    assert close(laws.apply_gain(d, e), np.diag(d) @ e, 1e-15)
    K = spd(rng, 6)
    assert close(laws.apply_gain(K, e), K @ e, 1e-15)


@pytest.mark.parametrize("K", [np.ones(5), np.ones((6, 5)), np.ones((2, 3, 3))], ids=str)
def test_bad_gain_shape_is_rejected(K: Array) -> None:
    with pytest.raises(InvalidInput, match="K"):
        laws.apply_gain(K, np.ones(6))
    with pytest.raises(ValueError):  # InvalidInput is a ValueError
        laws.joint_position_control(np.zeros(6), np.ones(6), K)


@pytest.mark.parametrize("seed", SEEDS)
def test_all_laws_accept_the_three_gain_forms(seed: int) -> None:
    rng = np.random.default_rng(seed)
    J = random_matrix(rng, 6, 7)
    e, xd = rng.normal(size=6), rng.normal(size=6)
    q, qd, qdd = rng.normal(size=7), rng.normal(size=7), rng.normal(size=7)
    k = 3.0
    for K6, K7 in ((k, k), (np.full(6, k), np.full(7, k)), (k * np.eye(6), k * np.eye(7))):
        assert close(laws.task_motion_control(J, xd, e, K6), laws.rrmc(J, xd + k * e), 1e-12)
        assert close(laws.task_position_control(J, e, K6), laws.rrmc(J, k * e), 1e-12)
        assert close(laws.jacobian_transpose_control(J, e, K6), k * J.T @ e, 1e-12)
        assert close(laws.joint_motion_control(q, qd, qdd, K7), qdd + k * (qd - q), 1e-12)
        assert close(laws.joint_position_control(q, qd, K7), k * (qd - q), 1e-12)


# ---------------------------------------------------------------------------------------------
# RRMC and task-space motion control
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_rrmc_solves_the_task_with_minimum_norm(seed: int) -> None:
    rng = np.random.default_rng(seed)
    J = random_matrix(rng, 6, 7)  # full row rank, redundant
    V_d = rng.normal(size=6)
    qdot = laws.rrmc(J, V_d)
    assert close(J @ qdot, V_d, TOL["linear_algebra"])
    # minimum norm: the solution lies in the row space, qdot = Jᵀ (JJᵀ)⁻¹ V_d
    assert close(qdot, J.T @ np.linalg.solve(J @ J.T, V_d), TOL["linear_algebra"])
    # ... and adding any null-space motion makes it longer
    Z = null_space(J)
    for _ in range(10):
        other = qdot + Z @ rng.normal(size=Z.shape[1])
        assert close(J @ other, V_d, TOL["linear_algebra"])
        assert np.linalg.norm(other) >= np.linalg.norm(qdot)


@pytest.mark.parametrize("seed", SEEDS)
def test_square_jacobian_gives_the_inverse(seed: int) -> None:
    rng = np.random.default_rng(seed)
    J = random_matrix(rng, 6, 6)
    xd, e, K = rng.normal(size=6), rng.normal(size=6), spd(rng, 6)
    assert close(laws.rrmc(J, xd), np.linalg.inv(J) @ xd, TOL["linear_algebra"])
    expected = np.linalg.inv(J) @ (xd + K @ e)
    assert close(laws.square_task_motion_control(J, xd, e, K), expected, TOL["linear_algebra"])
    assert close(laws.task_motion_control(J, xd, e, K), expected, TOL["linear_algebra"])


@pytest.mark.parametrize("seed", SEEDS)
def test_task_motion_control_achieves_the_task_and_projects_qdot0(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 7
    J = random_matrix(rng, 6, n)
    xd, e, K, qdot0 = rng.normal(size=6), rng.normal(size=6), spd(rng, 6), rng.normal(size=n)
    base = laws.task_motion_control(J, xd, e, K)
    full = laws.task_motion_control(J, xd, e, K, qdot0)
    # closed loop: ẋ = J θ̇ = ẋ_d + K e, hence ė = −K e; the secondary motion does not change it
    assert close(J @ base, xd + K @ e, TOL["linear_algebra"])
    assert close(J @ full, xd + K @ e, TOL["linear_algebra"])
    # the added term is the orthogonal projection of θ̇₀ onto null(J), computed by SVD
    Z = null_space(J)
    assert close(full - base, Z @ Z.T @ qdot0, TOL["linear_algebra"])
    assert close(J @ (full - base), np.zeros(6), TOL["linear_algebra"])
    # qdot0 = None is qdot0 = 0
    assert close(base, laws.task_motion_control(J, xd, e, K, np.zeros(n)), 1e-15)


@pytest.mark.parametrize("seed", SEEDS)
def test_task_position_control_is_motion_control_without_feedforward(seed: int) -> None:
    rng = np.random.default_rng(seed)
    J = random_matrix(rng, 6, 7)
    e, K, qdot0 = rng.normal(size=6), spd(rng, 6), rng.normal(size=7)
    zero = np.zeros(6)
    for q0 in (None, qdot0):
        assert close(
            laws.task_position_control(J, e, K, q0),
            laws.task_motion_control(J, zero, e, K, q0),
            1e-14,
        )
    Z = null_space(J)
    extra = laws.task_position_control(J, e, K, qdot0) - laws.task_position_control(J, e, K)
    assert close(extra, Z @ Z.T @ qdot0, TOL["linear_algebra"])


def test_task_space_closed_loop_with_and_without_feedforward() -> None:
    """Linear task x = A θ, moving target x_d(t) = x₀ + u t, Euler steps of Δt.

    With feedforward the error obeys e_{k+1} = (I − K Δt) e_k exactly; without it the error
    settles at ẋ_d/K (the chapter: position control does not track a moving target).
    """
    rng = np.random.default_rng(42)
    A = random_matrix(rng, 3, 5)
    x0, u = rng.normal(size=3), rng.normal(size=3)
    k, dt, steps = 20.0, 1e-3, 2000
    q_ff = q_fb = np.zeros(5)
    e0 = x0 - A @ q_ff
    for i in range(steps):
        t = i * dt
        e_ff = x0 + u * t - A @ q_ff
        assert close(e_ff, (1 - k * dt) ** i * e0, TOL["closed_loop"])
        q_ff = laws.euler_step(q_ff, laws.task_motion_control(A, u, e_ff, k), dt)
        e_fb = x0 + u * t - A @ q_fb
        q_fb = laws.euler_step(q_fb, laws.task_position_control(A, e_fb, k), dt)
    e_fb = x0 + u * steps * dt - A @ q_fb
    # discrete steady state: e = (1 − kΔt) e + u Δt  ⇒  e = u/k
    assert close(e_fb, u / k, 1e-10)


# ---------------------------------------------------------------------------------------------
# joint space
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_joint_motion_control_error_dynamics(seed: int) -> None:
    """θ_d(t) = θ₀ + w t tracked with feedforward: e_{k+1} = (I − K Δt) e_k, and the time
    constant 1/K does not depend on Δt (continuous-time gains)."""
    rng = np.random.default_rng(seed)
    n = 7
    qd0, w, d = rng.normal(size=n), rng.normal(size=n), rng.uniform(1.0, 10.0, n)
    for dt in (1e-3, 1e-4):
        q = np.zeros(n)
        steps = round(0.5 / dt)
        e0 = qd0 - q
        for i in range(steps):
            q_d = qd0 + w * i * dt
            q = laws.euler_step(q, laws.joint_motion_control(q, q_d, w, d), dt)
        e = qd0 + w * steps * dt - q
        assert close(e, (1 - d * dt) ** steps * e0, 1e-11)
        # e(0.5 s) ≈ e0 exp(−0.5 K) with a discretisation error O(K² Δt)
        assert np.allclose(e, e0 * np.exp(-0.5 * d), rtol=30 * d.max() ** 2 * dt, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_joint_position_control_dead_beat(seed: int) -> None:
    """K = I/Δt: one Euler step lands on θ_d, θ̇ = (θ_d − θ)/Δt."""
    rng = np.random.default_rng(seed)
    q, q_d, dt = rng.normal(size=7), rng.normal(size=7), 0.002
    qdot = laws.joint_position_control(q, q_d, np.eye(7) / dt)
    assert close(qdot, (q_d - q) / dt, 1e-9)
    assert close(laws.euler_step(q, qdot, dt), q_d, 1e-14)


def test_euler_step() -> None:
    rng = np.random.default_rng(7)
    q, qdot, dt = rng.normal(size=4), rng.normal(size=4), 0.01
    assert np.array_equal(laws.euler_step(q, qdot, dt), q + qdot * dt)
    x = q
    for _ in range(100):
        x = laws.euler_step(x, qdot, dt)
    assert close(x, q + 100 * dt * qdot, 1e-13)


# ---------------------------------------------------------------------------------------------
# Jacobian transpose and damped least squares
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_transpose_is_a_descent_direction(seed: int) -> None:
    """V = ½ eᵀe with ė = −J θ̇: V̇ = −eᵀ J Jᵀ K e ≤ 0 for K positive definite and diagonal."""
    rng = np.random.default_rng(seed)
    J = random_matrix(rng, 6, 4)  # tall: some e are not reachable, V̇ still ≤ 0
    e, d = rng.normal(size=6), rng.uniform(0.5, 3.0, 6)
    qdot = laws.jacobian_transpose_control(J, e, d)
    assert close(qdot, J.T @ (d * e), 1e-14)
    assert -e @ J @ laws.jacobian_transpose_control(J, e, 1.0) <= 0.0


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize(
    ("r", "n", "rank"), [(6, 7, None), (6, 4, None), (6, 7, 4), (3, 3, 2)], ids=str
)
@pytest.mark.parametrize("damping", [1e-3, 0.1, 10.0])
def test_damped_least_squares_equals_normal_equations(
    seed: int, r: int, n: int, rank: int | None, damping: float
) -> None:
    """θ̇ = argmin ‖Jθ̇ − b‖² + λ‖θ̇‖² = (JᵀJ + λI)⁻¹Jᵀb, also for tall or rank-deficient J."""
    rng = np.random.default_rng(seed)
    J = random_matrix(rng, r, n, rank)
    b = rng.normal(size=r)
    qdot = laws.damped_least_squares(J, b, damping)
    normal = np.linalg.solve(J.T @ J + damping * np.eye(n), J.T @ b)
    assert close(qdot, normal, TOL["linear_algebra"])
    # first-order optimality of the damped objective
    assert close(J.T @ (J @ qdot - b) + damping * qdot, np.zeros(n), TOL["linear_algebra"])


@pytest.mark.parametrize("seed", SEEDS)
def test_damped_least_squares_limits(seed: int) -> None:
    rng = np.random.default_rng(seed)
    J = random_matrix(rng, 6, 7)
    b = rng.normal(size=6)
    assert close(laws.damped_least_squares(J, b, 0.0), laws.rrmc(J, b), TOL["linear_algebra"])
    # singular J: λ → 0 tends to the pseudo-inverse. The bias is O(λ/σ_min²) and round-off
    # O(eps ‖b‖/λ) (the unreachable part of b is amplified by 1/λ before Jᵀ removes it), so
    # the error is smallest near λ ≈ 1e-8 (observed ≤ 7e-8 there).
    Js = random_matrix(rng, 6, 7, rank=4)
    assert close(laws.damped_least_squares(Js, b, 1e-8), np.linalg.pinv(Js) @ b, 1e-6)
    assert np.linalg.norm(laws.damped_least_squares(J, b, 1e6)) < 1e-5  # heavy damping


# ---------------------------------------------------------------------------------------------
# SE(3) error
# ---------------------------------------------------------------------------------------------


def random_pose(rng: np.random.Generator, max_angle: float = 3.0) -> Array:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    V = np.concatenate([rng.uniform(-2.0, 2.0, 3), rng.uniform(0.0, max_angle) * axis])
    return se3.exp(V)


@pytest.mark.parametrize("seed", SEEDS)
def test_se3_error_zero_at_target(seed: int) -> None:
    T = random_pose(np.random.default_rng(seed))
    assert close(laws.se3_error(T, T), np.zeros(6), 1e-14)
    assert close(laws.se3_error(T, T, frame="space"), np.zeros(6), 1e-14)


@pytest.mark.parametrize("seed", SEEDS)
def test_se3_error_body_and_space(seed: int) -> None:
    """T_sb exp([e_b]) = T_d, e_s = Ad_{T_sb} e_b, and exp([e_s]) T_sb = T_d."""
    rng = np.random.default_rng(seed)
    T_sb, T_d = random_pose(rng), random_pose(rng)
    e_b = laws.se3_error(T_sb, T_d)
    e_s = laws.se3_error(T_sb, T_d, frame="space")
    assert close(T_sb @ se3.exp(e_b), T_d, 1e-12)
    assert close(e_s, se3.adjoint(T_sb) @ e_b, 1e-12)
    assert close(se3.exp(e_s) @ T_sb, T_d, 1e-12)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("size", [1e-9, 1e-6, 1e-3])
def test_se3_error_of_small_perturbation(seed: int, size: float) -> None:
    """T_d = T_sb exp(ε) ⇒ e_b = ε; and to first order, T_d = T_sb (I + [ε]) ⇒ e_b ≈ ε."""
    rng = np.random.default_rng(seed)
    T_sb = random_pose(rng)
    eps = size * rng.normal(size=6)
    assert close(laws.se3_error(T_sb, T_sb @ se3.exp(eps)), eps, 1e-12 * (1 + size))
    T_first_order = T_sb @ (np.eye(4) + se3.hat(eps))  # not exactly rigid: O(ε²) off
    assert close(laws.se3_error(T_sb, T_first_order), eps, 10 * size**2 + 1e-13)


def test_se3_error_rejects_unknown_frame() -> None:
    with pytest.raises(InvalidInput, match="frame"):
        laws.se3_error(np.eye(4), np.eye(4), frame="world")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# IK on a planar 3R arm embedded in SE(3)
# ---------------------------------------------------------------------------------------------

LINKS = (1.0, 0.8, 0.5)  # m


def planar_fk(q: Array) -> Array:
    """Pose of the tool of a planar 3R arm (joints about z, links along x) in the base."""
    l1, l2, l3 = LINKS
    a1, a12, a123 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    x = l1 * math.cos(a1) + l2 * math.cos(a12) + l3 * math.cos(a123)
    y = l1 * math.sin(a1) + l2 * math.sin(a12) + l3 * math.sin(a123)
    c, s = math.cos(a123), math.sin(a123)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1.0]])


def planar_body_jacobian(q: Array) -> Array:
    """6×3 body Jacobian, rows (v, ω): v_b = Rᵀ ṗ, ω_b = (0, 0, q̇₁ + q̇₂ + q̇₃)."""
    l1, l2, l3 = LINKS
    a1, a12, a123 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    s1, s12, s123 = math.sin(a1), math.sin(a12), math.sin(a123)
    c1, c12, c123 = math.cos(a1), math.cos(a12), math.cos(a123)
    Jp = np.array(
        [
            [-(l1 * s1 + l2 * s12 + l3 * s123), -(l2 * s12 + l3 * s123), -l3 * s123],
            [l1 * c1 + l2 * c12 + l3 * c123, l2 * c12 + l3 * c123, l3 * c123],
        ]
    )
    Rt = np.array([[c123, s123], [-s123, c123]])  # Rᵀ restricted to the plane
    J = np.zeros((6, 3))
    J[:2] = Rt @ Jp
    J[5] = 1.0
    return J


Q_STAR = np.array([0.3, -0.5, 0.8])
T_STAR = planar_fk(Q_STAR)


def test_planar_body_jacobian_by_finite_differences() -> None:
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(10):
        q = rng.uniform(-math.pi, math.pi, 3)
        T_inv = se3.inv(planar_fk(q))
        J = planar_body_jacobian(q)
        for i in range(3):
            dq = np.zeros(3)
            dq[i] = h
            dT = (planar_fk(q + dq) - planar_fk(q - dq)) / (2 * h)
            assert close(se3.vee(T_inv @ dT), J[:, i], TOL["finite_diff"])


def _error_after(k: int, q0: Array) -> float:
    q, _ = laws.newton_raphson_ik(planar_fk, planar_body_jacobian, T_STAR, q0, 0.0, k)
    return float(np.linalg.norm(laws.se3_error(planar_fk(q), T_STAR)))


def test_newton_raphson_ik_converges_quadratically() -> None:
    q0 = Q_STAR + np.array([0.3, -0.25, 0.2])
    q, ok = laws.newton_raphson_ik(planar_fk, planar_body_jacobian, T_STAR, q0)
    assert ok
    assert close(planar_fk(q), T_STAR, TOL["ik"])
    errors = [_error_after(k, q0) for k in range(6)]
    # e_{k+1} ≤ C e_k² while above round-off (observed C ≤ 4.2 here), and the number of
    # correct digits roughly doubles per step; round-off (1e-14) is reached within 5 steps
    pairs = [(a, b) for a, b in itertools.pairwise(errors) if a > 1e-7]
    assert len(pairs) >= 3
    for a, b in pairs:
        assert b <= 10.0 * a * a, errors
        assert math.log(b) / math.log(a) > 1.8 or a > 0.1, errors
    assert errors[5] < 1e-14, errors


def test_newton_raphson_step_is_position_control_with_k_over_dt() -> None:
    """One NR update = one Euler step of task-space position control with K = I/Δt."""
    q0 = Q_STAR + np.array([0.2, 0.1, -0.3])
    dt = 0.002
    e_b = laws.se3_error(planar_fk(q0), T_STAR)
    qdot = laws.task_position_control(planar_body_jacobian(q0), e_b, 1.0 / dt)
    q1, _ = laws.newton_raphson_ik(planar_fk, planar_body_jacobian, T_STAR, q0, 0.0, 1)
    assert close(laws.euler_step(q0, qdot, dt), q1, 1e-12)


def test_newton_raphson_ik_reports_failure_for_unreachable_target() -> None:
    T_far = se3.make_pose(np.eye(3), np.array([3.0, 0.0, 0.0]))  # reach is 2.3 m
    q, ok = laws.newton_raphson_ik(planar_fk, planar_body_jacobian, T_far, np.zeros(3))
    assert not ok
    assert np.isfinite(q).all()


def test_newton_raphson_ik_returns_immediately_at_the_solution() -> None:
    q, ok = laws.newton_raphson_ik(planar_fk, planar_body_jacobian, T_STAR, Q_STAR, max_iter=0)
    assert ok
    assert np.array_equal(q, Q_STAR)
    assert q is not Q_STAR


def test_gradient_descent_ik_converges() -> None:
    q0 = Q_STAR + np.array([0.3, -0.25, 0.2])
    q, ok = laws.gradient_descent_ik(planar_fk, planar_body_jacobian, T_STAR, q0, step=0.1)
    assert ok
    assert close(planar_fk(q), T_STAR, 1e-6)
    # it is a first-order method: with the same budget as NR it is still far from done
    q5, ok5 = laws.gradient_descent_ik(
        planar_fk, planar_body_jacobian, T_STAR, q0, step=0.1, max_iter=5
    )
    assert not ok5
    assert np.linalg.norm(laws.se3_error(planar_fk(q5), T_STAR)) > 1e-3


# ---------------------------------------------------------------------------------------------
# every docstring formula, evaluated exactly as written
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Formula:
    law: Callable[..., Any]
    text: str  # the equation line, verbatim from the docstring
    as_written: Callable[[dict[str, Any]], Array]  # the equation, read off `text`
    call: Callable[[dict[str, Any]], Array]  # the law applied to the same inputs


pinv, inv_ = np.linalg.pinv, np.linalg.inv


def _ad_as_written(T: Array) -> Array:
    R, p = T[:3, :3], T[:3, 3]
    return np.block([[R, se3.hat(p) @ R], [np.zeros((3, 3)), R]])


def _nr_one_step(x: dict[str, Any], step: float | None) -> Array:
    q: Array = x["q"][:3]
    e_b = se3.log(inv_(planar_fk(q)) @ T_STAR)
    J_b = planar_body_jacobian(q)
    return q + (pinv(J_b) @ e_b if step is None else step * J_b.T @ e_b)


FORMULAS = [
    Formula(laws.rrmc, "θ̇ = J⁺ V_d",
            lambda x: pinv(x["J"]) @ x["V"],
            lambda x: laws.rrmc(x["J"], x["V"])),
    Formula(laws.joint_motion_control, "θ̇ = θ̇_d + K(θ_d − θ)",
            lambda x: x["qdot_d"] + x["Kn"] @ (x["q_d"] - x["q"]),
            lambda x: laws.joint_motion_control(x["q"], x["q_d"], x["qdot_d"], x["Kn"])),
    Formula(laws.task_motion_control, "θ̇ = J⁺(ẋ_d + K e) + (I − J⁺J) θ̇₀",
            lambda x: pinv(x["J"]) @ (x["V"] + x["Kr"] @ x["e"])
            + (np.eye(7) - pinv(x["J"]) @ x["J"]) @ x["qdot0"],
            lambda x: laws.task_motion_control(x["J"], x["V"], x["e"], x["Kr"], x["qdot0"])),
    Formula(laws.square_task_motion_control, "θ̇ = J⁻¹(ẋ_d + K e)",
            lambda x: inv_(x["Jsq"]) @ (x["V"] + x["Kr"] @ x["e"]),
            lambda x: laws.square_task_motion_control(x["Jsq"], x["V"], x["e"], x["Kr"])),
    Formula(laws.joint_position_control, "θ̇ = K(θ_d − θ)",
            lambda x: x["Kn"] @ (x["q_d"] - x["q"]),
            lambda x: laws.joint_position_control(x["q"], x["q_d"], x["Kn"])),
    Formula(laws.task_position_control, "θ̇ = J⁺ K e + (I − J⁺J) θ̇₀",
            lambda x: pinv(x["J"]) @ x["Kr"] @ x["e"]
            + (np.eye(7) - pinv(x["J"]) @ x["J"]) @ x["qdot0"],
            lambda x: laws.task_position_control(x["J"], x["e"], x["Kr"], x["qdot0"])),
    Formula(laws.jacobian_transpose_control, "θ̇ = Jᵀ K e",
            lambda x: x["J"].T @ x["Kr"] @ x["e"],
            lambda x: laws.jacobian_transpose_control(x["J"], x["e"], x["Kr"])),
    Formula(laws.damped_least_squares, "θ̇ = Jᵀ(JJᵀ + λI)⁻¹ b",
            lambda x: x["J"].T @ inv_(x["J"] @ x["J"].T + x["lam"] * np.eye(6)) @ x["V"],
            lambda x: laws.damped_least_squares(x["J"], x["V"], x["lam"])),
    Formula(laws.se3_error, "e_b = log(T_sb⁻¹ T_d)^∨ ; e_s = Ad_{T_sb} e_b",
            lambda x: np.concatenate([se3.log(inv_(x["T_sb"]) @ x["T_d"]),
                                      _ad_as_written(x["T_sb"])
                                      @ se3.log(inv_(x["T_sb"]) @ x["T_d"])]),
            lambda x: np.concatenate([laws.se3_error(x["T_sb"], x["T_d"], "body"),
                                      laws.se3_error(x["T_sb"], x["T_d"], "space")])),
    Formula(laws.euler_step, "θ_{k+1} = θ_k + θ̇ Δt",
            lambda x: x["q"] + x["qdot_d"] * x["dt"],
            lambda x: laws.euler_step(x["q"], x["qdot_d"], x["dt"])),
    Formula(laws.newton_raphson_ik,
            "θ^{k+1} = θ^k + J_b⁺(θ^k) e_b(θ^k),  e_b(θ) = log(fk(θ)⁻¹ T_d)^∨",
            lambda x: _nr_one_step(x, None),
            lambda x: laws.newton_raphson_ik(
                planar_fk, planar_body_jacobian, T_STAR, x["q"][:3], 0.0, 1)[0]),
    Formula(laws.gradient_descent_ik,
            "θ^{k+1} = θ^k + λ J_bᵀ(θ^k) e_b(θ^k),  e_b(θ) = log(fk(θ)⁻¹ T_d)^∨",
            lambda x: _nr_one_step(x, 0.05),
            lambda x: laws.gradient_descent_ik(
                planar_fk, planar_body_jacobian, T_STAR, x["q"][:3], 0.05, 0.0, 1)[0]),
]  # fmt: skip


def _inputs(seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    return {
        "J": random_matrix(rng, 6, 7),
        "Jsq": random_matrix(rng, 6, 6),
        "V": rng.normal(size=6),
        "e": rng.normal(size=6),
        "Kr": spd(rng, 6),
        "Kn": spd(rng, 7),
        "q": rng.normal(size=7),
        "q_d": rng.normal(size=7),
        "qdot_d": rng.normal(size=7),
        "qdot0": rng.normal(size=7),
        "lam": 0.05,
        "dt": 0.002,
        "T_sb": random_pose(rng),
        "T_d": random_pose(rng),
    }


def test_every_public_law_has_a_formula_entry() -> None:
    documented = {f.law.__name__ for f in FORMULAS} | {"apply_gain"}
    public = {name for name in laws.__all__ if inspect.isfunction(getattr(laws, name))}
    assert public == documented


@pytest.mark.parametrize("formula", FORMULAS, ids=lambda f: f.law.__name__)
@pytest.mark.parametrize("seed", SEEDS[:3])
def test_docstring_formula_as_written(formula: Formula, seed: int) -> None:
    doc = formula.law.__doc__ or ""
    lines = [" ".join(line.split()) for line in doc.splitlines()]
    assert " ".join(formula.text.split()) in lines, f"formula not in {formula.law.__name__} doc"
    x = _inputs(seed)
    assert close(formula.call(x), formula.as_written(x), TOL["docstring"])
