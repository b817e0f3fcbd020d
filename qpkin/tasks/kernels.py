"""Compiled kernels of the task kinds (numba, :mod:`qpkin.jit`): the task law and the rows of
the frame and joint-space tasks, written into a level's buffers.

Conventions: twists (v, ω); Jacobians 6×n with rows (v, ω); units m, rad, s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..jit import kernel
from ..linalg import not_positive_definite_shifted
from ..se3_kernels import _log_se3, spatial_twist


@kernel
def task_law(
    e: Any, J: Any, ff: Any, gain: Any, weight: Any, idx: Any,
    A: Any, b: Any, Aw: Any, bw: Any,
) -> None:  # fmt: skip
    """The task law on the axes ``idx``: b = ẋ_ff + K e, A = J, and the weighted rows w A, w b.

    Row k of the outputs is axis i = idx[k]: b_k = ff_i + K_i e_i, A_k = J_i, (Aw_k, bw_k) =
    w_i (A_k, b_k). The cost of the rows is ½ Σ_k (Aw_k θ̇ − bw_k)².
    """
    n = J.shape[1]
    for k in range(idx.shape[0]):
        i = idx[k]
        w = weight[i]
        bk = ff[i] + gain[i] * e[i]
        b[k] = bk
        bw[k] = w * bk
        for j in range(n):
            a = J[i, j]
            A[k, j] = a
            Aw[k, j] = w * a
    return


@kernel
def frame_error_jacobian_ff(
    xpos: Any, xmat: Any, f: int, jac: Any, dofs: Any,
    Td: Any, V: Any, twist_body: bool, error_body: bool,
    e: Any, J: Any, ff: Any,
) -> None:  # fmt: skip
    """The frame task's (e, J, ẋ_ff) at the current kinematics (qpkin.tasks.frame).

    T = [R p] is frame ``f`` (row f of MuJoCo's ``xpos`` (·, 3) and ``xmat`` (·, 9)); ``jac`` is
    its world-aligned Jacobian on the model's dofs, of which the columns ``dofs`` are taken.
    With e_b = log(T⁻¹ T_d)^∨ and V_d^s = :func:`spatial_twist` (ẋ_ff = 0 when V = 0):

        body:   e = e_b,            J = [Rᵀ J_p; Rᵀ J_ω],        ẋ_ff = Ad_{T⁻¹} V_d^s
        space:  e = Ad_T e_b,       J = [J_p + [p]× J_ω; J_ω],   ẋ_ff = V_d^s
    """
    r00, r01, r02 = xmat[f, 0], xmat[f, 1], xmat[f, 2]
    r10, r11, r12 = xmat[f, 3], xmat[f, 4], xmat[f, 5]
    r20, r21, r22 = xmat[f, 6], xmat[f, 7], xmat[f, 8]
    px, py, pz = xpos[f, 0], xpos[f, 1], xpos[f, 2]
    # T_bd = T⁻¹ T_d = [Rᵀ R_d, Rᵀ (p_d − p)]
    d00, d01, d02 = Td[0, 0], Td[0, 1], Td[0, 2]
    d10, d11, d12 = Td[1, 0], Td[1, 1], Td[1, 2]
    d20, d21, d22 = Td[2, 0], Td[2, 1], Td[2, 2]
    ex, ey, ez = Td[0, 3] - px, Td[1, 3] - py, Td[2, 3] - pz
    eb = np.empty(6)
    _log_se3(
        r00 * d00 + r10 * d10 + r20 * d20, r00 * d01 + r10 * d11 + r20 * d21,
        r00 * d02 + r10 * d12 + r20 * d22,
        r01 * d00 + r11 * d10 + r21 * d20, r01 * d01 + r11 * d11 + r21 * d21,
        r01 * d02 + r11 * d12 + r21 * d22,
        r02 * d00 + r12 * d10 + r22 * d20, r02 * d01 + r12 * d11 + r22 * d21,
        r02 * d02 + r12 * d12 + r22 * d22,
        r00 * ex + r10 * ey + r20 * ez, r01 * ex + r11 * ey + r21 * ez,
        r02 * ex + r12 * ey + r22 * ez,
        eb,
    )  # fmt: skip
    moving = False
    for i in range(6):
        if V[i] != 0.0:
            moving = True
    vs = np.zeros(6)
    if moving:
        spatial_twist(Td, V, twist_body, vs)
    n = dofs.shape[0]
    if error_body:
        for i in range(6):
            e[i] = eb[i]
        # Ad_{T⁻¹} V_s = (Rᵀ v_s − Rᵀ p × Rᵀ ω_s, Rᵀ ω_s) = (Rᵀ (v_s − p × ω_s), Rᵀ ω_s)
        vx = vs[0] - (py * vs[5] - pz * vs[4])
        vy = vs[1] - (pz * vs[3] - px * vs[5])
        vz = vs[2] - (px * vs[4] - py * vs[3])
        ff[0] = r00 * vx + r10 * vy + r20 * vz
        ff[1] = r01 * vx + r11 * vy + r21 * vz
        ff[2] = r02 * vx + r12 * vy + r22 * vz
        ff[3] = r00 * vs[3] + r10 * vs[4] + r20 * vs[5]
        ff[4] = r01 * vs[3] + r11 * vs[4] + r21 * vs[5]
        ff[5] = r02 * vs[3] + r12 * vs[4] + r22 * vs[5]
        for k in range(n):
            c = dofs[k]
            a0, a1, a2 = jac[0, c], jac[1, c], jac[2, c]
            b0, b1, b2 = jac[3, c], jac[4, c], jac[5, c]
            J[0, k] = r00 * a0 + r10 * a1 + r20 * a2
            J[1, k] = r01 * a0 + r11 * a1 + r21 * a2
            J[2, k] = r02 * a0 + r12 * a1 + r22 * a2
            J[3, k] = r00 * b0 + r10 * b1 + r20 * b2
            J[4, k] = r01 * b0 + r11 * b1 + r21 * b2
            J[5, k] = r02 * b0 + r12 * b1 + r22 * b2
    else:
        # Ad_T e_b = (R v + p × (R ω), R ω)
        ax = r00 * eb[3] + r01 * eb[4] + r02 * eb[5]
        ay = r10 * eb[3] + r11 * eb[4] + r12 * eb[5]
        az = r20 * eb[3] + r21 * eb[4] + r22 * eb[5]
        e[0] = r00 * eb[0] + r01 * eb[1] + r02 * eb[2] + py * az - pz * ay
        e[1] = r10 * eb[0] + r11 * eb[1] + r12 * eb[2] + pz * ax - px * az
        e[2] = r20 * eb[0] + r21 * eb[1] + r22 * eb[2] + px * ay - py * ax
        e[3] = ax
        e[4] = ay
        e[5] = az
        for i in range(6):
            ff[i] = vs[i]
        for k in range(n):
            c = dofs[k]
            b0, b1, b2 = jac[3, c], jac[4, c], jac[5, c]
            # J_p + [p]× J_ω
            J[0, k] = jac[0, c] + (py * b2 - pz * b1)
            J[1, k] = jac[1, c] + (pz * b0 - px * b2)
            J[2, k] = jac[2, c] + (px * b1 - py * b0)
            J[3, k] = b0
            J[4, k] = b1
            J[5, k] = b2


@kernel
def frame_task_rows(
    xpos: Any, xmat: Any, f: int, jac: Any, dofs: Any,
    Td: Any, V: Any, twist_body: bool, error_body: bool,
    gain: Any, weight: Any, idx: Any,
    e: Any, A: Any, b: Any, Aw: Any, bw: Any,
) -> None:  # fmt: skip
    """:func:`frame_error_jacobian_ff` then :func:`task_law`: the frame task's rows in one call."""
    J = np.empty((6, dofs.shape[0]))
    ff = np.empty(6)
    frame_error_jacobian_ff(xpos, xmat, f, jac, dofs, Td, V, twist_body, error_body, e, J, ff)
    task_law(e, J, ff, gain, weight, idx, A, b, Aw, bw)


@kernel
def joint_error(target: Any, q: Any, joints: Any, e: Any) -> None:
    """e_k = θ_d,k − θ_joints[k] (rad): the error of a joint-space task."""
    for k in range(joints.shape[0]):
        e[k] = target[k] - q[joints[k]]


@kernel
def joint_task_rows(
    target: Any, q: Any, joints: Any, S: Any, ff: Any, gain: Any, weight: Any, idx: Any,
    e: Any, A: Any, b: Any, Aw: Any, bw: Any,
) -> None:  # fmt: skip
    """:func:`joint_error` then :func:`task_law` with J = S (rows of I): a posture task's rows."""
    joint_error(target, q, joints, e)
    task_law(e, S, ff, gain, weight, idx, A, b, Aw, bw)


@kernel
def residual_norm(Aw: Any, bw: Any, x: Any) -> tuple[float, float]:
    """(‖Aw x − bw‖, ‖bw‖): a task's weighted residual at the command x and what it asked for
    (task units/s; qpkin.tasks.base, residual damping)."""
    m, n = Aw.shape
    rr = 0.0
    bb = 0.0
    for r in range(m):
        b = bw[r]
        s = -b
        for j in range(n):
            s += Aw[r, j] * x[j]
        rr += s * s
        bb += b * b
    return math.sqrt(rr), math.sqrt(bb)


@kernel
def residual_damping(kappa: float, dt: float, residual: float) -> float:
    """λ_task = 2 Δt κ ‖r‖: the damping a task adds to its level from the norm ‖r‖ of its weighted
    residual at the previous tick (κ in m, Δt in s; qpkin.tasks.base, residual damping)."""
    return 2.0 * dt * kappa * residual


@kernel
def level_damping(residual: Any, kappa: Any, watched: Any, dt: float, extra: Any) -> None:
    """extra[lv] = Σ λ_task of the watched tasks of level lv (:func:`residual_damping`, in the
    tasks' order): row i of ``watched`` is (first row, end row, level) of task i, ``kappa[i]``
    its κ and ``residual[i]`` its ‖r‖."""
    for lv in range(extra.shape[0]):
        extra[lv] = 0.0
    for i in range(watched.shape[0]):
        lv = watched[i, 2]
        extra[lv] += residual_damping(kappa[i], dt, residual[i])


@kernel
def tick_feedback(
    A: Any, Aw: Any, bw: Any, qdot: Any, watched: Any, kappa: Any, dt: float, stall_ratio: float,
    stall_floor: float, top: Any, s: float, residual: Any, extra: Any, stalled: Any, memory: float,
) -> int:  # fmt: skip
    """What a tick's command qdot did to its tasks, from the levels' stacked rows A, Aw, bw.

    Per watched task i (rows ``watched[i, 0]:watched[i, 1]`` of level ``watched[i, 2]``):
    ``residual[i]`` = max(‖Aw θ̇ − bw‖, memory · residual[i]) (:func:`residual_norm`; the
    residual that sets the damping falls by at most the factor ``memory`` a tick),
    ``stalled[i]`` = ‖bw‖ > stall_floor and ‖Aw θ̇ − bw‖ > stall_ratio ‖bw‖; then ``extra`` =
    the levels' residual damping for the next tick (:func:`level_damping`). Returns bit 0:
    σ_min(A_t) < s for some task t of ``top`` (rows ``top[j, 0]:top[j, 1]`` of A; never when s ≤ 0;
    :func:`qpkin.linalg.not_positive_definite_shifted`), bit 1: some watched task stalled.
    """
    flags = 0
    for i in range(watched.shape[0]):
        r0 = watched[i, 0]
        r1 = watched[i, 1]
        r, demand = residual_norm(Aw[r0:r1], bw[r0:r1], qdot)
        residual[i] = max(r, memory * residual[i])
        stuck = demand > stall_floor and r > stall_ratio * demand
        stalled[i] = stuck
        if stuck:
            flags |= 2
    level_damping(residual, kappa, watched, dt, extra)
    if s > 0.0:
        s2 = s * s
        for j in range(top.shape[0]):
            if not_positive_definite_shifted(A[top[j, 0] : top[j, 1]], s2):
                flags |= 1
                break
    return flags


# ------------------------------------------------------------------------- pointing tasks
@kernel
def tangent_basis(d: Any, B: Any) -> None:
    """B (3×2) ← an orthonormal basis [b₁ b₂] of the plane ⊥ the unit vector d, b₁ × b₂ = d
    (Duff et al., "Building an orthonormal basis, revisited", JCGT 2017; qpkin.tasks.pointing)."""
    x, y, z = d[0], d[1], d[2]
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    B[0, 0] = 1.0 + sign * x * x * a
    B[1, 0] = sign * b
    B[2, 0] = -sign * x
    B[0, 1] = b
    B[1, 1] = sign + y * y * a
    B[2, 1] = -y


@kernel
def _swing(u: Any, n: Any, theta: float, c: float, s: float, sign: float, out: Any) -> None:
    """out ← sign · [P_u + (θ c/s − 1) t tᵀ − θ u tᵀ] with t = n × u (qpkin.tasks.pointing)."""
    tx = n[1] * u[2] - n[2] * u[1]
    ty = n[2] * u[0] - n[0] * u[2]
    tz = n[0] * u[1] - n[1] * u[0]
    t = (tx, ty, tz)
    k = theta * c / s - 1.0
    for i in range(3):
        for j in range(3):
            p = (1.0 if i == j else 0.0) - u[i] * u[j]
            out[i, j] = sign * (p + k * t[i] * t[j] - theta * u[i] * t[j])


@kernel
def pointing_error(u: Any, d: Any, small: float, cap: float, r: Any, M: Any, N: Any) -> None:
    """(r, M, N) ← the rotation vector taking the unit vector u onto d and its derivatives with
    respect to small world rotations of u (M) and of d (N) (qpkin.tasks.pointing).

    ``small``: s = ‖u × d‖ at or below which, with u·d > 0, θ = 0 (M = −P_u, N = P_d);
    ``cap``: the floor on s used in 1/s when u·d < 0 (sin of the antipodal margin).
    """
    wx = u[1] * d[2] - u[2] * d[1]
    wy = u[2] * d[0] - u[0] * d[2]
    wz = u[0] * d[1] - u[1] * d[0]
    s = math.sqrt(wx * wx + wy * wy + wz * wz)
    c = u[0] * d[0] + u[1] * d[1] + u[2] * d[2]
    theta = math.atan2(s, c)
    if s <= small and c > 0.0:
        for i in range(3):
            r[i] = 0.0
            for j in range(3):
                eye = 1.0 if i == j else 0.0
                M[i, j] = u[i] * u[j] - eye
                N[i, j] = eye - d[i] * d[j]
        return
    n = np.empty(3)
    if s > small:
        n[0], n[1], n[2] = wx / s, wy / s, wz / s
    else:  # exactly opposite: b₁ of d's basis, made ⊥ u
        B = np.empty((3, 2))
        tangent_basis(d, B)
        dot = B[0, 0] * u[0] + B[1, 0] * u[1] + B[2, 0] * u[2]
        for i in range(3):
            n[i] = B[i, 0] - dot * u[i]
        norm = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        for i in range(3):
            n[i] /= norm
    s_eff = max(s, cap) if c < 0.0 else s
    for i in range(3):
        r[i] = theta * n[i]
    _swing(u, n, theta, c, s_eff, -1.0, M)
    m = np.empty(3)
    for i in range(3):
        m[i] = -n[i]
    _swing(d, m, theta, c, s_eff, 1.0, N)


@kernel
def pointing_error_jacobian_ff(
    xpos: Any, xmat: Any, f: int, jac: Any, dofs: Any, axis: Any,
    target: Any, rate: Any, look_at: bool, min_range: float, small: float, cap: float,
    e: Any, J: Any, ff: Any,
) -> bool:  # fmt: skip
    """The pointing tasks' (e, J, ẋ_ff) at the current kinematics (qpkin.tasks.pointing).

    Frame ``f`` as for :func:`frame_error_jacobian_ff` (``jac`` its world-aligned Jacobian on the
    model's dofs, columns ``dofs`` taken); u = R ``axis``. Axis-align (``look_at`` false):
    d = ``target``, ``rate`` = ω_d, e = Bᵀr, J = −Bᵀ M J_ω, ẋ_ff = Bᵀ N ω_d. Look-at: ``target``
    = x_t, ``rate`` = ẋ_t, d = (x_t − p)/ρ, J = −Bᵀ(M J_ω − N [d]× J_v/ρ), ẋ_ff = Bᵀ N [d]× ẋ_t/ρ;
    returns False and writes zeros when ρ < ``min_range`` (True otherwise).
    """
    n = dofs.shape[0]
    u = np.empty(3)
    for i in range(3):
        u[i] = xmat[f, 3 * i] * axis[0] + xmat[f, 3 * i + 1] * axis[1] + xmat[f, 3 * i + 2] * axis[2]
    d = np.empty(3)
    rho = 1.0
    if look_at:
        scale = 0.0
        for i in range(3):
            d[i] = target[i] - xpos[f, i]
            scale = max(scale, abs(d[i]))
        norm = 0.0
        if scale > 0.0:
            for i in range(3):
                d[i] /= scale
            norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            for i in range(3):
                d[i] /= norm
        rho = scale * norm
        if not rho >= min_range:
            for k in range(2):
                e[k] = 0.0
                ff[k] = 0.0
                for j in range(n):
                    J[k, j] = 0.0
            return False
    else:
        for i in range(3):
            d[i] = target[i]
    r = np.empty(3)
    M = np.empty((3, 3))
    N = np.empty((3, 3))
    pointing_error(u, d, small, cap, r, M, N)
    B = np.empty((3, 2))
    tangent_basis(d, B)
    BM = np.empty((2, 3))  # −Bᵀ M
    BN = np.empty((2, 3))  # Bᵀ N, then Bᵀ N [d]× / ρ for look-at
    for k in range(2):
        e[k] = B[0, k] * r[0] + B[1, k] * r[1] + B[2, k] * r[2]
        for j in range(3):
            BM[k, j] = -(B[0, k] * M[0, j] + B[1, k] * M[1, j] + B[2, k] * M[2, j])
            BN[k, j] = B[0, k] * N[0, j] + B[1, k] * N[1, j] + B[2, k] * N[2, j]
    if look_at:
        for k in range(2):  # the row v = (Bᵀ N)_k times [d]×, over ρ: (v [d]×)_j = (d × v)_j
            a0, a1, a2 = BN[k, 0], BN[k, 1], BN[k, 2]
            BN[k, 0] = (a1 * d[2] - a2 * d[1]) / rho
            BN[k, 1] = (a2 * d[0] - a0 * d[2]) / rho
            BN[k, 2] = (a0 * d[1] - a1 * d[0]) / rho
    for k in range(2):
        ff[k] = BN[k, 0] * rate[0] + BN[k, 1] * rate[1] + BN[k, 2] * rate[2]
        for j in range(n):
            col = dofs[j]
            v = BM[k, 0] * jac[3, col] + BM[k, 1] * jac[4, col] + BM[k, 2] * jac[5, col]
            if look_at:
                v += BN[k, 0] * jac[0, col] + BN[k, 1] * jac[1, col] + BN[k, 2] * jac[2, col]
            J[k, j] = v
    return True


@kernel
def pointing_task_rows(
    xpos: Any, xmat: Any, f: int, jac: Any, dofs: Any, axis: Any,
    target: Any, rate: Any, look_at: bool, min_range: float, small: float, cap: float,
    gain: Any, weight: Any, idx: Any,
    e: Any, A: Any, b: Any, Aw: Any, bw: Any,
) -> None:  # fmt: skip
    """:func:`pointing_error_jacobian_ff` then :func:`task_law`: a pointing task's rows."""
    J = np.empty((2, dofs.shape[0]))
    ff = np.empty(2)
    pointing_error_jacobian_ff(xpos, xmat, f, jac, dofs, axis, target, rate, look_at, min_range,
                               small, cap, e, J, ff)  # fmt: skip
    task_law(e, J, ff, gain, weight, idx, A, b, Aw, bw)
