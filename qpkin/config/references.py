"""References that drive one task over time during a run: a trajectory plus the glue to the task.

A :class:`Reference` knows which task it drives and turns ``trajectory.sample(t)`` into that
task's ``set_target`` keys with the task class's own conversion: a Cartesian sample through
:meth:`~qpkin.tasks.PoseReferenced.target_from_sample` (e.g. frame: ``pose``, ``twist``,
``twist_frame="world"``; position: ``position``, ``velocity``), a joint sample through
:meth:`~qpkin.tasks.JointReferenced.target_from_joints` (posture: ``q``, ``qdot``).

With ``feedforward: false`` the twist/velocity sent is zero, so only the gain K acts.

Two trajectory kinds live here because they are specific to runs: :class:`MinJerkSequence`
(min-jerk segments that stop at each corner, e.g. a square) and :class:`JointSine` (a posture
target that oscillates).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import se3
from ..controller import Controller
from ..errors import InvalidInput
from ..tasks import KINDS, JointReferenced, PoseReferenced
from ..trajectory import MinJerk, Sample, Trajectory

Array = NDArray[np.float64]


class MinJerkSequence:
    """Min-jerk segments through corners (m, world), orientation held; stops at each corner.

    Segment k goes from corner k−1 (corner −1 = the start) to corner k in ``segment_duration``
    s, then dwells ``dwell`` s. With ``repeat`` the sequence starts over from the last corner
    back to the first (a closed polygon repeats); otherwise the last corner is held.
    """

    def __init__(
        self,
        start: Array,
        corners: Sequence[Array],
        segment_duration: float,
        dwell: float = 0.0,
        repeat: bool = False,
    ) -> None:
        self.start = np.array(start, dtype=np.float64)
        self.corners = [np.asarray(c, dtype=np.float64) for c in corners]
        self.segment_duration = float(segment_duration)
        self.dwell = float(dwell)
        self.repeat = bool(repeat)
        self._slot = self.segment_duration + self.dwell
        R = self.start[:3, :3]

        def pose(p: Array) -> Array:
            return se3.make_pose(R, p)

        points = [self.start[:3, 3], *self.corners]
        self._segments = [
            MinJerk(pose(points[k]), pose(points[k + 1]), self.segment_duration)
            for k in range(len(self.corners))
        ]
        # when repeating: last corner → first corner, then around again
        n = len(self.corners)
        self._loop = [MinJerk(pose(self.corners[-1]), pose(self.corners[0]), self.segment_duration)]
        self._loop += [
            MinJerk(pose(self.corners[k - 1]), pose(self.corners[k]), self.segment_duration)
            for k in range(1, n)
        ]

    @property
    def duration(self) -> float:
        """End time in s (inf when repeating)."""
        return math.inf if self.repeat else self._slot * len(self._segments)

    def sample(self, t: float) -> Sample:
        """Pose and world-aligned twist at t (s)."""
        t = max(float(t), 0.0)
        k = int(t // self._slot)
        local = t - k * self._slot
        if k < len(self._segments):
            seg = self._segments[k]
        elif self.repeat:
            seg = self._loop[(k - len(self._segments)) % len(self._loop)]
        else:
            return self._segments[-1].sample(self.segment_duration)
        return seg.sample(min(local, self.segment_duration))


@dataclass(frozen=True)
class JointSample:
    """A posture reference at one instant: θ_d (rad) and θ̇_d (rad/s) on the task joints."""

    q: Array
    qdot: Array


class JointSine:
    """θ_d(t) = θ0 + A ⊙ sin(2π t / period) on selected entries (A = 0 elsewhere).

    θ̇_d(t) = A ⊙ (2π/period) cos(2π t / period). Units: rad, rad/s, s.
    """

    duration = math.inf

    def __init__(self, q0: Array, amplitude: Array, period: float) -> None:
        self.q0 = np.array(q0, dtype=np.float64)
        self.amplitude = np.array(amplitude, dtype=np.float64)
        self.period = float(period)
        self._rate = 2.0 * math.pi / self.period

    def sample(self, t: float) -> JointSample:
        """θ_d and θ̇_d at t (s)."""
        phi = self._rate * float(t)
        return JointSample(
            self.q0 + self.amplitude * math.sin(phi),
            self.amplitude * (self._rate * math.cos(phi)),
        )


class Reference:
    """Drives task ``task`` of kind ``task_kind`` with ``trajectory`` (see the module docstring)."""

    def __init__(
        self,
        task: str,
        task_kind: str,
        trajectory: Trajectory | JointSine,
        feedforward: bool = True,
    ) -> None:
        self.task = task
        self.task_kind = task_kind
        self.trajectory = trajectory
        self.feedforward = feedforward
        self._cls = KINDS.get(task_kind)

    def targets(self, t: float) -> dict[str, Any]:
        """The ``set_target`` keys for the task at time t (s)."""
        s = self.trajectory.sample(t)
        ff = 1.0 if self.feedforward else 0.0
        cls = self._cls
        if isinstance(s, JointSample):
            if not issubclass(cls, JointReferenced):
                raise InvalidInput("trajectory.kind", f"a {self.task_kind} task takes no joint trajectory")
            return cls.target_from_joints(s.q, ff * s.qdot)
        if not issubclass(cls, PoseReferenced):
            raise InvalidInput("trajectory.kind", f"a {self.task_kind} task takes no Cartesian trajectory")
        return cls.target_from_sample(s.pose, ff * s.twist)

    def apply(self, controller: Controller, t: float) -> dict[str, Any]:
        """Set the task's target for time t (s); returns the keys sent."""
        target = self.targets(t)
        controller.set_target(self.task, **target)
        return target
