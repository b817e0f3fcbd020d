"""``validation.pose_and_vector`` (the per-tick check of a target pose and its twist, one
compiled call) accepts and rejects exactly what ``pose`` then ``vector`` do, with the same error.

Independent truth: the two separate checks, applied in order. Seeded hypothesis cases: valid
poses, non-finite entries, non-orthonormal rotations, a bad last row, wrong shapes and lists.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from qpkin import se3
from qpkin.errors import InvalidInput
from qpkin.validation import pose, pose_and_vector, vector


def _outcome(f: Any) -> tuple[str, str] | tuple[bytes, bytes]:
    try:
        T, V = f()
    except InvalidInput as exc:
        return exc.field, exc.problem
    return np.asarray(T).tobytes(), np.asarray(V).tobytes()


@st.composite
def cases(draw: st.DrawFn) -> tuple[Any, Any]:
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    w = rng.normal(size=3)
    T = se3.make_pose(se3.so3_exp(w), rng.normal(size=3))
    V = rng.normal(size=6)
    fault = draw(st.sampled_from(["none", "nan_pose", "inf_twist", "scale", "last_row", "both",
                                  "short_twist", "lists", "pose_3x4"]))
    if fault == "nan_pose":
        T[rng.integers(0, 4), rng.integers(0, 4)] = np.nan
    elif fault == "inf_twist":
        V[rng.integers(0, 6)] = np.inf
    elif fault == "scale":
        T[:3, :3] *= 1.0 + 1e-3
    elif fault == "last_row":
        T[3, 0] = 1e-9
    elif fault == "both":
        T[0, 0] = np.nan
        V[0] = np.nan
    elif fault == "short_twist":
        return T, V[:5]
    elif fault == "lists":
        return T.tolist(), V.tolist()
    elif fault == "pose_3x4":
        return T[:3], V
    return T, V


@seed(20261216)
@settings(max_examples=300, deadline=None)
@given(cases())
def test_pose_and_vector_equals_the_two_checks(case: tuple[Any, Any]) -> None:
    T, V = case
    fused = _outcome(lambda: pose_and_vector(T, V, 6, "tcp.pose", "tcp.twist"))
    separate = _outcome(lambda: (pose(T, "tcp.pose"), vector(V, 6, "tcp.twist")))
    assert fused == separate
