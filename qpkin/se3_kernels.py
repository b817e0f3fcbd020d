"""Compiled SE(3) kernels: the logarithm, the spatial twist, the pose check (numba, :mod:`qpkin.jit`).

These are the formulas; :mod:`qpkin.se3` (numpy-facing) and the task kernels call them. The
SO(3) logarithm goes through Shepperd's quaternion, with the Taylor switch at θ² < 1/16
(see :mod:`qpkin.se3`). Conventions: twists (v, ω); poses 4×4 ``T_wf``; m, rad.
"""

from __future__ import annotations

import math
from typing import Any

from .jit import kernel

#: Taylor-series switch of the SE(3) coefficients (θ², rad²).
TAYLOR_T = 0.0625


@kernel
def coeff_d_taylor(t: float) -> float:
    """D = (1 − (θ/2) cot(θ/2))/θ² for t = θ² < 1/16 (as qpkin.se3)."""
    return (1.0 / 12.0) + t * (
        (1.0 / 720.0) + t * ((1.0 / 30240.0) + t * ((1.0 / 1209600.0) + t / 47900160.0))
    )


@kernel
def quat(
    r00: float, r01: float, r02: float,
    r10: float, r11: float, r12: float,
    r20: float, r21: float, r22: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Quaternion (w, x, y, z) of R with w ≥ 0, not renormalised: Shepperd's method (the largest
    of 1 + tr R and 1 + 2 R_ii − tr R under the square root)."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)  # 4 q_w
        qw, qx, qy, qz = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)  # 4 q_x
        qw, qx, qy, qz = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)  # 4 q_y
        qw, qx, qy, qz = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)  # 4 q_z
        qw, qx, qy, qz = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if qw < 0.0:
        return -qw, -qx, -qy, -qz
    return qw, qx, qy, qz


@kernel
def _log_rot(
    r00: float, r01: float, r02: float,
    r10: float, r11: float, r12: float,
    r20: float, r21: float, r22: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """(ωx, ωy, ωz, D) of log R, D = (1 − (θ/2) cot(θ/2))/θ²: Shepperd quaternion (qpkin.se3)."""
    qw, qx, qy, qz = quat(r00, r01, r02, r10, r11, r12, r20, r21, r22)
    n = math.sqrt(qx * qx + qy * qy + qz * qz)  # sin(θ/2), up to the quaternion's norm
    if n == 0.0:
        return 0.0, 0.0, 0.0, 1.0 / 12.0
    half = math.atan2(n, qw)
    f = 2.0 * half / n
    t = 4.0 * half * half
    d = coeff_d_taylor(t) if t < TAYLOR_T else (1.0 - half * qw / n) / t
    return f * qx, f * qy, f * qz, d


@kernel
def _log_se3(
    r00: float, r01: float, r02: float,
    r10: float, r11: float, r12: float,
    r20: float, r21: float, r22: float,
    px: float, py: float, pz: float,
    out: Any,
) -> None:  # fmt: skip
    """out = log(T)^∨ = (J_l(ω)⁻¹ p, ω) for T = [R p; 0 1] (as qpkin.se3.log)."""
    wx, wy, wz, d = _log_rot(r00, r01, r02, r10, r11, r12, r20, r21, r22)
    # v = p − ½ ω×p + D ω×(ω×p)
    cx = wy * pz - wz * py
    cy = wz * px - wx * pz
    cz = wx * py - wy * px
    out[0] = px - 0.5 * cx + d * (wy * cz - wz * cy)
    out[1] = py - 0.5 * cy + d * (wz * cx - wx * cz)
    out[2] = pz - 0.5 * cz + d * (wx * cy - wy * cx)
    out[3] = wx
    out[4] = wy
    out[5] = wz


@kernel
def se3_log(T: Any, out: Any) -> None:
    """out (6,) = log(T)^∨ = (v, ω) of a 4×4 rigid transform (m, rad)."""
    _log_se3(
        T[0, 0], T[0, 1], T[0, 2], T[1, 0], T[1, 1], T[1, 2], T[2, 0], T[2, 1], T[2, 2],
        T[0, 3], T[1, 3], T[2, 3], out,
    )  # fmt: skip


@kernel
def so3_log(R: Any, out: Any) -> None:
    """out (3,) = log(R)^∨ = ω (rad) of a 3×3 rotation (the upper-left block of R is read)."""
    wx, wy, wz, _ = _log_rot(
        R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2]
    )
    out[0] = wx
    out[1] = wy
    out[2] = wz


