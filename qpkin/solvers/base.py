"""The :class:`Solver` protocol every QP backend implements, and helpers shared by all of them.

A backend solves the problem of :class:`qpkin.qp.QP`::

    minimise ½ xᵀHx + gᵀx   s.t.   lb ≤ x ≤ ub,  Gx ≤ h,  Cx = d

and reports the outcome as a :class:`qpkin.qp.Solution`. Numerical trouble (infeasible problem,
iteration limit, indefinite H, …) is never raised: it comes back as ``status=INFEASIBLE`` or
``status=FAILED`` with ``x`` all NaN. Exceptions are reserved for programming errors (wrong shapes,
unknown options), which must not be mistaken for a failed solve.

Direct backends keep their solver object alive between calls and warm-start it from the previous
solution; :meth:`Solver.reset` drops that state (e.g. after the robot jumped to a new state).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from qpkin.qp import QP, Array, Solution, SolveStatus


@runtime_checkable
class Solver(Protocol):
    """A QP backend. One instance serves one stream of problems (one controller)."""

    name: str

    def solve(self, qp: QP) -> Solution:
        """Solve ``qp``; on a numerical failure return ``status`` FAILED/INFEASIBLE and NaN x."""
        ...

    def reset(self) -> None:
        """Forget warm-start state, so that the next :meth:`solve` starts cold."""
        ...


def no_solution(qp: QP, status: SolveStatus, solver: str, iterations: int = -1) -> Solution:
    """A :class:`Solution` that carries no primal point (x all NaN)."""
    return Solution(x=np.full(qp.n, np.nan), status=status, iterations=iterations, solver=solver)


def solved(qp: QP, x: Array, solver: str, iterations: int = -1) -> Solution:
    """Wrap a backend's success; downgrade to FAILED if x is not finite.

    ``x @ x`` is one cheap reduction that is non-finite iff some entry is NaN/inf (or |x| is
    astronomically large, which is a failure for joint velocities as well).
    """
    if x.shape != (qp.n,) or not math.isfinite(float(x @ x)):
        return no_solution(qp, SolveStatus.FAILED, solver, iterations)
    return Solution(x=x, status=SolveStatus.SOLVED, iterations=iterations, solver=solver)


def box_infeasible(qp: QP) -> bool:
    """True when some lb > ub (or a bound is NaN): no x can be feasible.

    Backends do not detect this uniformly: OSQP and DAQP reject the data with an error code,
    ProxQP iterates until its iteration limit. ProxQP checks it before solving; the others only on
    their failure path, to tell INFEASIBLE from FAILED without paying for the test every tick.
    """
    return not bool((qp.lb <= qp.ub).all())


#: Per-row loosening used by :func:`tie_break` (same unit as the rows of G x ≤ h).
DEGENERACY_STEP = 1e-13


def tie_break(h: Array) -> Array:
    """h + DEGENERACY_STEP·(1, 2, …, m): every inequality loosened by a distinct, negligible amount.

    Breaks degenerate active sets (linearly dependent rows active together, e.g. parallel rows
    with equal right-hand sides), which some backends report as inconsistent or infeasible.
    """
    return np.asarray(h + DEGENERACY_STEP * np.arange(1, h.shape[0] + 1))
