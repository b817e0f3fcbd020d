"""Trajectories: the analytic twist against central differences of the pose, end conditions,
geometry (radius, period, extent) and the CSV loader's errors.

Finite differences: linear ``(p(t+h) − p(t−h))/2h``; angular, in world coordinates,
``vee(log(R(t+h) R(t−h)ᵀ))/2h``. With h = 1e-5 s the truncation error is h²/6·|x'''|
(≲ 1e-8 for the motions below) and round-off ≈ ε|x|/h ≈ 1e-11.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from qpkin import se3
from qpkin import trajectory as tr
from qpkin.errors import InvalidInput

Array = NDArray[np.float64]

H = 1e-5  # s, finite-difference step
#: Absolute tolerance of |twist − FD| (m/s and rad/s) per trajectory kind.
FD_TOL: dict[str, float] = {
    "hold": 1e-12,
    "min_jerk": 1e-7,
    "circle": 1e-7,
    "figure_eight": 1e-7,
    "waypoints": 1e-6,
}
SETTINGS = settings(derandomize=True, max_examples=60, deadline=None)


def pose(rotvec: Any, p: Any) -> Array:
    return se3.make_pose(se3.so3_exp(np.asarray(rotvec, dtype=float)), np.asarray(p, dtype=float))


START = pose([0.4, -0.2, 2.5], [0.3, 0.05, 0.5])
GOAL = pose([-1.0, 0.7, 0.3], [0.45, -0.25, 0.35])
WP_TIMES = [0.0, 0.8, 1.5, 2.7, 3.0]
WP_POS = [[0.3, 0.0, 0.5], [0.4, 0.1, 0.5], [0.35, 0.2, 0.4], [0.2, 0.1, 0.45], [0.3, 0.0, 0.5]]
WP_QUAT = [
    [1.0, 0.0, 0.0, 0.0],
    [0.9238795325112867, 0.3826834323650898, 0.0, 0.0],
    [0.5, 0.5, 0.5, 0.5],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
]


def fd_twist(traj: tr.Trajectory, t: float, h: float = H) -> Array:
    a, b = traj.sample(t + h), traj.sample(t - h)
    v = (a.pose[:3, 3] - b.pose[:3, 3]) / (2 * h)
    w = se3.so3_log(a.pose[:3, :3] @ b.pose[:3, :3].T) / (2 * h)
    return np.concatenate((v, w))


CASES: dict[str, Callable[[], tr.Trajectory]] = {
    "hold": lambda: tr.Hold(START),
    "min_jerk": lambda: tr.MinJerk(START, GOAL, 1.7, 0.4),
    "circle": lambda: tr.Circle.through(START, 0.1, 2.1, "y"),
    "figure_eight": lambda: tr.FigureEight.through(START, 0.15, 2.5),
    "waypoints": lambda: tr.Waypoints(WP_TIMES, WP_POS, WP_QUAT),
}


def test_cases_cover_every_kind() -> None:
    assert set(CASES) == set(FD_TOL)


@pytest.mark.parametrize("kind", sorted(CASES))
def test_twist_is_the_derivative_of_the_pose(kind: str) -> None:
    traj = CASES[kind]()
    assert isinstance(traj, tr.Trajectory)
    # many times, avoiding the kinks of the clamped trajectories (t0, t0 + T, the end times)
    times = np.concatenate((np.linspace(0.013, 2.987, 151), [0.41, 2.09, 5.3, 17.77]))
    worst = 0.0
    for t in times:
        if kind == "min_jerk" and min(abs(t - 0.4), abs(t - 2.1)) < 2 * H:
            continue
        if kind == "waypoints" and t > 3.0 - 2 * H:
            continue
        s = traj.sample(float(t))
        assert s.pose.shape == (4, 4) and s.twist.shape == (6,)
        assert se3.is_rotation(s.pose[:3, :3], 1e-12)
        worst = max(worst, float(np.max(np.abs(s.twist - fd_twist(traj, float(t))))))
    assert worst <= FD_TOL[kind], worst


@pytest.mark.parametrize("kind", sorted(CASES))
def test_sample_rejects_non_finite_time(kind: str) -> None:
    with pytest.raises(InvalidInput):
        CASES[kind]().sample(math.nan)


def test_hold() -> None:
    traj = tr.Hold(START)
    for t in (-1.0, 0.0, 3.0):
        s = traj.sample(t)
        np.testing.assert_array_equal(s.pose, START)
        np.testing.assert_array_equal(s.twist, np.zeros(6))
    assert traj.duration == 0.0
    with pytest.raises(InvalidInput, match=r"trajectory\.pose"):
        tr.Hold(np.eye(3))


# ------------------------------------------------------------------------------ min jerk


def test_min_jerk_profile_formula() -> None:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, s'(τ) = 30τ² − 60τ³ + 30τ⁴, clamped to [0, 1]."""
    for tau in np.linspace(0.0, 1.0, 21):
        s, ds = tr.min_jerk_profile(float(tau))
        assert s == pytest.approx(10 * tau**3 - 15 * tau**4 + 6 * tau**5, abs=1e-14)
        assert ds == pytest.approx(30 * tau**2 - 60 * tau**3 + 30 * tau**4, abs=1e-13)
    assert tr.min_jerk_profile(-0.5) == (0.0, 0.0)
    assert tr.min_jerk_profile(1.5) == (1.0, 0.0)
    assert tr.min_jerk_profile(0.5) == (0.5, 1.875)


