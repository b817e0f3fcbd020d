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

:class:`TickProblem` holds every level's rows and QP in buffers sized once and solves them in
place with the kernels of :mod:`qpkin.linalg` (the unconstrained minimiser when it is feasible,
else the compiled active-set method, else the level's backend); :func:`solve_levels` is the same
on rows given as :class:`Level` values.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import linalg
from .jit import plain
from .limits import Bounds
from .qp import QP, Array, Solution, SolveStatus
from .solvers import Solver
from .tasks import TaskRows

#: Relative rank tolerance of the null-space basis: σ ≤ tol · σ_max counts as zero.
NULL_SPACE_RTOL = 1e-9
#: Conditioning ratio ρ = |R_{r−1,r−1}|/|R_00| of the levels above (pivoted QR) below which a
#: lower level's use of their null space fades out (:func:`qpkin.linalg.lower_level`).
NULL_SPACE_GAP = 1e-2


@dataclass(frozen=True)
class Level:
    """The stacked rows of one priority level (weighted: Aw = W A, bw = W b)."""

    priority: int
    Aw: Array
    bw: Array
    A: Array
    #: Damping added to this level's λ (rad/s regulariser weight), e.g. from its tasks' residual.
    extra_damping: float = 0.0
    #: The levels above count as having at least this rank (a rank floor, TickProblem).
    min_rank_above: int = 0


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


def null_space_basis(A: Array, rtol: float = NULL_SPACE_RTOL) -> Array:
    """Orthonormal basis Z (n×k) of null(A): A Z = 0, ZᵀZ = I (pivoted Householder QR,
    :func:`qpkin.linalg.null_space_basis`)."""
    n = A.shape[1]
    Z = np.empty((n, n))
    k = linalg.null_space_basis(np.ascontiguousarray(A, dtype=np.float64), float(rtol), Z)
    return np.ascontiguousarray(Z[:, :k])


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


_UNCONSTRAINED = "unconstrained"
#: The solver name of a level solved by the compiled active-set method (qpkin.linalg.active_set).
ACTIVE_SET = "active_set"
#: Iterations of the compiled active-set method before a level goes to its backend.
ACTIVE_SET_MAX_ITER = 200


class TickProblem:
    """The rows of every level and the QPs solved from them, in buffers sized once.

    ``A``, ``b``, ``Aw``, ``bw`` hold every level's stacked rows (level k = rows
    ``spans[k]``, in priority order; the higher levels' weighted rows are then ``Aw[:start_k]``,
    the rows a lower level's null space is taken of). :meth:`solve` writes level 0's QP (H, g)
    and, for each lower level, its null-space basis Z and its QP in z (module docstring) into
    per-level buffers, with the compiled kernels of :mod:`qpkin.linalg`; a backend is called
    only for a level whose shortcut fails, with the QP already in place. :meth:`result` builds
    the value types (copies) from the buffers.
    """

    def __init__(
        self, n: int, sizes: Sequence[int], priorities: Sequence[int], damping: float,
        null_space_gap: float = NULL_SPACE_GAP,
    ) -> None:  # fmt: skip
        self.n = n
        self.damping = float(damping)
        #: The fade of a lower level near a singularity of the levels above (0: none).
        self.null_space_gap = float(null_space_gap)
        self.priorities = tuple(int(p) for p in priorities)
        m = int(sum(sizes))
        self.A, self.b = np.zeros((m, n)), np.zeros(m)
        self.Aw, self.bw = np.zeros((m, n)), np.zeros(m)
        self.spans: list[tuple[int, int]] = []
        r = 0
        for size in sizes:
            self.spans.append((r, r + int(size)))
            r += int(size)
        #: Damping added to each level's λ for the next :meth:`solve` (residual damping,
        #: qpkin.tasks.base); the caller writes it in place, 0 leaves the level's λ = ``damping``.
        self.extra_damping: Array = np.zeros(len(self.spans))
        #: Per level, the rank floor of the levels above it for the next :meth:`solve` (the
        #: null space never gains the direction a singularity frees), and the rank of the levels
        #: above it found by the last solve (0 for level 0 and the levels not reached).
        self.min_rank_above: list[int] = [0] * len(self.spans)
        self.ranks_above: list[int] = [0] * len(self.spans)
        self.x = np.zeros(n)
        self._x_top = np.zeros(n)  # level 0's answer (x moves on in the lower levels)
        self.H, self.g, self.L = np.zeros((n, n)), np.zeros(n), np.zeros((n, n))
        self._levels = len(self.spans)
        self._rows_cap = 0
        self._lower: list[dict[str, Array]] = []
        self._size_lower(0)
        self._inf = np.full(n, np.inf)
        r0, r1 = self.spans[0] if self.spans else (0, 0)
        self._top_rows = (self.Aw[r0:r1], self.bw[r0:r1])
        #: per lower level: the weighted rows of the levels above it, and its own (views)
        self._lower_rows = [(self.Aw[:s0], self.Aw[s0:s1], self.bw[s0:s1]) for s0, s1 in self.spans[1:]]
        self._reset_record()

    def _size_lower(self, n_ineq: int) -> None:
        """Buffers of the lower levels for up to 2n + n_ineq inequality rows in z."""
        n = self.n
        cap = 2 * n + n_ineq
        if cap <= self._rows_cap and self._lower:
            return
        self._rows_cap = cap
        #: per lower level, one flat workspace (what its kernel takes) and its views by name (the
        #: plain function: sizing the buffers compiles nothing)
        self._lower_work = [np.zeros(3 * n * n + 2 * n + cap * (n + 1))
                            for _ in range(max(self._levels - 1, 0))]
        views = plain(linalg.lower_level_buffers)
        self._lower = [
            dict(zip(("Z", "H", "L", "g", "z", "G", "h"), views(w, n), strict=True))
            for w in self._lower_work
        ]

    def _reset_record(self) -> None:
        self.solutions: list[Solution | tuple[str, int]] = []
        self.shapes: list[tuple[int, int]] = []  # per lower level: (k, rows)
        self.failed_level: int | None = None
        self._bounds: tuple[Array, Array, Array, Array] | None = None

    # ------------------------------------------------------------------ views
    def level(self, k: int) -> Level:
        """Level k's stacked rows (views of the buffers)."""
        r0, r1 = self.spans[k]
        return Level(self.priorities[k], self.Aw[r0:r1], self.bw[r0:r1], self.A[r0:r1],
                     float(self.extra_damping[k]), self.min_rank_above[k])

    # ------------------------------------------------------------------ the solve
    def solve(
        self, lb: Array, ub: Array, G: Array, h: Array, solvers: Sequence[Solver],
        shortcut: bool = True, residual_tol: float = 1e-6,
    ) -> int | None:  # fmt: skip
        """Solve the levels in order into ``x``; the first level that fails, or None.

        A level's shortcut (``shortcut``) is its unconstrained minimiser when that is feasible
        (exact: the optimum); otherwise its backend (one persistent solver per level) solves the
        QP in the buffers. A level fails when its backend fails or answers with a constraint
        violation above ``residual_tol``; ``x`` is then the answer of the levels above it
        (NaN if level 0 failed). ``lb``, ``ub``, ``G``, ``h``: the tick's limits (read only).
        """
        solutions: list[Solution | tuple[str, int]] = []
        self.solutions = solutions
        self.shapes = []
        self.failed_level = None
        self._bounds = (lb, ub, G, h)
        x, n = self.x, self.n
        Aw0, bw0 = self._top_rows
        extra = self.extra_damping
        lam0 = self.damping + extra.item(0) if self._levels else self.damping
        it = linalg.solve_top(Aw0, bw0, lam0, lb, ub, G, h, shortcut, ACTIVE_SET_MAX_ITER,
                              self.H, self.g, self.L, x, self._x_top)
        if it >= 0:
            solutions.append(_UNCONSTRAINED_0 if it == 0 else _marker(it))
        else:
            qp = QP(H=self.H.copy(), g=self.g.copy(), lb=lb.copy(), ub=ub.copy(), G=G.copy(), h=h.copy())
            sol = solvers[0].solve(qp)
            self.solutions.append(sol)
            if not sol.ok or qp.primal_residual(sol.x) > residual_tol:
                x.fill(np.nan)
                self.failed_level = 0
                self._not_reached(1)
                return 0
            self._x_top[:] = sol.x
            np.minimum(np.maximum(sol.x, lb), ub, out=x)
        if self._levels > 1 and 2 * n + h.shape[0] > self._rows_cap:
            self._size_lower(int(h.shape[0]))
        for lv in range(1, self._levels):
            above, Aw, bw = self._lower_rows[lv - 1]
            k, rows, it, rank = linalg.lower_level(
                above, Aw, bw, self.damping + extra.item(lv), x, lb, ub, G, h, NULL_SPACE_RTOL,
                self.min_rank_above[lv], self.null_space_gap, shortcut, ACTIVE_SET_MAX_ITER,
                self._lower_work[lv - 1],
            )  # fmt: skip
            self.ranks_above[lv] = rank
            if k == 0:
                self._not_reached(lv + 1)
                break  # no freedom left: the levels below have nothing to act on
            self.shapes.append((k, rows))
            if it >= 0:
                self.solutions.append(_marker(it))
                continue
            qp = self._lower_qp(lv)
            sol = solvers[lv].solve(qp)
            self.solutions.append(sol)
            if not sol.ok or qp.primal_residual(sol.x) > residual_tol:
                self.failed_level = lv
                self._not_reached(lv + 1)
                return lv
            Z = self._lower[lv - 1]["Z"]
            linalg.add_null_space_step(Z[: n * k].reshape(n, k), sol.x, lb, ub, x)
        return None

    def _not_reached(self, first: int) -> None:
        """ranks_above = 0 for the levels from ``first`` on, which the last solve did not reach."""
        ranks = self.ranks_above
        for lv in range(first, self._levels):
            ranks[lv] = 0

    def _lower_qp(self, lv: int) -> QP:
        """Level lv's QP in z, from its buffers (copies)."""
        k, rows = self.shapes[lv - 1]
        buf = self._lower[lv - 1]
        G = buf["G"][: self._rows_cap * k].reshape(self._rows_cap, k)[:rows]
        inf = self._inf[:k]
        return QP(H=buf["H"][: k * k].reshape(k, k).copy(), g=buf["g"][:k].copy(), lb=-inf, ub=inf.copy(),
                  G=G.copy(), h=buf["h"][:rows].copy())

    # ------------------------------------------------------------------ reading the buffers
    def result(self) -> HierarchyResult:
        """The levels' QPs and solutions of the last :meth:`solve` (value types, copies)."""
        assert self._bounds is not None, "solve() first"
        lb, ub, G, h = self._bounds
        qps: list[QP] = [QP(H=self.H.copy(), g=self.g.copy(), lb=lb.copy(), ub=ub.copy(), G=G.copy(),
                            h=h.copy())]
        sols: list[Solution] = []
        for lv, sol in enumerate(self.solutions):
            if lv > 0:
                qps.append(self._lower_qp(lv))
            if isinstance(sol, Solution):
                sols.append(sol)
                continue
            if lv == 0:
                x = self._x_top.copy()
            else:
                k, _ = self.shapes[lv - 1]
                x = self._lower[lv - 1]["z"][:k].copy()
            name, iterations = sol
            sols.append(Solution(x=x, status=SolveStatus.SOLVED, iterations=iterations, solver=name))
        return HierarchyResult(self.x.copy(), tuple(qps[: len(sols)]), tuple(sols), self.failed_level)


_UNCONSTRAINED_0 = (_UNCONSTRAINED, 0)


def _marker(iterations: int) -> tuple[str, int]:
    """(solver name, iterations) of a level solved in the kernels (:func:`qpkin.linalg.solve_qp`)."""
    return _UNCONSTRAINED_0 if iterations == 0 else (ACTIVE_SET, iterations)


def solve_levels(
    levels: Sequence[Level],
    bounds: Bounds,
    damping: float,
    solvers: Sequence[Solver],
    residual_tol: float = 1e-6,
    shortcut: bool = True,
    null_space_gap: float = NULL_SPACE_GAP,
) -> HierarchyResult:
    """Solve the levels in order (one persistent solver per level, warm-started).

    The levels' rows are copied into a :class:`TickProblem` and solved there
    (:meth:`TickProblem.solve`: the shortcut, the backend, when a level fails).
    """
    n = bounds.lb.shape[0]
    prob = TickProblem(n, [lv.Aw.shape[0] for lv in levels], [lv.priority for lv in levels], damping,
                       null_space_gap)
    for k, lv in enumerate(levels):
        r0, r1 = prob.spans[k]
        prob.A[r0:r1], prob.Aw[r0:r1], prob.bw[r0:r1] = lv.A, lv.Aw, lv.bw
        prob.extra_damping[k] = float(lv.extra_damping)
        prob.min_rank_above[k] = int(lv.min_rank_above)
    G = bounds.G if bounds.h.shape[0] else np.zeros((0, n))
    prob.solve(bounds.lb, bounds.ub, G, bounds.h, solvers, shortcut, residual_tol)
    return prob.result()
