"""Task kinds. Each turns an error e, a Jacobian A and a feedforward ẋ_ff into rows
A θ̇ ≈ ẋ_ff + K e at its priority level (see :mod:`qpkin.tasks.base`).

Every kind is registered in :data:`KINDS` by its class decorator :func:`register`, which a
task defined outside qpkin uses the same way (docs/extending.md).
"""

from .base import KINDS, ErrorPart, JointReferenced, PoseReferenced, Task, TaskRows, register

# isort: off
# The import order is the registration order, the order in which kinds are listed.
from .frame import FrameTask, OrientationTask, PositionTask
from .posture import PostureTask
from .relative import RelativeFrameTask
from .nullspace import JointLimitCenteringTask, ManipulabilityTask
from .damping import DampingTask
from .pointing import AxisAlignTask, LookAtTask

# isort: on

__all__ = [
    "KINDS",
    "AxisAlignTask",
    "DampingTask",
    "ErrorPart",
    "FrameTask",
    "JointLimitCenteringTask",
    "JointReferenced",
    "LookAtTask",
    "ManipulabilityTask",
    "OrientationTask",
    "PoseReferenced",
    "PositionTask",
    "PostureTask",
    "RelativeFrameTask",
    "Task",
    "TaskRows",
    "register",
]