def test_min_jerk_endpoints_and_rest() -> None:
    traj = tr.MinJerk(START, GOAL, duration=1.7, t0=0.4)
    assert traj.duration == pytest.approx(2.1)
    assert traj.motion_time == 1.7
    for t in (-3.0, 0.0, 0.4):
        s = traj.sample(t)
        np.testing.assert_allclose(s.pose, START, atol=1e-15)
        np.testing.assert_array_equal(s.twist, np.zeros(6))
    for t in (2.1, 2.5, 100.0):
        s = traj.sample(t)
        np.testing.assert_allclose(s.pose, GOAL, atol=1e-14)
        np.testing.assert_array_equal(s.twist, np.zeros(6))
    # velocity → 0 continuously at both ends (acceleration too: |v| = O(δ²))
    for t in (0.4 + 1e-4, 2.1 - 1e-4):
        assert float(np.max(np.abs(traj.sample(t).twist))) < 1e-6


def test_min_jerk_midpoint_and_peak_speed() -> None:
    traj = tr.MinJerk(START, GOAL, duration=2.0)
    s = traj.sample(1.0)
    dp = GOAL[:3, 3] - START[:3, 3]
    np.testing.assert_allclose(s.position, START[:3, 3] + 0.5 * dp, atol=1e-15)
    np.testing.assert_allclose(s.twist[:3], 1.875 / 2.0 * dp, atol=1e-15)  # peak: 15/8 · Δp/T
    w01 = se3.so3_log(START[:3, :3].T @ GOAL[:3, :3])
    np.testing.assert_allclose(s.twist[3:], 1.875 / 2.0 * START[:3, :3] @ w01, atol=1e-15)
    np.testing.assert_allclose(s.rotation, START[:3, :3] @ se3.so3_exp(0.5 * w01), atol=1e-15)


def test_min_jerk_rejects_bad_input() -> None:
    with pytest.raises(InvalidInput, match=r"trajectory\.duration"):
        tr.MinJerk(START, GOAL, duration=0.0)
    with pytest.raises(InvalidInput, match=r"trajectory\.t0"):
        tr.MinJerk(START, GOAL, duration=1.0, t0=math.inf)
    bad = GOAL.copy()
    bad[0, 0] = 2.0
    with pytest.raises(InvalidInput, match=r"trajectory\.goal"):
        tr.MinJerk(START, bad, duration=1.0)


