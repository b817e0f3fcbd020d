"""Cartesian tasks on one frame: full pose, position only, orientation only.

FrameTask (chapter: e_b = log(T_sb⁻¹ T_d)^∨, e_s = Ad_{T_sb} e_b):

    body error:   e = e_b,            A = J_b (body Jacobian),  ẋ_ff = Ad_{T_bd} V_d
    space error:  e = Ad_{T_sb} e_b,  A = J_s (space Jacobian), ẋ_ff = Ad_{T_d} V_d

with T_bd = T_sb⁻¹ T_d and V_d the desired frame's *body* twist (Modern Robotics eq. 11.16). A
feedforward given ``twist_frame="world"`` is the world-aligned twist (ṗ_d, ω_d) of the desired
frame; it is converted first: V_d = (R_dᵀ ṗ_d, R_dᵀ ω_d). With A θ̇ = ẋ_ff + K e the error obeys
ė = −K e exactly along the geodesic of a static target, and to first order for a moving one.
Units: e in (m, rad), twists in (m/s, rad/s), K in 1/s.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, Any, Literal

import numpy as np
from annotated_types import Ge

from .. import se3
from ..errors import InvalidInput
from ..robot import Robot
from ..validation import pose, pose_and_vector, rotation, vector
from . import kernels
from .base import Array, ErrorPart, PoseReferenced, Task, register

ErrorFrame = Literal["body", "space"]
TwistFrame = Literal["world", "body"]
POSE_AXES = ("x", "y", "z", "rx", "ry", "rz")
_ZERO6 = np.zeros(6)
_ZERO3 = np.zeros(3)
_POSE_PARTS = (ErrorPart("position", "m", 0, 3), ErrorPart("orientation", "rad", 3, 6))


def _twist_frame(value: Any, field: str) -> TwistFrame:
    if value not in ("world", "body"):
        raise InvalidInput(field, f"must be 'world' or 'body', got {value!r}")
    return value  # type: ignore[no-any-return]


class _FrameBound(Task):
    """A task that reads one robot frame.

    Args:
        frame: The controlled frame (site or body; `qpkin robots` lists them).
    """

    RESIDUAL_DAMPING = 1.0  # m: the curvature bound of a point on an arm of reach ≲ 1 m

    def __init__(self, name: str, *, frame: str, **kw: Any) -> None:
        super().__init__(name, **kw)
        if not isinstance(frame, str):
            raise InvalidInput(f"{name}.frame", "must be a frame name")
        self.frame = frame
        self._fid = (0, 0)

    def _bind(self, robot: Robot) -> None:
        self._fid = robot.frame_id(self.frame)
        #: the frame's pose in MuJoCo's data (xpos, xmat, row; valid for the robot's life) and
        #: the model Jacobian's columns of the controlled joints, read by the tick's kernel
        self._pose_arrays = robot.frame_arrays(self._fid)
        self._dof_index = robot.dof_index


@register
class FrameTask(_FrameBound, PoseReferenced):
    """Track the full pose of a frame (6 axes x y z rx ry rz), with feedforward twist.

    Targets: ``pose`` (4×4 T_wd), ``twist`` (6, (v, ω)), ``twist_frame`` ("world": world-aligned
    (ṗ_d, ω_d); "body": the desired frame's body twist V_d).

    Args:
        frame: The controlled frame (site or body; `qpkin robots` lists them).
        error: Where the error lives: body e_b = log(T⁻¹T_d)^∨ or space Ad_T e_b.
        twist_frame: How a target twist is expressed: world (ṗ_d, ω_d in world coordinates)
            or body (the desired frame's body twist).
    """

    kind = "frame"
    target_keys = ("pose", "twist", "twist_frame")
    target_wire = "frame"
    error_parts = _POSE_PARTS
    _KEYS = frozenset(target_keys)  # the per-tick subset check
    axes = POSE_AXES

    def __init__(
        self,
        name: str,
        *,
        frame: str,
        error: ErrorFrame = "body",
        twist_frame: TwistFrame = "world",
        gain: float | Sequence[float] = 1.0,
        weight: float | Sequence[float] = 1.0,
        priority: int = 0,
        mask: Sequence[bool] | None = None,
        residual_damping: Annotated[float, Ge(0)] | None = None,
    ) -> None:
        super().__init__(name, frame=frame, gain=gain, weight=weight, priority=priority, mask=mask,
                         residual_damping=residual_damping)
        if error not in ("body", "space"):
            raise InvalidInput(f"{name}.error", f"must be 'body' or 'space', got {error!r}")
        self.error_frame: ErrorFrame = error
        self.twist_frame: TwistFrame = _twist_frame(twist_frame, f"{name}.twist_frame")
        self.target_pose: Array | None = None
        self.target_twist: Array = _ZERO6.copy()
        self._fields = (f"{name}.pose", f"{name}.twist", f"{name}.twist_frame")

    def set_target(self, **target: Any) -> None:
        """``pose=``, ``twist=``, ``twist_frame=``; validated before anything is stored."""
        if not target.keys() <= self._KEYS:
            self._unknown_keys(target)
        fields = self._fields
        T: Array | None
        V: Array | None
        if "pose" in target and "twist" in target:  # the tracking case: one compiled check
            T, V = pose_and_vector(target["pose"], target["twist"], 6, fields[0], fields[1])
        else:
            T = pose(target["pose"], fields[0]) if "pose" in target else None
            V = vector(target["twist"], 6, fields[1]) if "twist" in target else None
        tf = _twist_frame(target["twist_frame"], fields[2]) if "twist_frame" in target else None
        if T is not None:
            self.target_pose = T
        if V is not None:
            self.target_twist = V
        if tf is not None:
            self.twist_frame = tf

    def init_target(self, robot: Robot, q: Array) -> None:
        if self.target_pose is None:
            self.target_pose = robot.pose(self._fid)

    def reference_pose(self, robot: Robot) -> Array:
        return robot.pose(self._fid)

    @classmethod
    def target_from_sample(cls, pose: Array, twist: Array) -> dict[str, Any]:
        return {"pose": pose, "twist": twist, "twist_frame": "world"}

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        """Body: (log(T⁻¹T_d), J_b, Ad_{T⁻¹} V_d^s); space: (Ad_T e_b, J_s, V_d^s).

        Ad_{T⁻¹} V_d^s = Ad_{T⁻¹T_d} V_d: the eq. 11.16 feedforward (ẋ_ff = 0 when V_d = 0).
        One kernel, :func:`qpkin.tasks.kernels.frame_error_jacobian_ff`, also used by the tick.
        """
        assert self.target_pose is not None
        xpos, xmat, i = robot.frame_arrays(self._fid)
        e, J, ff = np.empty(6), np.empty((6, robot.n)), np.empty(6)
        kernels.frame_error_jacobian_ff(
            xpos, xmat, i, robot.jac_world_aligned_model(self._fid), robot.dof_index,
            self.target_pose, self.target_twist, self.twist_frame == "body",
            self.error_frame == "body", e, J, ff,
        )  # fmt: skip
        return e, J, ff

    def write_rows(self, robot: Robot, q: Array, A: Array, b: Array, Aw: Array, bw: Array) -> Array:
        """:meth:`Task.write_rows` in one kernel (:func:`qpkin.tasks.kernels.frame_task_rows`)."""
        assert self.target_pose is not None
        xpos, xmat, i = self._pose_arrays
        e = np.empty(6)
        kernels.frame_task_rows(
            xpos, xmat, i, robot.jac_world_aligned_model(self._fid), self._dof_index,
            self.target_pose, self.target_twist, self.twist_frame == "body",
            self.error_frame == "body", self.gain, self.weight, self._rows_idx, e, A, b, Aw, bw,
        )  # fmt: skip
        return e


@register
class PositionTask(_FrameBound, PoseReferenced):
    """Track the position of a frame's origin (3 axes x y z, world).

    e = p_d − p, A = J_p, ẋ_ff = ṗ_d (world). Targets: ``position`` (3, m), ``velocity``
    (3, m/s).
    """

    axes = ("x", "y", "z")
    kind = "position"
    target_keys = ("position", "velocity")
    target_wire = "position"
    error_parts = (ErrorPart("position", "m"),)

    def __init__(
        self, name: str, *, frame: str, residual_damping: Annotated[float, Ge(0)] | None = None, **kw: Any
    ) -> None:
        super().__init__(name, frame=frame, residual_damping=residual_damping, **kw)
        self.target_position: Array | None = None
        self.target_velocity: Array = _ZERO3.copy()

    def set_target(self, **target: Any) -> None:
        """``position=``, ``velocity=``."""
        self._unknown_keys(target)
        p = vector(target["position"], 3, f"{self.name}.position") if "position" in target else None
        v = vector(target["velocity"], 3, f"{self.name}.velocity") if "velocity" in target else None
        if p is not None:
            self.target_position = p
        if v is not None:
            self.target_velocity = v

    def init_target(self, robot: Robot, q: Array) -> None:
        if self.target_position is None:
            self.target_position = robot.pose(self._fid)[:3, 3].copy()

    def reference_pose(self, robot: Robot) -> Array:
        return robot.pose(self._fid)

    @classmethod
    def target_from_sample(cls, pose: Array, twist: Array) -> dict[str, Any]:
        return {"position": pose[:3, 3].copy(), "velocity": twist[:3]}

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        assert self.target_position is not None
        p = robot.pose(self._fid)[:3, 3]
        J = robot.jac_world_aligned(self._fid)[:3]
        return self.target_position - p, J, self.target_velocity


@register
class OrientationTask(_FrameBound, PoseReferenced):
    """Track the orientation of a frame (3 axes rx ry rz, world).

    e = R log(Rᵀ R_d)^∨ (world-aligned rotation error), A = J_ω, ẋ_ff = ω_d (world).
    Targets: ``rotation`` (3×3), ``angular_velocity`` (3, rad/s, world).
    """

    axes = ("rx", "ry", "rz")
    kind = "orientation"
    target_keys = ("rotation", "angular_velocity")
    target_wire = "orientation"
    error_parts = (ErrorPart("orientation", "rad"),)

    def __init__(
        self, name: str, *, frame: str, residual_damping: Annotated[float, Ge(0)] | None = None, **kw: Any
    ) -> None:
        super().__init__(name, frame=frame, residual_damping=residual_damping, **kw)
        self.target_rotation: Array | None = None
        self.target_angular_velocity: Array = _ZERO3.copy()

    def set_target(self, **target: Any) -> None:
        """``rotation=``, ``angular_velocity=``."""
        self._unknown_keys(target)
        R = rotation(target["rotation"], f"{self.name}.rotation") if "rotation" in target else None
        w = (
            vector(target["angular_velocity"], 3, f"{self.name}.angular_velocity")
            if "angular_velocity" in target
            else None
        )
        if R is not None:
            self.target_rotation = R
        if w is not None:
            self.target_angular_velocity = w

    def init_target(self, robot: Robot, q: Array) -> None:
        if self.target_rotation is None:
            self.target_rotation = robot.pose(self._fid)[:3, :3].copy()

    def reference_pose(self, robot: Robot) -> Array:
        return robot.pose(self._fid)

    @classmethod
    def target_from_sample(cls, pose: Array, twist: Array) -> dict[str, Any]:
        return {"rotation": pose[:3, :3].copy(), "angular_velocity": twist[3:]}

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        assert self.target_rotation is not None
        R = robot.pose(self._fid)[:3, :3]
        J = robot.jac_world_aligned(self._fid)[3:]
        e = R @ se3.so3_log(R.T @ self.target_rotation)
        return e, J, self.target_angular_velocity
