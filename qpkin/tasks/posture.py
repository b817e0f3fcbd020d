"""Joint-space motion control (chapter): θ̇ = θ̇_d + K(θ_d − θ) on all joints or a subset.

    e = θ_d − θ,  A = S (rows of the identity for the chosen joints),  ẋ_ff = θ̇_d

Alone and unconstrained, the QP returns exactly the joint-space motion law; with K = I/Δt and
θ̇_d = 0 it is the chapter's one-step (dead-beat) joint position control. Units: rad, rad/s, 1/s.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..robot import Robot
from ..validation import vector
from . import kernels
from .base import Array, ErrorPart, JointReferenced, JointSpaceTask, register


@register
class PostureTask(JointSpaceTask, JointReferenced):
    """Joint-space motion control θ̇ = θ̇_d + K(θ_d − θ) on all joints or a subset.

    Targets: ``q`` (rad), ``qdot`` (rad/s), one entry per task joint (``joints=None``: all
    joints).

    Args:
        joints: The task's joints (default: every controlled joint).
    """

    kind = "posture"
    target_keys = ("q", "qdot")
    target_wire = "posture"
    error_parts = (ErrorPart("joint", "rad"),)

    def __init__(self, name: str, *, joints: list[str] | None = None, **kw: Any) -> None:
        super().__init__(name, joints=joints, **kw)
        self.target_q: Array | None = None
        self.target_qdot: Array | None = None

    def set_target(self, **target: Any) -> None:
        """``q=``, ``qdot=`` (length = number of task joints)."""
        self._unknown_keys(target)
        d = self.dim
        q = vector(target["q"], d, f"{self.name}.q") if "q" in target else None
        qd = vector(target["qdot"], d, f"{self.name}.qdot") if "qdot" in target else None
        if q is not None:
            self.target_q = q
        if qd is not None:
            self.target_qdot = qd

    def init_target(self, robot: Robot, q: Array) -> None:
        if self.target_q is None:
            self.target_q = q[self.joint_index].copy()
        if self.target_qdot is None:
            self.target_qdot = np.zeros(self.dim)

    @classmethod
    def target_from_joints(cls, q: Array, qdot: Array) -> dict[str, Any]:
        return {"q": q, "qdot": qdot}

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        assert self.target_q is not None and self.target_qdot is not None
        e = np.empty(self.dim)
        kernels.joint_error(self.target_q, q, self.joint_index, e)
        return e, self._selection, self.target_qdot

    def write_rows(self, robot: Robot, q: Array, A: Array, b: Array, Aw: Array, bw: Array) -> Array:
        """:meth:`Task.write_rows` in one kernel (:func:`qpkin.tasks.kernels.joint_task_rows`)."""
        assert self.target_q is not None and self.target_qdot is not None
        e = np.empty(self.joint_index.shape[0])  # dim, without the property call
        kernels.joint_task_rows(
            self.target_q, q, self.joint_index, self._selection, self.target_qdot, self.gain,
            self.weight, self._rows_idx, e, A, b, Aw, bw,
        )  # fmt: skip
        return e
