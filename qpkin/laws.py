"""The closed-form laws of the kinematic-control chapter, as pure-numpy reference functions.

These are the references the QP controller is tested against: each is the chapter's formula
written as plainly as possible (``np.linalg.pinv`` for J⁺), with the formula on its own line in
the docstring, exactly as the code evaluates it. They validate nothing beyond the gain's shape.

Conventions (see ``docs/derivations.md``): twists and task velocities are ordered (v, ω) —
linear (m/s) first, angular (rad/s) second; Jacobians are r×n with the same row order; joint
positions θ are in rad (m for prismatic joints) and joint velocities θ̇ in rad/s (m/s). Gains K
are continuous-time, in 1/s (the chapter's ``ė + K e = 0``): ``K`` may be a scalar (``K I``), a
1-D array (``diag(K)``) or a square matrix, see :func:`apply_gain`. Changing Δt does not change
the closed-loop time constant 1/K.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from qpkin import se3
from qpkin.errors import InvalidInput

Array = NDArray[np.float64]

#: A gain K (1/s): a scalar, a 1-D array of diagonal entries, or a square matrix.
Gain = float | Array

__all__ = [
    "Array",
    "Gain",
    "apply_gain",
    "damped_least_squares",
    "euler_step",
    "gradient_descent_ik",
    "jacobian_transpose_control",
    "joint_motion_control",
    "joint_position_control",
    "newton_raphson_ik",
    "rrmc",
    "se3_error",
    "square_task_motion_control",
    "task_motion_control",
    "task_position_control",
]


def _gain_matrix(K: Gain, dim: int) -> Array:
    """The dim×dim matrix of a gain: ``K I`` (scalar), ``diag(K)`` (1-D) or ``K`` (matrix)."""
    k = np.asarray(K, dtype=np.float64)
    if k.ndim == 0:
        return float(k) * np.eye(dim)
    if k.shape == (dim,):
        return np.diag(k)
    if k.shape == (dim, dim):
        return k
    raise InvalidInput(
        "K", f"expected a scalar, shape ({dim},) or ({dim}, {dim}), got shape {k.shape}"
    )


def apply_gain(K: Gain, e: Array) -> Array:
    """K e for a gain K in 1/s and an error e of shape (dim,).

    K e  with  K → K I (scalar), diag(K) (1-D array of length dim), K (dim×dim matrix)

    Raises :class:`~qpkin.errors.InvalidInput` (a ``ValueError``) for any other shape of K.
    """
    ev = np.asarray(e, dtype=np.float64)
    return _gain_matrix(K, ev.shape[0]) @ ev


def rrmc(J: Array, V_d: Array) -> Array:
    """Resolved-rate motion control (open loop): joint velocity for a desired task velocity.

    θ̇ = J⁺ V_d

    J is r×n, V_d (r,) in the task's units (m/s, rad/s); returns θ̇ (n,). With
    :func:`euler_step`, ``θ_{k+1} = θ_k + J⁺(θ_k) V_d(t_k) Δt``.
    """
    return np.linalg.pinv(J) @ V_d


def joint_motion_control(q: Array, q_d: Array, qdot_d: Array, K: Gain) -> Array:
    """Kinematic motion control in joint space (feedforward + proportional feedback).

    θ̇ = θ̇_d + K(θ_d − θ)

    q, q_d (n,) in rad, qdot_d (n,) in rad/s, K in 1/s. The error e = θ_d − θ obeys
    ė + K e = 0.
    """
    return qdot_d + apply_gain(K, q_d - q)


def task_motion_control(
    J: Array, xdot_d: Array, e: Array, K: Gain, qdot0: Array | None = None
) -> Array:
    """Kinematic motion control in task space, with optional null-space motion θ̇₀.

    θ̇ = J⁺(ẋ_d + K e) + (I − J⁺J) θ̇₀

    J is r×n, xdot_d (r,) the feedforward task velocity, e (r,) the task error x_d − x, K in
    1/s (r×r), qdot0 (n,) in rad/s (``None`` means θ̇₀ = 0). For full-row-rank J the error
    obeys ė + K e = 0.
    """
    Jp = np.linalg.pinv(J)
    qdot = Jp @ (xdot_d + apply_gain(K, e))
    if qdot0 is not None:
        qdot = qdot + (np.eye(J.shape[1]) - Jp @ J) @ qdot0
    return qdot


def square_task_motion_control(J: Array, xdot_d: Array, e: Array, K: Gain) -> Array:
    """Task-space motion control of a non-redundant robot (n = r, J nonsingular).

    θ̇ = J⁻¹(ẋ_d + K e)

    Evaluated with ``np.linalg.solve``; equals :func:`task_motion_control` when J is square and
    nonsingular.
    """
    return np.asarray(np.linalg.solve(J, xdot_d + apply_gain(K, e)), dtype=np.float64)


def joint_position_control(q: Array, q_d: Array, K: Gain) -> Array:
    """Kinematic position control in joint space (no feedforward).

    θ̇ = K(θ_d − θ)

    q, q_d (n,) in rad, K in 1/s. With K = I/Δt one Euler step lands on θ_d (dead-beat):
    θ̇ = (θ_d − θ)/Δt.
    """
    return apply_gain(K, q_d - q)


def task_position_control(J: Array, e: Array, K: Gain, qdot0: Array | None = None) -> Array:
    """Kinematic position control in task space (no feedforward).

    θ̇ = J⁺ K e + (I − J⁺J) θ̇₀

    For θ̇₀ = 0 and K = I/Δt one Euler step is one Newton–Raphson IK step (see
    :func:`newton_raphson_ik`). With a moving target the error does not vanish.
    """
    Jp = np.linalg.pinv(J)
    qdot = Jp @ apply_gain(K, e)
    if qdot0 is not None:
        qdot = qdot + (np.eye(J.shape[1]) - Jp @ J) @ qdot0
    return qdot


def jacobian_transpose_control(J: Array, e: Array, K: Gain) -> Array:
    """Jacobian-transpose control (Lyapunov-stable for constant targets; not a QP optimum).

    θ̇ = Jᵀ K e

    With K = λ I and Euler steps of unit length it is gradient-descent IK
    (:func:`gradient_descent_ik`).
    """
    return J.T @ apply_gain(K, e)


def damped_least_squares(J: Array, b: Array, damping: float) -> Array:
    """Damped least squares: the minimiser of ‖J θ̇ − b‖² + λ ‖θ̇‖².

    θ̇ = Jᵀ(JJᵀ + λI)⁻¹ b

    damping = λ ≥ 0 weights ‖θ̇‖² directly (not λ²); its unit is that of JJᵀ. λ = 0 requires J
    of full row rank (it is then J⁺ b).
    """
    return J.T @ np.linalg.solve(J @ J.T + damping * np.eye(J.shape[0]), b)


def se3_error(T_sb: Array, T_d: Array, frame: Literal["body", "space"] = "body") -> Array:
    """Pose error (v, ω) in m and rad between the current pose T_sb and the desired pose T_d.

    e_b = log(T_sb⁻¹ T_d)^∨ ; e_s = Ad_{T_sb} e_b

    frame="body" returns e_b (expressed in the end-effector frame b), frame="space" returns
    e_s (expressed in the base frame s).
    """
    e_b = se3.log(se3.inv(T_sb) @ T_d)
    if frame == "body":
        return e_b
    if frame == "space":
        return se3.adjoint(T_sb) @ e_b
    raise InvalidInput("frame", f"expected 'body' or 'space', got {frame!r}")


def euler_step(q: Array, qdot: Array, dt: float) -> Array:
    """Explicit Euler integration of the joint velocity over one tick of dt seconds.

    θ_{k+1} = θ_k + θ̇ Δt
    """
    return q + qdot * dt


def newton_raphson_ik(
    fk: Callable[[Array], Array],
    jacobian: Callable[[Array], Array],
    T_d: Array,
    q0: Array,
    tol: float = 1e-8,
    max_iter: int = 100,
) -> tuple[Array, bool]:
    """Newton–Raphson (Jacobian pseudo-inverse) inverse kinematics on SE(3).

    θ^{k+1} = θ^k + J_b⁺(θ^k) e_b(θ^k),  e_b(θ) = log(fk(θ)⁻¹ T_d)^∨

    fk(q) returns the 4×4 pose T_sb, jacobian(q) the 6×n body Jacobian in (v, ω) order. Stops
    when ‖e_b‖ < tol (mixed m and rad) and returns (θ, True); after max_iter updates without
    convergence returns (θ, False). One update is one Euler step of
    :func:`task_position_control` with K = I/Δt.
    """
    q = np.array(q0, dtype=np.float64)
    for _ in range(max_iter):
        e_b = se3_error(fk(q), T_d)
        if np.linalg.norm(e_b) < tol:
            return q, True
        q = q + np.linalg.pinv(jacobian(q)) @ e_b
    return q, bool(np.linalg.norm(se3_error(fk(q), T_d)) < tol)


def gradient_descent_ik(
    fk: Callable[[Array], Array],
    jacobian: Callable[[Array], Array],
    T_d: Array,
    q0: Array,
    step: float,
    tol: float = 1e-6,
    max_iter: int = 10000,
) -> tuple[Array, bool]:
    """Gradient-descent (Jacobian transpose) inverse kinematics on SE(3).

    θ^{k+1} = θ^k + λ J_bᵀ(θ^k) e_b(θ^k),  e_b(θ) = log(fk(θ)⁻¹ T_d)^∨

    step = λ > 0 (small enough for stability, λ < 2/σ_max(J_b)²). Same fk/jacobian contract,
    stopping rule and return value as :func:`newton_raphson_ik`.
    """
    q = np.array(q0, dtype=np.float64)
    for _ in range(max_iter):
        e_b = se3_error(fk(q), T_d)
        if np.linalg.norm(e_b) < tol:
            return q, True
        q = q + step * (jacobian(q).T @ e_b)
    return q, bool(np.linalg.norm(se3_error(fk(q), T_d)) < tol)
