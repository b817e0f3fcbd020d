"""Joint position limits, as boxes on θ̇ for one tick.

Two boxes, resolved at different ranks (qpkin.limits.combine):

1. **hard** (the model range, never left): θ_base + θ̇ Δt ∈ [θ_min, θ_max], and, when the
   controller also has an acceleration bound θ̈_max, the braking condition that from the next
   position the joint can still stop inside the range:

       θ̇ Δt + θ̇² / (2 θ̈_max) ≤ D,   D = θ_max − θ_base   ⇒   θ̇ ≤ −θ̈_max Δt + √((θ̈_max Δt)² + 2 θ̈_max D)

   (and symmetrically at θ_min). Decelerating by θ̈_max Δt per tick keeps this true at every
   later tick, so a state that satisfies it never becomes infeasible.
2. **damper** (soft, the margin band): the velocity damper of the design notes. With
   x = θ_max − m − θ_base (the distance to the margin edge, negative inside the band),

       θ̇ ≤ u(x),   u(x) = γ x / Δt                                        (no θ̈_max)
                   u(x) = sign(x) min(γ |x| / Δt, braking(|x|))             (with θ̈_max)

   and symmetrically at θ_min, 0 < γ ≤ 1, so the arm slows down before it reaches θ_max − m
   instead of arriving at full speed. Under an acceleration bound the braking cap makes the
   damper a curve the joint can follow: it never asks for more deceleration than θ̈_max, so
   the acceleration bound never has to relax it, and a joint driven into the limit comes to
   rest at θ_max − m without a limit cycle (docs/derivations.md §10). ``braking_damper=False``
   restores the plain γ x/Δt (which, combined with the acceleration bound, can oscillate
   between the two at ±θ̈_max Δt).
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from annotated_types import Ge, Gt, Le

from ..errors import InvalidInput
from ..robot import Robot
from . import kernels
from .base import RANK_POSITION_DAMPER, RANK_POSITION_HARD, Array, BoxLimit, Limit, register


def braking_speed(distance: Array, a_max: Array, dt: float) -> Array:
    """Largest θ̇ ≥ 0 with θ̇ Δt + θ̇²/(2 θ̈_max) ≤ distance (distance clipped at 0), rad/s.

    θ̇ = −θ̈_max Δt + √((θ̈_max Δt)² + 2 θ̈_max max(d, 0)) (:func:`qpkin.limits.kernels.braking`);
    the arguments broadcast like numpy arrays.
    """
    d, a = np.broadcast_arrays(np.asarray(distance, dtype=np.float64), np.asarray(a_max, dtype=np.float64))
    d_flat, a_flat = np.ascontiguousarray(d).ravel(), np.ascontiguousarray(a).ravel()
    out = np.empty(d_flat.shape[0])
    kernels.braking_speed(d_flat, a_flat, float(dt), out)
    return out.reshape(d.shape)


@register
class JointPositionLimit(BoxLimit):
    """Keep θ in the model's range; slow down inside the margin (velocity damper).

    Args:
        margin: Band inside each limit where the damper acts, rad (≥ 0).
        gain: Velocity-damper gain γ in (0, 1]: θ̇ ≤ γ(θ_max − m − θ)/Δt.
        braking_damper: Under an acceleration limit, cap the damper by the braking speed to the
            margin edge, so that a joint driven into its limit comes to rest without a limit
            cycle (docs/derivations.md §10); false: the plain γ(θ_max − m − θ)/Δt.
    """

    name = "joint_position"
    kind = "joint_position"

    def __init__(
        self, margin: Annotated[float, Ge(0)] = 0.0, gain: Annotated[float, Gt(0), Le(1)] = 0.5,
        braking_damper: bool = True,
    ) -> None:  # fmt: skip
        if not (np.isfinite(margin) and margin >= 0.0):
            raise InvalidInput("joint_position.margin", f"must be ≥ 0 rad, got {margin!r}")
        if not (np.isfinite(gain) and 0.0 < gain <= 1.0):
            raise InvalidInput("joint_position.gain", f"must be in (0, 1], got {gain!r}")
        if not isinstance(braking_damper, (bool, np.bool_)):
            raise InvalidInput("joint_position.braking_damper",
                               f"must be true or false, got {braking_damper!r}")
        self.margin = float(margin)
        self.gain = float(gain)
        self.braking_damper = bool(braking_damper)
        self.a_brake: Array | None = None
        self._brake: Array = np.zeros(0)
        self._q_min: Array = np.zeros(0)
        self._q_max: Array = np.zeros(0)

    def bind(self, robot: Robot, siblings: tuple[Limit, ...]) -> None:
        self._q_min, self._q_max = robot.q_min, robot.q_max
        width = self._q_max - self._q_min
        if np.any(np.isfinite(width) & (width <= 2.0 * self.margin)):
            raise InvalidInput("joint_position.margin", "margin leaves no range on some joint")
        from .velocity import JointAccelerationLimit  # a sibling kind, imported when bound

        acc = [s for s in siblings if isinstance(s, JointAccelerationLimit)]
        for a in acc:  # binding is idempotent; the acceleration bound must be sized first
            a.bind(robot, siblings)
        self.a_brake = np.min([a.a_max for a in acc], axis=0) if acc else None
        # Both sides at once: distances d = (θ_max − θ, θ − θ_min) from (θ_max, −θ_min).
        self._hi_lo = np.concatenate((self._q_max, -self._q_min))
        self._brake = np.zeros(0)
        if self.a_brake is not None:
            self._brake = np.concatenate((self.a_brake, self.a_brake))

    def box_layout(self) -> tuple[tuple[str, int], ...]:
        return ((self.name, RANK_POSITION_HARD), (self.name + "_damper", RANK_POSITION_DAMPER))

    def write_boxes(self, q_base: Array, qdot_prev: Array, dt: float, out: Array) -> None:
        """Hard box (range + braking) and damper box (module docstring), each with ub ≥ lb so
        that outside the range (or inside the margin band) the box still points back inside
        (:func:`qpkin.limits.kernels.position_boxes`)."""
        kernels.position_boxes(
            q_base, self._hi_lo, self._brake, dt, self.gain, self.margin, self.braking_damper, out
        )
