"""Task kinds. Each turns an error e, a Jacobian A and a feedforward ẋ_ff into rows
A θ̇ ≈ ẋ_ff + K e at its priority level (see :mod:`qpkin.tasks.base`)."""

from .base import Task, TaskRows
from .damping import DampingTask
from .frame import FrameTask, OrientationTask, PositionTask
from .nullspace import JointLimitCenteringTask, ManipulabilityTask
from .posture import PostureTask
from .relative import RelativeFrameTask

__all__ = [
    "DampingTask",
    "FrameTask",
    "JointLimitCenteringTask",
    "ManipulabilityTask",
    "OrientationTask",
    "PositionTask",
    "PostureTask",
    "RelativeFrameTask",
    "Task",
    "TaskRows",
]
