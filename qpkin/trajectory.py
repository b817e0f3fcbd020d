"""Reference trajectories for a frame: the desired pose and its analytic twist at time t.

Every trajectory returns a :class:`Sample`: the desired pose ``T_wd(t)`` (4×4, m) and its
**world-aligned** twist ``(ṗ_d, ω_d)`` (m/s, rad/s), both in world coordinates, where

    ṗ_d = d/dt p_d(t),        [ω_d] = Ṙ_d R_dᵀ.

The twist is the analytic derivative of the pose (never a finite difference), so it can feed a
frame task's feedforward with ``twist_frame="world"`` directly. Time t is in s.

Kinds (the YAML ``trajectory`` section builds them: :mod:`qpkin.config.build`):

- :class:`Hold`: a constant pose, zero twist.
- :class:`MinJerk`: minimum-jerk point-to-point motion, straight line for position and the
  geodesic ``R0 exp(s log(R0ᵀ R1))`` for orientation.
- :class:`Circle`: the origin on a circle in a plane normal to a world axis, orientation fixed.
- :class:`FigureEight`: a 1:2 Lissajous figure (lemniscate of Gerono), orientation fixed.
- :class:`Waypoints`: a clamped cubic spline through positions and a ``RotationSpline`` through
  orientations; :meth:`Waypoints.from_csv` reads them from a CSV file (the only I/O here).

Plane bases for ``axis`` ∈ {x, y, z}: the in-plane unit vectors (e1, e2) are the next two world
axes in cyclic order, so (e1, e2, axis) is right-handed and phase grows counter-clockwise
about +axis: z → (x, y), x → (y, z), y → (z, x).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from . import se3
from .errors import InvalidInput
from .validation import finite_array, positive
from .validation import pose as check_pose

Array = NDArray[np.float64]
Axis = Literal["x", "y", "z"]

__all__ = [
    "CSV_COLUMNS",
    "QUATERNION_TOL",
    "Circle",
    "ConstantTwist",
    "CsvTable",
    "FigureEight",
    "Hold",
    "MinJerk",
    "Sample",
    "Trajectory",
    "Waypoints",
    "min_jerk_profile",
    "plane_basis",
    "read_csv_table",
]

#: Columns a waypoint CSV must have (any order): time (s), position (m), unit quaternion (w first).
CSV_COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
#: Accepted deviation of a waypoint quaternion's norm from 1 (it is then normalised).
QUATERNION_TOL = 1e-3

_BASIS: dict[str, tuple[int, int, int]] = {"z": (0, 1, 2), "x": (1, 2, 0), "y": (2, 0, 1)}


@dataclass(frozen=True, eq=False)
class Sample:
    """The reference at one instant.

    ``pose``: 4×4 desired pose ``T_wd`` (m). ``twist``: (6,) world-aligned ``(ṗ_d, ω_d)``
    in (m/s, rad/s), both in world coordinates.
    """

    pose: Array
    twist: Array

    @property
    def position(self) -> Array:
        """Desired origin ``p_d`` (m), a view into :attr:`pose`."""
        return self.pose[:3, 3]

    @property
    def rotation(self) -> Array:
        """Desired rotation ``R_d``, a view into :attr:`pose`."""
        return self.pose[:3, :3]


@runtime_checkable
class Trajectory(Protocol):
    """A reference for a frame: ``sample(t)`` gives the pose and its analytic twist at t (s).

    ``duration`` is the time (s, from t = 0) after which the trajectory has finished: for
    ``t ≥ duration`` the sample is constant with zero twist. It is 0 for :class:`Hold`,
    ``t0 + T`` for :class:`MinJerk`, the last time for :class:`Waypoints` and ``math.inf``
    for periodic ones.
    """

    @property
    def duration(self) -> float: ...

    def sample(self, t: float) -> Sample: ...


def plane_basis(axis: str) -> tuple[Array, Array, Array]:
    """(e1, e2, n): in-plane unit vectors and the normal for a world axis "x", "y" or "z".

    (e1, e2, n) is right-handed: z → (x, y, z), x → (y, z, x), y → (z, x, y).
    """
    if axis not in _BASIS:
        raise InvalidInput("trajectory.axis", f"unknown axis {axis!r}; use x, y or z")
    i, j, k = _BASIS[axis]
    eye = np.eye(3)
    return eye[i].copy(), eye[j].copy(), eye[k].copy()


def min_jerk_profile(tau: float) -> tuple[float, float]:
    """(s, ds/dτ) of the minimum-jerk time scaling at normalised time τ, clamped to [0, 1].

    ``s(τ) = 10τ³ − 15τ⁴ + 6τ⁵``, ``s'(τ) = 30τ² − 60τ³ + 30τ⁴ = 30τ²(1 − τ)²``;
    s(0) = 0, s(1) = 1, and s', s'' vanish at both ends.
    """
    u = min(max(tau, 0.0), 1.0)
    s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
    ds = 30.0 * u * u * (1.0 - u) * (1.0 - u)
    return s, ds


def _time(t: float) -> float:
    x = float(t)
    if not math.isfinite(x):
        raise InvalidInput("t", f"time must be finite, got {t!r}")
    return x


def _finite(value: Any, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(name, f"not a number: {value!r}") from None
    if not math.isfinite(x):
        raise InvalidInput(name, f"must be finite, got {value!r}")
    return x


def _sample(R: Array, p: Array, v: Array, w: Array) -> Sample:
    T = np.empty((4, 4))
    T[:3, :3] = R
    T[:3, 3] = p
    T[3] = (0.0, 0.0, 0.0, 1.0)
    return Sample(T, np.concatenate((v, w)))


_ZERO3 = np.zeros(3)


class Hold:
    """A constant pose: ``T_d(t) = T``, twist 0. ``duration`` = 0."""

    duration: float = 0.0

    def __init__(self, pose: Any) -> None:
        self.pose = check_pose(pose, "trajectory.pose").copy()

    def sample(self, t: float) -> Sample:
        """The held pose and a zero twist, at any finite t (s)."""
        _time(t)
        return Sample(self.pose.copy(), np.zeros(6))

    def __repr__(self) -> str:
        return f"Hold(p={self.pose[:3, 3].tolist()})"


class ConstantTwist:
    """A pose moving at a constant world-aligned twist ``(v, ω)`` (m/s, rad/s) from ``t0`` (s)
    for ``duration`` s (None: for ever), at rest before and after:

        p(t) = p0 + v τ,    R(t) = exp([ω] τ) R0,    τ = clip(t − t0, 0, duration),

    and the twist is (v, ω) for t0 ≤ t < t0 + duration, 0 otherwise. (How a moving obstacle
    of a run moves, and how the service predicts one between updates.)
    """

    def __init__(self, start: Any, twist: Any, t0: float = 0.0, duration: float | None = None) -> None:
        self.start = check_pose(start, "trajectory.start").copy()
        self.twist = finite_array(twist, (6,), "trajectory.twist").copy()
        self.t0 = _finite(t0, "trajectory.t0")
        #: How long it moves (s; inf: for ever).
        self.motion_time = math.inf if duration is None else positive(duration, "trajectory.duration")

    @property
    def duration(self) -> float:
        """When the motion ends, s from t = 0 (inf without a duration)."""
        return self.t0 + self.motion_time

    def sample(self, t: float) -> Sample:
        """The pose at time t (s) and its world-aligned twist."""
        t = _time(t)
        tau = min(max(t - self.t0, 0.0), self.motion_time)
        moving = self.t0 <= t < self.t0 + self.motion_time
        R = se3.so3_exp(self.twist[3:] * tau) @ self.start[:3, :3]
        p = self.start[:3, 3] + self.twist[:3] * tau
        return Sample(se3.make_pose(R, p), self.twist.copy() if moving else np.zeros(6))

    def __repr__(self) -> str:
        return f"ConstantTwist(p0={self.start[:3, 3].tolist()}, twist={self.twist.tolist()})"


class MinJerk:
    """Minimum-jerk point-to-point motion from ``start`` to ``goal`` in ``motion_time`` s.

    With τ = (t − t0)/T clamped to [0, 1], s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (:func:`min_jerk_profile`)
    and ṡ = s'(τ)/T (1/s):

        p(t) = p0 + s (p1 − p0),           ṗ(t) = ṡ (p1 − p0)                 (m, m/s)
        R(t) = R0 exp(s [ω01]),            ω(t) = ṡ R0 ω01    (world, rad/s)

    with ``ω01 = log(R0ᵀ R1)^∨`` (rad, in the start frame; R0 ω01 is the same axis in world and
    is left fixed by exp(s[ω01])). Constant at the start for t ≤ t0 and at the goal for
    t ≥ t0 + T; velocity and acceleration are zero at both ends.

    ``duration`` (the :class:`Trajectory` end time) is ``t0 + T``; the constructor's
    ``duration`` argument is T, kept as :attr:`motion_time`.
    """

    def __init__(self, start: Any, goal: Any, duration: float, t0: float = 0.0) -> None:
        self.start = check_pose(start, "trajectory.start").copy()
        self.goal = check_pose(goal, "trajectory.goal").copy()
        self.motion_time = positive(duration, "trajectory.duration")
        self.t0 = _finite(t0, "trajectory.t0")
        self._R0 = self.start[:3, :3].copy()
        self._p0 = self.start[:3, 3].copy()
        self._dp = self.goal[:3, 3] - self._p0
        self._w01 = se3.so3_log(self._R0.T @ self.goal[:3, :3])
        self._w01_world = self._R0 @ self._w01

    @property
    def duration(self) -> float:
        """End time t0 + T (s)."""
        return self.t0 + self.motion_time

    def sample(self, t: float) -> Sample:
        """Pose and world-aligned twist at t (s)."""
        x = _time(t)
        # compare times, not τ: (t0 + T − t0)/T may round below 1
        tau = 0.0 if x <= self.t0 else 1.0 if x >= self.duration else (x - self.t0) / self.motion_time
        s, ds = min_jerk_profile(tau)
        sdot = ds / self.motion_time
        R = self._R0 @ se3.so3_exp(s * self._w01)
        return _sample(R, self._p0 + s * self._dp, sdot * self._dp, sdot * self._w01_world)

    def __repr__(self) -> str:
        return (
            f"MinJerk(p0={self._p0.tolist()}, p1={self.goal[:3, 3].tolist()}, "
            f"T={self.motion_time}, t0={self.t0})"
        )


class Circle:
    """The frame origin on a circle, orientation held at the centre pose's rotation.

    With φ = 2π t / period (rad) and (e1, e2) the plane basis of ``axis`` (:func:`plane_basis`):

        p(t) = c + r (cos φ e1 + sin φ e2),     ṗ(t) = r φ̇ (−sin φ e1 + cos φ e2),   ω = 0

    φ̇ = 2π/period (rad/s), speed |ṗ| = 2π r / period (m/s). At t = 0 the point is c + r e1.
    ``duration`` = inf. Use :meth:`through` to start at a given pose.
    """

    duration: float = math.inf

    def __init__(self, center: Any, radius: float, period: float, axis: Axis = "z") -> None:
        self.center = check_pose(center, "trajectory.center").copy()
        self.radius = positive(radius, "trajectory.radius")
        self.period = positive(period, "trajectory.period")
        self.axis = axis
        self._e1, self._e2, _ = plane_basis(axis)
        self._rate = 2.0 * math.pi / self.period

    @classmethod
    def through(cls, start_pose: Any, radius: float, period: float, axis: Axis = "z") -> Circle:
        """The circle that is at ``start_pose`` at t = 0: centred at p_start − r e1.

        The first sample equals ``start_pose`` (position and rotation), so a run can start from
        the current tcp without a jump in position.
        """
        T = check_pose(start_pose, "trajectory.start").copy()
        e1, _, _ = plane_basis(axis)
        T[:3, 3] -= positive(radius, "trajectory.radius") * e1
        return cls(T, radius, period, axis)

    @property
    def speed(self) -> float:
        """Constant speed of the origin, 2π r / period (m/s)."""
        return self.radius * self._rate

    def sample(self, t: float) -> Sample:
        """Pose and world-aligned twist at t (s)."""
        phi = self._rate * _time(t)
        c, s = math.cos(phi), math.sin(phi)
        r = self.radius
        p = self.center[:3, 3] + r * (c * self._e1 + s * self._e2)
        v = (r * self._rate) * (-s * self._e1 + c * self._e2)
        return _sample(self.center[:3, :3], p, v, _ZERO3)

    def __repr__(self) -> str:
        return (
            f"Circle(c={self.center[:3, 3].tolist()}, r={self.radius}, "
            f"period={self.period}, axis={self.axis!r})"
        )


class FigureEight:
    """A figure eight (1:2 Lissajous, lemniscate of Gerono), orientation held at the centre's.

    With φ = 2π t / period (rad), A = ``amplitude`` (m) and (e1, e2) the plane basis of ``axis``:

        p(t) = c + A sin φ e1 + (A/2) sin 2φ e2
        ṗ(t) = A φ̇ (cos φ e1 + cos 2φ e2),        ω = 0

    The figure spans ±A along e1 and ±A/2 along e2 and crosses itself at the centre, where it
    is at t = 0 (heading (e1 + e2)/√2 at speed √2 A φ̇). ``duration`` = inf.
    """

    duration: float = math.inf

    def __init__(self, center: Any, amplitude: float, period: float, axis: Axis = "z") -> None:
        self.center = check_pose(center, "trajectory.center").copy()
        self.amplitude = positive(amplitude, "trajectory.amplitude")
        self.period = positive(period, "trajectory.period")
        self.axis = axis
        self._e1, self._e2, _ = plane_basis(axis)
        self._rate = 2.0 * math.pi / self.period

    @classmethod
    def through(cls, start_pose: Any, amplitude: float, period: float, axis: Axis = "z") -> FigureEight:
        """The figure eight that is at ``start_pose`` at t = 0 (its crossing point)."""
        return cls(start_pose, amplitude, period, axis)

    def sample(self, t: float) -> Sample:
        """Pose and world-aligned twist at t (s)."""
        phi = self._rate * _time(t)
        A = self.amplitude
        p = self.center[:3, 3] + A * math.sin(phi) * self._e1 + 0.5 * A * math.sin(2.0 * phi) * self._e2
        v = (A * self._rate) * (math.cos(phi) * self._e1 + math.cos(2.0 * phi) * self._e2)
        return _sample(self.center[:3, :3], p, v, _ZERO3)

    def __repr__(self) -> str:
        return (
            f"FigureEight(c={self.center[:3, 3].tolist()}, A={self.amplitude}, "
            f"period={self.period}, axis={self.axis!r})"
        )


@dataclass(frozen=True)
class _Rows:
    times: Array
    positions: Array
    quaternions: Array
    lines: tuple[int, ...] = field(default=())


def _check_rows(rows: _Rows, fld: str) -> Array:
    """Validate waypoint rows; return the normalised quaternions. Errors name CSV lines if known."""

    def where(k: int) -> str:
        return f"line {rows.lines[k]}" if rows.lines else f"waypoint {k}"

    n = rows.times.shape[0]
    if n < 2:
        raise InvalidInput(fld, f"needs at least 2 waypoints, got {n}")
    for k in range(1, n):
        if not rows.times[k] > rows.times[k - 1]:
            raise InvalidInput(
                fld,
                f"{where(k)}: time t={float(rows.times[k])!r} is not greater than the previous "
                f"t={float(rows.times[k - 1])!r} (times must be strictly increasing)",
            )
    norms = np.linalg.norm(rows.quaternions, axis=1)
    for k in range(n):
        if abs(norms[k] - 1.0) > QUATERNION_TOL:
            raise InvalidInput(
                fld,
                f"{where(k)}: quaternion (qw, qx, qy, qz) has norm {norms[k]:.6g}, not 1 "
                f"(tolerance {QUATERNION_TOL:g})",
            )
    return np.asarray(rows.quaternions / norms[:, None], dtype=np.float64)


@dataclass(frozen=True)
class CsvTable:
    """A numeric CSV file: its header, one row of finite floats per data line, the line numbers."""

    header: tuple[str, ...]
    values: Array
    lines: tuple[int, ...]

    def column_array(self, names: Sequence[str]) -> Array:
        """The columns ``names`` (in that order) as an (n_rows, len(names)) array."""
        idx = [self.header.index(c) for c in names]
        return np.asarray(self.values[:, idx], dtype=np.float64)


def read_csv_table(path: Path, fld: str, check_header: Any, expected: str) -> CsvTable:
    """Read a numeric CSV file: a header line, then ≥ 2 rows of finite numbers.

    Blank lines and lines starting with ``#`` are skipped. ``check_header(header)`` returns
    a list of problems with the header (empty if it is fine); a repeated column is always one.
    ``expected`` describes a valid header for the messages (e.g. ``"the columns t,x,y"``).
    Every error is :class:`~qpkin.errors.InvalidInput` on ``fld`` naming the file and the line:
    unreadable or empty file, bad header, wrong number of values, non-numeric or non-finite
    value, fewer than 2 data rows.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InvalidInput(fld, f"cannot read {p}: {reason}") from None
    header: list[str] | None = None
    header_line = 0
    values: list[list[float]] = []
    lines: list[int] = []
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row]
        if not cells or all(c == "" for c in cells) or cells[0].startswith("#"):
            continue
        if header is None:
            header, header_line = cells, lineno
            dup = sorted({c for c in header if header.count(c) > 1})
            problems = list(check_header(header)) + ([f"repeated column(s) {', '.join(dup)}"] if dup else [])
            if problems:
                raise InvalidInput(
                    fld, f"{p}: line {lineno} (header): {'; '.join(problems)}; expected {expected}"
                )
            continue
        if len(cells) != len(header):
            raise InvalidInput(fld, f"{p}: line {lineno}: {len(cells)} values, expected {len(header)}")
        rec: list[float] = []
        for name, cell in zip(header, cells, strict=True):
            try:
                x = float(cell)
            except ValueError:
                raise InvalidInput(
                    fld, f"{p}: line {lineno}: column {name}: not a number: {cell!r}"
                ) from None
            if not math.isfinite(x):
                raise InvalidInput(fld, f"{p}: line {lineno}: column {name}: {cell!r} is not finite")
            rec.append(x)
        values.append(rec)
        lines.append(lineno)
    if header is None:
        raise InvalidInput(fld, f"{p}: empty file; expected the header: {expected}")
    if len(values) < 2:
        raise InvalidInput(
            fld,
            f"{p}: needs at least 2 data rows after the header (line {header_line}), got {len(values)}",
        )
    return CsvTable(tuple(header), np.array(values, dtype=np.float64), tuple(lines))


