"""Pose of one frame relative to another: two arms, or a tool held in hand.

With T_ra = T_wr⁻¹ T_wa (frame a in root frame r) and the target T_d (also in r):

    e  = log(T_ra⁻¹ T_d)^∨                       (body error, in frame a)
    A  = J_a^b − Ad_{T_wa⁻¹ T_wr} J_r^b          (body twist of a relative to r, in a)
    ẋ_ff = Ad_{T_ra⁻¹ T_d} V_d                    (V_d: desired relative body twist)

Derivation: T_ra⁻¹ Ṫ_ra = T_wa⁻¹ Ṫ_wa − Ad_{T_wa⁻¹T_wr}(T_wr⁻¹ Ṫ_wr) (docs/derivations.md).
Units: m, rad, m/s, rad/s; K in 1/s.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any

import numpy as np
from annotated_types import Ge

from .. import se3
from ..errors import InvalidInput
from ..robot import Robot
from ..validation import pose, vector
from .base import Array, PoseReferenced, Task, register
from .frame import _POSE_PARTS, POSE_AXES


@register
class RelativeFrameTask(Task, PoseReferenced):
    """Track the pose of ``frame`` expressed in ``root`` (6 axes; both frames of one robot).

    Targets: ``pose`` (4×4 T_rd), ``twist`` (6, body twist of the desired relative frame).

    Args:
        frame: The controlled frame.
        root: The frame the pose is expressed in (must differ from frame).
    """

    axes = POSE_AXES
    kind = "relative_frame"
    target_keys = ("pose", "twist")
    target_wire = "frame"
    error_parts = _POSE_PARTS
    RESIDUAL_DAMPING = 1.0  # m, as the frame tasks

    def __init__(
        self,
        name: str,
        *,
        frame: str,
        root: str,
        gain: float | Sequence[float] = 1.0,
        weight: float | Sequence[float] = 1.0,
        priority: int = 0,
        mask: Sequence[bool] | None = None,
        residual_damping: Annotated[float, Ge(0)] | None = None,
    ) -> None:
        super().__init__(name, gain=gain, weight=weight, priority=priority, mask=mask,
                         residual_damping=residual_damping)
        if frame == root:
            raise InvalidInput(f"{name}.root", "frame and root must differ")
        self.frame = frame
        self.root = root
        self._fa = (0, 0)
        self._fr = (0, 0)
        self.target_pose: Array | None = None
        self.target_twist: Array = np.zeros(6)

    def _bind(self, robot: Robot) -> None:
        self._fa = robot.frame_id(self.frame)
        self._fr = robot.frame_id(self.root)

    def set_target(self, **target: Any) -> None:
        """``pose=`` (T_rd), ``twist=`` (relative body twist)."""
        self._unknown_keys(target)
        T = pose(target["pose"], f"{self.name}.pose") if "pose" in target else None
        V = vector(target["twist"], 6, f"{self.name}.twist") if "twist" in target else None
        if T is not None:
            self.target_pose = T
        if V is not None:
            self.target_twist = V

    def relative_pose(self, robot: Robot) -> Array:
        """T_ra = T_wr⁻¹ T_wa at the last ``robot.update``."""
        return se3.inv(robot.pose(self._fr)) @ robot.pose(self._fa)

    def init_target(self, robot: Robot, q: Array) -> None:
        if self.target_pose is None:
            self.target_pose = self.relative_pose(robot)

    def reference_pose(self, robot: Robot) -> Array:
        return self.relative_pose(robot)

    @classmethod
    def target_from_sample(cls, pose: Array, twist: Array) -> dict[str, Any]:
        """The sample's twist is in root coordinates; the task takes the desired relative
        frame's body twist (Rᵀ v, Rᵀ ω)."""
        R = pose[:3, :3]
        return {"pose": pose, "twist": np.concatenate((R.T @ twist[:3], R.T @ twist[3:]))}

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        assert self.target_pose is not None
        Ta, Tr = robot.pose(self._fa), robot.pose(self._fr)
        Ja, Jr = robot.jac(self._fa, "body"), robot.jac(self._fr, "body")
        T_ar = se3.inv(Ta) @ Tr
        T_ad = se3.inv(se3.inv(Tr) @ Ta) @ self.target_pose
        e = se3.log(T_ad)
        J = Ja - se3.adjoint(T_ar) @ Jr
        ff = se3.adjoint_apply(T_ad, self.target_twist)
        return e, J, ff
