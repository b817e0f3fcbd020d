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
        capped = brakes and damper_brakes
        u_hi = damper(x_hi, gain, dt, brake[i] if capped else 0.0)
        u_lo = damper(x_lo, gain, dt, brake[n + i] if capped else 0.0)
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


@kernel
def damper(x: float, gain: float, dt: float, a_brake: float) -> float:
    """The velocity damper on a gap x (rad or m) for one tick Δt (s): the largest approach speed
    allowed, u(x) = γ x / Δt, and, when a_brake > 0 (the largest deceleration of the gap, rad/s²
    or m/s²), sign(x) min(γ|x|/Δt, :func:`braking` (|x|, a_brake, Δt)). Negative inside (x < 0):
    then it asks for a return at up to that speed."""
    u = gain * x / dt
    if a_brake > 0.0:
        u = math.copysign(min(abs(u), braking(abs(x), a_brake, dt)), x)
    return u


#: Share of a gap's largest deceleration that its damper plans to brake with (gap_bound).
BRAKE_SHARE = 0.5


@kernel
def gap_bound(x: float, gain: float, dt: float, a_brake: float, closing_prev: float) -> float:
    """The largest closing speed ċ of a gap x (m) allowed this tick (m/s), in the rank order of
    the joint boxes (qpkin.limits.combine): the hard bound x/Δt (the gap stays ≥ 0 after the step)
    first, then the acceleration bound, then the damper:

        U = min(x/Δt, max(u(x), ċ_prev − a_brake Δt))      (a_brake > 0)
        U = u(x) = γ x/Δt                                   (no acceleration bound)

    u = :func:`damper` braking at :data:`BRAKE_SHARE` · a_brake (the rest of the deceleration
    is left to the tasks, so that avoiding does not take all of it); ċ_prev the closing speed of
    the previous command; a_brake Δt the most the
    acceleration box lets the closing speed fall in one tick, so the acceleration bound relaxes the
    damper, never the hard bound, as for the joint boxes."""
    u = damper(x, gain, dt, BRAKE_SHARE * a_brake)
    if a_brake > 0.0:
        u = min(x / dt, max(u, closing_prev - a_brake * dt))
    return u


@kernel
def step_bound(qdot_prev: Any, v_max: Any, a_max: Any, dt: float) -> float:
    """s = Σ_i Δt min(θ̇_max,i, |θ̇_prev,i| + θ̈_max,i Δt) (rad): a bound on Σ|Δθ_i| over one tick
    (``a_max`` empty: Σ Δt θ̇_max,i)."""
    s = 0.0
    acc = a_max.shape[0] > 0
    for i in range(v_max.shape[0]):
        v = v_max[i]
        if acc:
            v = min(v, abs(qdot_prev[i]) + a_max[i] * dt)
        s += v * dt
    return s


@kernel
def halfspace_rows(
    jac: Any, dof: Any, p: Any, normals: Any, offsets: Any, margin: float, gain: float, dt: float,
    a_max: Any, qdot_prev: Any, G: Any, h: Any,
) -> int:  # fmt: skip
    """Rows g θ̇ ≤ U(offsetₖ − nₖᵀ p − margin), g = nₖᵀ J_p, of the half-spaces nₖᵀ p ≤ offsetₖ on
    a frame origin p (m), J_p = jac[:3] (3×nv world-aligned, columns ``dof``); U =
    :func:`gap_bound` with the braking deceleration Σ_i |g_i| θ̈_max,i and ċ_prev = g θ̇_prev
    (``a_max`` empty: no acceleration bound, U = γ x/Δt). Returns k."""
    k = normals.shape[0]
    n = dof.shape[0]
    acc = a_max.shape[0] > 0
    for r in range(k):
        x = offsets[r] - margin
        a_d = 0.0
        prev = 0.0
        for c in range(3):
            x -= normals[r, c] * p[c]
        for j in range(n):
            col = dof[j]
            g = normals[r, 0] * jac[0, col] + normals[r, 1] * jac[1, col] + normals[r, 2] * jac[2, col]
            G[r, j] = g
            prev += g * qdot_prev[j]
            if acc:
                a_d += abs(g) * a_max[j]
        h[r] = gap_bound(x, gain, dt, a_d, prev)
    return int(k)


