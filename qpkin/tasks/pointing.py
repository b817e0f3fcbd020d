"""Pointing tasks: keep a tool axis along a world direction, or aimed at a world point, with the
rotation about the axis left free (2 rows each).

**The error.** A frame f with world rotation R carries a tool axis a (a unit vector in f's
coordinates); its world direction is u = R a. The wanted direction is d (unit, world). The error
is the rotation vector of the shortest rotation that takes u onto d,

    r = θ n̂,   θ = atan2(s, c) ∈ [0, π],   s = ‖u × d‖ = sin θ,   c = u·d = cos θ,
    n̂ = (u × d)/s,

which is perpendicular to d (and to u), so it has two coordinates: with B = [b₁ b₂] an
orthonormal basis of the plane ⊥ d (:func:`tangent_basis`, a function of d alone),

    e = Bᵀ r  (2, rad),   ‖e‖ = θ: the angle between the axis and the direction.

**Its derivatives** (derived in docs/derivations.md §12). Rotating the frame by a small world
rotation δφ moves u by δφ × u; rotating the direction by δψ moves d by δψ × d. Then δr = M δφ + N δψ
with t̂ᵤ = (d − c u)/s the unit tangent at u toward d and t̂_d = (u − c d)/s the one at d toward u:

    M = ∂r/∂φ = −[ P_u + (θ cot θ − 1) t̂ᵤ t̂ᵤᵀ − θ u t̂ᵤᵀ ],   P_u = I − u uᵀ,
    N = ∂r/∂ψ = +[ P_d + (θ cot θ − 1) t̂_d t̂_dᵀ − θ d t̂_dᵀ ],  P_d = I − d dᵀ

(N is M with u and d swapped and the sign flipped, because r(d, u) = −r(u, d)). Both are smooth at
θ = 0, where M = −P_u and N = P_d. M u = 0: **a rotation about the tool axis does not change the
error**, so that rotation is left to lower priorities (the null space). M n̂ = −n̂: turning the
axis toward d about n̂ lowers θ one for one.

**The rows** (the controller's A θ̇ = ẋ_ff + K e, with ω = J_ω θ̇ and ṗ = J_v θ̇ the frame's
world-aligned angular and linear velocities):

- :class:`AxisAlignTask`, d given and moving with the angular velocity ω_d (ḋ = ω_d × d):

      A = −Bᵀ M J_ω   (rad/rad),     ẋ_ff = Bᵀ N ω_d   (rad/s);

- :class:`LookAtTask`, d = (x_t − p)/ρ toward the target point x_t at range ρ = ‖x_t − p‖ from the
  frame origin p, the point moving at ẋ_t: ḋ = P_d (ẋ_t − ṗ)/ρ, which is the rotation
  δψ = d × ḋ = [d]× (ẋ_t − ṗ)/ρ of d, so the frame's own translation turns d as well:

      A = −Bᵀ (M J_ω − N [d]× J_v / ρ),     ẋ_ff = Bᵀ N [d]× ẋ_t / ρ.

**The law this gives.** A θ̇ = ẋ_ff + K e says P_d ṙ = −K r: the part of ṙ in the plane ⊥ d
(the only part that changes θ, as r ⊥ d) is −K r. Hence d(θ²)/dt = 2 r·ṙ = −2 K θ², i.e.
θ(t) = θ₀ e^{−K t} exactly in continuous time, for a moving target too, whenever the rows are met;
for a still direction r(t) = r₀ e^{−K t} (a straight line). That is basis-free, so the gain and the
weight must be the same on both rows and both rows are controlled (checked at bind).
For :class:`AxisAlignTask` B is constant while d is, so A = −∂e/∂θ and ẋ_ff = ∂e/∂t exactly; for
:class:`LookAtTask` B turns with d(θ), so A = −∂e/∂θ holds at e = 0 and, away from it,
for the world vector r: P_d ∂r/∂θ = −B A.

**Degenerate cases.** A zero ``axis`` or ``direction``, or any vector that is not 3 finite
numbers, is an :class:`~qpkin.InvalidInput` naming the field (non-zero vectors are normalised). At θ = π
(the axis exactly opposite d) n̂ is undefined: n̂ is then b₁ made ⊥ u, and within
:data:`ANTIPODAL_MARGIN` of π the factor 1/s is capped at 1/sin(ANTIPODAL_MARGIN), so the rows stay
bounded (only the swing of the plane of u and d is then inexact; the row that lowers θ is exact).
A target point closer than :data:`MIN_RANGE` to the frame origin has no direction: for that tick
the look-at task writes zero rows (e = 0, A = 0, ẋ_ff = 0), it constrains nothing, and when it is
a top-level task the tick's status is ``near_singular`` (σ_min(A) = 0).
Units: e in rad, ω in rad/s, points in m, velocities in m/s, K in 1/s; A in rad of error per rad
of joint motion (look-at's J_v/ρ: (m/rad)/m).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Sequence
from typing import Annotated, Any

import numpy as np
from annotated_types import Ge

from ..errors import InvalidInput
from ..robot import Robot
from ..validation import vector
from . import kernels
from .base import Array, ErrorPart, PoseReferenced, register
from .frame import _FrameBound

#: The axis names of the two rows: the coordinates along b₁ and b₂ of :func:`tangent_basis`.
POINTING_AXES = ("b1", "b2")
#: Vectors shorter than this (``axis``, ``direction``) are rejected as zero.
MIN_NORM = 1e-9
#: A look-at point nearer than this (m) to the frame origin has no direction (module docstring).
MIN_RANGE = 1e-3
#: Within this angle (rad) of θ = π the factor 1/sin θ of the rows is capped (module docstring).
ANTIPODAL_MARGIN = 1e-3
#: The range (m) of the point a look-at task without a target holds: this far along its axis.
HOLD_RANGE = 1.0
_POINTING_PARTS = (ErrorPart("pointing", "rad"),)
_SMALL_S = 1e-12  # below this s with c > 0, θ < 1e-12: M = −P_u, N = P_d to round-off
_CAP = math.sin(ANTIPODAL_MARGIN)


def _vector3(value: Any, field: str) -> Array:
    return vector(value, 3, field)


def unit(value: Any, field: str) -> Array:
    """A finite non-zero 3-vector, normalised; InvalidInput naming ``field`` otherwise."""
    v = vector(value, 3, field)
    scale = float(np.abs(v).max())  # scaled first: no overflow of ‖v‖² for |v| up to 1.8e308
    if not scale > MIN_NORM / 2.0:  # ‖v‖ ≤ √3 max|v|: every v of norm > MIN_NORM passes here
        raise InvalidInput(field, f"must be a non-zero 3-vector (|v|max {scale:.3g})")
    w = v / scale
    norm = scale * float(np.linalg.norm(w))
    if not norm > MIN_NORM:
        raise InvalidInput(field, f"must be a non-zero 3-vector (norm {norm:.3g} ≤ {MIN_NORM:g})")
    out: Array = w / float(np.linalg.norm(w))
    return out


def tangent_basis(d: Array) -> Array:
    """B = [b₁ b₂] (3×2): an orthonormal basis of the plane ⊥ the unit vector d, with
    b₁ × b₂ = d (Duff et al., "Building an orthonormal basis, revisited", JCGT 2017;
    :func:`qpkin.tasks.kernels.tangent_basis`).

    A function of d alone; it jumps where d_z changes sign, which re-expresses the error in the
    plane (same norm) and changes no command, since the pointing tasks' law is basis-free.
    """
    B = np.empty((3, 2))
    kernels.tangent_basis(np.asarray(d, dtype=np.float64), B)
    return B


def pointing_error(u: Array, d: Array) -> tuple[Array, Array, Array]:
    """(r, M, N) for the unit vectors u (the tool axis, world) and d (the wanted direction).

    r (3, rad) is the rotation vector of the shortest rotation taking u onto d; M = ∂r/∂φ and
    N = ∂r/∂ψ (3×3) its derivatives with respect to small world rotations φ of u and ψ of d
    (module docstring; :func:`qpkin.tasks.kernels.pointing_error`).
    """
    r, M, N = np.empty(3), np.empty((3, 3)), np.empty((3, 3))
    kernels.pointing_error(np.asarray(u, dtype=np.float64), np.asarray(d, dtype=np.float64),
                           _SMALL_S, _CAP, r, M, N)  # fmt: skip
    return r, M, N


class _PointingTask(_FrameBound):
    """A frame's tool axis pointed along a direction, two rows, the roll about the axis free.

    Args:
        frame: The controlled frame (site or body; `qpkin robots` lists them).
        axis: The tool axis a (3, in the frame's coordinates; normalised, must be non-zero).
    """

    axes = POINTING_AXES
    error_parts = _POINTING_PARTS

    def __init__(self, name: str, *, frame: str, axis: Sequence[float], **kw: Any) -> None:
        super().__init__(name, frame=frame, **kw)
        self.axis = unit(axis, f"{name}.axis")

    def bind(self, robot: Robot) -> None:
        """:meth:`Task.bind`, then the basis-free law's conditions: both rows controlled, one
        gain and one weight for both (module docstring)."""
        super().bind(robot)
        if not self.mask.all():
            raise InvalidInput(f"{self.name}.mask", "a pointing task controls both of its rows; mask none")
        for what, values in (("gain", self.gain), ("weight", self.weight)):
            if values[0] != values[1]:
                raise InvalidInput(
                    f"{self.name}.{what}",
                    f"must be the same on both rows (the basis of the error plane is arbitrary), "
                    f"got {values.tolist()}",
                )

    def tool_axis(self, robot: Robot) -> Array:
        """u = R a: the tool axis in world coordinates at the last ``robot.update``."""
        out: Array = robot.pose(self._fid)[:3, :3] @ self.axis
        return out

    #: Whether the target is a point (look-at) rather than a direction (axis-align).
    _LOOK_AT = False

    def set_target(self, **target: Any) -> None:
        """Each key of :attr:`target_keys` is a 3-vector, stored as ``target_<key>``; a
        direction is normalised and must be non-zero. Everything is checked before anything
        is stored."""
        self._unknown_keys(target)
        checked = {
            key: (unit if key == "direction" else _vector3)(value, f"{self.name}.{key}")
            for key, value in target.items()
        }
        for key, value in checked.items():
            setattr(self, f"target_{key}", value)

    @abstractmethod
    def _target_and_rate(self) -> tuple[Array, Array]:
        """(d, ω_d) for axis-align, (x_t, ẋ_t) for look-at: what the kernel reads."""

    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        """(e, A, ẋ_ff) at the last ``robot.update`` (module docstring), in one kernel
        (:func:`qpkin.tasks.kernels.pointing_error_jacobian_ff`), also used by the tick."""
        target, rate = self._target_and_rate()
        xpos, xmat, i = self._pose_arrays
        e, J, ff = np.empty(2), np.empty((2, robot.n)), np.empty(2)
        kernels.pointing_error_jacobian_ff(
            xpos, xmat, i, robot.jac_world_aligned_model(self._fid), self._dof_index, self.axis,
            target, rate, self._LOOK_AT, MIN_RANGE, _SMALL_S, _CAP, e, J, ff,
        )  # fmt: skip
        return e, J, ff

    def write_rows(self, robot: Robot, q: Array, A: Array, b: Array, Aw: Array, bw: Array) -> Array:
        """:meth:`Task.write_rows` in one kernel (:func:`qpkin.tasks.kernels.pointing_task_rows`)."""
        target, rate = self._target_and_rate()
        xpos, xmat, i = self._pose_arrays
        e = np.empty(2)
        kernels.pointing_task_rows(
            xpos, xmat, i, robot.jac_world_aligned_model(self._fid), self._dof_index, self.axis,
            target, rate, self._LOOK_AT, MIN_RANGE, _SMALL_S, _CAP, self.gain, self.weight,
            self._rows_idx, e, A, b, Aw, bw,
        )  # fmt: skip
        return e


@register
class AxisAlignTask(_PointingTask):
    """Keep a tool axis along a world direction (2 axes b1 b2), the rotation about it free.

    e = Bᵀ r with r the rotation vector taking u = R a onto d, A = −Bᵀ M J_ω, ẋ_ff = Bᵀ N ω_d
    (:mod:`qpkin.tasks.pointing`). Targets: ``direction`` (3, world, normalised, non-zero) and
    ``angular_velocity`` ω_d (3, rad/s, world): the direction moves as ḋ = ω_d × d (the part of
    ω_d along d does nothing).

    Args:
        frame: The controlled frame (site or body; `qpkin robots` lists them).
        axis: The tool axis a (3, in the frame's coordinates; normalised, must be non-zero).
        direction: The initial wanted direction d (3, world; normalised, must be non-zero).
            Default: the axis's direction at the first tick.
    """

    kind = "axis_align"
    target_keys = ("direction", "angular_velocity")
    target_wire = "values"

    def __init__(
        self,
        name: str,
        *,
        frame: str,
        axis: Sequence[float],
        direction: Sequence[float] | None = None,
        gain: float | Sequence[float] = 1.0,
        weight: float | Sequence[float] = 1.0,
        priority: int = 0,
        mask: Sequence[bool] | None = None,
        residual_damping: Annotated[float, Ge(0)] | None = None,
    ) -> None:
        super().__init__(name, frame=frame, axis=axis, gain=gain, weight=weight, priority=priority,
                         mask=mask, residual_damping=residual_damping)  # fmt: skip
        self.target_direction: Array | None = (
            None if direction is None else unit(direction, f"{name}.direction")
        )
        self.target_angular_velocity: Array = np.zeros(3)

    def init_target(self, robot: Robot, q: Array) -> None:
        if self.target_direction is None:
            self.target_direction = self.tool_axis(robot)

    def _target_and_rate(self) -> tuple[Array, Array]:
        assert self.target_direction is not None
        return self.target_direction, self.target_angular_velocity


@register
class LookAtTask(_PointingTask, PoseReferenced):
    """Point a camera or tool axis at a world point (2 axes b1 b2), the rotation about it free.

    d = (x_t − p)/ρ toward the point x_t from the frame origin p, ρ = ‖x_t − p‖; e = Bᵀ r,
    A = −Bᵀ(M J_ω − N [d]× J_v/ρ), ẋ_ff = Bᵀ N [d]× ẋ_t/ρ (:mod:`qpkin.tasks.pointing`; the
    frame's own translation turns d too). Targets: ``position`` x_t (3, m, world) and
    ``velocity`` ẋ_t (3, m/s, world). A point within 1 mm of the frame origin: zero rows for
    that tick (status near_singular at the top level). A Cartesian trajectory drives the point.

    Args:
        frame: The controlled frame (site or body; `qpkin robots` lists them).
        axis: The camera/tool axis a (3, in the frame's coordinates; normalised, must be
            non-zero).
        target_point: The initial point x_t looked at (3, m, world). Default: the point 1 m
            along the axis at the first tick.
    """

    kind = "look_at"
    target_keys = ("position", "velocity")
    target_wire = "position"
    _LOOK_AT = True

    def __init__(
        self,
        name: str,
        *,
        frame: str,
        axis: Sequence[float],
        target_point: Sequence[float] | None = None,
        gain: float | Sequence[float] = 1.0,
        weight: float | Sequence[float] = 1.0,
        priority: int = 0,
        mask: Sequence[bool] | None = None,
        residual_damping: Annotated[float, Ge(0)] | None = None,
    ) -> None:
        super().__init__(name, frame=frame, axis=axis, gain=gain, weight=weight, priority=priority,
                         mask=mask, residual_damping=residual_damping)  # fmt: skip
        self.target_position: Array | None = (
            None if target_point is None else vector(target_point, 3, f"{name}.target_point")
        )
        self.target_velocity: Array = np.zeros(3)

    def init_target(self, robot: Robot, q: Array) -> None:
        if self.target_position is None:
            self.target_position = robot.pose(self._fid)[:3, 3] + HOLD_RANGE * self.tool_axis(robot)

    def reference_pose(self, robot: Robot) -> Array:
        """The frame's rotation at the point looked at (x_t, or the point 1 m along the axis
        when no target is set): a trajectory moves the point from there."""
        T = robot.pose(self._fid).copy()
        T[:3, 3] = (
            self.target_position
            if self.target_position is not None
            else T[:3, 3] + HOLD_RANGE * self.tool_axis(robot)
        )
        return T

    @classmethod
    def target_from_sample(cls, pose: Array, twist: Array) -> dict[str, Any]:
        return {"position": pose[:3, 3].copy(), "velocity": twist[:3]}

    def actual_point(self, robot: Robot) -> Array:
        """The point of the line of sight nearest the target, p + max(0, (x_t − p)·u) u (m,
        world; the frame origin p before a target is set): what a run's report draws against
        the target's path. It equals x_t when the task's error is zero."""
        p = robot.pose(self._fid)[:3, 3]
        if self.target_position is None:
            return p.copy()
        u = self.tool_axis(robot)
        out: Array = p + max(0.0, float((self.target_position - p) @ u)) * u
        return out

    def _target_and_rate(self) -> tuple[Array, Array]:
        assert self.target_position is not None
        return self.target_position, self.target_velocity
