"""Axioms, round trips and independent cross-checks (MuJoCo, Pinocchio) for :mod:`qpkin.se3`.

Twists are (v, ω). Hypothesis runs derandomized (reproducible) with a fixed example budget;
the explicit edge cases (θ = 0, 1e-12, 1e-6, π − 1e-9, π, ...) are parametrized.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import ArrayLike, NDArray

from qpkin import se3
from qpkin.errors import InvalidInput

Array = NDArray[np.float64]

#: Absolute tolerances (rad for rotation vectors, m for translations, dimensionless for
#: matrices). Translational checks scale theirs by (1 + |v|) or (1 + |p|).
TOL: dict[str, float] = {
    "so3_roundtrip": 1e-14,  # log∘exp and exp∘log on SO(3) (observed ≤ 1.4e-15, also near π)
    "se3_roundtrip": 1e-14,  # ... on SE(3), times (1 + |v|)
    "group": 1e-12,  # adjoint / inverse / conjugation identities, times (1 + |p|)²
    "series": 1e-13,  # left Jacobian vs its defining integral (Gauss–Legendre quadrature)
    "finite_diff": 1e-7,  # central differences with h = 1e-5
    "mujoco": 1e-13,  # against mju_* quaternion routines
    "pinocchio": 1e-13,  # against pin.exp3/exp6/Jexp3/SE3.action
    # pin.log3/log6 (3.8) lose ~4 digits for π − 0.05 < θ < π − 0.003 (observed 4e-11 there,
    # where se3.so3_log matches the exact rotation vector to 1e-15): a looser bound for them.
    "pinocchio_log": 1e-10,
    # pin.Jexp3 switches to its Taylor branch at a different angle than we do: at |ω| ≈ 3e-4 it
    # differs from the closed form by 1.6e-13 (our branch agrees with quadrature to 1e-15).
    "pinocchio_jexp": 1e-12,
}

SETTINGS = settings(derandomize=True, max_examples=200, deadline=None)

PI = math.pi
#: Explicit rotation angles (rad), including the points where naive formulas break.
EDGE_ANGLES = [0.0, 1e-300, 1e-12, 1e-9, 1e-6, 1e-3, 0.25 - 1e-12, 0.25, 0.25 + 1e-12,
               1.0, 2.0, 3.0, PI - 1e-6, PI - 1e-9, PI - 1e-12]  # fmt: skip
#: Axes: coordinate axes (each Shepperd branch), diagonals and a generic one.
EDGE_AXES = [
    np.array(a, dtype=float) / np.linalg.norm(a)
    for a in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, -1, 1], [1, 1, 1], [0.3, -0.5, 0.8])
]


# ---------------------------------------------------------------------------------------------
# strategies and helpers
# ---------------------------------------------------------------------------------------------


@st.composite
def unit_axes(draw: Any) -> Array:
    """Uniform-ish unit vectors from spherical coordinates (no rejection)."""
    z = draw(st.floats(-1.0, 1.0))
    phi = draw(st.floats(0.0, 2.0 * PI))
    r = math.sqrt(max(0.0, 1.0 - z * z))
    return np.array([r * math.cos(phi), r * math.sin(phi), z])


angles_below_pi = st.one_of(
    st.floats(0.0, PI, exclude_max=True),
    st.floats(0.0, 1e-9),  # within 1e-9 of 0
    st.floats(1e-12, 1e-9).map(lambda d: PI - d),  # within 1e-9 of π (but below it)
    st.sampled_from(EDGE_ANGLES),
)


@st.composite
def rotvecs(draw: Any) -> Array:
    """Rotation vectors ω with |ω| < π."""
    axis: Array = draw(unit_axes())
    return float(draw(angles_below_pi)) * axis


translations = st.tuples(*[st.floats(-10.0, 10.0)] * 3).map(np.array)


@st.composite
def twists(draw: Any) -> Array:
    """Twists (v, ω) with |v_i| ≤ 10 m and |ω| < π."""
    return np.concatenate([draw(translations), draw(rotvecs())])


def quat_to_rot(q: Array) -> Array:
    """Rotation matrix of a unit quaternion (w, x, y, z), written independently of qpkin.se3."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@st.composite