rotvecs = (
    st.tuples(*[st.floats(-1.0, 1.0)] * 3)
    .map(np.array)
    .filter(lambda u: 1e-3 < float(np.linalg.norm(u)) <= 1.0)
)
positions = st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(np.array)
angles = st.floats(0.0, math.pi - 0.05)


@SETTINGS
@given(
    u0=rotvecs, a0=angles, p0=positions, u1=rotvecs, a1=angles, p1=positions,
    T=st.floats(0.5, 5.0), t0=st.floats(-1.0, 1.0), frac=st.floats(0.01, 0.99),
)  # fmt: skip
def test_min_jerk_random_poses(
    u0: Array, a0: float, p0: Array, u1: Array, a1: float, p1: Array,
    T: float, t0: float, frac: float,
) -> None:  # fmt: skip
    start = pose(a0 * u0 / np.linalg.norm(u0), p0)
    goal = pose(a1 * u1 / np.linalg.norm(u1), p1)
    traj = tr.MinJerk(start, goal, T, t0)
    a, b = traj.sample(t0), traj.sample(t0 + T)
    np.testing.assert_allclose(a.pose, start, atol=1e-13)
    np.testing.assert_allclose(b.pose, goal, atol=1e-12)
    assert not a.twist.any() and not b.twist.any()
    t = t0 + frac * T
    s = traj.sample(t)
    assert float(np.max(np.abs(s.twist - fd_twist(traj, t)))) <= 1e-6
    # position stays on the segment, ω keeps the direction R0 log(R0ᵀR1)
    d = s.position - p0
    dp = p1 - p0
    assert float(np.linalg.norm(np.cross(d, dp))) <= 1e-12 * (1 + float(np.linalg.norm(dp)))
    w01 = start[:3, :3] @ se3.so3_log(start[:3, :3].T @ goal[:3, :3])
    assert float(np.linalg.norm(np.cross(s.twist[3:], w01))) <= 1e-12 * (1 + float(w01 @ w01))


# ------------------------------------------------------------------------------ periodic


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_circle_geometry(axis: tr.Axis) -> None:
    r, period = 0.1, 2.0
    center = pose([0.1, 0.2, 0.3], [0.4, 0.0, 0.5])
    traj = tr.Circle(center, r, period, axis)
    e1, e2, n = tr.plane_basis(axis)
    assert np.allclose(np.cross(e1, e2), n)  # right-handed
    np.testing.assert_allclose(traj.sample(0.0).position, center[:3, 3] + r * e1, atol=1e-15)
    np.testing.assert_allclose(traj.sample(period / 4).position, center[:3, 3] + r * e2, atol=1e-15)
    assert traj.speed == pytest.approx(2 * math.pi * r / period)
    for t in np.linspace(0.0, 3 * period, 97):
        s = traj.sample(float(t))
        d = s.position - center[:3, 3]
        assert float(np.linalg.norm(d)) == pytest.approx(r, abs=1e-15)
        assert abs(float(d @ n)) <= 1e-15
        assert float(np.linalg.norm(s.twist[:3])) == pytest.approx(traj.speed, rel=1e-14)
        np.testing.assert_array_equal(s.rotation, center[:3, :3])
        np.testing.assert_allclose(traj.sample(float(t) + period).pose, s.pose, atol=1e-14)
    assert traj.duration == math.inf


