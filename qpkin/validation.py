"""Input checks shared by the controller, tasks and adapters.

Each check returns a clean float64 array or raises :class:`qpkin.InvalidInput` naming the field.
They run before any state changes, so a rejected input leaves the controller as it was.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInput

Array = NDArray[np.float64]

#: Tolerance of the orthonormality check ‖RᵀR − I‖_max and |det R − 1| on rotations.
ROTATION_TOL = 1e-6


def _array(value: Any, shape: tuple[int, ...], field: str) -> Array:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(field, f"not a numeric array ({exc})") from None
    if arr.shape != shape:
        raise InvalidInput(field, f"expected shape {shape}, got {arr.shape}")
    return arr


def finite_array(value: Any, shape: tuple[int, ...], field: str) -> Array:
    """``value`` as a float64 array of exactly ``shape``, with every entry finite."""
    arr = _array(value, shape, field)
    if not math.isfinite(float(np.sum(arr))) and not np.all(np.isfinite(arr)):
        raise InvalidInput(field, "contains NaN or Inf")
    return arr


def vector(value: Any, n: int, field: str) -> Array:
    """A finite vector of length n."""
    return finite_array(value, (n,), field)


def _check_rotation_rows(r: list[list[float]], field: str) -> None:
    """Raise unless rows r[0..2][0..2] form a rotation: ‖RᵀR − I‖_max and |det R − 1| ≤ tol.

    Evaluated on Python floats: this runs on every target update of the 1 kHz loop.
    """
    (a, b, c), (d, e, f), (g, h, i) = r[0][:3], r[1][:3], r[2][:3]
    off = (
        abs(a * a + d * d + g * g - 1.0),
        abs(b * b + e * e + h * h - 1.0),
        abs(c * c + f * f + i * i - 1.0),
        abs(a * b + d * e + g * h),
        abs(a * c + d * f + g * i),
        abs(b * c + e * f + h * i),
        abs(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) - 1.0),
    )
    if max(off) > ROTATION_TOL:
        raise InvalidInput(field, "rotation is not orthonormal with det +1")


def _finite_rows(rows: list[list[float]]) -> bool:
    """True when every entry is finite (a sum is NaN/Inf iff some entry is, or it overflows)."""
    return math.isfinite(sum(map(sum, rows)))


def rotation(value: Any, field: str) -> Array:
    """A finite 3×3 rotation matrix: RᵀR = I and det R = +1 within :data:`ROTATION_TOL`."""
    R = _array(value, (3, 3), field)
    rows = R.tolist()
    if not _finite_rows(rows):
        raise InvalidInput(field, "contains NaN or Inf")
    _check_rotation_rows(rows, field)
    return R


def pose(value: Any, field: str) -> Array:
    """A finite 4×4 homogeneous transform with an orthonormal rotation and last row (0, 0, 0, 1)."""
    T = _array(value, (4, 4), field)
    rows = T.tolist()
    if not _finite_rows(rows):
        raise InvalidInput(field, "contains NaN or Inf")
    _check_rotation_rows(rows, field + " rotation")
    if rows[3] != [0.0, 0.0, 0.0, 1.0]:
        raise InvalidInput(field, "last row of a pose must be (0, 0, 0, 1)")
    return T


def positive(value: float, field: str, *, allow_zero: bool = False) -> float:
    """A finite scalar > 0 (or ≥ 0 with allow_zero)."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(field, f"not a number: {value!r}") from None
    if not np.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        raise InvalidInput(field, f"must be {'≥' if allow_zero else '>'} 0, got {value!r}")
    return x


def per_axis(value: Any, dim: int, field: str, *, allow_zero: bool = True) -> Array:
    """A scalar or a length-``dim`` vector of finite non-negative numbers, as a length-dim vector."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(field, f"not numeric ({exc})") from None
    if arr.ndim == 0:
        arr = np.full(dim, float(arr))
    if arr.shape != (dim,):
        raise InvalidInput(field, f"expected a scalar or {dim} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise InvalidInput(field, "must be finite and ≥ 0")
    if not allow_zero and np.any(arr == 0.0):
        raise InvalidInput(field, "must be > 0")
    return arr