@kernel
def sphere_broadphase(
    centres: Any, rbound: Any, pair_a: Any, pair_b: Any, d_influence: float, out: Any
) -> int:
    """Indices of the pairs whose bounding spheres are closer than ``d_influence`` (m):
    ‖c_a − c_b‖ − r_a − r_b < d_influence. Written into ``out``; returns their count."""
    m = 0
    for k in range(pair_a.shape[0]):
        a, b = pair_a[k], pair_b[k]
        dx = centres[a, 0] - centres[b, 0]
        dy = centres[a, 1] - centres[b, 1]
        dz = centres[a, 2] - centres[b, 2]
        if math.sqrt(dx * dx + dy * dy + dz * dz) - rbound[a] - rbound[b] < d_influence:
            out[m] = k
            m += 1
    return m


@kernel
def _point_row(
    jac: Any, origin: Any, p: Any, nx: float, ny: float, nz: float, dof: Any, sign: float, out: Any
) -> None:
    """out_j += sign · nᵀ J_p(p)[:, dof_j], with J_p(p) = J_p(o) + J_ω × (p − o) (the velocity
    of the material point p of a body whose origin o has the 6×nv Jacobian ``jac``):
    nᵀ(jp_i + jr_i × r) = nᵀ jp_i + jr_i · (r × n)."""
    rx, ry, rz = p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]
    cx, cy, cz = ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx
    for j in range(dof.shape[0]):
        i = dof[j]
        out[j] += sign * (nx * jac[0, i] + ny * jac[1, i] + nz * jac[2, i]
                          + cx * jac[3, i] + cy * jac[4, i] + cz * jac[5, i])  # fmt: skip


@kernel
def _core_points(
    core: int, xpos: Any, xmat: Any, half_length: float, witness: Any, out: Any
) -> int:
    """The points a geom's distance rows are written at: a capsule's two segment ends
    (x ± L R e_z), a sphere's centre, else the witness point. Returns how many (1 or 2)."""
    if core == 2:
        for c in range(3):
            out[0, c] = xpos[c] + half_length * xmat[3 * c + 2]
            out[1, c] = xpos[c] - half_length * xmat[3 * c + 2]
        return 2
    for c in range(3):
        out[0, c] = xpos[c] if core == 1 else witness[c]
    return 1


