"""Generic adapter: any solver that qpsolvers knows, as ``"qpsolvers:<name>"``.

Each solve is one stateless call to ``qpsolvers.solve_qp(P, q, G, h, A, b, lb, ub, solver=name)``;
options given to :func:`qpkin.solvers.make` are passed through to it (e.g. ``eps_abs=1e-9`` for
``qpsolvers:proxqp``; qpsolvers otherwise uses each solver's defaults, which are often loose). This
path trades speed for reach: it rebuilds the problem on every call and does not warm-start.

qpsolvers returns ``None`` when the solver found no solution, without saying whether the problem
was infeasible, so that is reported as FAILED. ``qpsolvers.SolverError`` (the solver failed while
running) is FAILED too, and so is ``ProblemError`` for a cost matrix that is not positive definite
(quadprog); every other exception is a programming error and propagates.
"""

from __future__ import annotations

from typing import Any

from qpkin.qp import QP, Solution, SolveStatus
from qpkin.solvers.base import box_infeasible, no_solution, solved, tie_break

PREFIX = "qpsolvers:"
_NOT_PD = "positive definite"


def is_installed() -> bool:
    """True if ``qpsolvers`` can be imported."""
    try:
        import qpsolvers  # noqa: F401
    except ImportError:
        return False
    return True


def solver_names() -> list[str]:
    """The solvers qpsolvers reports as installed (empty when qpsolvers itself is missing)."""
    try:
        import qpsolvers
    except ImportError:
        return []
    return list(qpsolvers.available_solvers)


#: Accuracy settings applied unless the caller overrides them: the controller checks feasibility
#: of every answer, but only the backend can make it optimal. ProxQP in particular stops on
#: primal/dual residuals alone unless asked to close the duality gap too.
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "check_duality_gap": True},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000},
}


class QpsolversSolver:
    """``qpsolvers.solve_qp`` with a fixed ``solver=``; see the module docstring."""

    def __init__(self, solver: str, **options: Any) -> None:
        import qpsolvers  # lazy: a missing qpsolvers must not break `import qpkin`

        self.name = PREFIX + solver
        self._solver = solver
        self._options = {**DEFAULT_OPTIONS.get(solver, {}), **options}
        self._solve_qp: Any = qpsolvers.solve_qp
        self._solver_error: Any = qpsolvers.SolverError
        self._problem_error: Any = qpsolvers.ProblemError

    def reset(self) -> None:
        """The adapter keeps no warm-start state."""

    def solve(self, qp: QP) -> Solution:
        if box_infeasible(qp):
            return no_solution(qp, SolveStatus.INFEASIBLE, self.name)
        G, h = (qp.G, qp.h) if qp.n_ineq else (None, None)
        sol = self._call(qp, G, h)
        if sol.ok or h is None:
            return sol
        # Degenerate active sets (quadprog: "inconsistent") and ProxQP's occasional false
        # "primal infeasible" on feasible problems: one retry with every inequality loosened by a
        # distinct, negligible amount (the caller checks the answer against the original).
        return self._call(qp, G, tie_break(h))

    def _call(self, qp: QP, G: Any, h: Any) -> Solution:
        A, b = (qp.C, qp.d) if qp.n_eq else (None, None)
        try:
            x = self._solve_qp(qp.H, qp.g, G, h, A, b, qp.lb, qp.ub, solver=self._solver, **self._options)
        except self._solver_error:
            return no_solution(qp, SolveStatus.FAILED, self.name)
        except self._problem_error as err:
            if _NOT_PD in str(err):
                return no_solution(qp, SolveStatus.FAILED, self.name)
            raise
        if x is None:
            return no_solution(qp, SolveStatus.FAILED, self.name)
        return solved(qp, x, self.name)
