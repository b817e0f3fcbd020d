"""Joint velocity and acceleration limits as boxes on θ̇."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from annotated_types import Gt

from ..errors import InvalidInput
from ..robot import Robot
from ..validation import per_axis
from . import kernels
from .base import RANK_ACCELERATION, RANK_VELOCITY, Array, BoxLimit, Limit, register


@register
class JointVelocityLimit(BoxLimit):
    """|θ̇_i| ≤ θ̇_max,i: a box on θ̇.

    Args:
        v_max: θ̇_max in rad/s (> 0), a scalar or one per joint. Default: the robot's limits
            (robot.velocity_limits, the model, robot.default_v_max).
    """

    name = "joint_velocity"
    kind = "joint_velocity"

    def __init__(self, v_max: Annotated[float | Sequence[float], Gt(0)] | None = None) -> None:
        self._spec = v_max
        self.v_max: Array = np.zeros(0)

    def bind(self, robot: Robot, siblings: tuple[Limit, ...]) -> None:
        if self._spec is None:
            self.v_max = robot.v_max.copy()
        else:
            self.v_max = per_axis(self._spec, robot.n, "joint_velocity.v_max", allow_zero=False)

    def box_layout(self) -> tuple[tuple[str, int], ...]:
        return ((self.name, RANK_VELOCITY),)

    def write_boxes(self, q_base: Array, qdot_prev: Array, dt: float, out: Array) -> None:
        """−θ̇_max ≤ θ̇ ≤ θ̇_max (:func:`qpkin.limits.kernels.velocity_box`)."""
        kernels.velocity_box(self.v_max, out)


@register
class JointAccelerationLimit(BoxLimit):
    """|θ̇ − θ̇_prev| ≤ θ̈_max Δt against the previous command: a box on Δθ̇.

    Args:
        a_max: θ̈_max in rad/s² (> 0), a scalar or one per joint.
    """

    name = "joint_acceleration"
    kind = "joint_acceleration"

    def __init__(self, a_max: Annotated[float | Sequence[float], Gt(0)]) -> None:
        if a_max is None:
            raise InvalidInput("joint_acceleration.a_max", "an acceleration bound is required")
        self._spec = a_max
        self.a_max: Array = np.zeros(0)

    def bind(self, robot: Robot, siblings: tuple[Limit, ...]) -> None:
        self.a_max = per_axis(self._spec, robot.n, "joint_acceleration.a_max", allow_zero=False)

    def box_layout(self) -> tuple[tuple[str, int], ...]:
        return ((self.name, RANK_ACCELERATION),)

    def write_boxes(self, q_base: Array, qdot_prev: Array, dt: float, out: Array) -> None:
        """θ̇_prev − θ̈_max Δt ≤ θ̇ ≤ θ̇_prev + θ̈_max Δt (:func:`qpkin.limits.kernels.acceleration_box`)."""
        kernels.acceleration_box(qdot_prev, self.a_max, dt, out)
