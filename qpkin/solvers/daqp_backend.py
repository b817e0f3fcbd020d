"""DAQP (dual active-set) backend with a persistent, warm-started ``daqp.Model`` workspace.

DAQP solves ``min ½xᵀHx + fᵀx  s.t.  blower ≤ [I; A] x ≤ bupper`` where the first ``n`` entries
of ``bupper``/``blower`` are simple bounds on x (no rows of A for them), then one entry per row of
A. Rows are laid out as ``[box (n); G (m); C (p)]`` with ``sense`` 5 (equality) for the C rows and
``blower = -1e30`` (DAQP's infinity) for the G rows.

The workspace is set up once per dimension set and then ``update``-d; ``update`` without ``sense``
keeps the working set of the previous solve, which is DAQP's warm start. Exit flag -1 (primal
infeasible) is reported as INFEASIBLE, every other negative flag as FAILED.

The return code of ``setup``/``update`` is checked: when DAQP rejects the data (-1 for lb > ub, -5
for an H that is not positive definite) a following ``solve()`` still returns exit flag 1, for the
stale or NaN data.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpkin.qp import QP, Solution, SolveStatus
from qpkin.solvers.base import box_infeasible, no_solution, solved

NAME = "daqp"

#: DAQP's "infinite" bound (DAQP_INF).
INFINITE_BOUND = 1e30
_EXIT_INFEASIBLE = -1
_SENSE_EQUALITY = 5


def is_installed() -> bool:
    """True if ``daqp`` (with the ``Model`` workspace class) can be imported."""
    try:
        import daqp
    except ImportError:
        return False
    return hasattr(daqp, "Model")


class DAQPSolver:
    """DAQP backend; see the module docstring."""

    name = NAME

    def __init__(self, *, primal_tol: float = 1e-9, iter_limit: int = 1000, **settings: Any) -> None:
        import daqp  # lazy: a missing daqp must not break `import qpkin`

        self._daqp: Any = daqp
        self._settings: dict[str, Any] = {
            "primal_tol": float(primal_tol),
            "iter_limit": int(iter_limit),
            **settings,
        }
        self._model: Any = None  # the live daqp.Model
        self._dims: tuple[int, int, int] = (-1, -1, -1)

    def reset(self) -> None:
        """Drop the DAQP workspace: the next solve sets it up again and starts cold."""
        self._model = None

    def _alloc(self, n: int, m: int, p: int) -> None:
        self._A = np.empty((m + p, n))
        self._bu = np.empty(n + m + p)
        self._bl = np.empty(n + m + p)
        self._bl[n : n + m] = -INFINITE_BOUND
        self._sense = np.zeros(n + m + p, dtype=np.intc)
        self._sense[n + m :] = _SENSE_EQUALITY
        # views reused every tick
        self._bu_box, self._bl_box = self._bu[:n], self._bl[:n]
        self._bu_in = self._bu[n : n + m]
        self._bu_eq, self._bl_eq = self._bu[n + m :], self._bl[n + m :]
        self._A_in, self._A_eq = self._A[:m], self._A[m:]
        self._dims = (n, m, p)

    def _fill(self, qp: QP) -> None:
        np.maximum(qp.lb, -INFINITE_BOUND, out=self._bl_box)
        np.minimum(qp.ub, INFINITE_BOUND, out=self._bu_box)
        if qp.n_ineq:
            self._A_in[...] = qp.G
            np.minimum(qp.h, INFINITE_BOUND, out=self._bu_in)
        if qp.n_eq:
            self._A_eq[...] = qp.C
            self._bu_eq[...] = qp.d
            self._bl_eq[...] = qp.d

    def _fail(self, qp: QP, flag: int, iters: int = -1) -> Solution:
        self.reset()  # never warm-start from the working set of a failed solve
        infeasible = flag == _EXIT_INFEASIBLE or box_infeasible(qp)
        status = SolveStatus.INFEASIBLE if infeasible else SolveStatus.FAILED
        return no_solution(qp, status, NAME, iters)

    def solve(self, qp: QP) -> Solution:
        dims = (qp.n, qp.n_ineq, qp.n_eq)
        if dims != self._dims:
            self._alloc(*dims)
            self._model = None
        self._fill(qp)
        H = np.ascontiguousarray(qp.H)
        if self._model is None:
            model = self._daqp.Model()
            model.settings = self._settings
            flag, _ = model.setup(H, qp.g, self._A, self._bu, self._bl, self._sense)
            self._model = model
        else:
            A = self._A if (dims[1] or dims[2]) else None
            flag = self._model.update(H=H, f=qp.g, A=A, bupper=self._bu, blower=self._bl)
        if flag < 0:
            # DAQP rejected the data: -1 for lb > ub, -5 for an H that is not positive definite.
            # Its solve() would then still report success, for stale or NaN data.
            return self._fail(qp, flag)

        x, _fval, flag, info = self._model.solve()
        iters = int(info["iterations"])
        if flag > 0:  # 1 optimal, 2 soft-optimal (no soft constraints are used here)
            sol = solved(qp, x, NAME, iters)
            if sol.status is SolveStatus.SOLVED:
                return sol
        return self._fail(qp, flag, iters)
