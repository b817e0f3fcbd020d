"""Generic adapter: any solver that qpsolvers knows, as ``"qpsolvers:<name>"``.

Each solve is one stateless call to ``qpsolvers.solve_problem(Problem(P, q, G, h, A, b, lb, ub),
solver=name)``; options given to :func:`qpkin.solvers.make` are passed through to it (e.g.
``eps_abs=1e-9`` for ``qpsolvers:proxqp``; qpsolvers otherwise uses each solver's defaults, which
are often loose). This path trades speed for reach: it rebuilds the problem on every call and does
not warm-start.

Round-off rows of G are left out (:func:`qpkin.solvers.base.without_roundoff_rows`): a row whose
entries are ~1e-17 while others are ~1 is 0·x ≤ hᵢ to working precision, but a solver that
equilibrates rows (ProxQP's and OSQP's Ruiz scaling) rescales it to a unit row with a random
direction and then enforces that, e.g. a null-space QP whose row G·Z is zero up to round-off.

qpsolvers reports ``found=False`` when the solver found no solution, without a common way of
saying whether the problem was infeasible, so that is reported as FAILED, after one retry with
:func:`qpkin.solvers.base.tie_break` (degenerate active sets). ProxQP is the exception: its status
is in the ``Solution``'s ``extras["info"]``, and a PRIMAL_INFEASIBLE claim, which proxsuite
sometimes makes on clearly feasible problems, is re-checked as the direct ``proxqp`` backend does
it: one closest-feasible solve (``primal_infeasibility_solving``, at most
:data:`qpkin.solvers.proxqp.CONFIRM_MAX_ITER` iterations), judged by
:func:`qpkin.solvers.proxqp.closest_feasible_verdict` (SOLVED, or INFEASIBLE when confirmed).
``qpsolvers.SolverError`` (the solver failed while running) is FAILED too, and so is
``ProblemError`` for a cost matrix that is not positive definite (quadprog); every other exception
is a programming error and propagates.
"""

from __future__ import annotations

import warnings
from typing import Any

from qpkin.qp import QP, Solution, SolveStatus
from qpkin.solvers.base import box_infeasible, no_solution, solved, tie_break, without_roundoff_rows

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
#: primal/dual residuals alone unless asked to close the duality gap too. OSQP 1.x's
#: ``solve(raise_error=...)`` has a default that is announced to change (a
#: PendingDeprecationWarning on every call that leaves it out): qpsolvers forwards it, and the
#: adapter says ``False`` (a failed solve is a status here, never an exception).
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "check_duality_gap": True},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "raise_error": False},
}


class QpsolversSolver:
    """``qpsolvers.solve_problem`` with a fixed ``solver=``; see the module docstring."""

    def __init__(self, solver: str, **options: Any) -> None:
        import qpsolvers  # lazy: a missing qpsolvers must not break `import qpkin`

        self.name = PREFIX + solver
        self._solver = solver
        self._options = {**DEFAULT_OPTIONS.get(solver, {}), **options}
        self._problem: Any = qpsolvers.Problem
        self._solve_problem: Any = qpsolvers.solve_problem
        self._solver_error: Any = qpsolvers.SolverError
        self._problem_error: Any = qpsolvers.ProblemError
        self._infeasible: Any = None  # proxsuite's PRIMAL_INFEASIBLE status, for proxqp only
        if solver == "proxqp":
            from proxsuite import proxqp

            self._infeasible = proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE

    def reset(self) -> None:
        """The adapter keeps no warm-start state."""

    def solve(self, qp: QP) -> Solution:
        if box_infeasible(qp):
            return no_solution(qp, SolveStatus.INFEASIBLE, self.name)
        qp = without_roundoff_rows(qp)
        G, h = (qp.G, qp.h) if qp.n_ineq else (None, None)
        found, x, status = self._call(qp, G, h, self._options)
        if found:
            return solved(qp, x, self.name)
        if status is not None and status == self._infeasible:
            return self._second_opinion(qp, G, h)
        if h is None:
            return no_solution(qp, SolveStatus.FAILED, self.name)
        # Degenerate active sets (quadprog: "inconsistent"): one retry with every inequality
        # loosened by a distinct, negligible amount (the caller checks the answer against the
        # original).
        found, x, _ = self._call(qp, G, tie_break(h), self._options)
        return solved(qp, x, self.name) if found else no_solution(qp, SolveStatus.FAILED, self.name)

    def _second_opinion(self, qp: QP, G: Any, h: Any) -> Solution:
        """ProxQP claimed PRIMAL_INFEASIBLE: re-solve in closest-feasible mode and judge x."""
        from qpkin.solvers.proxqp import CONFIRM_MAX_ITER, closest_feasible_verdict

        options = {**self._options, "primal_infeasibility_solving": True, "max_iter": CONFIRM_MAX_ITER}
        _, x, status = self._call(qp, G, h, options)
        if status is None:
            return no_solution(qp, SolveStatus.FAILED, self.name)
        return closest_feasible_verdict(qp, status, x, self.name, -1)

    def _call(self, qp: QP, G: Any, h: Any, options: dict[str, Any]) -> tuple[bool, Any, Any]:
        """(found, x, proxsuite status or None) of one qpsolvers call; found=False on errors."""
        A, b = (qp.C, qp.d) if qp.n_eq else (None, None)
        problem = self._problem(qp.H, qp.g, G, h, A, b, qp.lb, qp.ub)
        try:
            # qpsolvers reports an unsolved problem twice: ``sol.found`` and a UserWarning
            # ("<solver> exited with status ..."). The adapter turns ``found`` into the
            # Solution's status, so the warning is consumed here rather than shown per tick.
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=r".* exited with status", category=UserWarning)
                sol = self._solve_problem(problem, solver=self._solver, **options)
        except self._solver_error:
            return False, None, None
        except self._problem_error as err:
            if _NOT_PD in str(err):
                return False, None, None
            raise
        info = sol.extras.get("info") if self._infeasible is not None else None
        return bool(sol.found), sol.x, None if info is None else info.status
