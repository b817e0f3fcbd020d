"""Shared pieces of the peer benchmark: robot files, scenarios, the adapter interface, statistics.

Every library in the comparison sits behind one small interface (:class:`Adapter`):

- ``setup(robot, scenario)``: load the robot from the *same* chain (MJCF for the MuJoCo-based
  libraries, its URDF twin for the Pinocchio-based ones), build the tasks and limits of the
  scenario, set the static targets, start at ``scenario.q0``;
- ``tick(k) -> qdot``: one control tick at time t = k·dt: update the moving targets from the
  scenario's precomputed trajectory, solve, integrate (ideal integrator plant:
  q ← q + θ̇ Δt), and return θ̇ in rad/s;
- ``q()``: the joint positions after the last tick, in ``robot.joints`` order (rad);
- ``tcp_pose(frame)``: the library's own forward kinematics of a frame at ``q()`` (4×4).

The trajectories are precomputed (4×4 poses and world-aligned twists (v, ω) per tick) so that
computing the circle is not part of anyone's tick; converting a 4×4 into the library's own pose
type *is* (a user of that library has to do it).

Units: m, rad, s; times in the results are µs.
"""

from __future__ import annotations

import math
import os
import platform
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = Path(__file__).resolve().parent / "results"
README = Path(__file__).resolve().parent / "README.md"

#: The libraries compared, in report order (qpkin first).
LIBRARIES = ("qpkin", "mink", "pink", "placo")
#: Distribution names, for version reporting.
DISTRIBUTIONS = {
    "qpkin": "qpkin",
    "mink": "mink",
    "pink": "pin-pink",
    "placo": "placo",
    "pinocchio": "pin",
    "mujoco": "mujoco",
    "numpy": "numpy",
    "daqp": "daqp",
    "proxsuite": "proxsuite",
    "osqp": "osqp",
    "quadprog": "quadprog",
    "qpsolvers": "qpsolvers",
}


# ---------------------------------------------------------------------------- robot files
@dataclass(frozen=True)
class RobotFiles:
    """One kinematic chain in two formats.

    ``mjcf`` is read by qpkin and mink (MuJoCo), ``urdf`` by pink and placo (Pinocchio). They
    describe the same chain; :mod:`benchmarks.fk_check` proves it before every benchmark.
    ``joints`` is the order of q everywhere in the harness; ``frames`` are the frames the
    scenarios use (MJCF sites, URDF links of the same name).
    """

    name: str
    mjcf: Path
    urdf: Path
    joints: tuple[str, ...]
    frames: tuple[str, ...]
    q_home: Array
    q_min: Array
    q_max: Array
    v_max: Array

    @property
    def n(self) -> int:
        return len(self.joints)


def robot_files(name: str, mjcf: Path, urdf: Path, frames: Sequence[str]) -> RobotFiles:
    """Describe a chain from its files; limits and home are read by qpkin from the MJCF."""
    import qpkin

    robot = qpkin.Robot.load(mjcf)
    return RobotFiles(
        name=name,
        mjcf=Path(mjcf),
        urdf=Path(urdf),
        joints=tuple(robot.joint_names),
        frames=tuple(frames),
        q_home=robot.q_home.copy(),
        q_min=robot.q_min.copy(),
        q_max=robot.q_max.copy(),
        v_max=robot.v_max.copy(),
    )


def builtin_files(name: str) -> RobotFiles:
    """A qpkin builtin robot (``panda``, ``iiwa14``, ``ur5e``, ``planar3r``)."""
    from qpkin.robot import builtin_model_path

    return robot_files(
        name,
        builtin_model_path(name, "xml"),
        builtin_model_path(name, "urdf"),
        ("tcp", "elbow"),
    )


# ---------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class FrameTarget:
    """The target of one frame task: a pose per tick and its world-aligned twist (v, ω).

    ``poses[k]`` and ``twists[k]`` hold at t = k·dt, k = 0 … n_ticks. A static target
    (``moving=False``) is set once at setup and never again.
    """

    frame: str
    poses: Array
    twists: Array
    moving: bool


@dataclass(frozen=True)
class PostureSpec:
    """A posture task: target q (rad), gain (1/s), weight, and whether it is a null-space level.

    ``null_space=True``: qpkin puts it at priority 1 (strict hierarchy); placo makes the frame
    tasks hard and the posture soft; mink and pink, which have one weighted level only, keep
    it weighted (their usual way of writing a "null-space" posture).
    """

    q: Array
    gain: float
    weight: float
    null_space: bool = False


