"""Input checks shared by the controller, tasks and adapters.

Each check returns a clean float64 array or raises :class:`qpkin.InvalidInput` naming the field.
They run before any state changes, so a rejected input leaves the controller as it was.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInput

Array = NDArray[np.float64]

#: Tolerance of the orthonormality check ‖RᵀR − I‖_max and |det R − 1| on rotations.
ROTATION_TOL = 1e-6


def finite_array(value: Any, shape: tuple[int, ...], field: str) -> Array:
    """``value`` as a float64 array of exactly ``shape``, with every entry finite."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(field, f"not a numeric array ({exc})") from None
    if arr.shape != shape:
        raise InvalidInput(field, f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(field, "contains NaN or Inf")
    return arr


def vector(value: Any, n: int, field: str) -> Array:
    """A finite vector of length n."""
    return finite_array(value, (n,), field)


def rotation(value: Any, field: str) -> Array:
    """A finite 3×3 rotation matrix: RᵀR = I and det R = +1 within :data:`ROTATION_TOL`."""
    R = finite_array(value, (3, 3), field)
    if float(np.max(np.abs(R.T @ R - np.eye(3)))) > ROTATION_TOL or abs(
        float(np.linalg.det(R)) - 1.0
    ) > ROTATION_TOL:
        raise InvalidInput(field, "rotation is not orthonormal with det +1")
    return R


def pose(value: Any, field: str) -> Array:
    """A finite 4×4 homogeneous transform with an orthonormal rotation and last row (0, 0, 0, 1)."""
    T = finite_array(value, (4, 4), field)
    rotation(T[:3, :3], field + " rotation")
    if not np.array_equal(T[3], np.array([0.0, 0.0, 0.0, 1.0])):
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