@kernel
def collision_rows(
    near: Any, pair_a: Any, pair_b: Any, dist: Any, fromto: Any, xpos: Any, xmat: Any,
    core: Any, radius: Any, half_length: Any, rbound: Any, body: Any, is_obstacle: Any,
    twists: Any, jac: Any, body_xpos: Any, dof: Any, a_max: Any, qdot_prev: Any, step: float,
    reach: float, d_safe: float, gain: float, dt: float, G: Any, h: Any, row_pair: Any,
) -> int:  # fmt: skip
    """The rows of the near pairs ``near`` (indices into pair_a/pair_b, scene geom ids) of the
    collision limit (docs/derivations.md §11): for each core point c_k of geom a and c_l of b,

        g = nᵀ(J_a(c_k) − J_b(c_l)),   g θ̇ ≤ U(x_kl) + nᵀ v_b(c_l),
        x_kl = nᵀ(c_l − c_k) − r_a − r_b − d_safe − δ,

    n the unit normal from a to b at the witness points (fromto), v_b the obstacle's velocity at
    c_l (twist (v, ω) at its origin), U = :func:`gap_bound` of the closing speed g θ̇ − nᵀv_b, with
    braking deceleration Σ_i |g_i| θ̈_max,i and ċ_prev = g θ̇_prev − nᵀv_b, and δ the step's
    second-order margin: ½ ρ s² per robot side, plus 2 r_bound s
    for a robot geom without a round core, plus the obstacle rotation term. ``step`` = s (rad),
    ``reach`` = ρ (m). row_pair[r] = the index into ``near`` of row r. Returns the row count.
    """
    n = dof.shape[0]
    acc = a_max.shape[0] > 0
    pts = np.empty((4, 3))  # the core points: of geom a in rows 0–1, of geom b in rows 2–3
    pts_a, pts_b = pts[0:2], pts[2:4]
    # each core point's part of g (a's +nᵀJ_a(c_k), b's −nᵀJ_b(c_l)), once per point, not per row
    point_g = np.empty((4, n))
    rows = 0
    for t in range(near.shape[0]):
        k = near[t]
        a, b = pair_a[k], pair_b[k]
        d = dist[t]
        nx = fromto[t, 3] - fromto[t, 0]
        ny = fromto[t, 4] - fromto[t, 1]
        nz = fromto[t, 5] - fromto[t, 2]
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm < 1e-12 or abs(d) < 1e-12:  # touching: the normal from the centres
            nx = xpos[b, 0] - xpos[a, 0]
            ny = xpos[b, 1] - xpos[a, 1]
            nz = xpos[b, 2] - xpos[a, 2]
            norm = math.sqrt(nx * nx + ny * ny + nz * nz)
            if norm < 1e-12:
                nx, ny, nz, norm = 0.0, 0.0, 1.0, 1.0
        elif d < 0.0:
            norm = -norm  # penetrating: fromto points from b's surface into a's side
        nx, ny, nz = nx / norm, ny / norm, nz / norm
        delta = 0.5 * reach * step * step
        if core[a] == 0:
            delta += 2.0 * rbound[a] * step
        ob = is_obstacle[b]
        if ob:
            w = math.sqrt(twists[b, 3] ** 2 + twists[b, 4] ** 2 + twists[b, 5] ** 2) * dt
            delta += w * rbound[b] if core[b] == 0 else 0.5 * w * w * rbound[b]
        else:
            delta += 0.5 * reach * step * step
            if core[b] == 0:
                delta += 2.0 * rbound[b] * step
        ka = _core_points(core[a], xpos[a], xmat[a], half_length[a], fromto[t, 0:3], pts_a)
        kb = _core_points(core[b], xpos[b], xmat[b], half_length[b], fromto[t, 3:6], pts_b)
        ba, bb = body[a], body[b]
        for i in range(ka):
            for c in range(n):
                point_g[i, c] = 0.0
            _point_row(jac[ba], body_xpos[ba], pts_a[i], nx, ny, nz, dof, 1.0, point_g[i])
        # an obstacle's velocity nᵀv_b at each of its core points; else b's part of g
        nv_0 = nv_1 = 0.0
        if ob:
            o = xpos[b]
            wx, wy, wz = twists[b, 3], twists[b, 4], twists[b, 5]
            for j in range(kb):
                rx, ry, rz = pts_b[j, 0] - o[0], pts_b[j, 1] - o[1], pts_b[j, 2] - o[2]
                vx = twists[b, 0] + wy * rz - wz * ry
                vy = twists[b, 1] + wz * rx - wx * rz
                vz = twists[b, 2] + wx * ry - wy * rx
                if j == 0:
                    nv_0 = nx * vx + ny * vy + nz * vz
                else:
                    nv_1 = nx * vx + ny * vy + nz * vz
        else:
            for j in range(kb):
                for c in range(n):
                    point_g[2 + j, c] = 0.0
                _point_row(jac[bb], body_xpos[bb], pts_b[j], nx, ny, nz, dof, -1.0, point_g[2 + j])
        for i in range(ka):
            for j in range(kb):
                x = (nx * (pts_b[j, 0] - pts_a[i, 0]) + ny * (pts_b[j, 1] - pts_a[i, 1])
                     + nz * (pts_b[j, 2] - pts_a[i, 2]) - radius[a] - radius[b] - d_safe - delta)  # fmt: skip
                # g = 0 + nᵀJ_a(c_k) − nᵀJ_b(c_l), summed in this order (both parts start at 0 and
                # never hold −0, so the sum of the parts equals the running sum bit for bit)
                nv = (nv_0 if j == 0 else nv_1) if ob else 0.0
                a_d = 0.0
                prev = -nv
                g_sum = 0.0
                for c in range(n):
                    gc = point_g[i, c] if ob else point_g[i, c] + point_g[2 + j, c]
                    G[rows, c] = gc
                    prev += gc * qdot_prev[c]
                    if acc:
                        a_d += abs(gc) * a_max[c]
                    g_sum += abs(gc)
                bound = gap_bound(x, gain, dt, a_d, prev) + nv
                if g_sum < 1e-12 and bound >= 0.0:
                    continue  # no joint moves this gap, and it holds: no row
                h[rows] = bound
                row_pair[rows] = t
                rows += 1
    return rows


