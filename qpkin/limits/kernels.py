"""Compiled kernels of the limits (numba, :mod:`qpkin.jit`): the boxes on θ̇ of each limit kind,
their rank-ordered combination and its provenance, and the command's final clip.

Units: rad, rad/s, rad/s², s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..jit import kernel


@kernel
def braking(distance: float, a_max: float, dt: float) -> float:
    """−θ̈ Δt + √((θ̈ Δt)² + 2 θ̈ max(d, 0)): the largest θ̇ ≥ 0 (rad/s) from which the joint
    can still stop within the distance d (rad) at deceleration θ̈ (rad/s²) after a tick Δt (s)."""
    adt = a_max * dt
    return -adt + math.sqrt(adt * adt + 2.0 * a_max * max(distance, 0.0))


@kernel
def braking_speed(distance: Any, a_max: Any, dt: float, out: Any) -> None:
    """out_i = :func:`braking` (d_i, θ̈_i, Δt) for 1-D arrays."""
    for i in range(distance.shape[0]):
        out[i] = braking(distance[i], a_max[i], dt)


@kernel
def position_boxes(
    q_base: Any, hi_lo: Any, brake: Any, dt: float, gain: float, margin: float,
    damper_brakes: bool, out: Any,
) -> None:  # fmt: skip
    """The joint position limit's two boxes on θ̇ (qpkin.limits.position).

    With d = (θ_max − θ, θ − θ_min) (``hi_lo`` = (θ_max, −θ_min)): hard = d/Δt, capped by the
    braking speed when ``brake`` (= (θ̈_max, θ̈_max)) is not empty; damper = γ x/Δt with
    x = d − m, and, when ``damper_brakes`` and ``brake`` is not empty,
    sign(x) min(γ|x|/Δt, braking(|x|, θ̈_max, Δt)) (the margin edge is approached, and
    returned to from inside the band, no faster than the joint can stop there).
    out[0] = (lb, ub) of the hard box, out[1] of the damper, each with ub ≥ lb.
    """
    n = q_base.shape[0]
    brakes = brake.shape[0] > 0
    k = gain / dt
    for i in range(n):
        d_hi = hi_lo[i] - q_base[i]
        d_lo = hi_lo[n + i] + q_base[i]
        h_hi = d_hi / dt
        h_lo = d_lo / dt
        if brakes:
            h_hi = min(h_hi, braking(d_hi, brake[i], dt))
            h_lo = min(h_lo, braking(d_lo, brake[n + i], dt))
        lb = -h_lo
        out[0, 0, i] = lb
        out[0, 1, i] = max(h_hi, lb)
        x_hi = d_hi - margin
        x_lo = d_lo - margin
        u_hi = k * x_hi
        u_lo = k * x_lo
        if brakes and damper_brakes:
            u_hi = math.copysign(min(abs(u_hi), braking(abs(x_hi), brake[i], dt)), x_hi)
            u_lo = math.copysign(min(abs(u_lo), braking(abs(x_lo), brake[n + i], dt)), x_lo)
        lb = -u_lo
        out[1, 0, i] = lb
        out[1, 1, i] = max(u_hi, lb)


@kernel
def velocity_box(v_max: Any, out: Any) -> None:
    """out[0] = (lb, ub) = (−θ̇_max, θ̇_max) (rad/s); out is (k, 2, n)."""
    for i in range(v_max.shape[0]):
        out[0, 0, i] = -v_max[i]
        out[0, 1, i] = v_max[i]


@kernel
def acceleration_box(qdot_prev: Any, a_max: Any, dt: float, out: Any) -> None:
    """out[0] = (lb, ub) = (θ̇_prev − θ̈_max Δt, θ̇_prev + θ̈_max Δt) (rad/s); out is (k, 2, n)."""
    for i in range(qdot_prev.shape[0]):
        s = a_max[i] * dt
        out[0, 0, i] = qdot_prev[i] - s
        out[0, 1, i] = qdot_prev[i] + s


@kernel
def combine_boxes(boxes: Any, order: Any, lb: Any, ub: Any) -> None:
    """Intersect the boxes (k, 2, n) in the given rank order; a later box that contradicts the
    earlier ones is clipped into them, so the earlier (higher-ranked) box wins."""
    n = lb.shape[0]
    first = order[0]
    for i in range(n):
        lo = boxes[first, 0, i]
        hi = boxes[first, 1, i]
        for r in range(1, order.shape[0]):
            b = order[r]
            new_lo = min(max(boxes[b, 0, i], lo), hi)
            hi = min(max(boxes[b, 1, i], lo), hi)
            lo = new_lo
        lb[i] = lo
        ub[i] = hi


@kernel
def box_provenance(boxes: Any, order: Any, lb_src: Any, ub_src: Any, relaxed: Any) -> None:
    """Which box set each side of the combined box, and which boxes were relaxed.

    Replays :func:`combine_boxes` from the unbounded box: lb_src[i] (ub_src[i]) is the index of
    the last box in ``order`` that raised joint i's lower (lowered its upper) bound, −1 if none;
    relaxed[j] is True when box j contradicted the boxes ranked above it (some lb_j > ub or
    ub_j < lb), so that it was clipped into them.
    """
    n = lb_src.shape[0]
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    for i in range(n):
        lb_src[i] = -1
        ub_src[i] = -1
    for r in range(order.shape[0]):
        b = order[r]
        relaxed[b] = False
        for i in range(n):
            bl, bu = boxes[b, 0, i], boxes[b, 1, i]
            if bl > hi[i] or bu < lo[i]:
                relaxed[b] = True
            new_lo = min(max(bl, lo[i]), hi[i])
            new_hi = min(max(bu, lo[i]), hi[i])
            if new_lo > lo[i]:
                lb_src[i] = b
            if new_hi < hi[i]:
                ub_src[i] = b
            lo[i] = new_lo
            hi[i] = new_hi


@kernel
def frame_speed_rows(jac: Any, dofs: Any, v_max: float, G: Any, h: Any) -> int:
    """The frame speed limit's six rows G θ̇ ≤ h: ±J_p θ̇ ≤ v_max (m/s); returns 6.

    ``jac`` is the frame's world-aligned Jacobian on the model's dofs (rows (v, ω)), of which
    the columns ``dofs`` are taken: rows 0–2 are +J_p (x, y, z), rows 3–5 are −J_p.
    """
    for a in range(3):
        for k in range(dofs.shape[0]):
            v = jac[a, dofs[k]]
            G[a, k] = v
            G[3 + a, k] = -v
        h[a] = v_max
        h[3 + a] = v_max
    return 6


@kernel
def finish(
    x: Any, lb: Any, ub: Any, G: Any, h: Any, q_base: Any, dt: float, q_min: Any, q_max: Any,
    tol: float, qdot: Any, q_next: Any,
) -> bool:  # fmt: skip
    """qdot = clip(x, lb, ub), q_next = clip(q_base + qdot Δt, θ_min, θ_max); True when some
    bound of the box or some row of G qdot ≤ h holds within ``tol`` (is active)."""
    active = False
    n = x.shape[0]
    for i in range(n):
        v = min(max(x[i], lb[i]), ub[i])
        qdot[i] = v
        q_next[i] = min(max(q_base[i] + v * dt, q_min[i]), q_max[i])
        if v - lb[i] <= tol or ub[i] - v <= tol:
            active = True
    for r in range(h.shape[0]):
        s = 0.0
        for j in range(n):
            s += G[r, j] * qdot[j]
        if h[r] - s <= tol:
            active = True
    return active


@kernel
def active_bounds(
    qdot: Any, lb: Any, ub: Any, G: Any, h: Any, boxes: Any, order: Any, tol: float,
    low: Any, high: Any, rows: Any, relaxed: Any,
) -> int:  # fmt: skip
    """Which bounds hold at qdot within ``tol``, and which box set each: the active-limit report.

    low[i] (high[i]) = the index of the box that set joint i's lower (upper) bound when that
    bound is active, −1 when it is active but no box set it, −2 when it is not active;
    rows[r] = row r of G qdot ≤ h is active; relaxed[j] as :func:`box_provenance` (written only
    when something is active). Returns the number of active bounds and rows.
    """
    n = qdot.shape[0]
    count = 0
    for i in range(n):
        low[i] = -1 if qdot[i] - lb[i] <= tol else -2
        high[i] = -1 if ub[i] - qdot[i] <= tol else -2
        count += (low[i] == -1) + (high[i] == -1)
    for r in range(h.shape[0]):
        s = 0.0
        for j in range(n):
            s += G[r, j] * qdot[j]
        rows[r] = h[r] - s <= tol
        count += rows[r]
    if count == 0 or order.shape[0] == 0:
        return count
    lb_src = np.empty(n, dtype=np.intp)
    ub_src = np.empty(n, dtype=np.intp)
    box_provenance(boxes, order, lb_src, ub_src, relaxed)
    for i in range(n):
        if low[i] == -1:
            low[i] = lb_src[i]
        if high[i] == -1:
            high[i] = ub_src[i]
    return count
