"""Limits on θ̇ for one tick: joint position (with damper and braking), velocity, acceleration,
and Cartesian frame speed; combined deterministically by :func:`combine`."""

from .base import Box, Inequalities, Limit, TickState
from .combine import Bounds, combine
from .frame_speed import FrameSpeedLimit
from .position import JointPositionLimit, braking_speed
from .velocity import JointAccelerationLimit, JointVelocityLimit

__all__ = [
    "Bounds",
    "Box",
    "FrameSpeedLimit",
    "Inequalities",
    "JointAccelerationLimit",
    "JointPositionLimit",
    "JointVelocityLimit",
    "Limit",
    "TickState",
    "braking_speed",
    "combine",
]
