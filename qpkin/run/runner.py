"""The closed-loop run behind ``qpkin run``: reference → set_target → step → plant, and its metrics.

One tick k (t = k Δt):

1. read the plant's measured θ (and θ̇);
2. if a trajectory is configured, sample it at t and set the driven task's target
   (pose and feedforward twist, see :mod:`qpkin.config.references`); every moving obstacle
   gets its pose and twist at t (:mod:`qpkin.config.obstacles`);
3. ``cmd = controller.step(θ)``;
4. ``plant.apply(cmd.qdot, cmd.q_next, Δt)``.

With a collision limit the log also holds, per tick, ``cmd.distances`` (the monitored pairs
within d_influence at the measured θ: the distance after the previous step), their minimum
and its pair, and every obstacle's pose.

Everything is recorded in a :class:`RunLog` (preallocated arrays, no per-tick allocation beyond
the controller's own). :func:`metrics` turns a log into the numbers of the summary table and of
``metrics.json``. A Ctrl-C (KeyboardInterrupt) or a plant failure stops the loop and returns
what was computed so far, flagged ``interrupted`` / ``failure``.

Errors are reported per task as norms over the task's controlled (masked) axes:
position in mm (frame, relative_frame, position tasks: ‖e_lin‖), orientation in mrad
(‖e_ang‖), posture (quantity "joint") in mrad (‖θ_d − θ‖). For a frame task with a body
error, e_lin is the linear part of log(T⁻¹T_d), equal to the position error up to second order
in the rotation error.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..config import QpkinConfig
from ..config import build as b
from ..config import models as m
from ..config.obstacles import build_motions
from ..controller import Controller
from ..errors import QpkinError
from ..limits import CollisionAvoidanceLimit, JointAccelerationLimit, JointPositionLimit, JointVelocityLimit
from ..limits.collision import PREFIX as COLLISION_PREFIX
from ..obstacles import Obstacle
from ..robot import Robot
from ..se3 import rotation_to_quaternion
from ..status import Status
from .sim import IdealPlant, MujocoPlant, make_plant

Array = NDArray[np.float64]
Progress = Callable[[int, int], None]

#: Display unit and scale of each SI unit a task's error part declares.
DISPLAY_UNITS = {"m": ("mm", 1e3), "rad": ("mrad", 1e3)}


class TickObserver(Protocol):
    """Something that watches the run (e.g. the view's publisher), called after every tick,
    outside the timed ``step``: ``tick(k, t, q, cmd, tasks, last, scene=)`` (``scene``: the
    controller's collision scene, its obstacles where this tick had them). It must return
    quickly."""

    def tick(
        self, k: int, t: float, q: Array, cmd: Any, tasks: Any, last: bool = False, *, scene: Any = None
    ) -> None: ...


@dataclass(frozen=True)
class ErrorChannel:
    """One reported error: task, quantity ("position", "orientation", "joint"), unit, scale."""

    task: str
    quantity: str
    unit: str
    rows: tuple[int, ...]
    scale: float

    @property
    def label(self) -> str:
        """e.g. ``"tcp position"``."""
        return f"{self.task} {self.quantity}"


@dataclass
class RunLog:
    """Everything one run recorded, one row per tick (only the first ``ticks`` rows are valid).

    ``active_limits[k]`` is the number of bounds that held with equality at tick k
    (``len(cmd.active_limits)``).
    """

    joint_names: tuple[str, ...]
    dt: float
    t: Array
    q: Array
    qdot_cmd: Array
    qdot_meas: Array
    solve_time_s: Array
    tick_time_s: Array
    status: list[str]
    errors: dict[str, Array]
    active_limits: NDArray[np.int64]
    ticks: int = 0
    #: Per Cartesian task: the frame's world position at the measured θ (m), one row per tick.
    path: dict[str, Array] = field(default_factory=dict)
    #: Per Cartesian task: the target's world position at that tick (m; NaN before a target).
    target_path: dict[str, Array] = field(default_factory=dict)
    #: Per task, the ticks at which it made no progress (Command.stalled), by reason:
    #: "unreachable" or "held by a limit".
    stalled: dict[str, dict[str, int]] = field(default_factory=dict)
    #: Per monitored pair "geomA|geomB" that came within d_influence: its distance (m) per tick,
    #: NaN where it was farther (Command.distances).
    distances: dict[str, Array] = field(default_factory=dict)
    #: The smallest of a tick's distances (m; NaN when no pair was within d_influence) and
    #: its pair ("" then).
    min_distance: Array = field(default_factory=lambda: np.zeros(0))
    closest_pair: list[str] = field(default_factory=list)
    #: Per obstacle, its pose T_wo at each tick (ticks × 4 × 4, m).
    obstacles: dict[str, Array] = field(default_factory=dict)
    #: True at the ticks where a collision row bound (an active limit ``collision:...``).
    collision_binding: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=np.bool_))

    @classmethod
    def empty(cls, ctrl: Controller, n_ticks: int) -> RunLog:
        n = ctrl.robot.n
        return cls(
            joint_names=ctrl.robot.joint_names,
            dt=ctrl.dt,
            t=np.zeros(n_ticks),
            q=np.zeros((n_ticks, n)),
            qdot_cmd=np.zeros((n_ticks, n)),
            qdot_meas=np.zeros((n_ticks, n)),
            solve_time_s=np.zeros(n_ticks),
            tick_time_s=np.zeros(n_ticks),
            status=[],
            errors={name: np.zeros((n_ticks, t.dim)) for name, t in ctrl.tasks.items()},
            active_limits=np.zeros(n_ticks, dtype=np.int64),
            path={name: np.zeros((n_ticks, 3)) for name in world_tasks(ctrl)},
            target_path={name: np.full((n_ticks, 3), np.nan) for name in world_tasks(ctrl)},
            min_distance=np.full(n_ticks, np.nan),
            obstacles={name: np.zeros((n_ticks, 4, 4)) for name in obstacles_of(ctrl)},
            collision_binding=np.zeros(n_ticks, dtype=np.bool_),
        )

    def record_distances(self, k: int, distances: dict[str, float], active: tuple[str, ...]) -> None:
        """Tick k's ``Command.distances`` (a pair's array is allocated when it first appears)
        and whether a collision row was active."""
        self.collision_binding[k] = any(a.startswith(COLLISION_PREFIX) for a in active)
        closest, pair = math.inf, ""
        for name, d in distances.items():
            row = self.distances.get(name)
            if row is None:
                row = self.distances[name] = np.full(self.t.shape[0], np.nan)
            row[k] = d
            if d < closest:
                closest, pair = d, name
        self.min_distance[k] = closest if pair else math.nan
        self.closest_pair.append(pair)

    def trimmed(self) -> RunLog:
        """A copy holding exactly the ticks that ran."""
        k = self.ticks
        return RunLog(
            self.joint_names,
            self.dt,
            self.t[:k].copy(),
            self.q[:k].copy(),
            self.qdot_cmd[:k].copy(),
            self.qdot_meas[:k].copy(),
            self.solve_time_s[:k].copy(),
            self.tick_time_s[:k].copy(),
            list(self.status[:k]),
            {name: e[:k].copy() for name, e in self.errors.items()},
            self.active_limits[:k].copy(),
            k,
            {name: p[:k].copy() for name, p in self.path.items()},
            {name: p[:k].copy() for name, p in self.target_path.items()},
            {name: dict(c) for name, c in self.stalled.items()},
            {name: d[:k].copy() for name, d in self.distances.items()},
            self.min_distance[:k].copy(),
            list(self.closest_pair[:k]),
            {name: p[:k].copy() for name, p in self.obstacles.items()},
            self.collision_binding[:k].copy(),
        )


def world_tasks(ctrl: Controller) -> dict[str, tuple[int, int]]:
    """The tasks whose target is a world position (frame and position tasks, not relative ones),
    with the frame id of the frame they drive."""
    out: dict[str, tuple[int, int]] = {}
    for name, task in ctrl.tasks.items():
        targeted = hasattr(task, "target_pose") or hasattr(task, "target_position")
        if targeted and getattr(task, "root", None) is None and isinstance(getattr(task, "frame", None), str):
            out[name] = ctrl.robot.frame_id(task.frame)  # type: ignore[attr-defined]
    return out


def _target_position(task: Any) -> Array | None:
    pose = getattr(task, "target_pose", None)
    if pose is not None:
        return np.asarray(pose[:3, 3])
    p = getattr(task, "target_position", None)
    return None if p is None else np.asarray(p)


@dataclass(frozen=True)
class JointBounds:
    """The bounds a run was held to, per joint (None where no such limit was configured)."""

    q_min: Array
    q_max: Array
    margin: float | None
    v_max: Array | None
    a_max: Array | None


def obstacles_of(ctrl: Controller) -> dict[str, Obstacle]:
    """The controller's obstacles by name (empty without a collision scene)."""
    return ctrl.scene.obstacles if ctrl.scene is not None else {}


@dataclass(frozen=True)
class CollisionBounds:
    """The collision limits of a run: the smallest d_safe and the largest d_influence (m)."""

    d_safe: float
    d_influence: float


def collision_bounds(ctrl: Controller) -> CollisionBounds | None:
    """The :class:`CollisionBounds` of a controller's collision limits (None without one)."""
    lims = [lim for lim in ctrl.limits if isinstance(lim, CollisionAvoidanceLimit)]
    if not lims:
        return None
    return CollisionBounds(min(lim.d_safe for lim in lims), max(lim.d_influence for lim in lims))


@dataclass(frozen=True)
class RunStart:
    """What is known of a run once its controller and plant are built, before the first tick:
    enough to lay out its report (:mod:`qpkin.run.report`) while it runs."""

    joint_names: tuple[str, ...]
    bounds: JointBounds
    dt: float
    n_ticks: int
    plant: str
    collision: CollisionBounds | None = None

    @property
    def t_end(self) -> float:
        """Time of the last planned tick, s: (n_ticks − 1) Δt."""
        return (self.n_ticks - 1) * self.dt

    @classmethod
    def of(cls, result: RunResult) -> RunStart:
        """The start of a finished run (the planned ticks, not only those that ran)."""
        return cls(result.log.joint_names, result.bounds, result.log.dt,
                   planned_ticks(result.duration, result.log.dt), result.plant, result.collision)

    def same_as(self, other: RunStart) -> bool:
        """True when both describe the same run layout (the bounds compared entry by entry)."""

        def same(a: Array | None, b: Array | None) -> bool:
            return (a is None) == (b is None) and (a is None or np.array_equal(a, b))  # type: ignore[arg-type]

        ba, bb = self.bounds, other.bounds
        return (
            (self.joint_names, self.dt, self.n_ticks, self.plant, ba.margin, self.collision)
            == (other.joint_names, other.dt, other.n_ticks, other.plant, bb.margin, other.collision)
            and all(same(x, y) for x, y in ((ba.q_min, bb.q_min), (ba.q_max, bb.q_max),
                                             (ba.v_max, bb.v_max), (ba.a_max, bb.a_max)))
        )


def run_start(cfg: QpkinConfig, duration: float | None = None, plant: str | None = None) -> RunStart:
    """The :class:`RunStart` that :func:`run` with these arguments will report, computed ahead
    (it builds a controller; no kernel runs)."""
    ctrl = cfg.build_controller()
    dur = cfg.run.duration if duration is None else float(duration)
    return _start(ctrl, planned_ticks(dur, ctrl.dt), plant_spec(cfg, plant).kind)


def _start(ctrl: Controller, n_ticks: int, plant: str) -> RunStart:
    return RunStart(ctrl.robot.joint_names, joint_bounds(ctrl), ctrl.dt, n_ticks, plant,
                    collision_bounds(ctrl))


def planned_ticks(duration: float, dt: float) -> int:
    """The number of ticks of a run of ``duration`` s at period ``dt`` s: round(duration/dt), ≥ 1."""
    return max(1, round(duration / dt))


@dataclass
class RunResult:
    """A finished (or interrupted) run: the log, the bounds, the error channels and metrics."""

    config: QpkinConfig
    plant: str
    servo: str | None
    duration: float
    log: RunLog
    bounds: JointBounds
    channels: tuple[ErrorChannel, ...]
    wall_time_s: float
    interrupted: bool = False
    failure: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    collision: CollisionBounds | None = None

    @property
    def ok(self) -> bool:
        """True when the run completed without a failure (an interruption is not ok either)."""
        return self.failure is None and not self.interrupted


def error_channels(ctrl: Controller, cfg: QpkinConfig) -> tuple[ErrorChannel, ...]:
    """The reported errors of every task, over its controlled axes: one channel per part its
    class declares (``Task.error_parts``; objectives declare none)."""
    out: list[ErrorChannel] = []
    for name, task in ctrl.tasks.items():
        mask = [bool(x) for x in task.mask]
        for part in task.error_parts:
            unit, scale = DISPLAY_UNITS.get(part.unit, (part.unit, 1.0))
            rng = range(task.dim)[part.start : part.stop]
            rows = tuple(i for i in rng if mask[i])
            if rows:
                out.append(ErrorChannel(name, part.quantity, unit, rows, scale))
    return tuple(out)


def joint_bounds(ctrl: Controller) -> JointBounds:
    """The position range, damper margin, velocity and acceleration bounds of a controller."""
    r = ctrl.robot
    margin = None
    v_max = a_max = None
    for lim in ctrl.limits:
        if isinstance(lim, JointPositionLimit):
            margin = lim.margin if margin is None else max(margin, lim.margin)
        elif isinstance(lim, JointVelocityLimit):
            v_max = lim.v_max.copy() if v_max is None else np.minimum(v_max, lim.v_max)
        elif isinstance(lim, JointAccelerationLimit):
            a_max = lim.a_max.copy() if a_max is None else np.minimum(a_max, lim.a_max)
    return JointBounds(r.q_min.copy(), r.q_max.copy(), margin, v_max, a_max)


def plant_spec(cfg: QpkinConfig, override: str | None) -> Any:
    """The plant to use: the configured one, or the override (``ideal`` / ``mujoco``)."""
    spec = cfg.plant
    if override is None or override == spec.kind:
        return spec
    return m.IdealPlantSpec(kind="ideal") if override == "ideal" else m.MujocoPlantSpec(kind="mujoco")


def resolved_servo(cfg: QpkinConfig, spec: m.MujocoPlantSpec) -> str:
    """The servo of a mujoco plant: ``auto`` is velocity for integrate_from=measured (the
    command is a velocity from the measured state) and position for reference (the command is
    the integrated reference θ_d)."""
    if spec.servo != "auto":
        return spec.servo
    return "velocity" if cfg.controller.integrate_from == "measured" else "position"


def build_plant(cfg: QpkinConfig, spec: Any, q0: Array) -> IdealPlant | MujocoPlant:
    """The plant of ``spec`` at q0, on its own robot instance."""
    robot = cfg.build_robot()
    if isinstance(spec, m.IdealPlantSpec):
        return make_plant("ideal", robot, q0)
    params = spec.model_dump(exclude={"kind"})
    params = {k: v for k, v in params.items() if v is not None}
    params["servo"] = resolved_servo(cfg, spec)
    if cfg.robot.model is not None:
        params["model_path"] = b.model_path(cfg)
    return make_plant("mujoco", robot, q0, **params)


@dataclass
class RunParts:
    """What a run is built from before its first tick: the controller, the plant (at q0) and
    the robot instance the reference is built on. :func:`build_parts` makes fresh ones; a
    batch worker keeps them and puts them back to this as-built state between files
    (:mod:`qpkin.batch.warm`)."""

    controller: Controller
    plant: IdealPlant | MujocoPlant
    reference_robot: Robot


def build_parts(cfg: QpkinConfig, plant: str | None = None) -> RunParts:
    """Fresh parts of a run of ``cfg`` (``plant`` overrides the configured plant kind)."""
    ctrl = cfg.build_controller()
    q0 = cfg.initial_q(ctrl.robot)
    pspec = plant_spec(cfg, plant)
    return RunParts(ctrl, build_plant(cfg, pspec, q0), cfg.build_robot())


def run(
    cfg: QpkinConfig,
    duration: float | None = None,
    plant: str | None = None,
    progress: Progress | None = None,
    progress_every: int = 50,
    observer: TickObserver | None = None,
    pace: float = 0.0,
    parts: RunParts | None = None,
    on_start: Callable[[RunStart], None] | None = None,
) -> RunResult:
    """Run the configuration's closed loop for ``duration`` s (default: ``run.duration``).

    ``plant`` overrides the configured plant kind. ``progress(k, n_ticks)`` is called every
    ``progress_every`` ticks and at the end. ``parts``: the controller, plant and reference
    robot to run on, in their as-built state (default: :func:`build_parts`). ``on_start`` is
    called once, with the :class:`RunStart`, after the controller and plant are built and
    before the first tick. Never raises for a failure inside the loop: a
    :class:`~qpkin.QpkinError` (e.g. an unstable simulation) ends the run with ``failure`` set,
    a KeyboardInterrupt with ``interrupted`` set; the log holds every completed tick.
    """
    dur = cfg.run.duration if duration is None else float(duration)
    if not (math.isfinite(dur) and dur > 0):
        raise ValueError(f"duration must be a finite number of seconds > 0, got {duration!r}")
    if parts is None:
        parts = build_parts(cfg, plant)
    ctrl = parts.controller
    dt = ctrl.dt
    n_ticks = planned_ticks(dur, dt)
    q0 = cfg.initial_q(ctrl.robot)
    pspec = plant_spec(cfg, plant)
    the_plant = parts.plant
    reference = cfg.build_reference(parts.reference_robot, q0)
    motions = build_motions(cfg)
    scene = ctrl.scene
    log = RunLog.empty(ctrl, n_ticks)
    obstacle_log = [(o, log.obstacles[name]) for name, o in obstacles_of(ctrl).items()]
    paths = [(log.path[name], log.target_path[name], fid, ctrl.tasks[name])
             for name, fid in world_tasks(ctrl).items()]
    # a task whose target is not where its frame goes (look-at: a point the axis aims at) says
    # which point to draw against its target: ``actual_point(robot)``, else the frame's origin
    actual_of = {id(task): getattr(task, "actual_point", None) for _, _, _, task in paths}
    if on_start is not None:
        on_start(_start(ctrl, n_ticks, pspec.kind))
    interrupted = False
    failure: str | None = None
    wall0 = time.perf_counter()
    try:
        for k in range(n_ticks):
            t = k * dt
            if pace > 0:
                ahead = wall0 + t / pace - time.perf_counter()
                if ahead > 0:
                    time.sleep(ahead)
            q = the_plant.q
            if reference is not None:
                reference.apply(ctrl, t)
            for motion in motions:
                motion.apply(ctrl, t)
            t0 = time.perf_counter()
            cmd = ctrl.step(q)
            t1 = time.perf_counter()
            log.t[k] = t
            log.q[k] = q
            log.qdot_meas[k] = the_plant.qdot
            log.qdot_cmd[k] = cmd.qdot
            log.solve_time_s[k] = cmd.solve_time_s
            log.tick_time_s[k] = t1 - t0
            log.status.append(cmd.status.value)
            log.active_limits[k] = len(cmd.active_limits)
            for name, why in cmd.stalled.items():
                reason = "unreachable" if why == "unreachable" else "held by a limit"
                c = log.stalled.setdefault(name, {})
                c[reason] = c.get(reason, 0) + 1
            for name, e in cmd.errors.items():
                log.errors[name][k] = e
            if cmd.distances or cmd.active_limits:
                log.record_distances(k, cmd.distances, cmd.active_limits)
            else:
                log.closest_pair.append("")
            for o, poses in obstacle_log:
                poses[k] = o.pose
            for actual, desired, fid, task in paths:  # the robot holds the FK of θ from the step
                point_of = actual_of[id(task)]
                actual[k] = ctrl.robot.pose(fid)[:3, 3] if point_of is None else point_of(ctrl.robot)
                target = _target_position(task)
                if target is not None:
                    desired[k] = target
            log.ticks = k + 1
            the_plant.apply(cmd.qdot, cmd.q_next, dt)
            if observer is not None:
                observer.tick(k, t, q, cmd, ctrl.tasks, k == n_ticks - 1, scene=scene)
            if progress is not None and (k + 1) % progress_every == 0:
                progress(k + 1, n_ticks)
    except KeyboardInterrupt:
        interrupted = True
    except QpkinError as exc:
        failure = f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - wall0
    if progress is not None:
        try:
            progress(log.ticks, n_ticks)
        except KeyboardInterrupt:
            interrupted = True
    result = RunResult(
        config=cfg,
        plant=pspec.kind,
        servo=resolved_servo(cfg, pspec) if isinstance(pspec, m.MujocoPlantSpec) else None,
        duration=dur,
        log=log.trimmed(),
        bounds=joint_bounds(ctrl),
        channels=error_channels(ctrl, cfg),
        wall_time_s=wall,
        interrupted=interrupted,
        failure=failure,
        collision=collision_bounds(ctrl),
    )
    result.metrics = metrics(result)
    return result


# ---------------------------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------------------------


def channel_values(log: RunLog, ch: ErrorChannel) -> Array:
    """The error norm of one channel at every tick, in its unit (mm or mrad)."""
    e = log.errors[ch.task][:, list(ch.rows)]
    return np.asarray(np.linalg.norm(e, axis=1) * ch.scale, dtype=np.float64)


def _stats(x: Array) -> tuple[float, float]:
    if x.size == 0:
        return math.nan, math.nan
    return float(np.sqrt(np.mean(x * x))), float(np.max(x))


def _pct(x: Array, p: float) -> float:
    return float(np.percentile(x, p)) if x.size else math.nan


def _none_if_nan(x: float) -> float | None:
    return None if not math.isfinite(x) else x


def qddot(log: RunLog) -> Array:
    """Commanded joint acceleration (θ̇_k − θ̇_{k−1})/Δt, rad/s², with θ̇_{−1} = 0."""
    prev = np.vstack((np.zeros((1, log.qdot_cmd.shape[1])), log.qdot_cmd[:-1]))
    return np.asarray((log.qdot_cmd - prev) / log.dt, dtype=np.float64)


#: The settled band of a channel: this many times its 95th percentile over the run's second half.
SETTLED_FACTOR = 2.0


def transient_end(result: RunResult) -> float:
    """When the start transient ends, s: the earliest t after which every error channel of the
    top-priority tracked tasks stays within its settled band for the rest of the run.

    A channel's settled band is :data:`SETTLED_FACTOR` × the 95th percentile of its error over
    the second half of the run; the transient is at most the first half. 0 for a run without
    top-priority channels or with fewer than 4 ticks.
    """
    log = result.log
    prio = {t.name: t.priority for t in result.config.tasks}
    chans = [c for c in result.channels if c.quantity != "joint"]
    if log.ticks < 4 or not chans:
        return 0.0
    top = min(prio[c.task] for c in chans)
    half = log.ticks // 2
    end = 0
    for ch in (c for c in chans if prio[c.task] == top):
        e = channel_values(log, ch)
        band = SETTLED_FACTOR * float(np.percentile(e[half:], 95))
        above = np.flatnonzero(e[:half] > band)
        if above.size:
            end = max(end, int(above[-1]) + 1)
    return float(end * log.dt)


#: Task kinds that drive a frame (a posture below one of them only gets its null space).
CARTESIAN_KINDS = ("frame", "relative_frame", "position", "orientation")


def null_space_preferences(cfg: QpkinConfig) -> list[tuple[str, str]]:
    """(posture task, the tasks above it) for every posture task below a Cartesian task."""
    cartesian = [t for t in cfg.tasks if t.kind in CARTESIAN_KINDS]
    out = []
    for t in cfg.tasks:
        if t.kind == "posture":
            above = [c.name for c in cartesian if c.priority < t.priority]
            if above:
                out.append((t.name, ", ".join(above)))
    return out


def metrics(result: RunResult) -> dict[str, Any]:
    """The numbers of the summary table (also written to metrics.json); NaN becomes null.

    Each error channel has its RMS and max over the whole run and, after the start transient
    (:func:`transient_end`, ``run.transient_s``), its RMS and max over t ≥ transient.
    """
    log = result.log
    cfg = result.config
    t_tr = transient_end(result)
    k_tr = min(round(t_tr / log.dt), max(log.ticks - 1, 0))
    tasks: dict[str, Any] = {}
    for ch in result.channels:
        e = channel_values(log, ch)
        rms, mx = _stats(e)
        rms_after, mx_after = _stats(e[k_tr:])
        entry = tasks.setdefault(ch.task, {"kind": next(t.kind for t in cfg.tasks if t.name == ch.task)})
        entry[f"{ch.quantity}_rms_{ch.unit}"] = _none_if_nan(rms)
        entry[f"{ch.quantity}_max_{ch.unit}"] = _none_if_nan(mx)
        entry[f"{ch.quantity}_rms_after_transient_{ch.unit}"] = _none_if_nan(rms_after)
        entry[f"{ch.quantity}_max_after_transient_{ch.unit}"] = _none_if_nan(mx_after)
    bd = result.bounds
    acc = qddot(log) if log.ticks else np.zeros((0, len(log.joint_names)))
    joints: dict[str, Any] = {}
    for i, name in enumerate(log.joint_names):
        q = log.q[:, i]
        lo = float(np.min(q - bd.q_min[i])) if log.ticks else math.nan
        hi = float(np.min(bd.q_max[i] - q)) if log.ticks else math.nan
        closest = min(lo, hi)
        joints[name] = {
            "q_min_rad": _none_if_nan(float(bd.q_min[i])),
            "q_max_rad": _none_if_nan(float(bd.q_max[i])),
            "closest_to_limit_rad": _none_if_nan(closest),
            "closest_side": "lower" if lo <= hi else "upper",
            "margin_rad": bd.margin,
            "peak_abs_qdot_rad_s": _none_if_nan(
                float(np.max(np.abs(log.qdot_cmd[:, i]))) if log.ticks else math.nan
            ),
            "qdot_bound_rad_s": None if bd.v_max is None else float(bd.v_max[i]),
            "peak_abs_qdot_measured_rad_s": _none_if_nan(
                float(np.max(np.abs(log.qdot_meas[:, i]))) if log.ticks else math.nan
            ),
            "peak_abs_qddot_rad_s2": _none_if_nan(
                float(np.max(np.abs(acc[:, i]))) if log.ticks else math.nan
            ),
            "qddot_bound_rad_s2": None if bd.a_max is None else float(bd.a_max[i]),
        }
    statuses: dict[str, int] = {s.value: 0 for s in Status}
    for s in log.status:
        statuses[s] += 1
    us = 1e6
    return {
        "config": {"name": cfg.name, "source": cfg.source, "sha256": cfg.hash},
        "run": {
            "plant": result.plant,
            "servo": result.servo,
            "dt_s": log.dt,
            "duration_s": result.duration,
            "simulated_s": log.ticks * log.dt,
            "ticks": log.ticks,
            "wall_time_s": result.wall_time_s,
            "transient_s": t_tr,
            "solver": cfg.controller.solver,
            "interrupted": result.interrupted,
            "failure": result.failure,
        },
        "tasks": tasks,
        "joints": joints,
        "solve_time_us": {
            "p50": _none_if_nan(_pct(log.solve_time_s, 50) * us),
            "p99": _none_if_nan(_pct(log.solve_time_s, 99) * us),
            "max": _none_if_nan(float(np.max(log.solve_time_s)) * us if log.ticks else math.nan),
        },
        "tick_time_us": {
            "p50": _none_if_nan(_pct(log.tick_time_s, 50) * us),
            "p99": _none_if_nan(_pct(log.tick_time_s, 99) * us),
        },
        "status": {k: v for k, v in statuses.items() if v or k in ("ok", "constrained")},
        "stalled": {name: dict(c) for name, c in log.stalled.items()},
        **({"collision": collision_metrics(result)} if result.collision is not None else {}),
    }


def collision_metrics(result: RunResult) -> dict[str, Any]:
    """The closest approach of a run with a collision limit: the smallest distance of any
    monitored pair (m; null when no pair came within d_influence), its pair and time, the
    bounds, the ticks with a pair within d_influence, and each pair's minimum."""
    log = result.log
    bounds = result.collision
    assert bounds is not None
    seen = np.isfinite(log.min_distance)
    closest: dict[str, Any] = {"min_distance_m": None, "closest_pair": None, "t_min_s": None}
    if seen.any():
        k = int(np.nanargmin(log.min_distance))
        closest = {
            "min_distance_m": float(log.min_distance[k]),
            "closest_pair": log.closest_pair[k],
            "t_min_s": float(log.t[k]),
        }
    return {
        "d_safe_m": bounds.d_safe,
        "d_influence_m": bounds.d_influence,
        **closest,
        "ticks_within_influence": int(np.count_nonzero(seen)),
        "binding_ticks": int(np.count_nonzero(log.collision_binding)),
        "pairs_min_m": {name: float(np.nanmin(d)) for name, d in sorted(log.distances.items())},
    }


# ---------------------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------------------


def write_csv(result: RunResult, path: Path) -> None:
    """trajectory.csv: t, θ, commanded and measured θ̇, status, solve time, task errors; with a
    collision limit the smallest distance (m, empty when no pair was within d_influence) and its
    pair; with obstacles each one's position (m) and unit quaternion (w, x, y, z)."""
    log = result.log
    names = log.joint_names
    chans = result.channels
    header = ["t_s"]
    header += [f"q_{j}_rad" for j in names]
    header += [f"qdot_cmd_{j}_rad_s" for j in names]
    header += [f"qdot_meas_{j}_rad_s" for j in names]
    header += ["status", "solve_time_us"]
    header += [f"err_{c.task}_{c.quantity}_{c.unit}" for c in chans]
    collision = result.collision is not None
    if collision:
        header += ["min_distance_m", "closest_pair"]
    for name in log.obstacles:
        header += [f"obstacle_{name}_{a}" for a in ("x_m", "y_m", "z_m", "qw", "qx", "qy", "qz")]
    quats = {name: np.array([rotation_to_quaternion(T[:3, :3]) for T in poses]) if len(poses) else poses
             for name, poses in log.obstacles.items()}
    errs = [channel_values(log, c) for c in chans]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(log.ticks):
            row: list[Any] = [f"{log.t[k]:.6f}"]
            row += [f"{x:.9g}" for x in log.q[k]]
            row += [f"{x:.9g}" for x in log.qdot_cmd[k]]
            row += [f"{x:.9g}" for x in log.qdot_meas[k]]
            row += [log.status[k], f"{log.solve_time_s[k] * 1e6:.2f}"]
            row += [f"{e[k]:.6g}" for e in errs]
            if collision:
                d = log.min_distance[k]
                row += ["" if math.isnan(d) else f"{d:.9g}", log.closest_pair[k]]
            for name, poses in log.obstacles.items():
                row += [f"{x:.9g}" for x in poses[k][:3, 3]]
                row += [f"{x:.9g}" for x in quats[name][k]]
            w.writerow(row)