def rotations(draw: Any) -> Array:
    """Rotation matrices from random quaternions (any angle in [0, π]), or half-turns."""
    if draw(st.booleans()):
        q = np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 4)))
        if np.linalg.norm(q) < 1e-3:
            q = np.array([1.0, 0.0, 0.0, 0.0])
        return quat_to_rot(q)
    u = draw(unit_axes())
    return 2.0 * np.outer(u, u) - np.eye(3)  # rotation by exactly π about u


@st.composite
def poses(draw: Any) -> Array:
    return se3.make_pose(draw(rotations()), draw(translations))


def cross(a: Array, b: Array) -> Array:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def same_rotvec(a: Array, b: Array, tol: float | np.floating[Any]) -> bool:
    """a ≈ b, or both are half-turns about the same axis (ω and −ω are both logs at θ = π)."""
    if np.allclose(a, b, rtol=0.0, atol=tol):
        return True
    return bool(
        abs(np.linalg.norm(a) - PI) < 1e-6
        and abs(np.linalg.norm(b) - PI) < 1e-6
        and np.allclose(a, -b, rtol=0.0, atol=tol + 1e-6)
    )


def expm_series(A: Array) -> Array:
    """Matrix exponential by scaling and squaring of a Taylor series (independent of se3)."""
    s = max(0, math.ceil(math.log2(max(np.abs(A).max(), 1e-300))) + 1)
    B = A / 2.0**s
    out = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for k in range(1, 30):
        term = term @ B / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def close(a: ArrayLike, b: ArrayLike, tol: float | np.floating[Any]) -> bool:
    return bool(np.allclose(a, b, rtol=0.0, atol=tol))


# ---------------------------------------------------------------------------------------------
# hat / vee
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(rotvecs(), translations)
def test_hat_is_cross_product_and_vee_inverts_it(w: Array, u: Array) -> None:
    W = se3.hat(w)
    assert W.shape == (3, 3)
    assert np.array_equal(W, -W.T)
    assert close(W @ u, cross(w, u), 1e-12)
    assert np.array_equal(se3.vee(W), w)


@SETTINGS
@given(twists())
def test_hat_vee_of_twists(V: Array) -> None:
    X = se3.hat(V)
    assert X.shape == (4, 4)
    assert np.array_equal(X[:3, :3], se3.hat(V[3:]))
    assert np.array_equal(X[:3, 3], V[:3])
    assert np.array_equal(X[3], np.zeros(4))
    assert np.array_equal(se3.vee(X), V)


# ---------------------------------------------------------------------------------------------
# SO(3)
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(rotvecs())
def test_so3_exp_is_a_rotation_and_matches_series(w: Array) -> None:
    R = se3.so3_exp(w)
    assert se3.is_rotation(R, tol=1e-13)
    assert close(R, expm_series(se3.hat(w)), 1e-13)


@SETTINGS
@given(rotvecs())
def test_so3_log_of_exp_is_identity(w: Array) -> None:
    assert same_rotvec(se3.so3_log(se3.so3_exp(w)), w, TOL["so3_roundtrip"])


@SETTINGS
@given(rotations())
def test_so3_exp_of_log_is_identity(R: Array) -> None:
    w = se3.so3_log(R)
    assert np.linalg.norm(w) <= PI + 1e-15
    assert close(se3.so3_exp(w), R, TOL["so3_roundtrip"])


@pytest.mark.parametrize("theta", EDGE_ANGLES)
@pytest.mark.parametrize("axis", EDGE_AXES, ids=lambda a: np.array2string(a, precision=2))
def test_so3_roundtrip_edge_cases(theta: float, axis: Array) -> None:
    w = theta * axis
    R = se3.so3_exp(w)
    assert close(se3.so3_log(R), w, TOL["so3_roundtrip"])
    assert close(se3.so3_exp(se3.so3_log(R)), R, TOL["so3_roundtrip"])