@kernel
def adjoint_apply(T: Any, V: Any, out: Any) -> None:
    """out = Ad_T V = (R v + p × (R ω), R ω) for V = (v, ω), T = [R p; 0 1]."""
    px, py, pz = T[0, 3], T[1, 3], T[2, 3]
    vx, vy, vz, wx, wy, wz = V[0], V[1], V[2], V[3], V[4], V[5]
    ax = T[0, 0] * wx + T[0, 1] * wy + T[0, 2] * wz
    ay = T[1, 0] * wx + T[1, 1] * wy + T[1, 2] * wz
    az = T[2, 0] * wx + T[2, 1] * wy + T[2, 2] * wz
    out[0] = T[0, 0] * vx + T[0, 1] * vy + T[0, 2] * vz + py * az - pz * ay
    out[1] = T[1, 0] * vx + T[1, 1] * vy + T[1, 2] * vz + pz * ax - px * az
    out[2] = T[2, 0] * vx + T[2, 1] * vy + T[2, 2] * vz + px * ay - py * ax
    out[3] = ax
    out[4] = ay
    out[5] = az


@kernel
def spatial_twist(Td: Any, V: Any, body: bool, out: Any) -> None:
    """out = V_d^s, the desired frame's spatial twist (Ṫ_d T_d⁻¹), from its twist V.

    body: V is the body twist V_d and V_d^s = Ad_{T_d} V_d (:func:`adjoint_apply`);
    world-aligned: V = (ṗ_d, ω_d) and V_d^s = (ṗ_d − ω_d × p_d, ω_d).
    """
    if body:
        adjoint_apply(Td, V, out)
        return
    px, py, pz = Td[0, 3], Td[1, 3], Td[2, 3]
    vx, vy, vz, wx, wy, wz = V[0], V[1], V[2], V[3], V[4], V[5]
    out[0] = vx - (wy * pz - wz * py)
    out[1] = vy - (wz * px - wx * pz)
    out[2] = vz - (wx * py - wy * px)
    out[3] = wx
    out[4] = wy
    out[5] = wz


@kernel
def pose_defect(T: Any, n_rows: int, tol: float) -> int:
    """Check a 4×4 pose (n_rows = 4) or a 3×3 rotation (n_rows = 3) read as rows of T.

    Returns 0 if valid, 1 if an entry is not finite, 2 if the rotation is not orthonormal with
    det +1 (‖RᵀR − I‖_max or |det R − 1| above ``tol``), 3 if a pose's last row is not (0, 0, 0, 1).
    """
    for i in range(n_rows):
        for j in range(n_rows):
            if not math.isfinite(T[i, j]):
                return 1
    a, b, c = T[0, 0], T[0, 1], T[0, 2]
    d, e, f = T[1, 0], T[1, 1], T[1, 2]
    g, h, i = T[2, 0], T[2, 1], T[2, 2]
    off = max(
        abs(a * a + d * d + g * g - 1.0),
        abs(b * b + e * e + h * h - 1.0),
        abs(c * c + f * f + i * i - 1.0),
        abs(a * b + d * e + g * h),
        abs(a * c + d * f + g * i),
        abs(b * c + e * f + h * i),
        abs(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) - 1.0),
    )
    if off > tol:
        return 2
    if n_rows == 4 and not (T[3, 0] == 0.0 and T[3, 1] == 0.0 and T[3, 2] == 0.0 and T[3, 3] == 1.0):
        return 3
    return 0


@kernel
def pose_and_vector_defect(T: Any, v: Any, tol: float) -> int:
    """:func:`pose_defect` of the 4×4 pose T, then 4 if an entry of the vector v is not finite:
    a target pose and its twist checked in one call."""
    d = pose_defect(T, 4, tol)
    if d != 0:
        return d
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return 4
    return 0