def test_circle_through_starts_at_the_start_pose() -> None:
    traj = tr.Circle.through(START, 0.12, 3.0, "z")
    np.testing.assert_allclose(traj.sample(0.0).pose, START, atol=1e-15)
    np.testing.assert_allclose(traj.center[:3, 3], START[:3, 3] - [0.12, 0.0, 0.0], atol=1e-15)
    # 0.3 m/s target speed: r = 0.1 m, period = 2π r / 0.3
    fast = tr.Circle.through(START, 0.1, 2 * math.pi * 0.1 / 0.3)
    assert fast.speed == pytest.approx(0.3)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_figure_eight_geometry(axis: tr.Axis) -> None:
    A, period = 0.2, 4.0
    traj = tr.FigureEight.through(START, A, period, axis)
    e1, e2, n = tr.plane_basis(axis)
    np.testing.assert_allclose(traj.sample(0.0).pose, START, atol=1e-15)
    ts = np.linspace(0.0, period, 401)
    d = np.array([traj.sample(float(t)).position - START[:3, 3] for t in ts])
    assert float(np.max(d @ e1)) == pytest.approx(A, rel=1e-4)
    assert float(np.min(d @ e1)) == pytest.approx(-A, rel=1e-4)
    assert float(np.max(d @ e2)) == pytest.approx(A / 2, rel=1e-4)
    assert float(np.max(np.abs(d @ n))) <= 1e-15
    # crosses itself at the centre at t = 0 and t = period/2, heading along (e1 ± e2)
    np.testing.assert_allclose(traj.sample(period / 2).position, START[:3, 3], atol=1e-15)
    v0 = traj.sample(0.0).twist[:3]
    np.testing.assert_allclose(v0, A * 2 * math.pi / period * (e1 + e2), atol=1e-15)
    np.testing.assert_allclose(traj.sample(1.3 + period).pose, traj.sample(1.3).pose, atol=1e-14)


def test_plane_basis_rejects_unknown_axis() -> None:
    with pytest.raises(InvalidInput, match="x, y or z"):
        tr.plane_basis("w")


# ------------------------------------------------------------------------------ waypoints