@dataclass(frozen=True)
class Scenario:
    """One benchmark problem, identical for every library.

    Frame tasks: body SE(3) error (qpkin ``error="body"``; mink/pink use the same right-minus
    error), gain ``gain`` K in 1/s, weight (position, orientation). Limits: joint position
    (velocity damper / configuration-limit gain ``position_limit_gain``, margin 0) and joint
    velocity (the model's v_max). Tikhonov damping ``damping`` on θ̇.
    """

    name: str
    title: str
    robot: RobotFiles
    dt: float
    n_ticks: int
    q0: Array
    frames: tuple[FrameTarget, ...]
    gain: float
    frame_weight: tuple[float, float] = (1.0, 1.0)
    posture: PostureSpec | None = None
    position_limit_gain: float = 0.95
    velocity_limits: bool = True
    damping: float = 1e-6
    settle_ticks: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def alpha(self) -> float:
        """The per-tick gain α = K·Δt of mink/pink (their task dynamics J Δq = −α e)."""
        return self.gain * self.dt

    @property
    def tracked(self) -> FrameTarget:
        """The frame whose tracking error is reported: the first moving target."""
        return next(f for f in self.frames if f.moving)


# ---------------------------------------------------------------------------- adapters
class Adapter(Protocol):
    """One library behind the benchmark interface (module docstring)."""

    library: str
    label: str

    def setup(self, robot: RobotFiles, scenario: Scenario) -> None: ...

    def tick(self, k: int) -> Array: ...

    def q(self) -> Array: ...

    def tcp_pose(self, frame: str | None = None) -> Array: ...

    def split(self) -> dict[str, float] | None: ...

    def describe(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Variant:
    """A named configuration of one adapter (e.g. qpkin with proxqp, without feedforward)."""

    label: str
    library: str
    options: dict[str, Any] = field(default_factory=dict)

    def make(self) -> Adapter:
        from benchmarks.peers import make_adapter

        return make_adapter(self.library, self.label, **self.options)


# ---------------------------------------------------------------------------- statistics
def summarize_ns(samples: Sequence[int]) -> dict[str, float]:
    """median, p99, mean, min (µs) of per-tick times given in ns."""
    if not samples:
        return {"n": 0, "median_us": math.nan, "p99_us": math.nan, "mean_us": math.nan,
                "min_us": math.nan}
    a = np.asarray(samples, dtype=np.float64) * 1e-3
    return {
        "n": int(a.size),
        "median_us": float(np.median(a)),
        "p99_us": float(np.percentile(a, 99)),
        "mean_us": float(a.mean()),
        "min_us": float(a.min()),
    }


def rotation_angle(R: Array) -> float:
    """Angle (rad) of a rotation matrix, robust near 0 and π."""
    c = 0.5 * (float(np.trace(R)) - 1.0)
    s = 0.5 * float(np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]))
    return math.atan2(s, c)


def tracking_errors(poses: Array, targets: Array) -> dict[str, float]:
    """RMS and max position error (mm) and max orientation error (mrad) over paired poses."""
    if len(poses) == 0:
        return {"pos_rms_mm": math.nan, "pos_max_mm": math.nan, "rot_rms_mrad": math.nan,
                "rot_max_mrad": math.nan}
    dp = np.linalg.norm(poses[:, :3, 3] - targets[:, :3, 3], axis=1)
    rot = np.array([rotation_angle(T[:3, :3].T @ Td[:3, :3]) for T, Td in zip(poses, targets, strict=True)])
    return {
        "pos_rms_mm": float(np.sqrt(np.mean(dp**2)) * 1e3),
        "pos_max_mm": float(dp.max() * 1e3),
        "rot_rms_mrad": float(np.sqrt(np.mean(rot**2)) * 1e3),
        "rot_max_mrad": float(rot.max() * 1e3),
    }


# ---------------------------------------------------------------------------- machine
def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (or platform.processor())."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def versions() -> dict[str, str | None]:
    """Installed versions of the compared libraries and what they build on."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for key, dist in DISTRIBUTIONS.items():
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    return out


def machine() -> dict[str, Any]:
    """What the numbers were measured on: absolute times hold for this machine only."""
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count() or 0
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "cores_usable": affinity,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "python_impl": platform.python_implementation(),
        "loadavg_at_start": [round(x, 2) for x in load],
        "versions": versions(),
    }


def installed(library: str) -> bool:
    """True when ``library`` (qpkin, mink, pink, placo) can be imported."""
    import importlib.util

    module = {"pink": "pink", "placo": "placo", "mink": "mink", "qpkin": "qpkin"}[library]
    return importlib.util.find_spec(module) is not None
