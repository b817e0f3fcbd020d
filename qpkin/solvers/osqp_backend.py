"""OSQP (1.x API) backend with a persistent, warm-started ``osqp.OSQP`` object.

OSQP solves ``min ½xᵀPx + qᵀx  s.t.  l ≤ Ax ≤ u`` with sparse P (upper triangle) and A, and its
``update(Px=, Ax=)`` only accepts new *values* for an unchanged sparsity pattern. So the pattern is
built once per dimension set, explicitly dense, storing entries that happen to be zero:

* P: the full upper triangle of H, column by column;
* A = [I; G; C]: column j holds row j of the identity (value 1, never updated) followed by every
  row of G and C.

Per tick only the value arrays ``Px``/``Ax`` and the vectors ``q``, ``l``, ``u`` are refreshed, in
preallocated buffers; no scipy.sparse matrix is rebuilt. OSQP's ``warm_starting`` setting starts
each solve from the previous primal/dual iterate.

Updates and solves go through the compiled solver object (``OSQP._solver``) rather than
``OSQP.update``/``OSQP.solve``: the Python wrapper discards the return codes of
``update_data_mat``/``update_data_vec``, so an update that OSQP rejects (e.g. an H that makes the
KKT matrix not quasi-definite) would silently leave a half-updated problem whose "solved" answer
belongs to no problem at all. Checking the codes turns that into FAILED. It also skips the
wrapper's per-call ``SimpleNamespace``/derivative-cache bookkeeping.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpkin.qp import QP, Solution, SolveStatus
from qpkin.solvers.base import box_infeasible, no_solution, solved

NAME = "osqp"


def is_installed() -> bool:
    """True if ``osqp`` (with the 1.x ``OSQP`` class) can be imported."""
    try:
        import osqp
    except ImportError:
        return False
    return hasattr(osqp, "OSQP")


class OSQPSolver:
    """OSQP backend; see the module docstring."""

    name = NAME

    def __init__(
        self,
        *,
        eps_abs: float = 1e-9,
        eps_rel: float = 1e-9,
        polishing: bool = False,  # OSQP 1.1 prints "Polishing not needed" on every polished solve
        max_iter: int = 10_000,
        **settings: Any,
    ) -> None:
        import osqp  # lazy: a missing osqp must not break `import qpkin`
        import scipy.sparse

        self._osqp_mod: Any = osqp
        self._sparse: Any = scipy.sparse
        self._settings: dict[str, Any] = {
            "eps_abs": float(eps_abs),
            "eps_rel": float(eps_rel),
            "polishing": bool(polishing),
            "max_iter": int(max_iter),
            "warm_starting": True,
            "verbose": False,
            **settings,
        }
        self._osqp: Any = None  # the live osqp.OSQP
        self._ext: Any = None  # its compiled solver, osqp.OSQP()._solver
        self._inf = float(osqp.constant("OSQP_INFTY"))
        st = osqp.SolverStatus
        self._solved = int(st.OSQP_SOLVED)
        self._infeasible = (
            int(st.OSQP_PRIMAL_INFEASIBLE),
            int(st.OSQP_PRIMAL_INFEASIBLE_INACCURATE),
        )
        self._dims: tuple[int, int, int] = (-1, -1, -1)

    def reset(self) -> None:
        """Drop the OSQP object: the next solve sets it up again and starts cold."""
        self._osqp = None
        self._ext = None

    def _alloc(self, n: int, m: int, p: int) -> None:
        rows = n + m + p
        # P = triu(H) in CSC order: column j holds H[0..j, j].
        cols_p = np.concatenate([np.full(j + 1, j) for j in range(n)]).astype(np.intp)
        rows_p = np.concatenate([np.arange(j + 1) for j in range(n)]).astype(np.intp)
        self._p_idx = rows_p * n + cols_p  # flat (C-order) indices into H
        self._p_rows = rows_p
        self._p_ptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.intp)
        self._Px = np.empty(self._p_idx.size)
        # A = [I; G; C] in CSC order: column j = [e_j (1 entry); G[:, j]; C[:, j]].
        self._Ax2 = np.empty((n, 1 + m + p))  # row j of Ax2 = stored values of column j
        self._Ax2[:, 0] = 1.0
        self._Ax = self._Ax2.reshape(-1)  # a view: filling Ax2 fills Ax
        a_rows = np.empty((n, 1 + m + p), dtype=np.intp)
        a_rows[:, 0] = np.arange(n)
        a_rows[:, 1:] = np.arange(n, rows)
        self._a_rows = a_rows.reshape(-1)
        self._a_ptr = np.arange(0, n * (1 + m + p) + 1, 1 + m + p, dtype=np.intp)
        self._l = np.empty(rows)
        self._u = np.empty(rows)
        self._l[n : n + m] = -self._inf  # Gx ≤ h has no lower side
        # views reused every tick
        self._Ax_in, self._Ax_eq = self._Ax2[:, 1 : 1 + m], self._Ax2[:, 1 + m :]
        self._l_box, self._u_box = self._l[:n], self._u[:n]
        self._u_in = self._u[n : n + m]
        self._l_eq, self._u_eq = self._l[n + m :], self._u[n + m :]
        self._dims = (n, m, p)

    def _fill(self, qp: QP) -> None:
        # OSQP wants infinite bounds as ±OSQP_INFTY (its infeasibility test multiplies them)
        np.take(qp.H.reshape(-1), self._p_idx, out=self._Px)
        np.maximum(qp.lb, -self._inf, out=self._l_box)
        np.minimum(qp.ub, self._inf, out=self._u_box)
        if qp.n_ineq:
            self._Ax_in[...] = qp.G.T
            np.minimum(qp.h, self._inf, out=self._u_in)
        if qp.n_eq:
            self._Ax_eq[...] = qp.C.T
            self._l_eq[...] = qp.d
            self._u_eq[...] = qp.d

    def _setup(self, qp: QP) -> bool:
        """Create and set up a new OSQP object; False if OSQP rejects the data (non-convex H)."""
        n, rows = qp.n, self._l.size
        sp = self._sparse
        P = sp.csc_matrix((self._Px.copy(), self._p_rows, self._p_ptr), shape=(n, n))
        A = sp.csc_matrix((self._Ax.copy(), self._a_rows, self._a_ptr), shape=(rows, n))
        solver = self._osqp_mod.OSQP()
        try:
            solver.setup(P, qp.g, A, self._l, self._u, **self._settings)
        except self._osqp_mod.OSQPException:
            return False
        self._osqp = solver
        self._ext = solver._solver  # the compiled OSQPSolver; see the module docstring
        return True

    def _update(self, qp: QP) -> bool:
        """Push this tick's values into the live solver; False if OSQP rejects them."""
        ext = self._ext
        if ext.update_data_vec(q=qp.g, l=self._l, u=self._u) != 0:
            return False
        a_x = self._Ax if (qp.n_ineq or qp.n_eq) else None  # A = I never changes
        return bool(ext.update_data_mat(P_x=self._Px, P_i=None, A_x=a_x, A_i=None) == 0)

    def _fail(self, qp: QP, infeasible: bool, iters: int = -1) -> Solution:
        self.reset()  # never warm-start from the iterate of a failed solve
        # lb > ub is rejected by OSQP's data validation (setup raises, update returns an error)
        infeasible = infeasible or box_infeasible(qp)
        status = SolveStatus.INFEASIBLE if infeasible else SolveStatus.FAILED
        return no_solution(qp, status, NAME, iters)

    def solve(self, qp: QP) -> Solution:
        dims = (qp.n, qp.n_ineq, qp.n_eq)
        if dims != self._dims:
            self._alloc(*dims)
            self._osqp = None
        self._fill(qp)
        if not (self._setup(qp) if self._osqp is None else self._update(qp)):
            return self._fail(qp, infeasible=False)
        ext = self._ext
        ext.solve()
        info = ext.info
        status = info.status_val
        iters = int(info.iter)
        if status == self._solved:
            # solution.x returns a fresh copy of OSQP's primal solution on every access
            sol = solved(qp, ext.solution.x, NAME, iters)
            if sol.status is SolveStatus.SOLVED:
                return sol
        # OSQP_SOLVED_INACCURATE is FAILED: it did not reach the tolerances asked for.
        return self._fail(qp, status in self._infeasible, iters)