@SETTINGS
@given(unit_axes())
def test_so3_log_of_half_turns(u: Array) -> None:
    """Rotation by exactly π about an arbitrary axis, built as 2uuᵀ − I (no trigonometry)."""
    R = 2.0 * np.outer(u, u) - np.eye(3)
    w = se3.so3_log(R)
    assert abs(np.linalg.norm(w) - PI) < 1e-14
    assert close(w, PI * u, 1e-13) or close(w, -PI * u, 1e-13)
    assert close(se3.so3_exp(w), R, TOL["so3_roundtrip"])


@pytest.mark.parametrize(
    "R",
    [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])],
    ids=["x", "y", "z"],
)
def test_so3_log_of_coordinate_half_turns(R: Array) -> None:
    w = se3.so3_log(R)
    axis = np.flatnonzero(np.diag(R) > 0)[0]
    assert abs(abs(w[axis]) - PI) < 1e-15
    assert np.count_nonzero(w) == 1
    assert np.array_equal(se3.so3_exp(w).round(15), R)


def test_so3_log_of_identity_is_exactly_zero() -> None:
    assert np.array_equal(se3.so3_log(np.eye(3)), np.zeros(3))
    assert np.array_equal(se3.so3_exp(np.zeros(3)), np.eye(3))


def test_so3_log_accepts_views() -> None:
    T = se3.exp(np.array([0.1, 0.2, 0.3, 0.4, -0.5, 0.6]))
    assert close(se3.so3_log(T[:3, :3]), np.array([0.4, -0.5, 0.6]), 1e-15)


# ---------------------------------------------------------------------------------------------
# left Jacobian (the V matrix of the SE(3) exponential)
# ---------------------------------------------------------------------------------------------


def _left_jacobian_quadrature(w: Array) -> Array:
    """J_l(ω) = ∫₀¹ exp(s[ω]) ds by 20-point Gauss–Legendre quadrature (exact to round-off)."""
    x, wts = np.polynomial.legendre.leggauss(20)
    s = 0.5 * (x + 1.0)
    out = np.zeros((3, 3))
    for si, wi in zip(s, wts, strict=True):
        out += 0.5 * wi * expm_series(si * se3.hat(w))
    return out


@SETTINGS
@given(rotvecs())
def test_left_jacobian_is_the_integral_of_exp(w: Array) -> None:
    assert close(se3.so3_left_jacobian(w), _left_jacobian_quadrature(w), TOL["series"])


@SETTINGS
@given(rotvecs())
def test_left_jacobian_inverse(w: Array) -> None:
    J = se3.so3_left_jacobian(w)
    Jinv = se3.so3_left_jacobian_inv(w)
    assert close(J @ Jinv, np.eye(3), 1e-13)
    assert close(Jinv @ J, np.eye(3), 1e-13)


@pytest.mark.parametrize("theta", [*EDGE_ANGLES, PI, 4.0, 6.0])
def test_left_jacobian_edge_cases(theta: float) -> None:
    w = theta * EDGE_AXES[-1]
    J = se3.so3_left_jacobian(w)
    assert close(J, _left_jacobian_quadrature(w), TOL["series"])
    assert close(J @ se3.so3_left_jacobian_inv(w), np.eye(3), 1e-12)


