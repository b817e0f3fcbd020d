"""Compiled linear-algebra kernels of the tick (numba, see :mod:`qpkin.jit`).

Cholesky factor and solve, the normal equations of a level, the null-space basis and the
projected QP of a lower level, the feasibility test, the exact QP solve of a level (the
unconstrained minimiser, else Goldfarb and Idnani's dual active-set method), the primal
residual.
Results agree with the numpy/LAPACK formulas to round-off (tests/test_kernels.py).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .jit import kernel


@kernel
def cholesky(M: Any, L: Any) -> bool:
    """Lower Cholesky factor L of M (L Lᵀ = M, n×n, lower triangle written); False if M is not
    positive definite (a pivot ≤ 0 or NaN: the test of LAPACK ``dpotrf``)."""
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return True


@kernel
def cholesky_solve(L: Any, rhs: Any, x: Any) -> None:
    """x = (L Lᵀ)⁻¹ rhs for the lower factor L of :func:`cholesky` (forward, then back substitution)."""
    n = L.shape[0]
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@kernel
def normal_equations(Aw: Any, bw: Any, damping: float, H: Any, g: Any) -> None:
    """H = Awᵀ Aw + λ I and g = −Awᵀ bw (the level-0 QP of weighted rows Aw θ̇ ≈ bw).

    Accumulated row by row (each H[i, j] still sums over the rows in order, so the result is the
    same as the column-wise sum), reading Aw contiguously and skipping exact zeros: a posture
    task's rows hold one non-zero each, so they cost O(n), not O(n³).
    """
    m, n = Aw.shape
    for i in range(n):
        g[i] = 0.0
        for j in range(i + 1):
            H[i, j] = 0.0
    for r in range(m):
        b = bw[r]
        for i in range(n):
            a = Aw[r, i]
            if a == 0.0:
                continue
            for j in range(i + 1):
                H[i, j] += a * Aw[r, j]
            g[i] -= a * b
    for i in range(n):
        for j in range(i):
            H[j, i] = H[i, j]
        H[i, i] += damping


@kernel
def null_space_terms(
    Aw: Any, bw: Any, Z: Any, x: Any, lb: Any, ub: Any, G: Any, h: Any, damping: float,
    H: Any, g: Any, Gz: Any, hz: Any,
) -> int:
    """A lower level's QP in z for θ̇ = θ̇* + Z z (qpkin.hierarchy); returns the rows written.

    H = (Aw Z)ᵀ(Aw Z) + λI,  g = Zᵀ(Awᵀ(Aw θ̇* − bw) + λ θ̇*), and the inequality rows
    Z_i z ≤ ub_i − θ̇*_i (finite ub), −Z_i z ≤ θ̇*_i − lb_i (finite lb), G Z z ≤ h − G θ̇*,
    each right-hand side clipped at 0 (θ̇* is feasible: only round-off is removed).
    """
    m, n = Aw.shape
    k = Z.shape[1]
    AZ = np.zeros((m, k))
    for r in range(m):
        for j in range(k):
            s = 0.0
            for i in range(n):
                s += Aw[r, i] * Z[i, j]
            AZ[r, j] = s
    for a in range(k):
        for b in range(a + 1):
            s = 0.0
            for r in range(m):
                s += AZ[r, a] * AZ[r, b]
            H[a, b] = s
            H[b, a] = s
        H[a, a] += damping
    w = damping * x
    for r in range(m):
        res = -bw[r]
        for i in range(n):
            res += Aw[r, i] * x[i]
        for i in range(n):
            w[i] += Aw[r, i] * res
    for j in range(k):
        s = 0.0
        for i in range(n):
            s += Z[i, j] * w[i]
        g[j] = s
    rows = 0
    for i in range(n):
        if math.isfinite(ub[i]):
            for j in range(k):
                Gz[rows, j] = Z[i, j]
            hz[rows] = max(ub[i] - x[i], 0.0)
            rows += 1
    for i in range(n):
        if math.isfinite(lb[i]):
            for j in range(k):
                Gz[rows, j] = -Z[i, j]
            hz[rows] = max(x[i] - lb[i], 0.0)
            rows += 1
    for c in range(G.shape[0]):
        gx = 0.0
        for i in range(n):
            gx += G[c, i] * x[i]
        for j in range(k):
            s = 0.0
            for i in range(n):
                s += G[c, i] * Z[i, j]
            Gz[rows, j] = s
        hz[rows] = max(h[c] - gx, 0.0)
        rows += 1
    return rows


@kernel
def feasible(x: Any, lb: Any, ub: Any, G: Any, h: Any) -> bool:
    """lb ≤ x ≤ ub and G x ≤ h, and x finite (G may have zero rows)."""
    n = x.shape[0]
    ss = 0.0
    for i in range(n):
        if x[i] < lb[i] or x[i] > ub[i]:
            return False
        ss += x[i] * x[i]
    for r in range(h.shape[0]):
        s = 0.0
        for j in range(n):
            s += G[r, j] * x[j]
        if s > h[r]:
            return False
    return math.isfinite(ss)


@kernel
def not_positive_definite_shifted(A: Any, s2: float) -> bool:
    """True when A Aᵀ − s² I (m ≤ n; else Aᵀ A − s² I) is not positive definite, i.e. when the
    smallest singular value of A is below s (the controller's near-singularity test)."""
    m, n = A.shape
    wide = m <= n
    k = m if wide else n
    M = np.empty((k, k))
    for i in range(k):
        for j in range(i + 1):
            s = 0.0
            if wide:
                for c in range(n):
                    s += A[i, c] * A[j, c]
            else:
                for r in range(m):
                    s += A[r, i] * A[r, j]
            M[i, j] = s
            M[j, i] = s
        M[i, i] -= s2
    L = np.empty((k, k))
    return not cholesky(M, L)


@kernel
def primal_residual(x: Any, lb: Any, ub: Any, G: Any, h: Any, C: Any, d: Any) -> float:
    """Largest violation of lb ≤ x ≤ ub, G x ≤ h, C x = d at x (0 if feasible; inf if x is not
    finite). G/h and C/d may have zero rows."""
    n = x.shape[0]
    ss = 0.0
    for i in range(n):
        ss += x[i] * x[i]
    if not math.isfinite(ss):
        return math.inf
    r = 0.0
    for i in range(n):
        r = max(r, lb[i] - x[i], x[i] - ub[i])
    for k in range(h.shape[0]):
        s = 0.0
        for j in range(n):
            s += G[k, j] * x[j]
        r = max(r, s - h[k])
    for k in range(d.shape[0]):
        s = 0.0
        for j in range(n):
            s += C[k, j] * x[j]
        r = max(r, abs(s - d[k]))
    return r


@kernel
def all_finite(a: Any) -> bool:
    """True when every entry of the 1-D array a is finite."""
    for i in range(a.shape[0]):  # noqa: SIM110 - a loop numba compiles, no generator
        if not math.isfinite(a[i]):
            return False
    return True


@kernel
def null_space_basis(A: Any, rtol: float, Z: Any) -> int:
    """Z[:, :k] = an orthonormal basis of null(A) (A Z = 0, ZᵀZ = I); returns k
    (:func:`ranked_null_space_basis` with no rank floor)."""
    k, _ = ranked_null_space_basis(A, rtol, 0, Z)
    return k


@kernel
def ranked_null_space_basis(A: Any, rtol: float, min_rank: int, Z: Any) -> tuple[int, float]:
    """Z[:, :k] = an orthonormal basis of null(A) (A Z = 0, ZᵀZ = I); returns k and the
    conditioning ratio ρ = |R_{r−1,r−1}| / |R_00| of the rank kept (1 when r = 0).

    Householder QR of Aᵀ with column pivoting, Aᵀ P = Q R (a rank-revealing factorisation:
    |R_00| ≥ |R_11| ≥ …, |R_00| the largest row norm of A): the rank r counts the pivots
    |R_jj| > rtol·|R_00|, and Z = the last n − r columns of Q. A with no rows (or zero): Z = I,
    k = n. Z is (n, ≥k), C-ordered.

    ``min_rank``: the rank counts as at least min(min_rank, n) — the factorisation goes on past
    the numerical rank (pivots ≤ rtol·|R_00|, down to an exactly zero residual) and Z leaves out
    those columns too, so the direction a singularity frees (the pivot that fell to zero) is not
    added to Z. Every column of Z is still in the numerical null(A); ρ is then about 0.
    """
    m, n = A.shape
    W = np.empty((n, m))  # Aᵀ, reduced in place
    for i in range(m):
        for j in range(n):
            W[j, i] = A[i, j]
    V = np.zeros((n, n))  # Householder vectors, column j acting on rows j..n-1
    beta = np.zeros(n)
    r = 0
    r00 = 0.0
    r_last = 0.0
    for j in range(min(m, n)):
        best, best_c = -1.0, j
        for c in range(j, m):
            s = 0.0
            for i in range(j, n):
                s += W[i, c] * W[i, c]
            if s > best:
                best, best_c = s, c
        norm = math.sqrt(best)
        if j == 0:
            r00 = norm
        if norm == 0.0 or (not norm > rtol * r00 and j >= min_rank):
            break
        if best_c != j:
            for i in range(n):
                W[i, j], W[i, best_c] = W[i, best_c], W[i, j]
        alpha = -norm if W[j, j] >= 0.0 else norm
        vv = 0.0
        for i in range(j, n):
            V[i, j] = W[i, j]
        V[j, j] -= alpha
        for i in range(j, n):
            vv += V[i, j] * V[i, j]
        if vv > 0.0:
            beta[j] = 2.0 / vv
            reflect(V, j, beta[j], W, j + 1, m)
        W[j, j] = alpha
        r_last = norm
        r += 1
    kept = min(max(r, min_rank), n)  # columns r..kept−1 of Q: left out (a rank floor)
    rho = 1.0 if kept == 0 else (r_last / r00 if kept == r and r00 > 0.0 else 0.0)
    k = n - kept
    for i in range(n):  # Z = H_0 ⋯ H_{r−1} [0; I], its last k columns
        for c in range(k):
            Z[i, c] = 1.0 if i == kept + c else 0.0
    for j in range(r - 1, -1, -1):
        if beta[j] != 0.0:
            reflect(V, j, beta[j], Z, 0, k)
    return int(k), rho


@kernel
def reflect(V: Any, j: int, beta: float, M: Any, c0: int, c1: int) -> None:
    """M[j:, c] ← (I − β v vᵀ) M[j:, c] for the columns c0 ≤ c < c1, v = V[j:, j] (Householder)."""
    n = V.shape[0]
    for c in range(c0, c1):
        s = 0.0
        for i in range(j, n):
            s += V[i, j] * M[i, c]
        s *= beta
        for i in range(j, n):
            M[i, c] -= s * V[i, j]


@kernel
def solve_qp(
    H: Any, g: Any, lb: Any, ub: Any, G: Any, h: Any, L: Any, x: Any, max_iter: int
) -> int:
    """The exact solve of one level's QP in the kernels: −1 when it has no answer.

    0: the unconstrained minimiser x = −H⁻¹g is feasible, so it is the optimum (KKT with every
    multiplier zero); k > 0: :func:`active_set` found the optimum in k iterations, starting
    from it. −1: H is not positive definite, or the active-set method gave up; the caller then
    asks a backend.
    """
    if not cholesky(H, L):
        return -1
    n = g.shape[0]
    for i in range(n):
        x[i] = -g[i]
    cholesky_solve(L, x, x)
    if feasible(x, lb, ub, G, h):
        return 0
    ss = 0.0
    for i in range(n):
        ss += x[i] * x[i]
    if not math.isfinite(ss):
        return -1
    return active_set(H, g, L, lb, ub, G, h, x, ACTIVE_SET_TOL, max_iter)


@kernel
def solve_top(
    Aw: Any, bw: Any, damping: float, lb: Any, ub: Any, G: Any, h: Any, shortcut: bool,
    max_iter: int, H: Any, g: Any, L: Any, x: Any, x_top: Any,
) -> int:  # fmt: skip
    """Level 0 in one call: :func:`normal_equations` into H, g; with ``shortcut``,
    :func:`solve_qp` into x_top, then x = clip(x_top, lb, ub). Returns as :func:`solve_qp`
    (−1 also when ``shortcut`` is off: the backend solves H, g)."""
    normal_equations(Aw, bw, damping, H, g)
    if not shortcut:
        return -1
    it = solve_qp(H, g, lb, ub, G, h, L, x_top, max_iter)
    if it >= 0:
        for i in range(x.shape[0]):
            x[i] = min(max(x_top[i], lb[i]), ub[i])
    return it


#: Slack (same unit as x) below which :func:`active_set` counts a constraint as violated.
ACTIVE_SET_TOL = 1e-12


@kernel
def lower_level(
    above: Any, Aw: Any, bw: Any, damping: float, x: Any, lb: Any, ub: Any, G: Any, h: Any,
    rtol: float, min_rank: int, gap: float, shortcut: bool, max_iter: int, work: Any,
) -> tuple[int, int, int, int]:  # fmt: skip
    """A lower level in place (qpkin.hierarchy): basis, projected QP, and its compiled solve.

    Z = φ · :func:`ranked_null_space_basis` of the rows ``above`` (the weighted rows of every
    higher level; rank at least ``min_rank``), k its width, with the fade
    φ = clip(2ρ/gap − 1, 0, 1) (φ = 1 when gap = 0; ρ = |R_{r−1,r−1}|/|R_00|): near a
    singularity of the levels above the split into rank and null space is ill-conditioned, so
    the lower level loses its freedom continuously (A Z = 0 still holds exactly); φ = 0 counts
    as k = 0. Then :func:`null_space_terms` writes the QP in z (H, g, Gz z ≤ hz,
    ``rows`` rows) into the flat buffers of ``work`` (:func:`lower_level_buffers`; Z, H, Gz read
    as (n, k), (k, k), (rows, k)).
    With ``shortcut``, :func:`solve_qp` solves it and θ̇ ← clip(θ̇ + Z z, lb, ub). Returns
    (k, rows, iterations, rank): iterations as :func:`solve_qp` (−1: not solved here), rank
    n − k of the basis before the fade.
    """
    n = x.shape[0]
    Zf, Hf, Lf, g, z, Gzf, hz = lower_level_buffers(work, n)
    Zn = Zf[: n * n].reshape((n, n))
    k, rho = ranked_null_space_basis(above, rtol, min_rank, Zn)
    phi = 1.0
    if gap > 0.0 and k < n:
        phi = min(max(2.0 * rho / gap - 1.0, 0.0), 1.0)
    if k == 0 or phi == 0.0:
        return 0, 0, -1, n - k
    Z = np.empty((n, k))
    for i in range(n):
        for j in range(k):
            Z[i, j] = phi * Zn[i, j]
    Zk = Zf[: n * k].reshape((n, k))
    for i in range(n):
        for j in range(k):
            Zk[i, j] = Z[i, j]
    H = Hf[: k * k].reshape((k, k))
    cap = Gzf.shape[0] // n
    Gz = Gzf[: cap * k].reshape((cap, k))
    gk, zk = g[:k], z[:k]
    rows = null_space_terms(Aw, bw, Zk, x, lb, ub, G, h, damping, H, gk, Gz, hz)
    if not shortcut:
        return k, rows, -1, n - k
    free = np.full(k, np.inf)
    it = solve_qp(H, gk, -free, free, Gz[:rows], hz[:rows], Lf[: k * k].reshape((k, k)), zk, max_iter)
    if it >= 0:
        add_null_space_step(Zk, zk, lb, ub, x)
    return k, rows, it, n - k


@kernel
def lower_level_buffers(work: Any, n: int) -> tuple[Any, Any, Any, Any, Any, Any, Any]:
    """The views of a lower level's flat workspace (3n² + 2n + cap (n + 1) entries, cap the
    rows of its inequalities in z): Z, H, L (n² each), g, z (n each), Gz (cap · n), hz (cap)."""
    cap = (work.shape[0] - 3 * n * n - 2 * n) // (n + 1)
    o = 3 * n * n
    return (work[: n * n], work[n * n : 2 * n * n], work[2 * n * n : o], work[o : o + n],
            work[o + n : o + 2 * n], work[o + 2 * n : o + 2 * n + cap * n],
            work[o + 2 * n + cap * n : o + 2 * n + cap * n + cap])


@kernel
def add_null_space_step(Z: Any, z: Any, lb: Any, ub: Any, x: Any) -> None:
    """θ̇ ← clip(θ̇ + Z z, lb, ub)."""
    n, k = Z.shape
    for i in range(n):
        s = x[i]
        for j in range(k):
            s += Z[i, j] * z[j]
        x[i] = min(max(s, lb[i]), ub[i])


@kernel
def active_set(
    H: Any, g: Any, L: Any, lb: Any, ub: Any, G: Any, h: Any, x: Any, tol: float, max_iter: int
) -> int:
    """min ½xᵀHx + gᵀx s.t. lb ≤ x ≤ ub, G x ≤ h, by Goldfarb and Idnani's dual active-set
    method (Math. Programming 27, 1983); returns its iterations, or −1 when it gives up.

    L is the lower Cholesky factor of H (H = L Lᵀ, from :func:`cholesky`) and x on entry the
    unconstrained minimiser −H⁻¹g. Every iterate is the optimum of the problem restricted to
    its active set, with multipliers u ≥ 0 (dual feasible): the method adds the most violated
    constraint (slack below −``tol``) and drops any constraint whose multiplier would turn
    negative, until no constraint is violated. The basis J (JᵀHJ = I, J = L⁻ᵀ at the start) and
    the triangular R with JᵀN = [R; 0] (N: normals of the active constraints) are updated by
    Givens rotations. −1: infeasible (a violated constraint that no step can reach), linearly
    dependent active normals, or more than ``max_iter`` iterations; x is then undefined.
    Constraints are c_iᵀx ≥ d_i: x_i ≥ lb_i (i < n), −x_i ≥ −ub_i (n ≤ i < 2n),
    −G_r x ≥ −h_r (2n + r); infinite bounds are skipped.
    """
    n = x.shape[0]
    m = h.shape[0]
    nc = 2 * n + m
    # one work buffer: J, R (n×n), d, z, r, u, the active list (n each), the active flags (nc)
    w = np.zeros(2 * n * n + 5 * n + nc)
    J = w[: n * n].reshape((n, n))
    R = w[n * n : 2 * n * n].reshape((n, n))
    o = 2 * n * n
    d, z, r = w[o : o + n], w[o + n : o + 2 * n], w[o + 2 * n : o + 3 * n]
    u, act = w[o + 3 * n : o + 4 * n], w[o + 4 * n : o + 5 * n]  # act: constraint indices
    is_active = w[o + 5 * n :]
    for c in range(n):  # J = L⁻ᵀ: solve L Jᵀ = I column by column (J upper triangular)
        for i in range(n):
            s = 1.0 if i == c else 0.0
            for k in range(i):
                s -= L[i, k] * J[c, k]
            J[c, i] = s / L[i, i]
    q = 0
    for it in range(max_iter):
        # 1. the most violated constraint p
        p = -1
        worst = -tol
        for i in range(nc):
            if is_active[i] != 0.0:
                continue
            if i < n:
                s = x[i] - lb[i] if math.isfinite(lb[i]) else math.inf
            elif i < 2 * n:
                s = ub[i - n] - x[i - n] if math.isfinite(ub[i - n]) else math.inf
            else:
                s = h[i - 2 * n]
                for j in range(n):
                    s -= G[i - 2 * n, j] * x[j]
            if s < worst:
                worst = s
                p = i
        if p < 0:
            return it
        up = 0.0
        while True:
            # 2a. d = Jᵀ n⁺, primal direction z = J₂ d₂, dual direction r = R⁻¹ d₁
            for j in range(n):  # d_j = c_pᵀ J[:, j]
                if p < n:
                    d[j] = J[p, j]
                elif p < 2 * n:
                    d[j] = -J[p - n, j]
                else:
                    s = 0.0
                    for i in range(n):
                        s -= G[p - 2 * n, i] * J[i, j]
                    d[j] = s
            for i in range(n):
                s = 0.0
                for j in range(q, n):
                    s += J[i, j] * d[j]
                z[i] = s
            for i in range(q - 1, -1, -1):
                s = d[i]
                for k in range(i + 1, q):
                    s -= R[i, k] * r[k]
                r[i] = s / R[i, i]
            # 2b. the partial (dual) step t1 and the full (primal) step t2
            t1 = math.inf
            ell = -1
            for j in range(q):
                if r[j] > 0.0 and u[j] / r[j] < t1:
                    t1 = u[j] / r[j]
                    ell = j
            # c_pᵀz and the slack of p
            if p < n:
                nz, sp = z[p], x[p] - lb[p]
            elif p < 2 * n:
                nz, sp = -z[p - n], ub[p - n] - x[p - n]
            else:
                nz, sp = 0.0, h[p - 2 * n]
                for i in range(n):
                    nz -= G[p - 2 * n, i] * z[i]
                    sp -= G[p - 2 * n, i] * x[i]
            zz = 0.0
            for i in range(n):
                zz += z[i] * z[i]
            t2 = math.inf
            if zz > 1e-24 and nz > 0.0:
                t2 = -sp / nz
            if t2 == math.inf and t1 == math.inf:
                return -1  # infeasible
            t = min(t1, t2)
            for j in range(q):
                u[j] -= t * r[j]
            up += t
            if t2 < math.inf:
                for i in range(n):
                    x[i] += t * z[i]
            if t2 <= t1:
                # add p: rotate d[q+1:] to zero (columns of J), new column of R = d[:q+1]
                for j in range(n - 1, q, -1):
                    a, b = d[j - 1], d[j]
                    hh = math.sqrt(a * a + b * b)
                    if hh == 0.0:
                        continue
                    c, s = a / hh, b / hh
                    d[j - 1] = hh
                    d[j] = 0.0
                    for k in range(n):
                        ja, jb = J[k, j - 1], J[k, j]
                        J[k, j - 1] = c * ja + s * jb
                        J[k, j] = -s * ja + c * jb
                if q >= n or abs(d[q]) <= 1e-14:
                    return -1  # dependent normals
                for i in range(q + 1):
                    R[i, q] = d[i]
                act[q] = float(p)
                u[q] = up
                is_active[p] = 1.0
                q += 1
                break
            # drop the constraint ell, restore R's triangle (rows of R = columns of J)
            is_active[int(act[ell])] = 0.0
            for j in range(ell, q - 1):
                act[j] = act[j + 1]
                u[j] = u[j + 1]
                for i in range(n):
                    R[i, j] = R[i, j + 1]
            q -= 1
            for i in range(n):
                R[i, q] = 0.0
            for j in range(ell, q):
                a, b = R[j, j], R[j + 1, j]
                hh = math.sqrt(a * a + b * b)
                if hh == 0.0:
                    continue
                c, s = a / hh, b / hh
                R[j, j] = hh
                R[j + 1, j] = 0.0
                for k in range(j + 1, q):
                    ra, rb = R[j, k], R[j + 1, k]
                    R[j, k] = c * ra + s * rb
                    R[j + 1, k] = -s * ra + c * rb
                for k in range(n):
                    ja, jb = J[k, j], J[k, j + 1]
                    J[k, j] = c * ja + s * jb
                    J[k, j + 1] = -s * ja + c * jb
    return -1
