"""The control tick: targets in, one prioritised QP, a safe command out.

Each :meth:`Controller.step`:

1. validates q_measured (nothing changes if it is rejected);
2. computes the kinematics once, then every task's rows A θ̇ ≈ ẋ_ff + K e;
3. combines the limits into one box and inequalities on θ̇ (qpkin.limits.combine);
4. solves the levels with strict priority (qpkin.hierarchy);
5. guarantees the command: finite, inside the box, q_next inside the position range; if a
   solver fails the command is the documented fallback (damped least squares of the top level,
   clipped to the box; a hold if that still violates an inequality), with status FALLBACK.

Integration (``integrate_from``):

- ``"measured"`` (closed loop): q_next = θ_measured + θ̇ Δt. Nothing accumulates: the next
  tick starts from what the robot really did.
- ``"reference"`` (the chapter's θ_d(t_{k+1}) = θ_d(t_k) + θ̇_d Δt, for robots that take
  positions only): q_next = θ_ref + θ̇ Δt, θ_ref ← q_next. The task feedback still reads the
  measured θ, so task errors stay bounded, but θ_ref can drift from θ_measured by the servo's
  tracking error (and wind up if the robot is blocked); :meth:`Controller.reset` re-syncs it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.linalg import lapack

from .errors import InvalidInput, UnknownTask
from .hierarchy import HierarchyResult, Level, add_to_diagonal, solve_levels, stack_levels
from .limits import Bounds, Limit, TickState, combine
from .qp import ACTIVE_TOL, Array
from .robot import Robot
from .solvers import DEFAULT as DEFAULT_SOLVER
from .solvers import Solver, make
from .status import Status
from .tasks import Task
from .tasks.frame import FrameTask, OrientationTask, PositionTask
from .tasks.relative import RelativeFrameTask
from .validation import positive

IntegrateFrom = Literal["measured", "reference"]
#: Damping of the fallback least-squares solve (λ of θ̇ = Jᵀ(JJᵀ + λI)⁻¹ b).
FALLBACK_DAMPING = 1e-3
_CARTESIAN = (FrameTask, PositionTask, OrientationTask, RelativeFrameTask)


@dataclass(frozen=True)
class Command:
    """The output of one tick.

    ``qdot`` (rad/s) and ``q_next`` (rad) are always finite and within the limits. ``errors``
    maps each task to its full error vector at the measured state (m, rad). ``active_limits``
    names each bound that holds with equality (e.g. ``"joint_velocity:joint3:upper"``).
    """

    qdot: Array
    q_next: Array
    status: Status
    errors: dict[str, Array]
    active_limits: tuple[str, ...] = ()
    solve_time_s: float = 0.0
    message: str = ""
    relaxed_limits: tuple[str, ...] = field(default=())


class Controller:
    """A kinematic task controller for one robot.

    Args:
        robot: the kinematic model.
        tasks: the task stack (unique names).
        limits: limits on θ̇ (position, velocity, acceleration, frame speed).
        dt: control period Δt in s.
        solver: a backend name (``qpkin.solvers.available()``) or a Solver instance factory name.
        damping: λ ≥ 0 added to every level's Hessian (rad/s regulariser weight).
        integrate_from: ``"measured"`` or ``"reference"`` (module docstring).
        singular_threshold: smallest singular value of a top-level Cartesian task Jacobian
            below which the status is NEAR_SINGULAR (0 disables the check).
        shortcut: take a level's unconstrained minimiser when it is feasible (exact: it is then
            the QP optimum) and call the backend only otherwise. ``False`` calls the backend on
            every level of every tick.
    """

    def __init__(
        self,
        robot: Robot,
        tasks: Sequence[Task],
        limits: Sequence[Limit] = (),
        dt: float = 0.002,
        solver: str = DEFAULT_SOLVER,
        damping: float = 1e-6,
        integrate_from: IntegrateFrom = "measured",
        singular_threshold: float = 1e-3,
        shortcut: bool = True,
    ) -> None:
        self.robot = robot
        self.dt = positive(dt, "dt")
        self.damping = positive(damping, "damping", allow_zero=True)
        if integrate_from not in ("measured", "reference"):
            raise InvalidInput("integrate_from", f"must be 'measured' or 'reference', got {integrate_from!r}")
        self.integrate_from: IntegrateFrom = integrate_from
        self.singular_threshold = positive(singular_threshold, "singular_threshold", allow_zero=True)
        if not tasks:
            raise InvalidInput("tasks", "a controller needs at least one task")
        names = [t.name for t in tasks]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InvalidInput("tasks", f"task name used twice: {', '.join(dup)}")
        self.tasks: dict[str, Task] = {t.name: t for t in tasks}
        for t in tasks:
            t.bind(robot)
        self.limits: tuple[Limit, ...] = tuple(limits)
        for lim in self.limits:
            lim.bind(robot, self.limits)
        self.solver_name = solver
        self.shortcut = bool(shortcut)
        n_levels = len({t.priority for t in tasks})
        self._solvers: list[Solver] = [make(solver) for _ in range(n_levels)]
        top = min(t.priority for t in tasks)
        self._top_cartesian_names = frozenset(
            t.name for t in tasks if isinstance(t, _CARTESIAN) and t.priority == top
        )
        self.qdot_prev = np.zeros(robot.n)
        self.q_ref: Array | None = None
        self.ticks = 0
        self.last_result: HierarchyResult | None = None
        self.last_bounds: Bounds | None = None
        #: Seconds spent in the parts of the last tick: tasks (kinematics, errors, rows),
        #: limits (bounds and stacking), solve (all levels), post (checks, status).
        self.last_timing: dict[str, float] = {}

    @classmethod
    def from_yaml(cls, path: str | Path) -> Controller:
        """Build a controller from a YAML task-stack file (schema: ``qpkin schema``)."""
        from .config import load

        return load(path).build_controller()

    # ------------------------------------------------------------------ targets
    def set_target(self, task_name: str, **target: Any) -> None:
        """Set a task's target (keys per task kind; see each task's ``set_target``)."""
        task = self.tasks.get(task_name)
        if task is None:
            raise UnknownTask(task_name, self.tasks)
        task.set_target(**target)

    def task(self, name: str) -> Task:
        """The task called ``name``."""
        if name not in self.tasks:
            raise UnknownTask(name, self.tasks)
        return self.tasks[name]

    def reset(self, q: Any | None = None) -> None:
        """Forget the previous command and the integration reference (re-sync θ_ref to q)."""
        self.qdot_prev = np.zeros(self.robot.n)
        self.q_ref = None if q is None else self.robot.check_q(q, "q")
        for s in self._solvers:
            s.reset()

    # ------------------------------------------------------------------ the tick
    def step(self, q_measured: Any) -> Command:
        """One tick at the measured joint positions (rad). See the module docstring."""
        q = self.robot.check_q(q_measured, "q_measured")
        robot = self.robot
        robot.update(q)
        if self.ticks == 0:
            for t in self.tasks.values():
                t.init_target(robot, q)
        q_base = q if self.integrate_from == "measured" or self.q_ref is None else self.q_ref
        t0 = time.perf_counter()
        rows = [t.rows(robot, q) for t in self.tasks.values()]
        t1 = time.perf_counter()
        state = TickState(robot, q, q_base, self.qdot_prev, self.dt)
        bounds = combine(self.limits, state)
        levels = stack_levels(rows)
        t2 = time.perf_counter()
        result = solve_levels(levels, bounds, self.damping, self._solvers, shortcut=self.shortcut)
        t3 = time.perf_counter()
        status, message = Status.OK, ""
        if result.failed_level == 0:
            qdot = self._fallback(levels[0], bounds)
            status = Status.FALLBACK
            message = f"solver {self.solver_name} failed at level 0: {result.solutions[0].status.value}"
        else:
            qdot = result.x
            if result.failed_level is not None:
                status = Status.FALLBACK
                message = (
                    f"solver failed at level {result.failed_level}; kept the levels above it"
                )
        qdot = np.minimum(np.maximum(qdot, bounds.lb), bounds.ub)
        t4 = time.perf_counter()
        solve_time = t3 - t2
        self.last_timing = {"tasks": t1 - t0, "limits": t2 - t1, "solve": t3 - t2, "post": t4 - t3}
        active = self._active(qdot, bounds)
        relaxed = bounds.relaxed() if active else ()  # a relaxed box always leaves one active
        if status is Status.OK:
            if active:
                status = Status.CONSTRAINED
            elif self._near_singular(rows):
                status = Status.NEAR_SINGULAR
        q_next = np.minimum(np.maximum(q_base + qdot * self.dt, robot.q_min), robot.q_max)
        self.qdot_prev = qdot
        self.q_ref = q_next
        self.ticks += 1
        self.last_result = result
        self.last_bounds = bounds
        return Command(
            qdot=qdot,
            q_next=q_next,
            status=status,
            errors={r.name: r.error for r in rows},
            active_limits=active,
            solve_time_s=solve_time,
            message=message,
            relaxed_limits=relaxed,
        )

    # ------------------------------------------------------------------ helpers
    def _fallback(self, top: Level, bounds: Bounds) -> Array:
        """Damped least squares of the top level, clipped to the box; a hold if G θ̇ ≤ h fails.

        θ̇ = Awᵀ(Aw Awᵀ + λ I)⁻¹ bw with λ = max(damping, FALLBACK_DAMPING); the hold is 0
        clipped to the box (the box may exclude 0 when the state is outside its range).
        """
        lam = max(self.damping, FALLBACK_DAMPING)
        Aw, bw = top.Aw, top.bw
        try:
            x = Aw.T @ np.linalg.solve(Aw @ Aw.T + lam * np.eye(Aw.shape[0]), bw)
        except np.linalg.LinAlgError:
            x = np.zeros(self.robot.n)
        x = np.clip(np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0), bounds.lb, bounds.ub)
        if bounds.h.shape[0] and np.any(bounds.G @ x > bounds.h + 1e-9):
            x = np.clip(np.zeros(self.robot.n), bounds.lb, bounds.ub)
        return np.asarray(x)

    def _active(self, qdot: Array, bounds: Bounds) -> tuple[str, ...]:
        """Names of the bounds that hold with equality, e.g. "joint_velocity:joint3:upper"."""
        slack_low, slack_high = qdot - bounds.lb, bounds.ub - qdot
        out: list[str] = []
        if min(slack_low.min(), slack_high.min()) <= ACTIVE_TOL:
            low, high = slack_low <= ACTIVE_TOL, slack_high <= ACTIVE_TOL
            names = self.robot.joint_names
            lb_src, ub_src = bounds.sources()
            out += [f"{lb_src[i]}:{names[i]}:lower" for i in np.flatnonzero(low)]
            out += [f"{ub_src[i]}:{names[i]}:upper" for i in np.flatnonzero(high)]
        if bounds.h.shape[0]:
            out += [
                bounds.ineq_names[i]
                for i in np.flatnonzero(bounds.h - bounds.G @ qdot <= ACTIVE_TOL)
            ]
        return tuple(out)

    def _near_singular(self, rows: Sequence[Any]) -> bool:
        if self.singular_threshold <= 0.0:
            return False
        # σ_min(A) < s  ⇔  A Aᵀ − s² I is not positive definite  ⇔  its Cholesky fails.
        s2 = self.singular_threshold**2
        for r in rows:
            if r.name in self._top_cartesian_names:
                A = r.A
                M = A @ A.T if A.shape[0] <= A.shape[1] else A.T @ A
                add_to_diagonal(M, -s2)
                if lapack.dpotrf(M)[1] != 0:
                    return True
        return False
