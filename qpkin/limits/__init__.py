"""Limits on θ̇ for one tick: joint position (with damper and braking), velocity, acceleration,
Cartesian frame speed, collision avoidance and workspace; combined deterministically by :func:`combine`.

Every kind is registered in :data:`KINDS` by its class decorator :func:`register`, which a
limit defined outside qpkin uses the same way (docs/extending.md).
"""

from .base import KINDS, Box, BoxLimit, Inequalities, InequalityLimit, Limit, TickState, register
from .combine import Bounds, LimitSet, combine

# isort: off
# The import order is the registration order, the order in which kinds are listed.
from .position import JointPositionLimit, braking_speed
from .velocity import JointAccelerationLimit, JointVelocityLimit
from .frame_speed import FrameSpeedLimit
from .collision import CollisionAvoidanceLimit, SceneLimit
from .workspace import WorkspaceHalfSpaceLimit, WorkspaceLimit

# isort: on

__all__ = [
    "KINDS",
    "Bounds",
    "Box",
    "BoxLimit",
    "CollisionAvoidanceLimit",
    "FrameSpeedLimit",
    "Inequalities",
    "InequalityLimit",
    "JointAccelerationLimit",
    "JointPositionLimit",
    "JointVelocityLimit",
    "Limit",
    "LimitSet",
    "SceneLimit",
    "TickState",
    "WorkspaceHalfSpaceLimit",
    "WorkspaceLimit",
    "braking_speed",
    "combine",
    "register",
]
