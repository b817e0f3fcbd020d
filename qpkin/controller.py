"""The control tick: targets in, one prioritised QP, a safe command out.

Each :meth:`Controller.step`:

1. validates q_measured (nothing changes if it is rejected);
2. computes the kinematics once, then every task's rows A θ̇ ≈ ẋ_ff + K e;
3. writes the limits' boxes and inequality rows into their slots and combines the boxes
   (qpkin.limits.LimitSet);
4. solves the levels with strict priority in place (qpkin.hierarchy.TickProblem);
5. guarantees the command: finite, inside the box, q_next inside the position range; if a
   solver fails the command is the documented fallback (damped least squares of the top level,
   clipped to the box; a hold if that still violates an inequality), with status FALLBACK.
   When collision rows are present and the hold still violates one (an acceleration bound
   that cannot stop in time, an obstacle coming faster than the damper lets the arm leave),
   the command is the collision fallback, in the velocity and position-range boxes with the
   acceleration bound relaxed (``relaxed_limits``): the *stop* θ̇ = 0 when it meets the pairs'
   hard-gap rows (d ≥ d_safe after the step), else the *evasion*, the smallest command that
   meets them; when no command can, the stop if it keeps every pair at d ≥ d_safe, else the
   *escape*, the command that breaks them least. The message names the pairs and says which
   (docs/collision.md, docs/derivations.md §11.5).

Integration (``integrate_from``):

- ``"measured"`` (closed loop): q_next = θ_measured + θ̇ Δt. Nothing accumulates: the next
  tick starts from what the robot really did.
- ``"reference"`` (the chapter's θ_d(t_{k+1}) = θ_d(t_k) + θ̇_d Δt, for robots that take
  positions only): q_next = θ_ref + θ̇ Δt, θ_ref ← q_next. The task feedback still reads the
  measured θ, so task errors stay bounded, but θ_ref can drift from θ_measured by the servo's
  tracking error (and wind up if the robot is blocked); :meth:`Controller.reset` re-syncs it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from .errors import InvalidInput, UnknownTask
from .hierarchy import NULL_SPACE_GAP, HierarchyResult, Level, TickProblem
from .limits import (
    Bounds,
    CollisionAvoidanceLimit,
    JointAccelerationLimit,
    Limit,
    LimitSet,
    SceneLimit,
)
from .limits import kernels as limit_kernels
from .limits.collision import PREFIX as COLLISION_PREFIX
from .obstacles import NearPairs, Obstacle, Scene, TwistFrame, UnknownObstacle, check_obstacles, distances_of
from .qp import ACTIVE_TOL, QP, Array, Solution
from .robot import Robot
from .solvers import DEFAULT as DEFAULT_SOLVER
from .solvers import Solver, make
from .status import Status, stall_message
from .tasks import PoseReferenced, Task
from .tasks import kernels as task_kernels
from .validation import positive

IntegrateFrom = Literal["measured", "reference"]
#: Damping of the fallback least-squares solve (λ of θ̇ = Jᵀ(JJᵀ + λI)⁻¹ b).
FALLBACK_DAMPING = 1e-3
#: Largest constraint violation of a backend's answer that still counts as solved (as solve_levels).
RESIDUAL_TOL = 1e-6
#: A Cartesian task (curved map) is *stalled* when its weighted residual ‖w ⊙ (A θ̇ − b)‖ exceeds
#: this fraction of ‖w ⊙ b‖ (it achieves less than half of the velocity it asks for) ...
STALL_RATIO = 0.5
#: ... and ‖w ⊙ b‖ is above this floor (task units/s), so that a met target is never stalled.
STALL_FLOOR = 1e-6
#: Default of ``Controller(stall_after=…)``: a task is reported stalled once its residual has
#: exceeded STALL_RATIO for this long (s), so that a start or a step held for a few ticks by the
#: acceleration bound is not reported as a task that cannot make progress.
STALL_AFTER = 0.05
#: The residual that sets the next tick's residual damping falls by at most this factor a tick:
#: ‖r̃_k‖ = max(‖r_k‖, RESIDUAL_MEMORY ‖r̃_{k−1}‖) (docs/derivations.md §9, "Leaving the boundary").
RESIDUAL_MEMORY = 0.5
#: What the collision fallback does (the end of its message; docs/collision.md): the stop keeps
#: every pair ...
STOPPING = "stopping"
#: ... the smallest command that keeps every pair (the stop would not) ...
EVADING = "evading"
#: ... no command in the velocity and position-range boxes keeps them: the stop when it keeps
#: every pair at d ≥ d_safe (all are, and no obstacle of theirs moves) ...
PINNED = "stopping: no command within the velocity and position limits keeps them"
#: ... else the escape (a stop would let a moving obstacle close at its full speed, or leave a
#: pair inside d_safe for good).
PINNED_ESCAPE = "escaping: no command within the velocity and position limits keeps them"
#: Weight of ‖θ̇‖² against the rows' squared violations in the escape (s²/rad²; it only makes
#: the problem strictly convex).
ESCAPE_REGULARISATION = 1e-6
_new_command = object.__new__


@dataclass(frozen=True)
class Command:
    """The output of one tick.

    ``qdot`` (rad/s) and ``q_next`` (rad) are always finite and within the limits. ``errors``
    maps each task to its full error vector at the measured state (m, rad). ``active_limits``
    names each bound that holds with equality (e.g. ``"joint_velocity:joint3:upper"``).
    ``stalled`` maps each Cartesian task that cannot make progress to why: ``"unreachable"``
    (its rows are not met and no limit is active: the target is out of reach or at a
    singularity) or ``"held by <active limits>"``; a task is in it once it has achieved less
    than half of what it asks for (:data:`STALL_RATIO`) for the controller's ``stall_after``
    seconds in a row. ``distances`` maps each monitored collision pair within its limit's
    ``d_influence`` to its distance (m) (:mod:`qpkin.obstacles`); a command from
    :meth:`Controller.step` makes that dict when it is first read, from copies of the tick's
    near pairs.
    """

    qdot: Array
    q_next: Array
    status: Status
    errors: dict[str, Array]
    active_limits: tuple[str, ...] = ()
    solve_time_s: float = 0.0
    message: str = ""
    relaxed_limits: tuple[str, ...] = field(default=())
    stalled: dict[str, str] = field(default_factory=dict)
    distances: dict[str, float] = field(default_factory=dict)

    if not TYPE_CHECKING:  # hidden from mypy, so that a misspelt attribute stays an error

        def __getattr__(self, name: str) -> Any:
            """``distances`` of a command from :meth:`Controller.step`, made from the tick's
            near pairs (copies) when first read, and kept (:func:`qpkin.obstacles.distances_of`)."""
            near = self.__dict__.get("_near_pairs") if name == "distances" else None
            if near is None:
                raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
            out = self.__dict__["distances"] = distances_of(near)
            return out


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
        null_space_fade: lower levels never gain the directions a singularity of the levels
            above them frees (the largest rank seen is a floor), and fade out as the levels
            above approach a singularity (ρ = |R_rr|/|R_00| of their pivoted QR below
            ``NULL_SPACE_GAP``; :func:`qpkin.linalg.lower_level`, docs/derivations.md §9).
            ``False``: the plain numerical null space.
        obstacles: :class:`qpkin.Obstacle` values, watched by the collision limits (moved with
            :meth:`set_obstacle`; :mod:`qpkin.obstacles`).
        stall_after: s (≥ 0); a Cartesian task is reported in ``Command.stalled`` once it has
            made no progress for this long (:data:`STALL_AFTER`; 0: from the first such tick).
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
        null_space_fade: bool = True,
        obstacles: Sequence[Obstacle] = (),
        stall_after: float = STALL_AFTER,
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
        self._scene_limits = [lim for lim in self.limits if isinstance(lim, SceneLimit)]
        #: what the collision stop relaxes (the acceleration bound, when there is one)
        has_acceleration = any(isinstance(lim, JointAccelerationLimit) for lim in self.limits)
        self._stop_relaxes: tuple[str, ...] = ("joint_acceleration",) if has_acceleration else ()
        obstacle_list = check_obstacles(obstacles)
        #: The robot's collision geoms and the obstacles (qpkin.obstacles.Scene); None when the
        #: controller has neither obstacles nor a collision limit.
        self.scene: Scene | None = (
            Scene(robot, obstacle_list) if obstacle_list or self._scene_limits else None
        )
        for scene_limit in self._scene_limits:
            scene_limit.bind_scene(self.scene)
        for lim in self.limits:
            lim.bind(robot, self.limits)
        #: the collision evasion's rows: per collision limit, its hard-gap twin and row buffers
        self._evasion_rows: list[tuple[CollisionAvoidanceLimit, Array, Array]] = []
        for lim in self.limits:
            if isinstance(lim, CollisionAvoidanceLimit):
                twin = lim.hard_gap_limit(robot, self.limits)
                k_max = len(twin.inequality_layout())
                self._evasion_rows.append((twin, np.zeros((k_max, robot.n)), np.zeros(k_max)))
        self.solver_name = solver
        self.shortcut = bool(shortcut)
        if not isinstance(null_space_fade, (bool, np.bool_)):
            raise InvalidInput("null_space_fade", f"must be true or false, got {null_space_fade!r}")
        self.null_space_fade = bool(null_space_fade)
        self.stall_after = positive(stall_after, "stall_after", allow_zero=True)
        #: ticks in a row a task must be stalled before it is reported (at least 1)
        self._stall_ticks = max(1, math.ceil(self.stall_after / self.dt - 1e-9))
        n_levels = len({t.priority for t in tasks})
        self._solvers: list[Solver] = [make(solver) for _ in range(n_levels)]
        self._evasion_solver: Solver | None = make(solver) if self._evasion_rows else None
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
        self._timing: tuple[float, float, float, float, float] | None = None  # clock at 5 points
        self._bind_buffers()

    # ------------------------------------------------------------------ buffers (bind time)
    def _bind_buffers(self) -> None:
        """The tick's one assembly path: a :class:`LimitSet` (boxes, inequality slots, combined
        box) and a :class:`TickProblem` (every level's rows and QP buffers), each task writing
        its rows into its own slice of its level, and the command's buffers."""
        n = self.robot.n
        by_level: dict[int, list[Task]] = {}
        for t in self.tasks.values():
            by_level.setdefault(t.priority, []).append(t)
        order = sorted(by_level)
        self._limit_set = LimitSet(self.limits, n)
        self._problem = prob = TickProblem(
            n, [sum(t.n_rows for t in by_level[p]) for p in order], order, self.damping,
            NULL_SPACE_GAP if self.null_space_fade else 0.0,
        )
        self._task_slots: list[tuple[Task, Array, Array, Array, Array]] = []
        #: residual damping (qpkin.tasks.base): each task with a curved map (damped, or damped by
        #: default: watched for stalls), its rows (first, end, level) in the problem's buffers
        #: and its κ; the norms of their weighted residuals at the previous tick; the top-level
        #: Cartesian tasks' rows (first, end), tested for a near singularity. The tick reads
        #: them in one kernel (qpkin.tasks.kernels.tick_feedback).
        self._damped: list[Task] = []
        watched: list[tuple[int, int, int]] = []
        top: list[tuple[int, int]] = []
        for k, p in enumerate(order):
            r = prob.spans[k][0]
            for t in by_level[p]:
                e = r + t.n_rows
                if t.residual_damping > 0.0 or type(t).RESIDUAL_DAMPING > 0.0:
                    self._damped.append(t)
                    watched.append((r, e, k))
                if t.name in self._top_cartesian_names:
                    top.append((r, e))
                self._task_slots.append((t, prob.A[r:e], prob.b[r:e], prob.Aw[r:e], prob.bw[r:e]))
                r = e
        self._watched = np.array(watched, dtype=np.int64).reshape(len(watched), 3)
        self._kappa = np.array([t.residual_damping for t in self._damped], dtype=np.float64)
        self._top_rows = np.array(top, dtype=np.int64).reshape(len(top), 2)
        self._residual_norms = np.zeros(len(watched))
        self._stall_flags = np.zeros(len(watched), dtype=np.bool_)
        #: ticks in a row each watched task has been stalled (counted while any is, or was)
        self._stall_run = np.zeros(len(watched), dtype=np.int64)
        self._stall_counting = False
        self._feedback = bool(watched or top)
        #: the rank floor of the lower levels is kept (null_space_fade) and there are lower levels
        self._rank_floor = self.null_space_fade and len(order) > 1

    @property
    def _residual(self) -> list[float]:
        """‖w ⊙ (A θ̇ − b)‖ of each watched task at the last tick (residual damping)."""
        return [float(r) for r in self._residual_norms]

    @_residual.setter
    def _residual(self, value: Sequence[float]) -> None:
        """Set the residual norms and the levels' residual damping of the next tick from them."""
        self._residual_norms[:] = value
        if self._damped:
            task_kernels.level_damping(self._residual_norms, self._kappa, self._watched, self.dt,
                                       self._problem.extra_damping)

    # ------------------------------------------------------------------ results of the last tick
    @property
    def last_result(self) -> HierarchyResult | None:
        """The levels' QPs and solutions of the last tick (None before the first tick)."""
        if self._lazy_result:
            self._lazy_result = False
            self._last_result = self._problem.result()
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
            self._last_bounds = self._limit_set.bounds()
        return self._last_bounds

    @last_bounds.setter
    def last_bounds(self, value: Bounds | None) -> None:
        self._lazy_bounds = False
        self._last_bounds = value


    @property
    def last_timing(self) -> dict[str, float]:
        """Seconds spent in the parts of the last tick: tasks (kinematics, errors, rows),
        limits (bounds and stacking), solve (all levels), post (checks, status); {} before the
        first tick."""
        if self._timing is None:
            return {}
        t0, t1, t2, t3, t4 = self._timing
        return {"tasks": t1 - t0, "limits": t2 - t1, "solve": t3 - t2, "post": t4 - t3}

    # ------------------------------------------------------------------ targets
    def set_target(self, task_name: str, **target: Any) -> None:
        """Set a task's target (keys per task kind; see each task's ``set_target``)."""
        task = self.tasks.get(task_name)
        if task is None:
            raise UnknownTask(task_name, self.tasks)
        task.set_target(**target)

    def set_obstacle(
        self, name: str, pose: Any | None = None, twist: Any | None = None,
        twist_frame: TwistFrame = "world",
    ) -> None:  # fmt: skip
        """Move an obstacle: a new pose (4×4 T_wo) and/or twist (v, ω; m/s, rad/s), in world
        axes or, with ``twist_frame="local"``, in the obstacle's own axes. An unknown name raises
        :class:`qpkin.UnknownObstacle`; a bad value InvalidInput naming the field."""
        if self.scene is None:
            raise UnknownObstacle(str(name), ())
        self.scene.set_obstacle(name, pose=pose, twist=twist, twist_frame=twist_frame)

    def task(self, name: str) -> Task:
        """The task called ``name``."""
        if name not in self.tasks:
            raise UnknownTask(name, self.tasks)
        return self.tasks[name]

    def reset(self, q: Any | None = None) -> None:
        """Forget the previous command and the integration reference (re-sync θ_ref to q)."""
        self.qdot_prev = np.zeros(self.robot.n)
        self.q_ref = None if q is None else self.robot.check_q(q, "q")
        self._residual_norms.fill(0.0)  # and so no residual damping (no kernel call: reset
        self._stall_run.fill(0)
        self._stall_counting = False
        self._problem.extra_damping.fill(0.0)  # compiles nothing)
        floor = self._problem.min_rank_above
        for lv in range(len(floor)):
            floor[lv] = 0
        for s in self._solvers:
            s.reset()
        if self._evasion_solver is not None:
            self._evasion_solver.reset()

    # ------------------------------------------------------------------ the tick
    def step(self, q_measured: Any) -> Command:
        """One tick at the measured joint positions (rad). See the module docstring.

        One path for every task stack: each task writes its rows into its slice of its level's
        buffers, the limits write their boxes and inequality rows into theirs
        (:class:`~qpkin.limits.LimitSet`), and :class:`~qpkin.hierarchy.TickProblem` solves the
        levels in place. ``last_result`` and ``last_bounds`` are built from those buffers when
        read.
        """
        robot = self.robot
        q = robot.check_q(q_measured, "q_measured")
        robot.update(q)
        if self.ticks == 0:
            for t in self.tasks.values():
                t.init_target(robot, q)
        q_base = q if self.integrate_from == "measured" or self.q_ref is None else self.q_ref
        dt = self.dt
        if self._lazy_result or self._lazy_bounds:
            # the buffers are about to change: an exception below must not leave a mixed snapshot
            self._lazy_result = self._lazy_bounds = False
            self._last_result = self._last_bounds = None
        clock = time.perf_counter
        t0 = clock()
        errors: dict[str, Array] = {}  # a loop, not a comprehension: no function frame per tick
        for t, A, b, Aw, bw in self._task_slots:
            errors[t.name] = t.write_rows(robot, q, A, b, Aw, bw)
        prob = self._problem
        t1 = clock()
        limits = self._limit_set
        limits.write(robot, q, q_base, self.qdot_prev, dt)
        lb, ub = limits.lb, limits.ub
        G, h = limits.G_tick, limits.h_tick
        t2 = clock()
        failed = prob.solve(lb, ub, G, h, self._solvers, self.shortcut, RESIDUAL_TOL)
        x = prob.x
        if self._rank_floor:  # the largest rank of the levels above each level, so far
            floor, seen = prob.min_rank_above, prob.ranks_above
            for lv in range(1, len(floor)):
                if seen[lv] > floor[lv]:
                    floor[lv] = seen[lv]
        t3 = clock()
        status, message = Status.OK, ""
        if failed == 0:
            x = self._fallback(prob.level(0), lb, ub, G, h)
            status = Status.FALLBACK
            sol = prob.solutions[0]
            reason = sol.status.value if isinstance(sol, Solution) else "failed"
            message = f"solver {self.solver_name} failed at level 0: {reason}"
        elif failed is not None:
            status = Status.FALLBACK
            message = f"solver failed at level {failed}; kept the levels above it"
        n = robot.n
        qdot, q_next = np.empty(n), np.empty(n)
        stop_relaxed: tuple[str, ...] = ()
        x_fallback = x
        safe_command = ""
        if status is Status.FALLBACK and self._scene_limits and G.shape[0] and np.any(G @ x > h + 1e-9):
            # the collision fallback (docs/collision.md): in the velocity and position-range
            # boxes, the acceleration bound giving way: the stop, the evasion or the escape
            lb, ub = limits.hard_box()
            x, safe_command = self._collision_fallback(lb, ub, q_base, G, h)
            stop_relaxed = self._stop_relaxes
            if safe_command in (EVADING, PINNED_ESCAPE):
                stop_relaxed = tuple(dict.fromkeys((*stop_relaxed, *limits.left_boxes(x, 1e-9))))
        any_active = limit_kernels.finish(
            x, lb, ub, G, h, q_base, dt, robot.q_min, robot.q_max, ACTIVE_TOL, qdot, q_next
        )
        t4 = clock()
        self._timing = (t0, t1, t2, t3, t4)
        self._last_bounds, self._lazy_bounds = None, True
        self._last_result, self._lazy_result = None, True
        active: tuple[str, ...] = ()
        relaxed: tuple[str, ...] = ()
        if any_active:
            active, relaxed = limits.active(qdot, robot.joint_names, ACTIVE_TOL)
        relaxed += stop_relaxed
        # the watched tasks' residuals (and from them the next tick's residual damping), stalls,
        # and the near-singularity test of the top-level Cartesian tasks, in one kernel
        feedback = 0
        if self._feedback:
            feedback = task_kernels.tick_feedback(
                prob.A, prob.Aw, prob.bw, qdot, self._watched, self._kappa, dt, STALL_RATIO,
                STALL_FLOOR, self._top_rows, self.singular_threshold, self._residual_norms,
                prob.extra_damping, self._stall_flags, RESIDUAL_MEMORY,
            )  # fmt: skip
        if status is Status.OK:
            if active:
                status = Status.CONSTRAINED
            elif feedback & 1:
                status = Status.NEAR_SINGULAR
        near: tuple[NearPairs, ...] = ()  # the scene limits' pairs within d_influence (copies)
        for lim in self._scene_limits:
            pairs = lim.near_pairs()
            if pairs is not None:
                near += (pairs,)
        if status is Status.FALLBACK and near:
            message += self._collision_message(x_fallback, G, h, safe_command or STOPPING)
        stalled: dict[str, str] = {}
        if feedback & 2 or self._stall_counting:
            stalled = self._stall_reasons(active)
            if stalled and not message:
                message = stall_message(stalled)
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
        fields["stalled"] = stalled
        if near:
            fields["_near_pairs"] = near  # Command.distances is made from them when first read
        else:
            fields["distances"] = {}
        self.last_command = cmd
        return cmd

    # ------------------------------------------------------------------ helpers
    def _fallback(self, top: Level, lb: Array, ub: Array, G: Array, h: Array) -> Array:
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
        x = np.clip(np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0), lb, ub)
        if h.shape[0] and np.any(G @ x > h + 1e-9):
            x = np.clip(np.zeros(self.robot.n), lb, ub)
        return np.asarray(x)

    def _collision_fallback(
        self, lb: Array, ub: Array, q_base: Array, G: Array, h: Array
    ) -> tuple[Array, str]:
        """The command of a tick whose QP failed with a collision row broken, and what it does
        (:data:`STOPPING`, :data:`EVADING`, :data:`PINNED`, :data:`PINNED_ESCAPE`), in the hard
        box (lb, ub): the velocity and position-range boxes, the acceleration bound and the
        position damper left out (docs/derivations.md §11.5).

        The rows it keeps: the hard-gap rows G_gap θ̇ ≤ h_gap of every collision limit (U = x/Δt,
        δ from the velocity limit alone, :meth:`CollisionAvoidanceLimit.hard_gap_limit`: d ≥ d_safe
        after the step for any θ̇ in the box, whatever θ̇_prev was) and the tick's other rows
        (workspace, frame speed) as written. The stop θ̇₀ = clip(0, lb, ub) when it keeps them;
        else the evasion

            minimise ½‖θ̇‖²   subject to   lb ≤ θ̇ ≤ ub,   G_gap θ̇ ≤ h_gap,   G_o θ̇ ≤ h_o

        (rad/s; the smallest command that keeps every pair, solved by the controller's backend).
        When the evasion is infeasible (no command keeps them): the stop if it keeps every pair
        at d ≥ d_safe (:meth:`CollisionAvoidanceLimit.stop_keeps_pairs`), else the escape
        (:meth:`_escape`: the command that breaks the rows least)."""
        robot, dt = self.robot, self.dt
        stop = np.clip(np.zeros(robot.n), lb, ub)
        solver = self._evasion_solver
        if solver is None:
            return stop, STOPPING
        names = self._limit_set.row_names()
        other = [r for r, name in enumerate(names) if not name.startswith(COLLISION_PREFIX)]
        G_rows, h_rows = [G[other]], [h[other]]
        for twin, G_gap, h_gap in self._evasion_rows:
            k = twin.write_inequalities(robot, q_base, self.qdot_prev, dt, G_gap, h_gap)
            G_rows.append(G_gap[:k])
            h_rows.append(h_gap[:k])
        G_e, h_e = np.vstack(G_rows), np.concatenate(h_rows)
        if not np.any(G_e @ stop > h_e + 1e-9):
            return stop, STOPPING
        qp = QP(H=np.eye(robot.n), g=np.zeros(robot.n), lb=lb.copy(), ub=ub.copy(), G=G_e, h=h_e)
        sol = solver.solve(qp)
        if sol.ok and qp.primal_residual(sol.x) <= RESIDUAL_TOL:
            return np.asarray(np.clip(sol.x, lb, ub)), EVADING
        if all(twin.stop_keeps_pairs() for twin, _, _ in self._evasion_rows):
            return stop, PINNED
        escape = self._escape(solver, lb, ub, G_e, h_e)
        return (stop, PINNED) if escape is None else (escape, PINNED_ESCAPE)

    def _escape(self, solver: Solver, lb: Array, ub: Array, G: Array, h: Array) -> Array | None:
        """The command that breaks the rows G θ̇ ≤ h of the evasion least, in the hard box (lb, ub)::

            minimise ½(ε‖θ̇‖² + ‖σ‖²)   subject to   lb ≤ θ̇ ≤ ub,  σ ≥ 0,  G θ̇ − σ ≤ h

        (σ the rows' violations, m/s; ε = :data:`ESCAPE_REGULARISATION`): against an obstacle the
        arm cannot outrun, the pairs close at the least rate the joint limits allow. None if the
        backend fails."""
        n, m = self.robot.n, h.shape[0]
        H = np.diag(np.concatenate((np.full(n, ESCAPE_REGULARISATION), np.ones(m))))
        qp = QP(H=H, g=np.zeros(n + m), lb=np.concatenate((lb, np.zeros(m))),
                ub=np.concatenate((ub, np.full(m, np.inf))), G=np.hstack((G, -np.eye(m))),
                h=h.copy())  # fmt: skip
        sol = solver.solve(qp)
        if not sol.ok or qp.primal_residual(sol.x) > RESIDUAL_TOL:
            return None
        return np.asarray(np.clip(sol.x[:n], lb, ub))

    def _collision_message(self, qdot: Array, G: Array, h: Array, action: str) -> str:
        """When the tick fell back with collision rows present: the pairs that could not be
        held (the rows the fallback command ``qdot`` violates, else those that demand
        separation, h < 0), and what the command does (``action``: :data:`STOPPING`,
        :data:`EVADING`, :data:`PINNED`, :data:`PINNED_ESCAPE`)."""
        names = self._limit_set.row_names()
        slack = h - G @ qdot if h.shape[0] else np.zeros(0)
        rows = [(n, s, v) for n, s, v in zip(names, slack.tolist(), h.tolist(), strict=True)
                if n.startswith(COLLISION_PREFIX)]  # fmt: skip
        pairs = [n for n, s, _ in rows if s < -1e-9] or [n for n, _, v in rows if v < 0.0]
        pairs = list(dict.fromkeys(p.removeprefix(COLLISION_PREFIX) for p in pairs))
        if not pairs:
            return ""
        return f"; collision rows cannot hold with the other limits ({', '.join(pairs)}): {action}"

    def _stall_reasons(self, active: tuple[str, ...]) -> dict[str, str]:
        """Each task stalled (:data:`STALL_RATIO`) on the last ``stall_after`` s of ticks in a row,
        this one included, and why; counts the runs of stalled ticks per task."""
        run = self._stall_run
        run[:] = np.where(self._stall_flags, run + 1, 0)
        self._stall_counting = bool(run.any())
        why = "held by " + ", ".join(active) if active else "unreachable"
        need = self._stall_ticks
        return {t.name: why for t, n in zip(self._damped, run.tolist(), strict=True) if n >= need}
