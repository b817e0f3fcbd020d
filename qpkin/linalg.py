"""Compiled linear-algebra kernels of the tick (numba, see :mod:`qpkin.jit`).

Cholesky factor and solve, the normal equations of a level, the projected QP of a lower level
(null-space form), the feasibility test, the unconstrained minimiser, the primal residual.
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
def unconstrained(H: Any, g: Any, lb: Any, ub: Any, G: Any, h: Any, L: Any, x: Any) -> bool:
    """x = −H⁻¹ g (Cholesky, scratch L) and whether it is feasible: then it is the QP optimum.

    False when H is not positive definite or x violates a bound, a row of G x ≤ h, or is not
    finite; x is then undefined.
    """
    if not cholesky(H, L):
        return False
    n = g.shape[0]
    for i in range(n):
        x[i] = -g[i]
    cholesky_solve(L, x, x)
    return feasible(x, lb, ub, G, h)


@kernel
def solve_top(
    Aw: Any, bw: Any, damping: float, lb: Any, ub: Any, G: Any, h: Any,
    H: Any, g: Any, L: Any, x: Any,
) -> bool:  # fmt: skip
    """:func:`normal_equations` into H, g, then :func:`unconstrained` into x (True: x is optimal)."""
    normal_equations(Aw, bw, damping, H, g)
    return unconstrained(H, g, lb, ub, G, h, L, x)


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
    """Z[:, :k] = an orthonormal basis of null(A) (A Z = 0, ZᵀZ = I); returns k.

    From the full SVD A = U S Vᵀ (LAPACK): the rows of Vᵀ past the rank, the rank counting the
    singular values σ > rtol·σ_max. A with no rows: Z = I, k = n. Z is (n, ≥k), C-ordered.
    """
    m, n = A.shape
    if m == 0:
        for i in range(n):
            for j in range(n):
                Z[i, j] = 1.0 if i == j else 0.0
        return int(n)
    _, s, vt = np.linalg.svd(A)
    rank = 0
    if s.shape[0] and s[0] > 0.0:
        for i in range(s.shape[0]):
            if s[i] > rtol * s[0]:
                rank += 1
    k = n - rank
    for i in range(n):
        for j in range(k):
            Z[i, j] = vt[rank + j, i]
    return int(k)


@kernel
def lower_level(
    above: Any, Aw: Any, bw: Any, damping: float, x: Any, lb: Any, ub: Any, G: Any, h: Any,
    rtol: float, shortcut: bool, Zf: Any, Hf: Any, g: Any, Gzf: Any, hz: Any, Lf: Any, z: Any,
) -> tuple[int, int, bool]:  # fmt: skip
    """A lower level in place (qpkin.hierarchy): basis, projected QP, and its shortcut solve.

    Z = :func:`null_space_basis` of the rows ``above`` (the weighted rows of every higher
    level), k its width; then :func:`null_space_terms` writes the QP in z (H, g, Gz z ≤ hz,
    ``rows`` rows) into the flat buffers Zf, Hf, Gzf (read as (n, k), (k, k), (rows, k)).
    With ``shortcut``, when the unconstrained minimiser z = −H⁻¹g satisfies Gz z ≤ hz it is the
    optimum: θ̇ ← clip(θ̇ + Z z, lb, ub) and ``solved`` is True. Returns (k, rows, solved).
    """
    n = x.shape[0]
    Zn = Zf[: n * n].reshape((n, n))
    k = null_space_basis(above, rtol, Zn)
    if k == 0:
        return 0, 0, False
    Z = np.empty((n, k))
    for i in range(n):
        for j in range(k):
            Z[i, j] = Zn[i, j]
    Zk = Zf[: n * k].reshape((n, k))
    for i in range(n):
        for j in range(k):
            Zk[i, j] = Z[i, j]
    H = Hf[: k * k].reshape((k, k))
    Gz = Gzf[: Gzf.shape[0] // n * k].reshape((Gzf.shape[0] // n, k))
    gk, hzk, zk = g[:k], hz, z[:k]
    rows = null_space_terms(Aw, bw, Zk, x, lb, ub, G, h, damping, H, gk, Gz, hzk)
    if not shortcut:
        return k, rows, False
    L = Lf[: k * k].reshape((k, k))
    if not cholesky(H, L):
        return k, rows, False
    for i in range(k):
        zk[i] = -gk[i]
    cholesky_solve(L, zk, zk)
    ss = 0.0
    for i in range(k):
        ss += zk[i] * zk[i]
    if not math.isfinite(ss):
        return k, rows, False
    for r in range(rows):
        s = 0.0
        for j in range(k):
            s += Gz[r, j] * zk[j]
        if s > hzk[r]:
            return k, rows, False
    add_null_space_step(Zk, zk, lb, ub, x)
    return k, rows, True


@kernel
def add_null_space_step(Z: Any, z: Any, lb: Any, ub: Any, x: Any) -> None:
    """θ̇ ← clip(θ̇ + Z z, lb, ub)."""
    n, k = Z.shape
    for i in range(n):
        s = x[i]
        for j in range(k):
            s += Z[i, j] * z[j]
        x[i] = min(max(s, lb[i]), ub[i])
