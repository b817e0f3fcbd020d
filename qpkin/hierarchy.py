"""Strict priorities: solve the levels in order, each one only in the null space of those above.

For level k with stacked rows (A, b, weights w) and W = diag(w):

    minimise    ½‖W(A θ̇ − b)‖² + ½ λ ‖θ̇‖²
    subject to  lb ≤ θ̇ ≤ ub,  G θ̇ ≤ h,
                θ̇ = θ̇*_{k−1} + Z z,   Z an orthonormal basis of null([A_0; …; A_{k−1}])

so every higher level keeps exactly the task velocity it achieved (A_j Z = 0). In z:

    H_z = (W A Z)ᵀ(W A Z) + λ I,   g_z = Zᵀ(Aᵀ W² (A θ̇* − b) + λ θ̇*),
    [Z; −Z] z ≤ [ub − θ̇*; θ̇* − lb],   G Z z ≤ h − G θ̇*.

z = 0 is feasible whenever θ̇* is, so a lower level can never make a solved problem infeasible.
Level 0 is the plain weighted problem in θ̇ with its box: the fast common case.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from . import kernels
from .limits import Bounds
from .qp import QP, Array, Solution, SolveStatus
from .solvers import Solver
from .tasks import TaskRows

#: Relative rank tolerance of the null-space basis: σ ≤ tol · σ_max counts as zero.
NULL_SPACE_RTOL = 1e-9


@dataclass(frozen=True)
class Level:
    """The stacked rows of one priority level (weighted: Aw = W A, bw = W b)."""

    priority: int
    Aw: Array
    bw: Array
    A: Array


def stack_levels(rows: Sequence[TaskRows]) -> list[Level]:
    """Group task rows by priority (ascending) and stack them."""
    levels: list[Level] = []
    for p in sorted({r.priority for r in rows}):
        mine = [r for r in rows if r.priority == p]
        if len(mine) == 1:
            r = mine[0]
            A, b, w = r.A, r.b, r.w
        else:
            A = np.vstack([r.A for r in mine])
            b = np.concatenate([r.b for r in mine])
            w = np.concatenate([r.w for r in mine])
        levels.append(Level(p, w[:, None] * A, w * b, A))
    return levels


def add_to_diagonal(M: Array, value: float) -> None:
    """M ← M + value·I in place (M square and C-contiguous)."""
    M.ravel()[:: M.shape[0] + 1] += value


def top_level_qp(level: Level, bounds: Bounds, damping: float) -> QP:
    """The level-0 QP in θ̇: H = AwᵀAw + λI, g = −Awᵀbw (:func:`qpkin.kernels.normal_equations`),
    with the box and G θ̇ ≤ h."""
    n = level.Aw.shape[1]
    H, g = np.empty((n, n)), np.empty(n)
    kernels.normal_equations(level.Aw, level.bw, float(damping), H, g)
    return QP(H=H, g=g, lb=bounds.lb, ub=bounds.ub, G=bounds.G, h=bounds.h)


def null_space_qp(level: Level, bounds: Bounds, damping: float, x_star: Array, Z: Array) -> QP:
    """The QP in z for a lower level, θ̇ = θ̇* + Z z (module docstring;
    :func:`qpkin.kernels.null_space_terms`)."""
    n, k = Z.shape
    G = bounds.G if bounds.h.shape[0] else np.zeros((0, n))
    H, g = np.empty((k, k)), np.empty(k)
    Gz, hz = np.empty((2 * n + G.shape[0], k)), np.empty(2 * n + G.shape[0])
    rows = kernels.null_space_terms(
        level.Aw, level.bw, Z, x_star, bounds.lb, bounds.ub, G, bounds.h, float(damping), H, g, Gz, hz
    )
    inf = np.full(k, np.inf)
    return QP(H=H, g=g, lb=-inf, ub=inf, G=Gz[:rows], h=hz[:rows])


def null_space_basis(A: Array, rtol: float = NULL_SPACE_RTOL) -> Array:
    """Orthonormal basis Z (n×k) of null(A): A Z = 0, ZᵀZ = I (full SVD, LAPACK dgesdd)."""
    n = A.shape[1]
    if A.shape[0] == 0:
        return np.eye(n)
    _, s, Vt, info = lapack.dgesdd(A, compute_uv=1, full_matrices=1)
    if info != 0:  # dgesdd did not converge: the slower, more robust driver
        _, s, Vt = np.linalg.svd(A, full_matrices=True)
    rank = int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0
    return np.ascontiguousarray(Vt[rank:].T)


@dataclass(frozen=True)
class HierarchyResult:
    """θ̇ after every level that solved, and what happened per level."""

    x: Array
    qps: tuple[QP, ...]
    solutions: tuple[Solution, ...]
    failed_level: int | None

    @property
    def ok(self) -> bool:
        return self.failed_level is None


def unconstrained_if_feasible(qp: QP) -> Solution | None:
    """The QP's solution when its unconstrained minimiser x = −H⁻¹g is feasible, else None.

    A convex QP whose unconstrained minimiser satisfies every constraint has that point as its
    optimum (KKT with all multipliers zero): the empty working set of an active-set method. It
    is exact, so most ticks, where no limit is active, need no iterative solve.
    Cholesky solve and feasibility test in one kernel (:func:`qpkin.kernels.unconstrained`).
    """
    n = qp.n
    x = np.empty(n)
    G = qp.G if qp.n_ineq else np.zeros((0, n))
    if not kernels.unconstrained(qp.H, qp.g, qp.lb, qp.ub, G, qp.h, np.empty((n, n)), x):
        return None
    return Solution(x=x, status=SolveStatus.SOLVED, iterations=0, solver="unconstrained")


def solve_levels(
    levels: Sequence[Level],
    bounds: Bounds,
    damping: float,
    solvers: Sequence[Solver],
    residual_tol: float = 1e-6,
    shortcut: bool = True,
) -> HierarchyResult:
    """Solve the levels in order (one persistent solver per level, warm-started).

    With ``shortcut``, a level whose unconstrained minimiser is feasible takes it directly
    (:func:`unconstrained_if_feasible`); otherwise its backend solves it. Stops at the first
    level whose solver fails or whose answer violates the constraints by more than
    ``residual_tol``; ``x`` is then the answer of the levels above it (NaN if level 0 failed).
    """
    n = bounds.lb.shape[0]
    qps: list[QP] = []
    sols: list[Solution] = []
    x = np.full(n, np.nan)
    above: list[Array] = []
    for k, level in enumerate(levels):
        if k == 0:
            qp = top_level_qp(level, bounds, damping)
        else:
            Z = null_space_basis(np.vstack(above))
            if Z.shape[1] == 0:
                break
            qp = null_space_qp(level, bounds, damping, x, Z)
        fast = unconstrained_if_feasible(qp) if shortcut else None
        sol = fast if fast is not None else solvers[k].solve(qp)
        qps.append(qp)
        sols.append(sol)
        if fast is None and (not sol.ok or qp.primal_residual(sol.x) > residual_tol):
            return HierarchyResult(x, tuple(qps), tuple(sols), k)
        x = sol.x if k == 0 else x + Z @ sol.x
        x = np.minimum(np.maximum(x, bounds.lb), bounds.ub)
        above.append(level.Aw)  # rows of zero weight do not constrain lower levels
    return HierarchyResult(x, tuple(qps), tuple(sols), None)
