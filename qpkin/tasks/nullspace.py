"""Null-space objectives: tasks that produce a joint velocity θ̇₀ to follow at a low priority.

Both are "follow θ̇₀" tasks: A = I, b = θ̇₀ = K e, where e is the ascent direction of an
objective. Placed at a level below the primary tasks they give the chapter's
θ̇ = J⁺b + (I − J⁺J) θ̇₀ (without active limits).

- :class:`JointLimitCenteringTask`: e_i = (c_i − θ_i)(r̄ / r_i)² with c_i the middle of the
  range, r_i its width and r̄ the mean width (rad). Joints near a narrow range are pushed harder.
  b = K e is in rad/s for K in 1/s.
- :class:`ManipulabilityTask`: e = ∇_θ m(θ) with Yoshikawa's m = √det(J Jᵀ) of a frame's
  Jacobian (J⁺J form when there are fewer joints than rows). The gradient is analytic:
  ∂m/∂θ_k = m · tr(J⁺ ∂J/∂θ_k), and for the space Jacobian of a chain
  ∂S_j/∂θ_k = ad_{S_k} S_j when joint k precedes joint j (else 0), with
  ad_{(v,ω)} = [[ω̂, v̂], [0, ω̂]] (:meth:`qpkin.Robot.space_jacobian_derivative`, which also
  differentiates coupled joints). K scales it to rad/s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..robot import Robot
from .base import Array, JointSpaceTask, register


@register
class JointLimitCenteringTask(JointSpaceTask):
    """Drift joints toward the middle of their ranges: e = (c − θ)(r̄/r)² per joint, b = K e in
    rad/s (a null-space objective; joints with infinite range are left free).

    Args:
        joints: The task's joints (default: every controlled joint).
    """

    kind = "joint_limit_centering"

    def _bind(self, robot: Robot) -> None:
        super()._bind(robot)
        lo, hi = robot.q_min[self.joint_index], robot.q_max[self.joint_index]
        finite = np.isfinite(lo) & np.isfinite(hi)
        width = np.where(finite, hi - lo, 1.0)
        mean_width = float(np.mean(width[finite])) if finite.any() else 1.0
        self._center = np.where(finite, 0.5 * (lo + hi), 0.0)
        self._scale = np.where(finite, (mean_width / width) ** 2, 0.0)

    def centering_direction(self, q: Array) -> Array:
        """e = (c − θ)(r̄/r)² on the task joints (rad)."""
        e: Array = (self._center - q[self.joint_index]) * self._scale
        return e

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        return self.centering_direction(q), self._selection, np.zeros(self.dim)


@register
class ManipulabilityTask(JointSpaceTask):
    """Climb Yoshikawa's manipulability m(θ) = √det(J Jᵀ) of a frame (all joints; e = ∇θ m(θ),
    a null-space objective).

    Args:
        frame: The frame whose Jacobian is used.
    """

    kind = "manipulability"

    def __init__(self, name: str, *, frame: str, **kw: Any) -> None:
        super().__init__(name, joints=None, **kw)
        self.frame = frame
        self._fid = (0, 0)

    def _bind(self, robot: Robot) -> None:
        super()._bind(robot)
        self._fid = robot.frame_id(self.frame)

    def manipulability(self, robot: Robot) -> float:
        """m = √det(J Jᵀ) (or √det(JᵀJ) when n < 6) at the last ``robot.update``."""
        J = robot.jac(self._fid, "space")
        M = J @ J.T if J.shape[1] >= 6 else J.T @ J
        return float(np.sqrt(max(np.linalg.det(M), 0.0)))

    def gradient(self, robot: Robot) -> Array:
        """∇_θ m (n,) at the last ``robot.update``; see the module docstring."""
        S = robot.jac(self._fid, "space")
        m = self.manipulability(robot)
        dS = robot.space_jacobian_derivative(self._fid)  # ∂S_j/∂θ_k, couplings included
        grad: Array = m * np.einsum("ja,kaj->k", np.linalg.pinv(S), dS)
        return grad

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        return self.gradient(robot), self._selection, np.zeros(self.dim)
