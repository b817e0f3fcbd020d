"""Cartesian speed of a frame: ‖J_p θ̇‖_∞ ≤ v_max (box on the world linear velocity of its origin)."""

from __future__ import annotations

import numpy as np

from ..robot import Robot
from ..validation import positive
from .base import Box, Inequalities, Limit, TickState, register


@register
class FrameSpeedLimit(Limit):
    """Cartesian speed of a frame's origin: −v_max ≤ (J_p θ̇)_k ≤ v_max for k = x, y, z, six
    rows G θ̇ ≤ h.

    Args:
        frame: The limited frame (site or body).
        v_max: Largest |ṗ_x|, |ṗ_y|, |ṗ_z| of the frame origin, m/s (> 0).
    """

    kind = "frame_speed"

    def __init__(self, frame: str, v_max: float) -> None:
        self.frame = frame
        self.v_max = positive(v_max, f"frame_speed[{frame}].v_max")
        self.name = f"frame_speed[{frame}]"
        self._fid = (0, 0)
        self._h = np.full(6, self.v_max)
        self._rows = tuple(f"{self.name}:{s}{a}" for s in "+-" for a in "xyz")

    def bind(self, robot: Robot, siblings: tuple[Limit, ...]) -> None:
        self._fid = robot.frame_id(self.frame)

    def constraints(self, state: TickState) -> tuple[Box | Inequalities, ...]:
        Jp = state.robot.jac_world_aligned(self._fid)[:3]
        return (Inequalities(self.name, np.vstack((Jp, -Jp)), self._h, self._rows),)
