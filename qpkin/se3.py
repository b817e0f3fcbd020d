"""SO(3) and SE(3) helpers: hat/vee, exponential and logarithm, left Jacobian, adjoint, inverse.

Conventions (see ``docs/derivations.md``):

- A twist is ordered ``V = (v, ω)``: linear velocity first (m/s), angular velocity second
  (rad/s). An element of se(3) integrated over one unit of time is ``V = (v, ω)`` in (m, rad).
- ``T`` is a 4×4 homogeneous matrix ``[[R, p], [0, 1]]`` with ``R ∈ SO(3)`` and ``p`` in m.
- Body twist ``[V_b] = T⁻¹ Ṫ``, spatial twist ``[V_s] = Ṫ T⁻¹``, and
  ``[V] = [[ [ω], v ], [0, 0]]``.

Numerics. Every function is a closed form (no ``np.linalg`` call, one array allocated for the
result): they run inside a 1 kHz control loop. The logarithms and the adjoint action are the
compiled kernels of :mod:`qpkin.se3_kernels` (the tick's task kernels call the same ones), so
each formula is written once; the first call compiles them (:mod:`qpkin.jit`). The coefficients of the
Rodrigues-type series are evaluated from their Taylor series when ``θ² < 1/16`` (θ < 0.25 rad),
where the closed forms lose digits to cancellation, and from the closed forms above; both branches
agree to ≲ 1e-14 relative at the switch. The SO(3) logarithm goes through a unit quaternion
built with Shepperd's method (largest of ``1 + tr R`` and ``1 + 2 R_ii − tr R`` under the square
root), so it is accurate to round-off near θ = 0 *and* near θ = π, where ``R − Rᵀ`` vanishes and
the usual ``arccos((tr R − 1)/2)`` formula loses half the digits.

Inputs are not validated (no shape/orthonormality checks in the hot path): pass float arrays of
the documented shapes; :func:`is_rotation` checks a rotation explicitly.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from qpkin import jit, se3_kernels
from qpkin.errors import InvalidInput
from qpkin.se3_kernels import TAYLOR_T as _TAYLOR_T

Array = NDArray[np.float64]

__all__ = [
    "Array",
    "adjoint",
    "adjoint_apply",
    "exp",
    "hat",
    "inv",
    "is_rotation",
    "log",
    "make_pose",
    "quaternion_to_rotation",
    "rotation_to_quaternion",
    "so3_exp",
    "so3_left_jacobian",
    "so3_left_jacobian_inv",
    "so3_log",
    "vee",
]

_F64 = np.float64


_Mat3 = tuple[float, float, float, float, float, float, float, float, float]
#: Shepperd's quaternion, run as plain Python (the wire's conversions must not load numba).
_quat = jit.plain(se3_kernels.quat)


# --------------------------------------------------------------------------------------------
# scalar kernels
# --------------------------------------------------------------------------------------------


def _coeffs_abc(t: float) -> tuple[float, float, float]:
    """A = sin θ/θ, B = (1 − cos θ)/θ², C = (θ − sin θ)/θ³ as functions of t = θ²."""
    if t < _TAYLOR_T:
        # Truncation error < 1e-17 relative for t < 1/16.
        a = 1.0 - t / 6.0 * (
            1.0 - t / 20.0 * (1.0 - t / 42.0 * (1.0 - t / 72.0 * (1.0 - t / 110.0)))
        )
        b = 0.5 - t / 24.0 * (
            1.0 - t / 30.0 * (1.0 - t / 56.0 * (1.0 - t / 90.0 * (1.0 - t / 132.0)))
        )
        c = (1.0 / 6.0) - t / 120.0 * (
            1.0 - t / 42.0 * (1.0 - t / 72.0 * (1.0 - t / 110.0 * (1.0 - t / 156.0)))
        )
        return a, b, c
    th = math.sqrt(t)
    sh = math.sin(0.5 * th)
    ch = math.cos(0.5 * th)
    s = 2.0 * sh * ch
    return s / th, 2.0 * sh * sh / t, (th - s) / (t * th)


def _i_plus(wx: float, wy: float, wz: float, a: float, b: float) -> _Mat3:
    """Row-major entries of I + a[w] + b[w]², using [w]² = w wᵀ − |w|² I."""
    xx = wx * wx
    yy = wy * wy
    zz = wz * wz
    bxy = b * wx * wy
    bxz = b * wx * wz
    byz = b * wy * wz
    ax = a * wx
    ay = a * wy
    az = a * wz
    return (
        1.0 - b * (yy + zz), bxy - az, bxz + ay,
        bxy + az, 1.0 - b * (xx + zz), byz - ax,
        bxz - ay, byz + ax, 1.0 - b * (xx + yy),
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------


def hat(w: Array) -> Array:
    """Skew matrix of a 3-vector, or the 4×4 se(3) matrix of a 6-vector twist.

    For ``w = (x, y, z)``: ``[w] = [[0, −z, y], [z, 0, −x], [−y, x, 0]]`` so ``[w] u = w × u``.
    For ``V = (v, ω)``: ``[V] = [[[ω], v], [0, 0]]`` (4×4). Units are those of the input.
    """
    a = np.asarray(w)
    if a.shape == (6,):
        vx, vy, vz, x, y, z = a.tolist()
        return np.array(
            (0.0, -z, y, vx, z, 0.0, -x, vy, -y, x, 0.0, vz, 0.0, 0.0, 0.0, 0.0), dtype=_F64
        ).reshape(4, 4)
    x, y, z = a.tolist()
    return np.array((0.0, -z, y, z, 0.0, -x, -y, x, 0.0), dtype=_F64).reshape(3, 3)


def vee(W: Array) -> Array:
    """Inverse of :func:`hat`: ``[w]^∨ = (W₂₁, W₀₂, W₁₀)``; for 4×4, ``[V]^∨ = (v, ω)``.

    W is assumed skew-symmetric: the entries are read off directly, not averaged with their
    mirror images.
    """
    a = np.asarray(W)
    if a.shape == (4, 4):
        return np.array((a[0, 3], a[1, 3], a[2, 3], a[2, 1], a[0, 2], a[1, 0]), dtype=_F64)
    return np.array((a[2, 1], a[0, 2], a[1, 0]), dtype=_F64)


def so3_exp(w: Array) -> Array:
    """Rotation matrix of the rotation vector ω (rad): Rodrigues' formula.

    ``R = exp([ω]) = I + (sin θ/θ) [ω] + ((1 − cos θ)/θ²) [ω]²``,  θ = |ω|.
    """
    wx, wy, wz = np.asarray(w).tolist()
    a, b, _ = _coeffs_abc(wx * wx + wy * wy + wz * wz)
    return np.array(_i_plus(wx, wy, wz, a, b), dtype=_F64).reshape(3, 3)


def so3_log(R: Array) -> Array:
    """Rotation vector ω (rad) with ``exp([ω]) = R`` and ``|ω| = θ ∈ [0, π]``.

    ``θ = 2 atan2(|q_v|, q_w)``, ``ω = θ q_v/|q_v|`` for the quaternion ``q = (q_w, q_v)`` of
    R with ``q_w ≥ 0`` (Shepperd's method), equivalent to ``[ω] = θ (R − Rᵀ)/(2 sin θ)`` away
    from θ ∈ {0, π}. At θ = π exactly, ω and −ω are both logarithms; either may be returned.
    """
    out = np.empty(3)
    se3_kernels.so3_log(np.ascontiguousarray(R, dtype=_F64), out)
    return out


def so3_left_jacobian(w: Array) -> Array:
    """Left Jacobian of SO(3), the matrix V of the SE(3) exponential (dimensionless).

    ``J_l(ω) = Σ_k [ω]^k/(k+1)! = I + ((1 − cos θ)/θ²) [ω] + ((θ − sin θ)/θ³) [ω]²``, so that
    ``exp((v, ω)) = [[exp([ω]), J_l(ω) v], [0, 1]]``.
    """
    wx, wy, wz = np.asarray(w).tolist()
    _, b, c = _coeffs_abc(wx * wx + wy * wy + wz * wz)
    return np.array(_i_plus(wx, wy, wz, b, c), dtype=_F64).reshape(3, 3)


def so3_left_jacobian_inv(w: Array) -> Array:
    """Inverse of :func:`so3_left_jacobian`, defined for θ = |ω| < 2π (rad).

    ``J_l(ω)⁻¹ = I − ½[ω] + (1/θ²)(1 − (θ/2) cot(θ/2)) [ω]²``.
    """
    wx, wy, wz = np.asarray(w).tolist()
    t = wx * wx + wy * wy + wz * wz
    if t < _TAYLOR_T:
        d = se3_kernels.coeff_d_taylor(t)
    else:
        h = 0.5 * math.sqrt(t)
        d = (1.0 - h * math.cos(h) / math.sin(h)) / t
    return np.array(_i_plus(wx, wy, wz, -0.5, d), dtype=_F64).reshape(3, 3)


def exp(V: Array) -> Array:
    """Pose reached by following the twist ``V = (v, ω)`` (m, rad) for unit time: ``exp([V])``.

    ``exp([V]) = [[exp([ω]), J_l(ω) v], [0, 1]]`` with
    ``J_l(ω) = I + ((1 − cos θ)/θ²) [ω] + ((θ − sin θ)/θ³) [ω]²`` (see
    :func:`so3_left_jacobian`).
    """
    vx, vy, vz, wx, wy, wz = np.asarray(V).tolist()
    a, b, c = _coeffs_abc(wx * wx + wy * wy + wz * wz)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _i_plus(wx, wy, wz, a, b)
    # p = v + B ω×v + C ω×(ω×v)
    cx = wy * vz - wz * vy
    cy = wz * vx - wx * vz
    cz = wx * vy - wy * vx
    px = vx + b * cx + c * (wy * cz - wz * cy)
    py = vy + b * cy + c * (wz * cx - wx * cz)
    pz = vz + b * cz + c * (wx * cy - wy * cx)
    return np.array(
        (r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz, 0.0, 0.0, 0.0, 1.0), dtype=_F64
    ).reshape(4, 4)


def log(T: Array) -> Array:
    """Twist ``V = (v, ω)`` (m, rad) with ``exp([V]) = T`` and ``|ω| ≤ π``.

    ``ω = log(R)^∨`` (:func:`so3_log`), ``v = J_l(ω)⁻¹ p`` with
    ``J_l(ω)⁻¹ = I − ½[ω] + (1/θ²)(1 − (θ/2) cot(θ/2)) [ω]²``.
    """
    out = np.empty(6)
    se3_kernels.se3_log(np.ascontiguousarray(T, dtype=_F64), out)
    return out


def adjoint(T: Array) -> Array:
    """Adjoint map of T on (v, ω) twists: ``Ad_T = [[R, [p] R], [0, R]]`` (6×6).

    ``[Ad_T V] = T [V] T⁻¹``; e.g. a body twist maps to the spatial twist ``V_s = Ad_T V_b``.
    """
    r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz = np.asarray(T).ravel().tolist()[:12]
    # [p] R, row by row: [p] = [[0, −pz, py], [pz, 0, −px], [−py, px, 0]]
    a00, a01, a02 = py * r20 - pz * r10, py * r21 - pz * r11, py * r22 - pz * r12
    a10, a11, a12 = pz * r00 - px * r20, pz * r01 - px * r21, pz * r02 - px * r22
    a20, a21, a22 = px * r10 - py * r00, px * r11 - py * r01, px * r12 - py * r02
    return np.array(
        (
            r00, r01, r02, a00, a01, a02,
            r10, r11, r12, a10, a11, a12,
            r20, r21, r22, a20, a21, a22,
            0.0, 0.0, 0.0, r00, r01, r02,
            0.0, 0.0, 0.0, r10, r11, r12,
            0.0, 0.0, 0.0, r20, r21, r22,
        ),
        dtype=_F64,
    ).reshape(6, 6)  # fmt: skip


def adjoint_apply(T: Array, V: Array) -> Array:
    """``Ad_T V`` without forming the 6×6 matrix: ``(R v + p × (R ω), R ω)`` for V = (v, ω).

    Same result as ``adjoint(T) @ V``; units follow V (m/s, rad/s for a twist).
    """
    out = np.empty(6)
    se3_kernels.adjoint_apply(np.ascontiguousarray(T, dtype=_F64), np.ascontiguousarray(V, dtype=_F64), out)
    return out


def inv(T: Array) -> Array:
    """Inverse of a rigid transform in closed form: ``T⁻¹ = [[Rᵀ, −Rᵀ p], [0, 1]]``."""
    r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz = np.asarray(T).ravel().tolist()[:12]
    return np.array(
        (
            r00, r10, r20, -(r00 * px + r10 * py + r20 * pz),
            r01, r11, r21, -(r01 * px + r11 * py + r21 * pz),
            r02, r12, r22, -(r02 * px + r12 * py + r22 * pz),
            0.0, 0.0, 0.0, 1.0,
        ),
        dtype=_F64,
    ).reshape(4, 4)  # fmt: skip


def is_rotation(R: Array, tol: float = 1e-6) -> bool:
    """True when R is a 3×3 finite matrix with ``‖RᵀR − I‖_max ≤ tol`` and ``|det R − 1| ≤ tol``.

    Reflections (det −1), scaled and sheared matrices, wrong shapes and NaN/Inf are rejected.
    """
    a = np.asarray(R)
    if a.shape != (3, 3) or not np.isfinite(a).all():
        return False
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = a.astype(_F64).ravel().tolist()
    gram = (  # entries of RᵀR − I (upper triangle): column dot products
        r00 * r00 + r10 * r10 + r20 * r20 - 1.0,
        r01 * r01 + r11 * r11 + r21 * r21 - 1.0,
        r02 * r02 + r12 * r12 + r22 * r22 - 1.0,
        r00 * r01 + r10 * r11 + r20 * r21,
        r00 * r02 + r10 * r12 + r20 * r22,
        r01 * r02 + r11 * r12 + r21 * r22,
    )
    det = (
        r00 * (r11 * r22 - r12 * r21)
        - r01 * (r10 * r22 - r12 * r20)
        + r02 * (r10 * r21 - r11 * r20)
    )
    return max(abs(g) for g in gram) <= tol and abs(det - 1.0) <= tol


def make_pose(R: Array, p: Array) -> Array:
    """Homogeneous matrix ``T = [[R, p], [0, 1]]`` from a 3×3 rotation and a position (m).

    Raises :class:`~qpkin.errors.InvalidInput` when the shapes are not (3, 3) and (3,); R is
    not checked for orthonormality (use :func:`is_rotation`).
    """
    Ra = np.asarray(R, dtype=_F64)
    pa = np.asarray(p, dtype=_F64)
    if Ra.shape != (3, 3):
        raise InvalidInput("R", f"expected shape (3, 3), got {Ra.shape}")
    if pa.shape != (3,):
        raise InvalidInput("p", f"expected shape (3,), got {pa.shape}")
    T = np.empty((4, 4), dtype=_F64)
    T[:3, :3] = Ra
    T[:3, 3] = pa
    T[3] = (0.0, 0.0, 0.0, 1.0)
    return T


def rotation_to_quaternion(R: Array) -> Array:
    """Unit quaternion (w, x, y, z) of a rotation matrix, with w ≥ 0 (Shepperd's method on the
    largest of 1 + tr R, 1 + 2 R_ii − tr R, then normalised)."""
    r = np.asarray(R, dtype=_F64).reshape(9).tolist()
    qw, qx, qy, qz = _quat(*r)
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return np.array((qw / n, qx / n, qy / n, qz / n))


def quaternion_to_rotation(q: Array) -> Array:
    """3×3 rotation of a unit quaternion q = (w, x, y, z): R = I + 2 w [v]× + 2 [v]×², v = (x, y, z).

    Entry-wise: [[1 − 2(y² + z²), 2(xy − wz), 2(xz + wy)], [2(xy + wz), 1 − 2(x² + z²),
    2(yz − wx)], [2(xz − wy), 2(yz + wx), 1 − 2(x² + y²)]]. q is not renormalised.
    """
    w, x, y, z = np.asarray(q, dtype=_F64).reshape(4).tolist()
    return np.array(
        (
            1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
        )
    ).reshape(3, 3)  # fmt: skip
