"""qpkin.wire's rotation ↔ quaternion conversions (qpkin.se3's) against SciPy's Rotation."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from qpkin import se3, wire

TOL = 1e-14  # absolute, on matrix entries and quaternion components


def _rotations() -> list[np.ndarray]:
    rng = np.random.default_rng(20261216)
    out = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    out += list(Rotation.random(500, random_state=rng).as_matrix())
    out += [se3.so3_exp(np.array([0.0, 0.0, np.pi - 1e-9])), se3.so3_exp(np.array([1e-12, 0.0, 0.0]))]
    return out


def test_matrix_to_quat_is_scipys_with_w_non_negative() -> None:
    for R in _rotations():
        q = wire.matrix_to_quat(R)
        ref = Rotation.from_matrix(R).as_quat(scalar_first=True)
        ref = -ref if ref[0] < 0 or (ref[0] == 0 and q @ ref < 0) else ref
        assert q[0] >= 0.0 and abs(np.linalg.norm(q) - 1.0) <= TOL
        np.testing.assert_allclose(q, ref, rtol=0, atol=TOL)


def test_quat_to_matrix_is_scipys() -> None:
    for R in _rotations():
        q = Rotation.from_matrix(R).as_quat(scalar_first=True)
        ref = Rotation.from_quat(q, scalar_first=True).as_matrix()
        np.testing.assert_allclose(wire.quat_to_matrix(q), ref, rtol=0, atol=TOL)
