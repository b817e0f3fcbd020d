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

import dataclasses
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


#: A row of G whose largest entry is at most this fraction of G's largest entry is round-off.
ROUNDOFF_RTOL = 1e-12


def without_roundoff_rows(qp: QP) -> QP:
    """``qp`` without the rows of G x ≤ h that are 0·x ≤ hᵢ to working precision and hold.

    Row i is dropped when ``‖Gᵢ‖∞ ≤ ε‖G‖∞`` and ``hᵢ ≥ −ε‖h‖∞`` (ε = :data:`ROUNDOFF_RTOL`;
    ‖h‖∞ over the finite entries). Every x of moderate size then satisfies it up to round-off:
    the violation is at most ``‖Gᵢ‖₁‖x‖∞ + ε‖h‖∞``, and the caller checks the answer against
    the original problem.
    Such rows come from projections that are zero in exact arithmetic, e.g. a limit row
    ``aᵀθ̇ ≤ b`` of a direction that a higher level already fixes, in that level's null space:
    ``(aᵀZ)ᵢ ~ 1e-17``. A backend that equilibrates rows (Ruiz scaling: ProxQP, OSQP) turns such a
    row into a unit row of random direction and enforces it; active-set methods compare it with
    their absolute tolerances and ignore it. A round-off row with hᵢ clearly negative (0 ≤ hᵢ
    false: the problem is infeasible) is kept, for the backend to report. Returns ``qp`` itself
    when nothing is dropped.
    """
    if not qp.n_ineq:
        return qp
    row_max = np.abs(qp.G).max(axis=1)
    tiny = row_max <= ROUNDOFF_RTOL * float(row_max.max())
    if not tiny.any():  # the common case: one pass over G, no copy
        return qp
    h = qp.h
    h_max = float(np.max(np.abs(h), where=np.isfinite(h), initial=0.0))  # h may hold +inf
    keep = ~(tiny & (h >= -ROUNDOFF_RTOL * h_max))
    if keep.all():
        return qp
    return dataclasses.replace(qp, G=qp.G[keep], h=h[keep])
