"""qpkin: kinematic task control for robot arms, one constrained QP per tick.

>>> import qpkin
>>> from qpkin import tasks, limits
>>> robot = qpkin.Robot.builtin("panda")

The names below are loaded on first use (PEP 562), so ``import qpkin.client`` or
``import qpkin.wire`` does not import MuJoCo, the controller or the solvers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .errors import (
    ConfigError,
    InvalidInput,
    ModelWarning,
    QpkinError,
    SolverUnavailable,
    UnknownFrame,
    UnknownObstacle,
    UnknownTask,
)
from .status import Status

if TYPE_CHECKING:
    from . import laws, limits, se3, solvers, tasks
    from .controller import Command, Controller
    from .obstacles import Obstacle
    from .robot import Robot, UnknownRobot

__version__ = "0.1.0"

#: Public name → the module that defines it (a submodule when the name is the module itself).
_LAZY = {
    "Command": "qpkin.controller",
    "Controller": "qpkin.controller",
    "Obstacle": "qpkin.obstacles",
    "Robot": "qpkin.robot",
    "UnknownRobot": "qpkin.robot",
    "laws": "qpkin.laws",
    "limits": "qpkin.limits",
    "se3": "qpkin.se3",
    "solvers": "qpkin.solvers",
    "tasks": "qpkin.tasks",
}


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use and cache the name here."""
    where = _LAZY.get(name)
    if where is None:
        raise AttributeError(f"module 'qpkin' has no attribute {name!r}")
    module = importlib.import_module(where)
    value = module if where.endswith("." + name) else getattr(module, name)
    globals()[name] = value
    return value


__all__ = [
    "Command",
    "ConfigError",
    "Controller",
    "InvalidInput",
    "ModelWarning",
    "Obstacle",
    "QpkinError",
    "Robot",
    "SolverUnavailable",
    "Status",
    "UnknownFrame",
    "UnknownObstacle",
    "UnknownRobot",
    "UnknownTask",
    "__version__",
    "laws",
    "limits",
    "se3",
    "solvers",
    "tasks",
]
