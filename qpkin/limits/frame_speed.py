"""Cartesian speed of a frame: ‖J_p θ̇‖_∞ ≤ v_max (box on the world linear velocity of its origin)."""

from __future__ import annotations

from typing import Annotated

from annotated_types import Gt

from ..robot import Robot
from ..validation import positive
from . import kernels
from .base import Array, InequalityLimit, Limit, register


@register
class FrameSpeedLimit(InequalityLimit):
    """Cartesian speed of a frame's origin: −v_max ≤ (J_p θ̇)_k ≤ v_max for k = x, y, z, six
    rows G θ̇ ≤ h (:func:`qpkin.limits.kernels.frame_speed_rows`).

    J_p is the frame's world-aligned linear Jacobian (m/rad). Rows "+x", "+y", "+z" are
    J_p θ̇ ≤ v_max, rows "-x", "-y", "-z" are −J_p θ̇ ≤ v_max.

    Args:
        frame: The limited frame (site or body).
        v_max: Largest |ṗ_x|, |ṗ_y|, |ṗ_z| of the frame origin, m/s (> 0).
    """

    kind = "frame_speed"

    def __init__(self, frame: str, v_max: Annotated[float, Gt(0)]) -> None:
        self.frame = frame
        self.v_max = positive(v_max, f"frame_speed[{frame}].v_max")
        self.name = f"frame_speed[{frame}]"
        self._fid = (0, 0)
        self._rows = tuple(f"{self.name}:{s}{a}" for s in "+-" for a in "xyz")

    def bind(self, robot: Robot, siblings: tuple[Limit, ...]) -> None:
        self._fid = robot.frame_id(self.frame)

    def inequality_layout(self) -> tuple[str, ...]:
        return self._rows

    def write_inequalities(
        self, robot: Robot, q_base: Array, qdot_prev: Array, dt: float, G: Array, h: Array
    ) -> int:
        return int(kernels.frame_speed_rows(
            robot.jac_world_aligned_model(self._fid), robot.dof_index, self.v_max, G, h
        ))  # fmt: skip