@kernel
def _segment_ends(core: int, xpos: Any, xmat: Any, half_length: float, out: Any) -> None:
    """out[0], out[1] = a round geom's core segment: a capsule's x ± L R e_z, a sphere's centre twice."""
    h = half_length if core == 2 else 0.0
    for c in range(3):
        out[0, c] = xpos[c] + h * xmat[3 * c + 2]
        out[1, c] = xpos[c] - h * xmat[3 * c + 2]


@kernel
def round_distances(
    cand: Any, n_cand: int, pair_a: Any, pair_b: Any, is_round: Any, core: Any, radius: Any,
    half_length: Any, xpos: Any, xmat: Any, d_influence: float, dist: Any, fromto: Any, near: Any,
    other: Any,
) -> Any:  # fmt: skip
    """The distances of the candidate pairs of two round geoms (spheres and capsules), in closed
    form: the closest points c_a, c_b of the two core segments (Ericson, Real-Time Collision
    Detection §5.1.9), d = ‖c_b − c_a‖ − r_a − r_b, witness points c_a + r_a n, c_b − r_b n with
    n = (c_b − c_a)/‖c_b − c_a‖ (MuJoCo's from-to convention). Pairs with d < d_influence go to
    near/dist/fromto (from index 0); candidates with a non-round geom go to ``other`` (for
    ``mujoco.mj_geomDistance``). Returns (near count, other count)."""
    seg_a = np.empty((2, 3))
    seg_b = np.empty((2, 3))
    t_near = 0
    t_other = 0
    for i in range(n_cand):
        k = cand[i]
        a, b = pair_a[k], pair_b[k]
        if not (is_round[a] and is_round[b]):
            other[t_other] = k
            t_other += 1
            continue
        _segment_ends(core[a], xpos[a], xmat[a], half_length[a], seg_a)
        _segment_ends(core[b], xpos[b], xmat[b], half_length[b], seg_b)
        d1x, d1y, d1z = seg_a[1, 0] - seg_a[0, 0], seg_a[1, 1] - seg_a[0, 1], seg_a[1, 2] - seg_a[0, 2]
        d2x, d2y, d2z = seg_b[1, 0] - seg_b[0, 0], seg_b[1, 1] - seg_b[0, 1], seg_b[1, 2] - seg_b[0, 2]
        rx, ry, rz = seg_a[0, 0] - seg_b[0, 0], seg_a[0, 1] - seg_b[0, 1], seg_a[0, 2] - seg_b[0, 2]
        aa = d1x * d1x + d1y * d1y + d1z * d1z
        ee = d2x * d2x + d2y * d2y + d2z * d2z
        ff = d2x * rx + d2y * ry + d2z * rz
        s = 0.0
        t = 0.0
        if aa <= 1e-18 and ee <= 1e-18:
            s = 0.0
            t = 0.0
        elif aa <= 1e-18:
            t = min(max(ff / ee, 0.0), 1.0)
        else:
            cc = d1x * rx + d1y * ry + d1z * rz
            if ee <= 1e-18:
                s = min(max(-cc / aa, 0.0), 1.0)
            else:
                bb = d1x * d2x + d1y * d2y + d1z * d2z
                denom = aa * ee - bb * bb
                s = min(max((bb * ff - cc * ee) / denom, 0.0), 1.0) if denom > 1e-18 else 0.0
                t = (bb * s + ff) / ee
                if t < 0.0:
                    t = 0.0
                    s = min(max(-cc / aa, 0.0), 1.0)
                elif t > 1.0:
                    t = 1.0
                    s = min(max((bb - cc) / aa, 0.0), 1.0)
        cax, cay, caz = seg_a[0, 0] + s * d1x, seg_a[0, 1] + s * d1y, seg_a[0, 2] + s * d1z
        cbx, cby, cbz = seg_b[0, 0] + t * d2x, seg_b[0, 1] + t * d2y, seg_b[0, 2] + t * d2z
        vx, vy, vz = cbx - cax, cby - cay, cbz - caz
        length = math.sqrt(vx * vx + vy * vy + vz * vz)
        d = length - radius[a] - radius[b]
        if d >= d_influence:
            continue
        if length > 1e-12:
            vx, vy, vz = vx / length, vy / length, vz / length
        else:
            vx, vy, vz = 0.0, 0.0, 0.0
        dist[t_near] = d
        near[t_near] = k
        fromto[t_near, 0] = cax + radius[a] * vx
        fromto[t_near, 1] = cay + radius[a] * vy
        fromto[t_near, 2] = caz + radius[a] * vz
        fromto[t_near, 3] = cbx - radius[b] * vx
        fromto[t_near, 4] = cby - radius[b] * vy
        fromto[t_near, 5] = cbz - radius[b] * vz
        t_near += 1
    return t_near, t_other


