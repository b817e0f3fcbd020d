"""Input checks shared by the controller, tasks and adapters.

Each check returns a clean float64 array or raises :class:`qpkin.InvalidInput` naming the field.
They run before any state changes, so a rejected input leaves the controller as it was.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import linalg, se3_kernels
from .errors import InvalidInput

Array = NDArray[np.float64]
_F64 = np.dtype(np.float64)

#: Tolerance of the orthonormality check ‖RᵀR − I‖_max and |det R − 1| on rotations.
ROTATION_TOL = 1e-6


def _array(value: Any, shape: tuple[int, ...], field: str) -> Array:
    if type(value) is np.ndarray and value.dtype == _F64 and value.shape == shape:
        return value  # what np.asarray returns for it, without the call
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
    if len(shape) == 1:
        ok = linalg.all_finite(arr)
    else:
        ok = math.isfinite(float(np.sum(arr))) or bool(np.all(np.isfinite(arr)))
    if not ok:
        raise InvalidInput(field, "contains NaN or Inf")
    return arr


def vector(value: Any, n: int, field: str) -> Array:
    """A finite vector of length n (:func:`finite_array`)."""
    if type(value) is np.ndarray and value.dtype == _F64 and value.shape == (n,):
        if linalg.all_finite(value):  # the per-tick case, without the calls of finite_array
            return value
        raise InvalidInput(field, "contains NaN or Inf")
    return finite_array(value, (n,), field)


def _check(T: Array, n_rows: int, field: str) -> None:
    """Raise unless T is finite, its rotation block orthonormal with det +1 within
    :data:`ROTATION_TOL` (‖RᵀR − I‖_max and |det R − 1|), and, for a pose, its last row (0, 0, 0, 1).

    One compiled check (:func:`qpkin.se3_kernels.pose_defect`): it runs on every target update.
    """
    defect = se3_kernels.pose_defect(T, n_rows, ROTATION_TOL)
    if defect:
        _defect_error(defect, n_rows, field)


def _defect_error(defect: int, n_rows: int, field: str) -> None:
    """Raise the InvalidInput of a :func:`qpkin.se3_kernels.pose_defect` code (1, 2 or 3)."""
    if defect == 1:
        raise InvalidInput(field, "contains NaN or Inf")
    if defect == 2:
        suffix = " rotation" if n_rows == 4 else ""
        raise InvalidInput(field + suffix, "rotation is not orthonormal with det +1")
    if defect == 3:
        raise InvalidInput(field, "last row of a pose must be (0, 0, 0, 1)")


def rotation(value: Any, field: str) -> Array:
    """A finite 3×3 rotation matrix: RᵀR = I and det R = +1 within :data:`ROTATION_TOL`."""
    R = _array(value, (3, 3), field)
    _check(R, 3, field)
    return R


def pose(value: Any, field: str) -> Array:
    """A finite 4×4 homogeneous transform with an orthonormal rotation and last row (0, 0, 0, 1)."""
    T = value if type(value) is np.ndarray and value.dtype == _F64 and value.shape == (4, 4) else (
        _array(value, (4, 4), field))  # fmt: skip
    defect = se3_kernels.pose_defect(T, 4, ROTATION_TOL)  # _check, without its call per tick
    if defect:
        _defect_error(defect, 4, field)
    return T


def pose_and_vector(
    T_value: Any, v_value: Any, n: int, pose_field: str, vector_field: str
) -> tuple[Array, Array]:
    """(:func:`pose` of T_value, :func:`vector` of v_value): the same checks and errors (the
    pose's first), in one compiled call when both are float64 arrays of their shapes (a target
    pose and its twist, every tick)."""
    if (type(T_value) is np.ndarray and T_value.dtype == _F64 and T_value.shape == (4, 4)
            and type(v_value) is np.ndarray and v_value.dtype == _F64 and v_value.shape == (n,)):
        defect = se3_kernels.pose_and_vector_defect(T_value, v_value, ROTATION_TOL)
        if defect == 4:
            raise InvalidInput(vector_field, "contains NaN or Inf")
        if defect:
            _defect_error(defect, 4, pose_field)
        return T_value, v_value
    return pose(T_value, pose_field), vector(v_value, n, vector_field)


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
