"""Damping: minimise ½ Σ_i (w_i θ̇_i)² — rows A = I, b = 0 (no error, no gain)."""

from __future__ import annotations

import numpy as np

from ..robot import Robot
from .base import Array, JointSpaceTask, register


@register
class DampingTask(JointSpaceTask):
    """Penalise joint velocity: ½ Σ (w_i θ̇_i)², i.e. e = 0, A = S, ẋ_ff = 0 (the gain is
    unused; ``weight`` sets the damping per joint).

    Args:
        joints: The damped joints (default: every controlled joint).
    """

    kind = "damping"

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        z = np.zeros(self.dim)
        return z, self._selection, z
