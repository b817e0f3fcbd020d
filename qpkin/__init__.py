"""qpkin: kinematic task control for robot arms, one constrained QP per tick.

>>> import qpkin
>>> from qpkin import tasks, limits
>>> robot = qpkin.Robot.builtin("panda")
"""

from . import laws, limits, se3, solvers, tasks
from .controller import Command, Controller
from .errors import (
    ConfigError,
    InvalidInput,
    ModelWarning,
    QpkinError,
    SolverUnavailable,
    UnknownFrame,
    UnknownTask,
)
from .robot import Robot, UnknownRobot
from .status import Status

__version__ = "0.1.0"

__all__ = [
    "Command",
    "ConfigError",
    "Controller",
    "InvalidInput",
    "ModelWarning",
    "QpkinError",
    "Robot",
    "SolverUnavailable",
    "Status",
    "UnknownFrame",
    "UnknownRobot",
    "UnknownTask",
    "__version__",
    "laws",
    "limits",
    "se3",
    "solvers",
    "tasks",
]