@kernel
def near_body_jacobians(
    near: Any, pair_a: Any, pair_b: Any, body: Any, body_dofnum: Any, body_dofadr: Any,
    body_parentid: Any, body_rootid: Any, dof_parentid: Any, cdof: Any, subtree_com: Any,
    body_xpos: Any, jac: Any, done: Any,
) -> int:  # fmt: skip
    """jac[b] = the 6×nv world-aligned Jacobian (ṗ; ω) of the origin o_b of every body b that a
    near pair's geom moves with, from MuJoCo's motion axes after ``mj_kinematics`` +
    ``mj_comPos`` (what ``mujoco.mj_jacBody`` computes): for each dof i on the chain from b to
    the world (``dof_parentid``),

        J_ω[:, i] = cdof_ang,i,    J_v[:, i] = cdof_lin,i + cdof_ang,i × (o_b − c_root),

    c_root the subtree centre of mass of b's root body; every other column 0. A body without
    dofs takes its nearest moving ancestor's chain (the world body: all zeros). ``done`` (one
    flag per body, cleared here) lists the bodies written; returns their count. The point
    Jacobian at a witness point p of b is then J_v − [p − o_b]× J_ω (:func:`_point_row`)."""
    for b in range(done.shape[0]):
        done[b] = False
    count = 0
    nv = jac.shape[2]
    for t in range(near.shape[0]):
        k = near[t]
        for side in range(2):
            b0 = body[pair_a[k]] if side == 0 else body[pair_b[k]]
            if done[b0]:
                continue
            done[b0] = True
            count += 1
            for r in range(6):
                for i in range(nv):
                    jac[b0, r, i] = 0.0
            b = b0
            while b > 0 and body_dofnum[b] == 0:
                b = body_parentid[b]
            if b == 0:
                continue
            c = subtree_com[body_rootid[b0]]
            ox, oy, oz = body_xpos[b0, 0] - c[0], body_xpos[b0, 1] - c[1], body_xpos[b0, 2] - c[2]
            i = body_dofadr[b] + body_dofnum[b] - 1
            while i >= 0:
                wx, wy, wz = cdof[i, 0], cdof[i, 1], cdof[i, 2]
                jac[b0, 0, i] = cdof[i, 3] + wy * oz - wz * oy
                jac[b0, 1, i] = cdof[i, 4] + wz * ox - wx * oz
                jac[b0, 2, i] = cdof[i, 5] + wx * oy - wy * ox
                jac[b0, 3, i] = wx
                jac[b0, 4, i] = wy
                jac[b0, 5, i] = wz
                i = dof_parentid[i]
    return count


