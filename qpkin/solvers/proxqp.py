"""ProxQP (proxsuite) dense backend with a persistent, warm-started ``proxqp.dense.QP``.

The proxsuite object is created and ``init``-ed on the first solve and whenever the problem
dimensions (n, n_eq, n_in) change; otherwise it is ``update``-d in place and warm-started from the
previous result (``InitialGuess.WARM_START_WITH_PREVIOUS_RESULT``). The box ``lb ≤ x ≤ ub`` uses
proxsuite's dedicated box interface (``box_constraints=True``).

Infinite bounds are replaced by ±``sqrt(float max)``, the value proxsuite itself fills in for an
absent bound (``proxsuite::helpers::infinite_bound``), so that its infeasibility test
(``uᵀ[dz]₊ − lᵀ[−dz]₊``) never meets ``0·inf``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpkin.qp import QP, Solution, SolveStatus
from qpkin.solvers.base import box_infeasible, no_solution, solved

NAME = "proxqp"

#: proxsuite's own "infinite" bound, sqrt(DBL_MAX).
INFINITE_BOUND = float(np.sqrt(np.finfo(np.float64).max))


def is_installed() -> bool:
    """True if ``proxsuite`` and its ``proxqp`` part can be imported."""
    try:
        from proxsuite import proxqp  # noqa: F401  (an attribute of proxsuite, not a submodule)
    except ImportError:
        return False
    return True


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
    ) -> None:
        from proxsuite import proxqp  # lazy: a missing proxsuite must not break `import qpkin`

        self._proxqp: Any = proxqp
        self._eps_abs = float(eps_abs)
        self._eps_rel = float(eps_rel)
        self._max_iter = int(max_iter)
        self._update_preconditioner = bool(update_preconditioner)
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
        s.verbose = False
        s.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return qp

    def solve(self, qp: QP) -> Solution:
        if box_infeasible(qp):
            self.reset()
            return no_solution(qp, SolveStatus.INFEASIBLE, NAME)
        n, n_eq, n_in = qp.n, qp.n_eq, qp.n_ineq
        dims = (n, n_eq, n_in)
        if dims != self._dims:
            self._alloc(n, n_in)
            self._dims = dims
            self._qp = None
        np.maximum(qp.lb, -INFINITE_BOUND, out=self._lb)
        np.minimum(qp.ub, INFINITE_BOUND, out=self._ub)
        A = b = C = lo = up = None
        if n_eq:
            A, b = qp.C, qp.d
        if n_in:
            np.minimum(qp.h, INFINITE_BOUND, out=self._h)
            C, lo, up = qp.G, self._l_in, self._h

        if self._qp is None:
            self._qp = self._create(n, n_eq, n_in)
            self._qp.init(qp.H, qp.g, A, b, C, lo, up, self._lb, self._ub)
        else:
            self._qp.update(
                qp.H, qp.g, A, b, C, lo, up, self._lb, self._ub,
                update_preconditioner=self._update_preconditioner,
            )
        self._qp.solve()

        res = self._qp.results
        status = res.info.status
        iters = int(res.info.iter)
        out = self._proxqp.QPSolverOutput
        if status == out.PROXQP_SOLVED:
            # results.x is a view of proxsuite's memory, overwritten by the next solve: copy it.
            sol = solved(qp, np.array(res.x), NAME, iters)
            if sol.ok:
                return sol
        self.reset()  # never warm-start from the iterate of a failed solve
        if status == out.PROXQP_PRIMAL_INFEASIBLE:
            return no_solution(qp, SolveStatus.INFEASIBLE, NAME, iters)
        return no_solution(qp, SolveStatus.FAILED, NAME, iters)