class Waypoints:
    """A smooth path through timed waypoints.

    Position: ``scipy.interpolate.CubicSpline`` per axis with clamped ends (ṗ = 0 at the first
    and last time), C². Orientation: ``scipy.spatial.transform.RotationSpline`` (C², natural
    end conditions). Its ``angular_rate`` is the *body* rate ω_b = Rᵀω (checked against finite
    differences); the sample returns the world rate ω = R ω_b.

    ``quaternions`` are (qw, qx, qy, qz), scalar first, unit within :data:`QUATERNION_TOL`
    (normalised here). Outside [t_first, t_last] the sample holds the end pose with zero twist.
    Caveat: the rotation spline's rate at the ends is not forced to zero, so ω jumps to 0 at
    t_last (and from 0 at t_first) unless the data makes it vanish (e.g. repeated orientations
    at the ends). ``duration`` = t_last.
    """

    def __init__(self, times: Any, positions: Any, quaternions: Any) -> None:
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1:
            raise InvalidInput("trajectory.times", f"expected a 1-D array, got shape {t.shape}")
        n = t.shape[0]
        rows = _Rows(
            finite_array(t, (n,), "trajectory.times"),
            finite_array(positions, (n, 3), "trajectory.positions"),
            finite_array(quaternions, (n, 4), "trajectory.quaternions"),
        )
        self._init(rows, "trajectory.waypoints")

    def _init(self, rows: _Rows, fld: str) -> None:
        quats = _check_rows(rows, fld)
        self.times = rows.times.copy()
        self.positions = rows.positions.copy()
        self.quaternions = quats
        from scipy.interpolate import CubicSpline  # here: scipy only for a trajectory that needs it
        from scipy.spatial.transform import Rotation, RotationSpline

        self._pos = CubicSpline(self.times, self.positions, axis=0, bc_type="clamped")
        self._rot = RotationSpline(self.times, Rotation.from_quat(quats, scalar_first=True))

    @classmethod
    def from_csv(cls, path: str | Path) -> Waypoints:
        """Read waypoints from a CSV file with the header ``t,x,y,z,qw,qx,qy,qz``.

        Columns may come in any order; blank lines and lines starting with ``#`` are skipped.
        Units: t in s, x/y/z in m, the quaternion dimensionless (scalar first). Errors are
        :class:`~qpkin.errors.InvalidInput` with field ``"trajectory.csv"`` and the line number:
        missing or unknown column, wrong number of values, non-numeric or non-finite value,
        non-increasing time, non-unit quaternion, fewer than 2 rows.
        """
        fld = "trajectory.csv"
        p = Path(path)

        def check_header(header: list[str]) -> list[str]:
            missing = [c for c in CSV_COLUMNS if c not in header]
            unknown = [c for c in header if c not in CSV_COLUMNS]
            problems = []
            if missing:
                problems.append(f"missing column(s) {', '.join(missing)}")
            if unknown:
                problems.append(f"unknown column(s) {', '.join(repr(c) for c in unknown)}")
            return problems

        table = read_csv_table(p, fld, check_header, f"the columns {','.join(CSV_COLUMNS)}")
        a = table.column_array(CSV_COLUMNS)
        rows = _Rows(a[:, 0].copy(), a[:, 1:4].copy(), a[:, 4:8].copy(), table.lines)
        out = cls.__new__(cls)
        try:
            out._init(rows, fld)
        except InvalidInput as exc:
            raise InvalidInput(fld, f"{p}: {exc.problem}") from None
        return out

    @property
    def duration(self) -> float:
        """Time of the last waypoint (s)."""
        return float(self.times[-1])

    def sample(self, t: float) -> Sample:
        """Pose and world-aligned twist at t (s); clamped to the end poses outside the range."""
        x = _time(t)
        lo, hi = float(self.times[0]), float(self.times[-1])
        if x <= lo or x >= hi:
            k = 0 if x <= lo else -1
            from scipy.spatial.transform import Rotation

            R = Rotation.from_quat(self.quaternions[k], scalar_first=True).as_matrix()
            return _sample(R, self.positions[k], _ZERO3, _ZERO3)
        p = np.asarray(self._pos(x), dtype=np.float64)
        v = np.asarray(self._pos(x, 1), dtype=np.float64)
        R = np.asarray(self._rot(x).as_matrix(), dtype=np.float64)
        w_body = np.asarray(self._rot(x, 1), dtype=np.float64)
        return _sample(R, p, v, R @ w_body)

    def __repr__(self) -> str:
        return f"Waypoints(n={self.times.shape[0]}, t=[{self.times[0]}, {self.times[-1]}])"