@kernel
def near_round_pairs(
    robot_xpos: Any, robot_xmat: Any, robot_ids: Any, xpos: Any, xmat: Any, rbound: Any,
    pair_a: Any, pair_b: Any, d_influence: float, cand: Any, is_round: Any, core: Any,
    radius: Any, half_length: Any, dist: Any, fromto: Any, near: Any, other: Any,
) -> Any:  # fmt: skip
    """The first half of a collision tick in one call: the robot geoms' world poses copied into
    the scene (xpos[i] = robot_xpos[robot_ids[i]], the same for xmat; ``robot_ids`` empty when
    the caller has synced the scene itself), then :func:`sphere_broadphase` and
    :func:`round_distances`. Returns (near count, other count) as round_distances does."""
    for i in range(robot_ids.shape[0]):
        s = robot_ids[i]
        for c in range(3):
            xpos[i, c] = robot_xpos[s, c]
        for c in range(9):
            xmat[i, c] = robot_xmat[s, c]
    m = sphere_broadphase(xpos, rbound, pair_a, pair_b, d_influence, cand)
    return round_distances(
        cand, m, pair_a, pair_b, is_round, core, radius, half_length, xpos, xmat, d_influence,
        dist, fromto, near, other,
    )  # fmt: skip


@kernel
def near_pair_rows(
    n_near: int, near: Any, pair_a: Any, pair_b: Any, dist: Any, fromto: Any, xpos: Any,
    xmat: Any, core: Any, radius: Any, half_length: Any, rbound: Any, body: Any,
    is_obstacle: Any, twists: Any, body_dofnum: Any, body_dofadr: Any, body_parentid: Any,
    body_rootid: Any, dof_parentid: Any, cdof: Any, subtree_com: Any, body_xpos: Any, jac: Any,
    done: Any, dof: Any, v_max: Any, a_max: Any, qdot_prev: Any, reach: float, d_safe: float,
    gain: float, dt: float, G: Any, h: Any, row_pair: Any,
) -> int:  # fmt: skip
    """The second half of a collision tick in one call, for a robot without joint couplings:
    :func:`near_body_jacobians` of the first ``n_near`` near pairs, the step bound s =
    :func:`step_bound` and :func:`collision_rows`. Returns the row count."""
    nr = near[:n_near]
    near_body_jacobians(
        nr, pair_a, pair_b, body, body_dofnum, body_dofadr, body_parentid, body_rootid,
        dof_parentid, cdof, subtree_com, body_xpos, jac, done,
    )  # fmt: skip
    step = step_bound(qdot_prev, v_max, a_max, dt)
    return collision_rows(
        nr, pair_a, pair_b, dist[:n_near], fromto[:n_near], xpos, xmat, core, radius,
        half_length, rbound, body, is_obstacle, twists, jac, body_xpos, dof, a_max, qdot_prev,
        step, reach, d_safe, gain, dt, G, h, row_pair,
    )  # fmt: skip


