"""The model of a whole configuration file for the kinds registered now, and the entry points
that build qpkin objects from a validated one.

:func:`config_model` makes :class:`QpkinConfig`'s ``tasks`` and ``limits`` the discriminated
unions of every registered task and limit kind (:mod:`qpkin.config.kinds`); it is rebuilt when
a kind joins a registry, so a kind registered after ``import qpkin.config`` is valid YAML too.
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field, create_model

from ..controller import Controller
from ..limits import KINDS as LIMIT_KINDS
from ..robot import Robot
from ..tasks import KINDS as TASK_KINDS
from . import build
from .kinds import limit_model, task_model
from .models import ConfigBase
from .multitask import References
from .references import Reference


class QpkinConfig(ConfigBase):
    """A validated qpkin task stack, with its builders (:mod:`qpkin.config.build`)."""

    def build_robot(self) -> Robot:
        """A new :class:`~qpkin.Robot` (its own MuJoCo data) for this configuration."""
        return build.build_robot(self)

    def build_controller(self, robot: Robot | None = None) -> Controller:
        """The :class:`~qpkin.Controller` of this configuration, initial targets set."""
        return build.build_controller(self, robot)

    def initial_q(self, robot: Robot) -> NDArray[np.float64]:
        """robot.q0 in rad (default: the model's home keyframe)."""
        return build.initial_q(self, robot)

    def build_reference(self, robot: Robot, q0: NDArray[np.float64]) -> Reference | References | None:
        """The trajectory bound to its task(s), starting at q0 (None without a trajectory)."""
        return build.build_reference(self, robot, q0)


def _union(models: list[type[BaseModel]]) -> Any:
    if len(models) == 1:
        return Annotated[models[0], Field(discriminator="kind")]
    u: Any = models[0]
    for mod in models[1:]:
        u = u | mod
    return Annotated[u, Field(discriminator="kind")]


_CONFIG: tuple[tuple[int, int], type[QpkinConfig]] | None = None


def config_model() -> type[QpkinConfig]:
    """The model of a whole file for the kinds registered now (rebuilt when a kind joins)."""
    global _CONFIG
    task_classes = TASK_KINDS.classes()
    limit_classes = LIMIT_KINDS.classes()
    key = (TASK_KINDS.version, LIMIT_KINDS.version)
    if _CONFIG is None or _CONFIG[0] != key:
        tasks = _union([task_model(c) for c in task_classes.values()])
        limits = _union([limit_model(c) for c in limit_classes.values()])
        model = create_model(
            "QpkinConfig",
            __base__=QpkinConfig,
            __doc__=QpkinConfig.__doc__,
            tasks=(list[tasks], Field(min_length=1, description="The task stack (≥ 1 task).")),  # type: ignore[valid-type]
            limits=(
                list[limits],  # type: ignore[valid-type]
                Field(
                    default_factory=list,
                    description="Limits on θ̇ (position, velocity, acceleration, ...).",
                ),
            ),
        )
        _CONFIG = (key, model)
    return _CONFIG[1]
