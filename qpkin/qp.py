"""Value types of one quadratic program and its solution.

The problem, in the variable x ∈ ℝⁿ (joint velocities θ̇ in rad/s for the controller)::

    minimise    ½ xᵀ H x + gᵀ x
    subject to  lb ≤ x ≤ ub          (box; entries may be ±inf)
                G x ≤ h              (general inequalities; optional)
                C x = d              (equalities; optional)

Building the problem is separate from solving it, so tests can inspect the problem without a
solver. A :class:`Solution` can prove itself: its primal residual, active set and objective are
computed from the problem, not reported by the backend.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from . import linalg

Array = NDArray[np.float64]

#: Bound or inequality counted as active when its slack is below this (same unit as x).
ACTIVE_TOL = 1e-7


@dataclass(frozen=True)
class QP:
    """``min ½xᵀHx + gᵀx  s.t.  lb ≤ x ≤ ub, Gx ≤ h, Cx = d``. G/h and C/d may be empty."""

    H: Array
    g: Array
    lb: Array
    ub: Array
    G: Array = field(default_factory=lambda: np.zeros((0, 0)))
    h: Array = field(default_factory=lambda: np.zeros(0))
    C: Array = field(default_factory=lambda: np.zeros((0, 0)))
    d: Array = field(default_factory=lambda: np.zeros(0))

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.g.shape[0])

    @property
    def n_ineq(self) -> int:
        """Number of general inequality rows (G)."""
        return int(self.h.shape[0])

    @property
    def n_eq(self) -> int:
        """Number of equality rows (C)."""
        return int(self.d.shape[0])

    def G_full(self) -> Array:
        """G as an (m, n) array, also when there are no inequalities."""
        return self.G if self.n_ineq else np.zeros((0, self.n))

    def C_full(self) -> Array:
        """C as a (p, n) array, also when there are no equalities."""
        return self.C if self.n_eq else np.zeros((0, self.n))

    def objective(self, x: Array) -> float:
        """½ xᵀ H x + gᵀ x."""
        return float(0.5 * x @ self.H @ x + self.g @ x)

    def primal_residual(self, x: Array) -> float:
        """Largest violation of any constraint at x (0 when x is feasible); inf if x is not finite.

        max(0, lb − x, x − ub, G x − h, |C x − d|) over all entries
        (:func:`qpkin.linalg.primal_residual`).
        """
        x = np.asarray(x, dtype=np.float64)
        if not math.isfinite(float(x @ x)):
            return float("inf")
        return float(linalg.primal_residual(
            x, np.asarray(self.lb, dtype=np.float64), np.asarray(self.ub, dtype=np.float64),
            self.G_full(), np.asarray(self.h, dtype=np.float64), self.C_full(),
            np.asarray(self.d, dtype=np.float64),
        ))  # fmt: skip


class SolveStatus(enum.Enum):
    """Outcome reported by a solver backend."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    FAILED = "failed"


@dataclass(frozen=True)
class Solution:
    """The result of solving a :class:`QP`.

    ``x`` is the primal solution (all NaN when the solver produced nothing). ``iterations`` is the
    backend's iteration count where it reports one (else -1).
    """

    x: Array
    status: SolveStatus
    iterations: int = -1
    solver: str = ""

    @property
    def ok(self) -> bool:
        """True when the backend reports success and x is finite."""
        if self.status is not SolveStatus.SOLVED:
            return False
        x = self.x
        if x.dtype == np.float64 and x.ndim == 1:
            return bool(linalg.all_finite(x))
        return bool(np.all(np.isfinite(x)))

    def active_lower(self, qp: QP, tol: float = ACTIVE_TOL) -> NDArray[np.bool_]:
        """Mask of box lower bounds that hold with equality (within tol)."""
        return np.asarray(self.x - qp.lb <= tol)

    def active_upper(self, qp: QP, tol: float = ACTIVE_TOL) -> NDArray[np.bool_]:
        """Mask of box upper bounds that hold with equality (within tol)."""
        return np.asarray(qp.ub - self.x <= tol)

    def active_ineq(self, qp: QP, tol: float = ACTIVE_TOL) -> NDArray[np.bool_]:
        """Mask of rows of G x ≤ h that hold with equality (within tol)."""
        if not qp.n_ineq:
            return np.zeros(0, dtype=bool)
        return np.asarray(qp.h - qp.G @ self.x <= tol)