#: The parts of a collision workspace's int buffer (:func:`pack_workspace`), in order: the pairs'
#: geoms, the broadphase candidates, per scene geom its roundness, core and body and whether it
#: is an obstacle, the near pairs and the other (non-round) candidates, the robot model's body
#: and dof tree (as :func:`near_body_jacobians` reads it), the bodies written, the controlled
#: dofs, each row's near pair and the robot geom id of each robot scene geom.
WORKSPACE_INTS = (
    "pair_a", "pair_b", "cand", "is_round", "core", "near", "other", "body", "is_obstacle",
    "body_dofnum", "body_dofadr", "body_parentid", "body_rootid", "dof_parentid", "done", "dof",
    "row_pair", "robot_ids",
)  # fmt: skip
#: ... and of its float buffer: per scene geom r_bound, radius and half-length, the step's
#: θ̇_max and θ̈_max (empty: none), the near pairs' distances and from-to witness points (k × 6),
#: the body Jacobians (nbody × 6 × nv), and the scalars (d_influence, ρ, d_safe, γ).
WORKSPACE_FLOATS = ("rbound", "radius", "half_length", "v_max", "a_max", "dist", "fromto", "jac", "scalars")
_NI, _NF = len(WORKSPACE_INTS), len(WORKSPACE_FLOATS)
(_PAIR_A, _PAIR_B, _CAND, _IS_ROUND, _CORE, _NEAR, _OTHER, _BODY, _IS_OBSTACLE, _DOFNUM, _DOFADR,
 _PARENT, _ROOT, _DOF_PARENT, _DONE, _DOF, _ROW_PAIR, _ROBOT_IDS) = range(_NI)  # fmt: skip
_RBOUND, _RADIUS, _HALF, _V_MAX, _A_MAX, _DIST, _FROMTO, _JAC, _SCALARS = range(_NF)


def pack_workspace(ints: dict[str, Any], floats: dict[str, Any]) -> tuple[Any, Any, dict[str, Any]]:
    """The constant inputs and the scratch arrays of a collision tick in two buffers, so that
    :func:`collision_tick` takes 14 arguments instead of 42 (numba checks the type of every
    argument of every call). ``ints`` / ``floats``: each part of :data:`WORKSPACE_INTS` /
    :data:`WORKSPACE_FLOATS` by name (any shape; copied in C order; bools as 0/1).

    The int buffer starts with a header: the offsets of its parts (``_NI + 1`` entries), then
    those of the float buffer's parts (``_NF + 1``). Returns (int buffer, float buffer, each
    part by name as a view into its buffer, in its own shape; writes through it reach the
    kernel and the kernel's writes reach it)."""
    if tuple(ints) != WORKSPACE_INTS or tuple(floats) != WORKSPACE_FLOATS:
        raise ValueError("pack_workspace: the parts must be WORKSPACE_INTS and WORKSPACE_FLOATS, in order")
    head = _NI + 1 + _NF + 1
    int_parts = [np.ascontiguousarray(a, dtype=np.intp) for a in ints.values()]
    float_parts = [np.ascontiguousarray(a, dtype=np.float64) for a in floats.values()]
    int_off = np.cumsum([head] + [a.size for a in int_parts])
    float_off = np.cumsum([0] + [a.size for a in float_parts])
    ibuf = np.empty(int(int_off[-1]), dtype=np.intp)
    fbuf = np.empty(int(float_off[-1]), dtype=np.float64)
    ibuf[: _NI + 1] = int_off
    ibuf[_NI + 1 : head] = float_off
    views: dict[str, Any] = {}
    for buf, names, parts, offsets in ((ibuf, WORKSPACE_INTS, int_parts, int_off),
                                       (fbuf, WORKSPACE_FLOATS, float_parts, float_off)):  # fmt: skip
        for name, part, o in zip(names, parts, offsets[:-1].tolist(), strict=True):
            views[name] = buf[o : o + part.size].reshape(part.shape)
            views[name][...] = part
    return ibuf, fbuf, views


@kernel
def _part(buf: Any, head: Any, i: int) -> Any:
    """Part i of a packed buffer (:func:`pack_workspace`): buf[head[i] : head[i + 1]], 1-D."""
    return buf[head[i] : head[i + 1]]


