"""Workspace limits on a frame's position: half-spaces nᵀp ≤ offset and axis-aligned boxes.

One row per half-space, with the damper of the collision and joint position limits
(:func:`qpkin.limits.kernels.damper`, :func:`qpkin.limits.kernels.halfspace_rows`):

    nᵀ J_p θ̇ ≤ u(offset − nᵀp − δ),   δ = ½ ρ s²,

J_p the frame's world-aligned linear Jacobian, ρ the robot's reach and s a bound on Σ|Δθ_i| over
the tick (:func:`qpkin.limits.collision.reach`, :func:`qpkin.limits.kernels.step_bound`), so that
nᵀp ≤ offset holds after the Euler step (docs/derivations.md §11).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import InvalidInput
from ..robot import Robot
from . import kernels
from .base import Array, InequalityLimit, Limit, register
from .collision import check_gain, reach, step_limits


class _HalfSpaces(InequalityLimit):
    """Half-spaces nₖᵀ p ≤ offsetₖ on the origin of one frame (module docstring)."""

    def _setup(self, frame: str, normals: Array, offsets: Array, names: tuple[str, ...], gain: float) -> None:
        self.frame = frame
        self._normals = np.ascontiguousarray(normals, dtype=np.float64)
        self._offsets = np.ascontiguousarray(offsets, dtype=np.float64)
        self._rows = names
        self.gain = check_gain(gain, f"{self.kind}.gain")
        self._fid = (0, 0)
        self._v_max, self._a_max = np.zeros(0), np.zeros(0)
        self._reach = 0.0

    def bind(self, robot: Robot, siblings: tuple[Limit, ...]) -> None:
        self._fid = robot.frame_id(self.frame)
        self._v_max, self._a_max = step_limits(robot, siblings)
        self._reach = reach(robot)

    def inequality_layout(self) -> tuple[str, ...]:
        return self._rows

    def write_inequalities(
        self, robot: Robot, q_base: Array, qdot_prev: Array, dt: float, G: Array, h: Array
    ) -> int:
        xpos, _, row = robot.frame_arrays(self._fid)
        s = float(kernels.step_bound(qdot_prev, self._v_max, self._a_max, dt))
        return int(
            kernels.halfspace_rows(
                robot.jac_world_aligned_model(self._fid),
                robot.dof_index,
                xpos[row],
                self._normals,
                self._offsets,
                0.5 * self._reach * s * s,
                self.gain,
                dt,
                self._a_max,
                qdot_prev,
                G,
                h,
            )
        )


def _vec3(value: Sequence[float], field: str) -> Array:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(field, f"not numeric ({exc})") from None
    if v.shape != (3,):
        raise InvalidInput(field, f"expected 3 values (x, y, z), got shape {v.shape}")
    if np.any(np.isnan(v)):
        raise InvalidInput(field, "contains NaN")
    return v


@register
class WorkspaceLimit(_HalfSpaces):
    """Keep a frame's origin inside an axis-aligned box, lower ≤ p ≤ upper (world, m).

    Six half-space rows (named ``workspace[<frame>]:+x`` for p_x ≤ upper_x, ``-x`` for
    −p_x ≤ −lower_x, ...); an infinite entry leaves that side open.

    Args:
        frame: The limited frame (site or body).
        lower: Lowest (x, y, z) of the frame origin in the world, m (-inf: open).
        upper: Highest (x, y, z) of the frame origin in the world, m (inf: open).
        gain: Velocity-damper gain γ in (0, 1].
    """

    kind = "workspace"

    def __init__(
        self,
        frame: str,
        lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None,
        gain: float = 0.5,
    ) -> None:
        self.name = f"workspace[{frame}]"
        lo = np.full(3, -np.inf) if lower is None else _vec3(lower, f"{self.name}.lower")
        hi = np.full(3, np.inf) if upper is None else _vec3(upper, f"{self.name}.upper")
        if np.any(lo > hi) or np.any(np.isposinf(lo)) or np.any(np.isneginf(hi)):
            raise InvalidInput(f"{self.name}.lower", f"must be ≤ upper, got {lo.tolist()} and {hi.tolist()}")
        self.lower, self.upper = lo, hi
        normals, offsets, names = [], [], []
        for sign, bound in ((1.0, hi), (-1.0, -lo)):
            for axis in range(3):
                if np.isfinite(bound[axis]):
                    nrm = np.zeros(3)
                    nrm[axis] = sign
                    normals.append(nrm)
                    offsets.append(bound[axis])
                    names.append(f"{self.name}:{'+' if sign > 0 else '-'}{'xyz'[axis]}")
        if not names:
            raise InvalidInput(f"{self.name}.upper", "the box is open on every side: give lower or upper")
        self._setup(frame, np.array(normals).reshape(-1, 3), np.array(offsets), tuple(names), gain)


@register
class WorkspaceHalfSpaceLimit(_HalfSpaces):
    """Keep a frame's origin in the half-space normal · p ≤ offset (world, m); both are divided
    by ‖normal‖ inside (the same half-space).

    One row, named ``halfspace[<frame>]``.

    Args:
        frame: The limited frame (site or body).
        normal: Outward normal n of the boundary plane in the world (any length ≠ 0).
        offset: The bound of n · p (m times ‖n‖; with a unit normal, the plane's offset in m).
        gain: Velocity-damper gain γ in (0, 1].
    """

    kind = "halfspace"

    def __init__(self, frame: str, normal: Sequence[float], offset: float, gain: float = 0.5) -> None:
        self.name = f"halfspace[{frame}]"
        nrm = _vec3(normal, f"{self.name}.normal")
        length = float(np.linalg.norm(nrm))
        if not (np.isfinite(length) and length > 1e-12):
            raise InvalidInput(f"{self.name}.normal", f"must be finite and nonzero, got {nrm.tolist()}")
        try:
            off = float(offset)
        except (TypeError, ValueError):
            raise InvalidInput(f"{self.name}.offset", f"not a number: {offset!r}") from None
        if not np.isfinite(off):
            raise InvalidInput(f"{self.name}.offset", f"must be finite, got {offset!r}")
        self.normal, self.offset = nrm / length, off / length
        self._setup(frame, self.normal.reshape(1, 3), np.array([self.offset]), (self.name,), gain)