def test_left_jacobian_is_the_derivative_of_exp() -> None:
    """exp([ω + δ]) ≈ exp([J_l(ω) δ]) exp([ω]) (left-trivialised derivative)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        w = rng.uniform(-1.5, 1.5, 3)
        h = 1e-5
        J = se3.so3_left_jacobian(w)
        R = se3.so3_exp(w)
        for i in range(3):
            d = np.zeros(3)
            d[i] = h
            dR = (se3.so3_exp(w + d) - se3.so3_exp(w - d)) / (2 * h)
            assert close(se3.vee(dR @ R.T), J[:, i], TOL["finite_diff"])


# ---------------------------------------------------------------------------------------------
# SE(3): exp / log
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(twists())
def test_exp_matches_matrix_exponential(V: Array) -> None:
    T = se3.exp(V)
    assert close(T, expm_series(se3.hat(V)), 1e-12 * (1 + np.linalg.norm(V[:3])))
    assert se3.is_rotation(T[:3, :3], tol=1e-13)
    assert np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    assert close(T[:3, 3], se3.so3_left_jacobian(V[3:]) @ V[:3], 1e-12 * (1 + abs(V).max()))


@SETTINGS
@given(twists())
def test_log_of_exp_is_identity(V: Array) -> None:
    W = se3.log(se3.exp(V))
    assert close(W, V, TOL["se3_roundtrip"] * (1 + np.linalg.norm(V[:3])))


@SETTINGS
@given(poses())
def test_exp_of_log_is_identity(T: Array) -> None:
    V = se3.log(T)
    assert np.linalg.norm(V[3:]) <= PI + 1e-15
    assert close(se3.exp(V), T, TOL["se3_roundtrip"] * (1 + np.linalg.norm(T[:3, 3])))


@pytest.mark.parametrize("theta", [*EDGE_ANGLES, PI])
@pytest.mark.parametrize("axis", EDGE_AXES, ids=lambda a: np.array2string(a, precision=2))
def test_se3_roundtrip_edge_cases(theta: float, axis: Array) -> None:
    V = np.concatenate([[0.7, -2.0, 3.0], theta * axis])
    T = se3.exp(V)
    tol = TOL["se3_roundtrip"] * (1 + np.linalg.norm(V[:3]))
    assert close(se3.exp(se3.log(T)), T, tol)
    W = se3.log(T)
    if theta < PI:
        assert close(W, V, tol)
    else:  # at θ = π either sign of ω is a logarithm, and v follows it
        assert same_rotvec(W[3:], V[3:], tol)


def test_pure_translation_and_pure_rotation() -> None:
    v = np.array([1.0, -2.0, 0.5])
    T = se3.exp(np.concatenate([v, np.zeros(3)]))
    assert np.array_equal(T[:3, :3], np.eye(3))
    assert np.array_equal(T[:3, 3], v)
    assert np.array_equal(se3.log(T), np.concatenate([v, np.zeros(3)]))
    T = se3.exp(np.array([0.0, 0.0, 0.0, 0.0, 0.0, PI / 2]))
    assert close(T[:3, :3], np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), 1e-15)
    assert np.array_equal(T[:3, 3], np.zeros(3))


@SETTINGS
@given(twists(), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_one_parameter_subgroup(V: Array, s: float, t: float) -> None:
    """exp(sV) exp(tV) = exp((s+t)V) and exp(−V) = exp(V)⁻¹."""
    tol = TOL["group"] * (1 + np.linalg.norm(V[:3]))
    assert close(se3.exp(s * V) @ se3.exp(t * V), se3.exp((s + t) * V), tol)
    assert close(se3.exp(-V), se3.inv(se3.exp(V)), tol)


@SETTINGS
@given(poses(), twists())
def test_body_twist_convention(T0: Array, V: Array) -> None:
    """For T(t) = T0 exp(tV): V = (T⁻¹Ṫ)^∨ (body twist) and Ad_T V = (ṪT⁻¹)^∨ (spatial)."""
    h = 1e-5
    V = V / (1 + np.linalg.norm(V))  # keep the finite difference well scaled
    Tdot = (T0 @ se3.exp(h * V) - T0 @ se3.exp(-h * V)) / (2 * h)
    assert close(se3.vee(se3.inv(T0) @ Tdot), V, TOL["finite_diff"])
    scale = 1 + np.linalg.norm(T0[:3, 3])
    assert close(se3.vee(Tdot @ se3.inv(T0)), se3.adjoint(T0) @ V, TOL["finite_diff"] * scale)


# ---------------------------------------------------------------------------------------------
# adjoint and inverse
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(poses())
def test_adjoint_layout(T: Array) -> None:
    Ad = se3.adjoint(T)
    R, p = T[:3, :3], T[:3, 3]
    assert np.array_equal(Ad[:3, :3], R)
    assert np.array_equal(Ad[3:, 3:], R)
    assert np.array_equal(Ad[3:, :3], np.zeros((3, 3)))
    assert close(Ad[:3, 3:], se3.hat(p) @ R, 1e-13 * (1 + np.linalg.norm(p)))


@SETTINGS
@given(poses(), twists())
def test_adjoint_apply_equals_the_matrix_product(T: Array, V: Array) -> None:
    scale = (1 + np.linalg.norm(T[:3, 3])) * (1 + np.linalg.norm(V))
    assert close(se3.adjoint_apply(T, V), se3.adjoint(T) @ V, 1e-14 * scale)


@SETTINGS
@given(poses(), poses())
def test_adjoint_is_a_homomorphism(T1: Array, T2: Array) -> None:
    scale = (1 + np.linalg.norm(T1[:3, 3])) * (1 + np.linalg.norm(T2[:3, 3]))
    assert close(se3.adjoint(T1 @ T2), se3.adjoint(T1) @ se3.adjoint(T2), TOL["group"] * scale)


@SETTINGS
@given(poses())
def test_adjoint_of_inverse(T: Array) -> None:
    scale = (1 + np.linalg.norm(T[:3, 3])) ** 2
    assert close(se3.adjoint(se3.inv(T)), np.linalg.inv(se3.adjoint(T)), TOL["group"] * scale)


@SETTINGS
@given(poses(), twists())
def test_conjugation(T: Array, V: Array) -> None:
    """T exp(V) T⁻¹ = exp(Ad_T V), and T [V] T⁻¹ = [Ad_T V]."""
    scale = (1 + np.linalg.norm(T[:3, 3])) ** 2 * (1 + np.linalg.norm(V[:3]))
    lhs = T @ se3.exp(V) @ se3.inv(T)
    assert close(lhs, se3.exp(se3.adjoint(T) @ V), TOL["group"] * scale)
    assert close(T @ se3.hat(V) @ se3.inv(T), se3.hat(se3.adjoint(T) @ V), TOL["group"] * scale)


@SETTINGS
@given(poses())
def test_inverse(T: Array) -> None:
    tol = TOL["group"] * (1 + np.linalg.norm(T[:3, 3]))
    assert close(se3.inv(T) @ T, np.eye(4), tol)
    assert close(T @ se3.inv(T), np.eye(4), tol)
    assert close(se3.inv(T), np.linalg.inv(T), tol)
    assert np.array_equal(se3.inv(T)[3], [0.0, 0.0, 0.0, 1.0])


# ---------------------------------------------------------------------------------------------
# is_rotation / make_pose
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(rotations())
def test_is_rotation_accepts_rotations(R: Array) -> None:
    assert se3.is_rotation(R)
    assert se3.is_rotation(R + 1e-8)  # within the default tolerance of 1e-6


@pytest.mark.parametrize(
    "M",
    [
        -np.eye(3),  # point reflection, det −1
        np.diag([1.0, 1.0, -1.0]),  # mirror, det −1
        1.01 * np.eye(3),  # scaled
        np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # sheared
        np.eye(3) + 1e-4,  # not orthonormal beyond tol
        np.zeros((3, 3)),
        np.full((3, 3), np.nan),
        np.eye(4),  # wrong shape
        np.eye(3)[:2],
    ],
    ids=["minus_I", "mirror", "scaled", "sheared", "perturbed", "zero", "nan", "4x4", "2x3"],
)
def test_is_rotation_rejects(M: Array) -> None:
    assert not se3.is_rotation(M)


def test_is_rotation_tolerance() -> None:
    R = se3.so3_exp(np.array([0.1, 0.2, 0.3]))
    assert not se3.is_rotation(R + 1e-8, tol=1e-10)
    assert se3.is_rotation(R + 1e-8, tol=1e-6)


def test_make_pose() -> None:
    R = se3.so3_exp(np.array([0.1, 0.2, 0.3]))
    p = np.array([1.0, 2.0, 3.0])
    T = se3.make_pose(R, p)
    assert np.array_equal(T[:3, :3], R)
    assert np.array_equal(T[:3, 3], p)
    assert np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(InvalidInput, match="R"):
        se3.make_pose(R[:2], p)
    with pytest.raises(InvalidInput, match="p"):
        se3.make_pose(R, np.ones(4))


# ---------------------------------------------------------------------------------------------
# independent implementations: MuJoCo
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def mj() -> Any:
    return pytest.importorskip("mujoco")


def _mj_rot(mj: Any, axis: Array, angle: float) -> Array:
    q = np.zeros(4)
    mj.mju_axisAngle2Quat(q, axis, angle)
    R = np.zeros(9)
    mj.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def _mj_log(mj: Any, R: Array) -> Array:
    q = np.zeros(4)
    mj.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    w = np.zeros(3)
    mj.mju_quat2Vel(w, q, 1.0)
    return w


@pytest.mark.parametrize("theta", [*EDGE_ANGLES, PI])
@pytest.mark.parametrize("axis", EDGE_AXES, ids=lambda a: np.array2string(a, precision=2))
def test_mujoco_edge_cases(mj: Any, theta: float, axis: Array) -> None:
    R_mj = _mj_rot(mj, axis, theta)
    assert close(se3.so3_exp(theta * axis), R_mj, TOL["mujoco"])
    assert same_rotvec(se3.so3_log(R_mj), _mj_log(mj, R_mj), TOL["mujoco"])


@SETTINGS
@given(unit_axes(), angles_below_pi)
def test_mujoco_exp(mj: Any, axis: Array, theta: float) -> None:
    assert close(se3.so3_exp(theta * axis), _mj_rot(mj, axis, theta), TOL["mujoco"])


@SETTINGS
@given(rotations())
def test_mujoco_log(mj: Any, R: Array) -> None:
    assert same_rotvec(se3.so3_log(R), _mj_log(mj, R), TOL["mujoco"])


# ---------------------------------------------------------------------------------------------
# independent implementations: Pinocchio (Motion is (linear, angular) as here)
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def pin() -> Any:
    return pytest.importorskip("pinocchio")


@SETTINGS
@given(twists())
def test_pinocchio_exp6_and_exp3(pin: Any, V: Array) -> None:
    tol = TOL["pinocchio"] * (1 + np.linalg.norm(V[:3]))
    assert close(se3.exp(V), pin.exp6(V).homogeneous, tol)
    assert close(se3.so3_exp(V[3:]), pin.exp3(V[3:]), TOL["pinocchio"])


@SETTINGS
@given(poses())
def test_pinocchio_log6_and_log3(pin: Any, T: Array) -> None:
    tol = TOL["pinocchio_log"] * (1 + np.linalg.norm(T[:3, 3]))
    V_pin = pin.log6(T).vector
    V = se3.log(T)
    if abs(np.linalg.norm(V[3:]) - PI) < 1e-6:  # half-turn: sign of ω (and hence v) ambiguous
        assert close(pin.exp6(V).homogeneous, pin.exp6(V_pin).homogeneous, tol)
    else:
        assert close(V, V_pin, tol)
    assert same_rotvec(se3.so3_log(T[:3, :3]), pin.log3(T[:3, :3]), TOL["pinocchio_log"])


@pytest.mark.parametrize("theta", [*EDGE_ANGLES, PI])
def test_pinocchio_edge_cases(pin: Any, theta: float) -> None:
    V = np.concatenate([[0.7, -2.0, 3.0], theta * EDGE_AXES[-1]])
    tol = TOL["pinocchio"] * (1 + np.linalg.norm(V[:3]))
    T = pin.exp6(V).homogeneous
    assert close(se3.exp(V), T, tol)
    if theta < PI:
        log_tol = TOL["pinocchio_log"] * (1 + np.linalg.norm(V[:3]))
        assert close(se3.log(T), pin.log6(T).vector, log_tol)
    assert close(se3.exp(se3.log(T)), T, tol)


@SETTINGS
@given(poses())
def test_pinocchio_adjoint_and_inverse(pin: Any, T: Array) -> None:
    M = pin.SE3(T)
    tol = TOL["pinocchio"] * (1 + np.linalg.norm(T[:3, 3]))
    assert close(se3.adjoint(T), M.action, tol)
    assert close(se3.inv(T), M.inverse().homogeneous, tol)


@SETTINGS
@given(rotvecs())
def test_pinocchio_left_jacobian(pin: Any, w: Array) -> None:
    """Pinocchio's Jexp3 is the right Jacobian J_r; J_l(ω) = exp([ω]) J_r(ω)."""
    J_l = se3.so3_exp(w) @ pin.Jexp3(w)
    assert close(se3.so3_left_jacobian(w), J_l, TOL["pinocchio_jexp"])