@kernel
def collision_tick(
    ints: Any, floats: Any, robot_xpos: Any, robot_xmat: Any, xpos: Any, xmat: Any, twists: Any,
    cdof: Any, subtree_com: Any, body_xpos: Any, qdot_prev: Any, dt: float, G: Any, h: Any,
) -> Any:  # fmt: skip
    """:func:`round_pairs_tick` with its constant inputs and scratch arrays read from a
    workspace (:func:`pack_workspace`); the other arguments are the live ones: the robot's geom
    poses, the scene's geom poses and twists, the robot's motion axes, subtree centres of mass
    and body origins (after ``robot.update``), θ̇_prev, Δt and the rows' slots. Returns (near
    count, row count)."""
    hf = ints[_NI + 1 : _NI + _NF + 2]
    k = ints[_PAIR_A + 1] - ints[_PAIR_A]
    nbody = ints[_DONE + 1] - ints[_DONE]
    nv = ints[_DOF_PARENT + 1] - ints[_DOF_PARENT]
    sc = _part(floats, hf, _SCALARS)
    return round_pairs_tick(
        robot_xpos, robot_xmat, _part(ints, ints, _ROBOT_IDS), xpos, xmat,
        _part(floats, hf, _RBOUND), _part(ints, ints, _PAIR_A), _part(ints, ints, _PAIR_B), sc[0],
        _part(ints, ints, _CAND), _part(ints, ints, _IS_ROUND), _part(ints, ints, _CORE),
        _part(floats, hf, _RADIUS), _part(floats, hf, _HALF), _part(floats, hf, _DIST),
        _part(floats, hf, _FROMTO).reshape((k, 6)), _part(ints, ints, _NEAR),
        _part(ints, ints, _OTHER), _part(ints, ints, _BODY), _part(ints, ints, _IS_OBSTACLE),
        twists, _part(ints, ints, _DOFNUM), _part(ints, ints, _DOFADR),
        _part(ints, ints, _PARENT), _part(ints, ints, _ROOT), _part(ints, ints, _DOF_PARENT),
        cdof, subtree_com, body_xpos, _part(floats, hf, _JAC).reshape((nbody, 6, nv)),
        _part(ints, ints, _DONE), _part(ints, ints, _DOF), _part(floats, hf, _V_MAX),
        _part(floats, hf, _A_MAX), qdot_prev, sc[1], sc[2], sc[3], dt, G, h,
        _part(ints, ints, _ROW_PAIR),
    )  # fmt: skip


@kernel
def round_pairs_tick(
    robot_xpos: Any, robot_xmat: Any, robot_ids: Any, xpos: Any, xmat: Any, rbound: Any,
    pair_a: Any, pair_b: Any, d_influence: float, cand: Any, is_round: Any, core: Any,
    radius: Any, half_length: Any, dist: Any, fromto: Any, near: Any, other: Any, body: Any,
    is_obstacle: Any, twists: Any, body_dofnum: Any, body_dofadr: Any, body_parentid: Any,
    body_rootid: Any, dof_parentid: Any, cdof: Any, subtree_com: Any, body_xpos: Any, jac: Any,
    done: Any, dof: Any, v_max: Any, a_max: Any, qdot_prev: Any, reach: float, d_safe: float,
    gain: float, dt: float, G: Any, h: Any, row_pair: Any,
) -> Any:  # fmt: skip
    """A whole collision tick in one call when every monitored pair joins two spheres or
    capsules and the robot has no joint couplings: :func:`near_round_pairs` (no pair is left
    for ``mj_geomDistance``), then :func:`near_pair_rows`. Returns (near count, row count)."""
    t, _ = near_round_pairs(
        robot_xpos, robot_xmat, robot_ids, xpos, xmat, rbound, pair_a, pair_b, d_influence, cand,
        is_round, core, radius, half_length, dist, fromto, near, other,
    )  # fmt: skip
    if t == 0:
        return 0, 0
    k = near_pair_rows(
        t, near, pair_a, pair_b, dist, fromto, xpos, xmat, core, radius, half_length, rbound,
        body, is_obstacle, twists, body_dofnum, body_dofadr, body_parentid, body_rootid,
        dof_parentid, cdof, subtree_com, body_xpos, jac, done, dof, v_max, a_max, qdot_prev,
        reach, d_safe, gain, dt, G, h, row_pair,
    )  # fmt: skip
    return t, k
