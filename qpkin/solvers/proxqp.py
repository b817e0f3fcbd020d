"""ProxQP (proxsuite) dense backend with a persistent, warm-started ``proxqp.dense.QP``.

The proxsuite object is created and ``init``-ed on the first solve and whenever the problem
dimensions (n, n_eq, n_in) change; otherwise it is ``update``-d in place and warm-started from the
previous result (``InitialGuess.WARM_START_WITH_PREVIOUS_RESULT``). The box ``lb ≤ x ≤ ub`` uses
proxsuite's dedicated box interface (``box_constraints=True``).

Convergence is declared on the primal and dual residuals (``eps_abs``) *and* on the duality gap
(``check_duality_gap``, on by default): the residuals alone do not enforce complementarity, and
without the gap test a warm-started solve can stop with multipliers on constraints that are 1e-5
inside their bound, i.e. an x that is 1e-5 off the optimum although both residuals are 1e-9.

An infeasibility claim gets a second opinion. proxsuite 0.8 now and then (about 1 solve in 100 on
slowly drifting, clearly feasible 7-variable problems with a few G rows; margin 0.3, cond(H) 40)
returns PRIMAL_INFEASIBLE after ~15 iterations, with or without warm start, Ruiz scaling or the
box interface; lowering ``eps_primal_inf`` makes it rarer but not absent and makes genuine
infeasibility take ~10⁴ iterations to certify. So on PRIMAL_INFEASIBLE the problem is re-solved
cold with ``primal_infeasibility_solving`` (the closest feasible problem), capped at
``confirm_max_iter`` iterations: if the resulting x satisfies the *original* constraints to
``feasibility_tol`` (checked here, not by proxsuite) it is the optimum and is returned as SOLVED;
if it needed a real shift, or the claim is repeated, the problem is reported INFEASIBLE. That
costs one extra cold solve on such ticks (≈0.1 ms on a false alarm, ≈1–3 ms on a genuinely
infeasible problem). :func:`closest_feasible_verdict` is that judgement; the
``qpsolvers:proxqp`` adapter uses it too.

``lb > ub`` is checked before calling proxsuite, which does not detect it and runs to its
iteration limit (millions of inner iterations).

Rows of G that are round-off (``‖Gᵢ‖∞ ≤ 1e-12‖G‖∞``, e.g. a limit row projected into the null
space of the level that fixes its direction) are left out
(:func:`qpkin.solvers.base.without_roundoff_rows`): proxsuite's Ruiz equilibration rescales such
a row to a unit row of random direction and enforces it, which gave SOLVED answers 1–5 away from
the optimum on random problems with one such row, and false PRIMAL_INFEASIBLE claims on
null-space QPs. The check costs one pass over G per solve (≈4 µs).

Infinite bounds are replaced by ±``sqrt(float max)``, the value proxsuite itself fills in for an
absent bound (``proxsuite::helpers::infinite_bound``), so that its infeasibility test
(``uᵀ[dz]₊ − lᵀ[−dz]₊``) never meets ``0·inf``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpkin.qp import QP, Solution, SolveStatus
from qpkin.solvers.base import box_infeasible, no_solution, solved, without_roundoff_rows

NAME = "proxqp"

#: proxsuite's own "infinite" bound, sqrt(DBL_MAX).
INFINITE_BOUND = float(np.sqrt(np.finfo(np.float64).max))
#: Iteration cap of the closest-feasible solve that checks a PRIMAL_INFEASIBLE claim.
CONFIRM_MAX_ITER = 100
#: Largest violation of the original constraints (:meth:`QP.primal_residual`) for which the
#: closest-feasible solve's x counts as a solution of the original problem.
FEASIBILITY_TOL = 1e-7


def is_installed() -> bool:
    """True if ``proxsuite`` and its ``proxqp`` part can be imported."""
    try:
        from proxsuite import proxqp  # noqa: F401  (an attribute of proxsuite, not a submodule)
    except ImportError:
        return False
    return True


def closest_feasible_verdict(
    qp: QP, status: Any, x: Any, solver: str, iterations: int, feasibility_tol: float = FEASIBILITY_TOL
) -> Solution:
    """Judge a PRIMAL_INFEASIBLE claim from the closest-feasible solve of the same problem.

    ``status``/``x`` come from proxsuite run with ``primal_infeasibility_solving``: once it
    believes the problem infeasible it solves instead ``min ½xᵀHx + gᵀx`` subject to the
    constraints shifted by the smallest s (in the least-squares sense) that makes them feasible.
    For a feasible problem s = 0 and x is the optimum of the original problem; a genuinely
    infeasible problem needs ‖s‖ ≥ its distance to feasibility. So:

    - status SOLVED or SOLVED_CLOSEST_PRIMAL_FEASIBLE and
      ``qp.primal_residual(x) ≤ feasibility_tol`` (measured here, on the *original* constraints
      ``lb ≤ x ≤ ub, Gx ≤ h, Cx = d``): the claim was false, x is returned as SOLVED;
    - SOLVED_CLOSEST_PRIMAL_FEASIBLE with a larger residual (a real shift was needed), or
      PRIMAL_INFEASIBLE again (the closest-problem solve ran out of iterations): INFEASIBLE;
    - anything else (e.g. MAX_ITER) confirms nothing: FAILED.
    """
    from proxsuite import proxqp

    out = proxqp.QPSolverOutput
    if status in (out.PROXQP_SOLVED, out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE):
        x = np.array(x)  # a copy: proxsuite's result memory is overwritten by its next solve
        if qp.primal_residual(x) <= feasibility_tol:
            return solved(qp, x, solver, iterations)
    if status in (out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE, out.PROXQP_PRIMAL_INFEASIBLE):
        return no_solution(qp, SolveStatus.INFEASIBLE, solver, iterations)
    return no_solution(qp, SolveStatus.FAILED, solver, iterations)


class ProxQPSolver:
    """ProxQP dense backend; see the module docstring."""

    name = NAME

    def __init__(
        self,
        *,
        eps_abs: float = 1e-9,
        eps_rel: float = 0.0,
        max_iter: int = 10_000,
        update_preconditioner: bool = False,
        check_duality_gap: bool = True,
        eps_duality_gap: float = 1e-9,
        eps_primal_inf: float = 1e-4,
        confirm_max_iter: int = CONFIRM_MAX_ITER,
        feasibility_tol: float = FEASIBILITY_TOL,
    ) -> None:
        from proxsuite import proxqp  # lazy: a missing proxsuite must not break `import qpkin`

        self._proxqp: Any = proxqp
        self._eps_abs = float(eps_abs)
        self._eps_rel = float(eps_rel)
        self._max_iter = int(max_iter)
        self._update_preconditioner = bool(update_preconditioner)
        self._check_duality_gap = bool(check_duality_gap)
        self._eps_duality_gap = float(eps_duality_gap)
        self._eps_primal_inf = float(eps_primal_inf)
        self._confirm_max_iter = int(confirm_max_iter)
        self._feasibility_tol = float(feasibility_tol)
        self._qp: Any = None  # the live proxsuite.proxqp.dense.QP
        self._dims: tuple[int, int, int] = (-1, -1, -1)
        self._alloc(0, 0)

    def _alloc(self, n: int, m: int) -> None:
        self._lb = np.empty(n)
        self._ub = np.empty(n)
        self._l_in = np.full(m, -INFINITE_BOUND)  # Gx ≤ h has no lower side
        self._h = np.empty(m)

    def reset(self) -> None:
        """Drop the proxsuite object: the next solve re-creates and cold-starts it."""
        self._qp = None

    def _create(self, n: int, n_eq: int, n_in: int) -> Any:
        qp = self._proxqp.dense.QP(n, n_eq, n_in, True)
        s = qp.settings
        s.eps_abs = self._eps_abs
        s.eps_rel = self._eps_rel
        s.max_iter = self._max_iter
        s.check_duality_gap = self._check_duality_gap
        s.eps_duality_gap_abs = self._eps_duality_gap
        s.eps_duality_gap_rel = 0.0
        s.eps_primal_inf = self._eps_primal_inf
        s.verbose = False
        s.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return qp

    def _data(self, qp: QP) -> tuple[Any, ...]:
        """(H, g, A, b, C, l, u, l_box, u_box) in proxsuite's terms, from preallocated buffers."""
        np.maximum(qp.lb, -INFINITE_BOUND, out=self._lb)
        np.minimum(qp.ub, INFINITE_BOUND, out=self._ub)
        A = b = C = lo = up = None
        if qp.n_eq:
            A, b = qp.C, qp.d
        if qp.n_ineq:
            np.minimum(qp.h, INFINITE_BOUND, out=self._h)
            C, lo, up = qp.G, self._l_in, self._h
        return qp.H, qp.g, A, b, C, lo, up, self._lb, self._ub

    def _cold_solve(self, qp: QP, data: tuple[Any, ...]) -> Any:
        """A new proxsuite object, initialised with ``data`` and solved from a cold start."""
        solver = self._create(qp.n, qp.n_eq, qp.n_ineq)
        solver.init(*data)
        solver.solve()
        return solver

    def _second_opinion(self, qp: QP, data: tuple[Any, ...]) -> Solution:
        """Check a PRIMAL_INFEASIBLE claim by solving the closest feasible problem.

        A cold proxsuite object with ``primal_infeasibility_solving``, capped at
        ``confirm_max_iter`` iterations (which bounds the time spent on a genuinely infeasible
        tick), judged by :func:`closest_feasible_verdict`. A confirmed solution becomes the
        warm start of the next tick, with the normal settings restored.
        """
        solver = self._create(qp.n, qp.n_eq, qp.n_ineq)
        solver.settings.primal_infeasibility_solving = True
        solver.settings.max_iter = self._confirm_max_iter
        solver.init(*data)
        solver.solve()
        res = solver.results
        sol = closest_feasible_verdict(
            qp, res.info.status, res.x, NAME, int(res.info.iter), self._feasibility_tol
        )
        if sol.ok:
            solver.settings.primal_infeasibility_solving = False
            solver.settings.max_iter = self._max_iter
            self._qp = solver
        else:
            self.reset()
        return sol

    def solve(self, qp: QP) -> Solution:
        if box_infeasible(qp):
            self.reset()
            return no_solution(qp, SolveStatus.INFEASIBLE, NAME)
        qp = without_roundoff_rows(qp)
        dims = (qp.n, qp.n_eq, qp.n_ineq)
        if dims != self._dims:
            self._alloc(qp.n, qp.n_ineq)
            self._dims = dims
            self._qp = None
        data = self._data(qp)
        if self._qp is None:
            self._qp = self._cold_solve(qp, data)
        else:
            self._qp.update(*data, update_preconditioner=self._update_preconditioner)
            self._qp.solve()

        res = self._qp.results
        status = res.info.status
        iters = int(res.info.iter)
        out = self._proxqp.QPSolverOutput
        if status == out.PROXQP_SOLVED:
            # results.x is a view of proxsuite's memory, overwritten by the next solve: copy it.
            sol = solved(qp, np.array(res.x), NAME, iters)
            if sol.status is SolveStatus.SOLVED:
                return sol
        if status == out.PROXQP_PRIMAL_INFEASIBLE:
            return self._second_opinion(qp, data)
        self.reset()  # never warm-start from the iterate of a failed solve
        return no_solution(qp, SolveStatus.FAILED, NAME, iters)
