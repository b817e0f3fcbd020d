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
from typing import Any, Literal

import numpy as np

from . import kernels
from .errors import InvalidInput, UnknownTask
from .hierarchy import HierarchyResult, Level, solve_levels
from .limits import Bounds, Box, Limit, TickState, combine
from .qp import ACTIVE_TOL, QP, Array, Solution, SolveStatus
from .robot import Robot
from .solvers import DEFAULT as DEFAULT_SOLVER
from .solvers import Solver, make
from .status import Status
from .tasks import PoseReferenced, Task
from .validation import positive

IntegrateFrom = Literal["measured", "reference"]
#: Damping of the fallback least-squares solve (λ of θ̇ = Jᵀ(JJᵀ + λI)⁻¹ b).
FALLBACK_DAMPING = 1e-3
#: Largest constraint violation of a backend's answer that still counts as solved (as solve_levels).
RESIDUAL_TOL = 1e-6
_new_command = object.__new__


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
        singular_threshold: smallest singular value of a top-level Cartesian task Jacobian (a
            :class:`~qpkin.tasks.PoseReferenced` task) below which the status is NEAR_SINGULAR
            (0 disables the check).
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
            t.name for t in tasks if isinstance(t, PoseReferenced) and t.priority == top
        )
        self.qdot_prev = np.zeros(robot.n)
        self.q_ref: Array | None = None
        self.ticks = 0
        self._last_result: HierarchyResult | None = None
        #: The Command of the last tick (None before the first tick).
        self.last_command: Command | None = None
        self._last_bounds: Bounds | None = None
        self._lazy_result = False  # last_result / last_bounds still to be built from the buffers
        self._lazy_bounds = False
        #: Seconds spent in the parts of the last tick: tasks (kinematics, errors, rows),
        #: limits (bounds and stacking), solve (all levels), post (checks, status).
        self.last_timing: dict[str, float] = {}
        self._bind_buffers()

    # ------------------------------------------------------------------ buffers (bind time)
    def _bind_buffers(self) -> None:
        """Preallocate what the tick writes into: per level the stacked rows (A, b) and weighted
        rows (Aw, bw) with one slice per task; the limits' boxes (k, 2, n) in declaration order
        with their rank order; H, g, the Cholesky factor and x of the top level."""
        n = self.robot.n
        by_level: dict[int, list[Task]] = {}
        for t in self.tasks.values():
            by_level.setdefault(t.priority, []).append(t)
        self._levels: list[tuple[int, Array, Array, Array, Array]] = []
        self._task_slots: list[tuple[Task, Array, Array, Array, Array]] = []
        self._top_cartesian: list[Array] = []
        for p in sorted(by_level):
            m = sum(t.n_rows for t in by_level[p])
            A, b, Aw, bw = np.empty((m, n)), np.empty(m), np.empty((m, n)), np.empty(m)
            self._levels.append((p, A, b, Aw, bw))
            r = 0
            for t in by_level[p]:
                k = r + t.n_rows
                self._task_slots.append((t, A[r:k], b[r:k], Aw[r:k], bw[r:k]))
                if t.name in self._top_cartesian_names:
                    self._top_cartesian.append(A[r:k])
                r = k
        # Limits: every one that writes its boxes with a kernel, or the generic combine().
        layouts = [lim.box_layout() for lim in self.limits]
        self._box_plan: list[tuple[Limit, Array]] | None = None
        self._box_names: list[tuple[str, int]] = []
        if all(lay is not None for lay in layouts):
            k = sum(len(lay) for lay in layouts if lay is not None)
            self._boxes = np.empty((max(k, 1), 2, n))
            self._box_plan = []
            s = 0
            for lim, lay in zip(self.limits, layouts, strict=True):
                assert lay is not None
                self._box_plan.append((lim, self._boxes[s : s + len(lay)]))
                self._box_names += list(lay)
                s += len(lay)
            # stable sort by rank, as combine() does
            self._box_order = np.array(
                sorted(range(k), key=lambda j: self._box_names[j][1]), dtype=np.intp
            )
        self._lb, self._ub = np.full(n, -np.inf), np.full(n, np.inf)
        self._G0, self._h0 = np.zeros((0, n)), np.zeros(0)
        self._H, self._g = np.empty((n, n)), np.empty(n)
        self._L, self._x = np.zeros((n, n)), np.empty(n)
        self._G, self._h = self._G0, self._h0  # the inequalities of the last tick

    # ------------------------------------------------------------------ results of the last tick
    @property
    def last_result(self) -> HierarchyResult | None:
        """The levels' QPs and solutions of the last tick (None before the first tick)."""
        if self._lazy_result:
            self._lazy_result = False
            x = self._x.copy()
            lb, ub = self._lb.copy(), self._ub.copy()
            qp = QP(H=self._H.copy(), g=self._g.copy(), lb=lb, ub=ub, G=self._G, h=self._h)
            sol = Solution(x=x, status=SolveStatus.SOLVED, iterations=0, solver="unconstrained")
            self._last_result = HierarchyResult(np.minimum(np.maximum(x, lb), ub), (qp,), (sol,), None)
        return self._last_result

    @last_result.setter
    def last_result(self, value: HierarchyResult | None) -> None:
        self._lazy_result = False
        self._last_result = value

    @property
    def last_bounds(self) -> Bounds | None:
        """The combined limits of the last tick (None before the first tick)."""
        if self._lazy_bounds:
            self._lazy_bounds = False
            self._last_bounds = self._buffered_bounds()
        return self._last_bounds

    @last_bounds.setter
    def last_bounds(self, value: Bounds | None) -> None:
        self._lazy_bounds = False
        self._last_bounds = value

    def _buffered_bounds(self) -> Bounds:
        """The Bounds value of what the tick's kernels wrote (copies; boxes in rank order)."""
        boxes = tuple(
            Box(self._box_names[j][0], self._boxes[j, 0].copy(), self._boxes[j, 1].copy(),
                self._box_names[j][1])
            for j in self._box_order.tolist()
        )  # fmt: skip
        return Bounds(self._lb.copy(), self._ub.copy(), self._G, self._h, boxes, ())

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
        """One tick at the measured joint positions (rad). See the module docstring.

        The tick writes every task's rows, the limits' boxes and the top level's H, g and x into
        buffers preallocated at construction, with the kernels of :mod:`qpkin.kernels` (the same
        ones behind ``Task.rows``, ``combine``, ``top_level_qp`` and
        ``unconstrained_if_feasible``). ``last_result`` and ``last_bounds`` are built from
        those buffers when read. Several levels go through :func:`qpkin.hierarchy.solve_levels`.
        """
        robot = self.robot
        q = robot.check_q(q_measured, "q_measured")
        robot.update(q)
        if self.ticks == 0:
            for t in self.tasks.values():
                t.init_target(robot, q)
        q_base = q if self.integrate_from == "measured" or self.q_ref is None else self.q_ref
        qdot_prev = self.qdot_prev
        dt = self.dt
        if self._lazy_result or self._lazy_bounds:
            # the buffers are about to change: an exception below must not leave a mixed snapshot
            self._lazy_result = self._lazy_bounds = False
            self._last_result = self._last_bounds = None
        clock = time.perf_counter
        t0 = clock()
        errors = {t.name: t.write_rows(robot, q, A, b, Aw, bw) for t, A, b, Aw, bw in self._task_slots}
        t1 = clock()
        lb, ub = self._lb, self._ub
        bounds: Bounds | None = None
        if self._box_plan is not None:
            G, h = self._G0, self._h0
            if self._box_plan:
                for lim, out in self._box_plan:
                    lim.write_boxes(q_base, qdot_prev, dt, out)
                kernels.combine_boxes(self._boxes, self._box_order, lb, ub)
        else:
            bounds = combine(self.limits, TickState(robot, q, q_base, qdot_prev, dt))
            lb[:], ub[:] = bounds.lb, bounds.ub
            G, h = (bounds.G, bounds.h) if bounds.h.shape[0] else (self._G0, self._h0)
        self._G, self._h = G, h
        t2 = clock()
        x = self._x
        failed: int | None = None
        result: HierarchyResult | None = None
        if len(self._levels) == 1:
            _, _, _, Aw, bw = self._levels[0]
            if self.shortcut:
                ok = kernels.solve_top(Aw, bw, self.damping, lb, ub, G, h, self._H, self._g, self._L, x)
            else:
                kernels.normal_equations(Aw, bw, self.damping, self._H, self._g)
                ok = False
            if not ok:
                result = self._solve_top_with_backend(lb, ub, G, h)
                failed = result.failed_level
                x = result.x
        else:
            # the QPs keep lb/ub: give them copies (the boxes are built only if last_bounds is read)
            box = bounds if bounds is not None else Bounds(lb.copy(), ub.copy(), G, h, (), ())
            levels = [Level(p, Aw, bw, A) for p, A, _, Aw, bw in self._levels]
            result = solve_levels(levels, box, self.damping, self._solvers, shortcut=self.shortcut)
            failed = result.failed_level
            x = result.x
        t3 = clock()
        status, message = Status.OK, ""
        if failed == 0:
            _, A0, _, Aw0, bw0 = self._levels[0]
            x = self._fallback(Level(self._levels[0][0], Aw0, bw0, A0), Bounds(lb, ub, G, h, (), ()))
            status = Status.FALLBACK
            assert result is not None
            message = f"solver {self.solver_name} failed at level 0: {result.solutions[0].status.value}"
        elif failed is not None:
            status = Status.FALLBACK
            message = f"solver failed at level {failed}; kept the levels above it"
        n = robot.n
        qdot, q_next = np.empty(n), np.empty(n)
        box_active = kernels.finish(
            x, lb, ub, q_base, dt, robot.q_min, robot.q_max, ACTIVE_TOL, qdot, q_next
        )
        t4 = clock()
        self.last_timing = {"tasks": t1 - t0, "limits": t2 - t1, "solve": t3 - t2, "post": t4 - t3}
        if bounds is None:
            self._last_bounds, self._lazy_bounds = None, True
        else:
            self._last_bounds, self._lazy_bounds = bounds, False
        if result is None:
            self._last_result, self._lazy_result = None, True
        else:
            self._last_result, self._lazy_result = result, False
        active: tuple[str, ...] = ()
        relaxed: tuple[str, ...] = ()
        if box_active or h.shape[0]:
            active, relaxed = self._active(qdot, lb, ub, G, h, bounds)
        if status is Status.OK:
            if active:
                status = Status.CONSTRAINED
            elif self._near_singular():
                status = Status.NEAR_SINGULAR
        self.qdot_prev = qdot
        self.q_ref = q_next
        self.ticks += 1
        # Command(qdot=…, …) without the frozen dataclass's per-field object.__setattr__ calls
        # (≈1 µs a tick): the same instance, its fields set in its __dict__ directly.
        cmd: Command = _new_command(Command)
        fields = cmd.__dict__
        fields["qdot"] = qdot
        fields["q_next"] = q_next
        fields["status"] = status
        fields["errors"] = errors
        fields["active_limits"] = active
        fields["solve_time_s"] = t3 - t2
        fields["message"] = message
        fields["relaxed_limits"] = relaxed
        self.last_command = cmd
        return cmd

    def _solve_top_with_backend(self, lb: Array, ub: Array, G: Array, h: Array) -> HierarchyResult:
        """The single level's QP (H, g already in the buffers) on the backend, as solve_levels
        does for level 0: failed when the solver fails or its answer violates the constraints."""
        n = self.robot.n
        qp = QP(H=self._H.copy(), g=self._g.copy(), lb=lb.copy(), ub=ub.copy(), G=G, h=h)
        sol = self._solvers[0].solve(qp)
        if not sol.ok or qp.primal_residual(sol.x) > RESIDUAL_TOL:
            return HierarchyResult(np.full(n, np.nan), (qp,), (sol,), 0)
        return HierarchyResult(np.minimum(np.maximum(sol.x, qp.lb), qp.ub), (qp,), (sol,), None)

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

    def _active(
        self, qdot: Array, lb: Array, ub: Array, G: Array, h: Array, bounds: Bounds | None
    ) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Names of the bounds that hold with equality (e.g. "joint_velocity:joint3:upper"), and,
        when any does, the names of the relaxed boxes (a relaxed box always leaves one active).

        Each side of the box is named by the limit that set it (:meth:`Bounds.sources`, from
        the tick's box buffer when ``bounds`` is None: :func:`qpkin.kernels.box_provenance`).
        """
        low = np.flatnonzero(qdot - lb <= ACTIVE_TOL).tolist()
        high = np.flatnonzero(ub - qdot <= ACTIVE_TOL).tolist()
        out: list[str] = []
        if h.shape[0]:
            names_g = self._G_names(bounds)
            out += [names_g[i] for i in np.flatnonzero(h - G @ qdot <= ACTIVE_TOL).tolist()]
        if not (low or high or out):
            return (), ()
        if bounds is not None:
            lb_src, ub_src = bounds.sources()
            relaxed = bounds.relaxed()
        else:
            n = lb.shape[0]
            lb_i, ub_i = np.empty(n, dtype=np.intp), np.empty(n, dtype=np.intp)
            rel = np.zeros(self._boxes.shape[0], dtype=np.bool_)
            if self._box_names:
                kernels.box_provenance(self._boxes, self._box_order, lb_i, ub_i, rel)
            else:
                lb_i[:] = ub_i[:] = -1
            box = [name for name, _ in self._box_names]
            lb_src = [box[j] if j >= 0 else "" for j in lb_i.tolist()]
            ub_src = [box[j] if j >= 0 else "" for j in ub_i.tolist()]
            relaxed = tuple(box[j] for j in self._box_order.tolist() if rel[j])
        joints = self.robot.joint_names
        boxes = [f"{lb_src[i]}:{joints[i]}:lower" for i in low]
        boxes += [f"{ub_src[i]}:{joints[i]}:upper" for i in high]
        return tuple(boxes + out), relaxed

    @staticmethod
    def _G_names(bounds: Bounds | None) -> tuple[str, ...]:
        return bounds.ineq_names if bounds is not None else ()

    def _near_singular(self) -> bool:
        """σ_min(A) < s for a top-level Cartesian task's rows A (s = ``singular_threshold``):
        A Aᵀ − s² I is then not positive definite (its Cholesky fails)."""
        s = self.singular_threshold
        if s <= 0.0:
            return False
        for A in self._top_cartesian:  # noqa: SIM110 - a plain loop is cheaper than any(genexpr)
            if kernels.not_positive_definite_shifted(A, s * s):
                return True
        return False
