"""The moving obstacles of a ``qpkin run``: the ``motion`` of an entry of ``obstacles:`` (the
obstacles themselves are built by :func:`qpkin.config.build.build_obstacles`).

A ``motion`` makes an obstacle move during a run: every tick (t = k Δt) the runner calls
:meth:`ObstacleMotion.apply`, which sets the obstacle's pose and its **world-aligned** twist
(ṗ, ω) (m/s, rad/s) with ``Controller.set_obstacle(..., twist_frame="world")``, so the
collision limit sees the obstacle's own velocity over the step. Two kinds:

- ``twist`` (:class:`qpkin.trajectory.ConstantTwist`): p(t) = p0 + v τ, R(t) = exp([ω] τ) R0 with
  τ = clip(t − t0, 0, duration); the twist is (v, ω) while it moves and 0 otherwise;
- ``waypoints``: :class:`qpkin.trajectory.Waypoints`, a clamped cubic spline through the pose at
  t = 0 and the listed points, holding the last one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..controller import Controller
from ..trajectory import ConstantTwist, Sample, Trajectory, Waypoints
from . import models as m
from .build import obstacle_pose, rotation_of

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ObstacleMotion:
    """Moves obstacle ``name`` along ``trajectory`` during a run."""

    name: str
    trajectory: Trajectory

    def sample(self, t: float) -> Sample:
        """The obstacle's pose (4×4, m) and world-aligned twist at time t (s)."""
        return self.trajectory.sample(t)

    def apply(self, controller: Controller, t: float) -> Sample:
        """Set the obstacle's pose and twist for time t (s); returns the sample sent."""
        s = self.sample(t)
        controller.set_obstacle(self.name, pose=s.pose, twist=s.twist, twist_frame="world")
        return s


def build_motion(spec: m.ObstacleSpec) -> ObstacleMotion | None:
    """The motion of one obstacle (None when it has none)."""
    mo = spec.motion
    if mo is None:
        return None
    start = obstacle_pose(spec)
    if isinstance(mo, m.TwistMotionSpec):
        return ObstacleMotion(spec.name, ConstantTwist(start, mo.twist, mo.t0, mo.duration))
    R0 = start[:3, :3]
    from scipy.spatial.transform import Rotation  # here: scipy only for waypoint motions

    q0 = Rotation.from_matrix(R0).as_quat(scalar_first=True)
    quats = [q0] + [
        Rotation.from_matrix(rotation_of(pt, R0)).as_quat(scalar_first=True)
        if (pt.quaternion is not None or pt.rpy is not None)
        else q0
        for pt in mo.points
    ]
    times = [0.0] + [pt.t for pt in mo.points]
    positions = [start[:3, 3]] + [np.asarray(pt.position) for pt in mo.points]
    return ObstacleMotion(spec.name, Waypoints(times, positions, quats))


def build_motions(cfg: m.ConfigBase) -> list[ObstacleMotion]:
    """The motions of the moving obstacles, in order."""
    return [mo for o in cfg.obstacles if (mo := build_motion(o)) is not None]
