"""quadprog (Goldfarb–Idnani dual active set) backend.

quadprog minimises ``½xᵀGx − aᵀx  s.t.  Cᵀx ≥ b`` with the first ``meq`` columns of C as
equalities, so our problem maps to ``G = H``, ``a = −g`` and the columns of C (with b) are::

    Cᵀ (= d, the meq equalities) | −Gᵀ (≥ −h) | e_j (≥ lb_j) | −e_j (≥ −ub_j)

Box columns whose bound is infinite are dropped. quadprog has no warm start (``reset`` is a
no-op); the constraint buffer is preallocated per dimension set.

quadprog needs a strictly positive-definite H and nothing is added to make it so: it raises
``ValueError("matrix G is not positive definite")``, reported as FAILED, and
``ValueError("constraints are inconsistent, no solution")``, reported as INFEASIBLE (which it also
says for linearly dependent active constraints, and for lb > ub). On "inconsistent" the solve is
retried once with the inequalities loosened by distinct amounts of 1e-13, which breaks a
degenerate active set; a truly infeasible problem stays infeasible. Any other exception, including
other ValueErrors such as shape mismatches, is a programming error and propagates.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from qpkin.qp import QP, Solution, SolveStatus
from qpkin.solvers.base import no_solution, solved, tie_break

NAME = "quadprog"
_NOT_PD = "positive definite"
_INCONSISTENT = "constraints are inconsistent"


def is_installed() -> bool:
    """True if ``quadprog`` can be imported."""
    try:
        import quadprog  # noqa: F401
    except ImportError:
        return False
    return True


class QuadprogSolver:
    """quadprog backend; see the module docstring."""

    name = NAME

    def __init__(self) -> None:
        import quadprog  # lazy: a missing quadprog must not break `import qpkin`

        self._solve_qp: Any = quadprog.solve_qp
        self._dims: tuple[int, int, int] = (-1, -1, -1)

    def reset(self) -> None:
        """quadprog keeps no state between solves."""

    def _alloc(self, n: int, m: int, p: int) -> None:
        k = p + m
        self._C = np.zeros((n, k + 2 * n))
        self._C[:, k : k + n] = np.eye(n)
        self._C[:, k + n :] = -np.eye(n)
        self._b = np.empty(k + 2 * n)
        self._keep = np.ones(k + 2 * n, dtype=bool)
        self._neg_g = np.empty(n)
        self._dims = (n, m, p)

    def solve(self, qp: QP) -> Solution:
        n, m, p = qp.n, qp.n_ineq, qp.n_eq
        if (n, m, p) != self._dims:
            self._alloc(n, m, p)
        C, b, k = self._C, self._b, p + m
        if p:
            C[:, :p] = qp.C.T
            b[:p] = qp.d
        if m:
            np.negative(qp.G.T, out=C[:, p:k])
            np.negative(qp.h, out=b[p:k])
        b[k : k + n] = qp.lb
        np.negative(qp.ub, out=b[k + n :])
        if not math.isfinite(float(b[k:].sum())):  # some bound is ±inf (one cheap reduction)
            keep = self._keep
            np.isinf(b[k:], out=keep[k:])
            np.logical_not(keep[k:], out=keep[k:])
            C, b = C[:, keep], b[keep]
        np.negative(qp.g, out=self._neg_g)

        try:
            return self._call(qp, C, b, p)
        except ValueError as err:
            message = str(err)
            if _NOT_PD in message:
                return no_solution(qp, SolveStatus.FAILED, NAME)
            if _INCONSISTENT not in message:
                raise
        # quadprog also says "inconsistent" for a degenerate active set (linearly dependent
        # constraints active together, e.g. parallel rows with the same right-hand side). Break
        # the tie once (base.tie_break): loosen each inequality by a distinct 1e-13·(i + 1), far
        # below every tolerance (the controller checks the answer against the unperturbed problem).
        if p < b.size:
            b = b.copy()
            b[p:] = -tie_break(-b[p:])  # the rows are Cᵀx ≥ b, i.e. −Cᵀx ≤ −b
            try:
                return self._call(qp, C, b, p)
            except ValueError as err:
                if _INCONSISTENT not in str(err):
                    raise
        return no_solution(qp, SolveStatus.INFEASIBLE, NAME)

    def _call(self, qp: QP, C: Any, b: Any, p: int) -> Solution:
        if b.size:
            x, _f, _xu, iters, _lag, _act = self._solve_qp(qp.H, self._neg_g, C, b, p)
        else:
            x, _f, _xu, iters, _lag, _act = self._solve_qp(qp.H, self._neg_g)
        return solved(qp, x, NAME, int(iters[0]))