def write_csv(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "traj.csv"
    p.write_text(text)
    return p


def csv_text(times: list[float], pos: list[list[float]], quat: list[list[float]]) -> str:
    rows = ["t,x,y,z,qw,qx,qy,qz"]
    rows += [
        ",".join(repr(v) for v in [t, *p, *q]) for t, p, q in zip(times, pos, quat, strict=True)
    ]
    return "\n".join(rows) + "\n"


def test_waypoints_pass_through_the_waypoints_with_clamped_ends() -> None:
    traj = tr.Waypoints(WP_TIMES, WP_POS, WP_QUAT)
    from scipy.spatial.transform import Rotation

    for t, p, q in zip(WP_TIMES, WP_POS, WP_QUAT, strict=True):
        s = traj.sample(t)
        np.testing.assert_allclose(s.position, p, atol=1e-14)
        R = Rotation.from_quat(q, scalar_first=True).as_matrix()
        np.testing.assert_allclose(s.rotation, R, atol=1e-12)
    for t in (1e-9, 3.0 - 1e-9):  # clamped: ṗ → 0 at both ends
        assert float(np.max(np.abs(traj.sample(t).twist[:3]))) < 1e-7
    np.testing.assert_array_equal(traj.sample(-1.0).twist, np.zeros(6))
    np.testing.assert_array_equal(traj.sample(4.0).twist, np.zeros(6))
    assert traj.duration == 3.0


def test_waypoints_angular_rate_is_world() -> None:
    """A constant-rate rotation about world z from a tilted start: ω must be (0, 0, ω_z)."""
    R0 = se3.so3_exp(np.array([1.2, 0.0, 0.0]))
    times = np.linspace(0.0, 2.0, 9)
    quats = []
    from scipy.spatial.transform import Rotation

    for t in times:
        R = se3.so3_exp(np.array([0.0, 0.0, 0.5 * t])) @ R0  # ω_world = (0, 0, 0.5)
        quats.append(Rotation.from_matrix(R).as_quat(scalar_first=True))
    traj = tr.Waypoints(times, np.zeros((9, 3)), np.array(quats))
    w = traj.sample(1.1).twist[3:]
    np.testing.assert_allclose(w, [0.0, 0.0, 0.5], atol=2e-3)  # spline, not exact mid-range
    assert abs(w[2] - 0.5) < 2e-3 and float(np.linalg.norm(w[:2])) < 1e-9


def test_waypoints_from_csv_matches_constructor(tmp_path: Path) -> None:
    p = write_csv(tmp_path, "# a comment line\n\n" + csv_text(WP_TIMES, WP_POS, WP_QUAT))
    a = tr.Waypoints.from_csv(p)
    b = tr.Waypoints(WP_TIMES, WP_POS, WP_QUAT)
    for t in np.linspace(-0.5, 3.5, 33):
        np.testing.assert_array_equal(a.sample(float(t)).pose, b.sample(float(t)).pose)
        np.testing.assert_array_equal(a.sample(float(t)).twist, b.sample(float(t)).twist)
    # columns in any order
    text = "qw,qx,qy,qz,t,z,y,x\n" + "".join(
        f"{q[0]},{q[1]},{q[2]},{q[3]},{t},{pz},{py},{px}\n"
        for t, (px, py, pz), q in zip(WP_TIMES, WP_POS, WP_QUAT, strict=True)
    )
    c = tr.Waypoints.from_csv(write_csv(tmp_path, text))
    np.testing.assert_allclose(c.sample(1.2).pose, b.sample(1.2).pose, atol=1e-15)
    assert isinstance(tr.Waypoints.from_csv(str(p)), tr.Waypoints)


CSV_ERRORS: list[tuple[str, str]] = [
    ("t,x,y,qw,qx,qy,qz\n0,0,0,1,0,0,0\n1,0,0,1,0,0,0\n",
     r"line 1 \(header\): missing column\(s\) z"),
    ("t,x,y,z,qw,qx,qy,qz,w\n", r"unknown column\(s\) 'w'"),
    ("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n0.5,0,0,0,1,0,0,0\n0.5,0,0,0,1,0,0,0\n",
     r"line 4: time t=0\.5 is not greater than the previous t=0\.5"),
    ("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,0,0,0,1,0,0,0\n0.9,0,0,0,1,0,0,0\n",
     r"line 4: time t=0\.9 is not greater"),
    ("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,0,0,0,0.5,0.5,0,0\n",
     r"line 3: quaternion .* norm 0\.707107, not 1"),
    ("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n", r"at least 2 data rows .* got 1"),
    ("t,x,y,z,qw,qx,qy,qz\n", r"at least 2 data rows .* got 0"),
    ("", r"empty file"),
    ("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,0,abc,0,1,0,0,0\n",
     r"line 3: column y: not a number"),
    ("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,0,nan,0,1,0,0,0\n",
     r"line 3: column y: 'nan' is not finite"),
    ("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,0,0,0,1,0,0\n", r"line 3: 7 values, expected 8"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "match"), CSV_ERRORS)
def test_csv_errors(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(InvalidInput, match=match) as info:
        tr.Waypoints.from_csv(write_csv(tmp_path, text))
    assert info.value.field == "trajectory.csv"


def test_csv_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InvalidInput, match="cannot read") as info:
        tr.Waypoints.from_csv(tmp_path / "nope.csv")
    assert info.value.field == "trajectory.csv"


def test_quaternion_is_normalised_within_tolerance() -> None:
    q = np.array(WP_QUAT) * (1 + 0.5 * tr.QUATERNION_TOL)
    traj = tr.Waypoints(WP_TIMES, WP_POS, q)
    np.testing.assert_allclose(np.linalg.norm(traj.quaternions, axis=1), 1.0, atol=1e-15)


def test_waypoints_constructor_errors() -> None:
    with pytest.raises(InvalidInput, match=r"waypoint 2: time"):
        tr.Waypoints([0.0, 1.0, 1.0], np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (3, 1)))
    with pytest.raises(InvalidInput, match=r"trajectory\.positions"):
        tr.Waypoints([0.0, 1.0], np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (2, 1)))
    with pytest.raises(InvalidInput, match="at least 2 waypoints"):
        tr.Waypoints([0.0], np.zeros((1, 3)), [[1.0, 0, 0, 0]])


def test_sample_is_frozen() -> None:
    s = tr.Hold(START).sample(0.0)
    with pytest.raises(AttributeError):
        s.pose = np.eye(4)  # type: ignore[misc]
