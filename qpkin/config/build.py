"""From a validated :class:`~qpkin.config.QpkinConfig` to qpkin objects.

Everything here is a plain function of the configuration; the same objects can be built by hand
with the Python API (``tests/test_config.py`` checks that both give the same command to 1e-12).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import se3
from ..controller import Controller
from ..errors import InvalidInput
from ..limits import JointPositionLimit, Limit
from ..obstacles import Obstacle
from ..robot import HOME_MARGIN, Robot, builtin_model_path
from ..tasks import JointReferenced, PoseReferenced, Task
from ..trajectory import Circle, FigureEight, Hold, MinJerk, Trajectory, Waypoints
from . import kinds
from . import models as m
from .multitask import References, read_multi_task
from .references import JointSine, MinJerkSequence, Reference

Array = NDArray[np.float64]


def model_path(cfg: m.ConfigBase) -> Path:
    """The robot model file: the builtin's packaged MJCF, or robot.model relative to the YAML."""
    spec = cfg.robot
    if spec.builtin is not None:
        return builtin_model_path(spec.builtin)
    assert spec.model is not None  # the schema requires exactly one of builtin/model
    p = Path(spec.model)
    return p if p.is_absolute() else cfg.base_dir / p


def package_dirs(cfg: m.ConfigBase) -> tuple[str, ...]:
    """robot.package_dirs, each relative to the YAML file's folder."""
    return tuple(str(p if (p := Path(d)).is_absolute() else cfg.base_dir / p) for d in cfg.robot.package_dirs)


def home_margin(cfg: m.ConfigBase) -> float:
    """How far (rad, m) the default home sits off each limit: the joint_position margin, ≥ 0.05."""
    position = [lim for lim in cfg.limits if issubclass(kinds.limit_class(lim), JointPositionLimit)]
    margins = [float(lim.margin) for lim in position]
    return max([HOME_MARGIN, *margins])


def build_robot(cfg: m.ConfigBase) -> Robot:
    """A new :class:`~qpkin.Robot` for the configuration (its own MjData each call)."""
    spec = cfg.robot
    home = spec.home
    robot = Robot.load(
        model_path(cfg),
        spec.joints,
        package_dirs(cfg),
        home=dict(home) if isinstance(home, dict) else (list(home) if home is not None else None),
        velocity_limits=dict(spec.velocity_limits),
        default_v_max=spec.default_v_max,
        home_margin=home_margin(cfg),
    )
    if spec.builtin is not None:
        robot.name = spec.builtin
    return robot


def joint_vector(
    values: Sequence[float] | dict[str, float], names: Sequence[str], default: Array, field: str
) -> Array:
    """A list (one per name) or a mapping name → value (the rest from ``default``) as a vector."""
    if isinstance(values, dict):
        out = np.array(default, dtype=np.float64)
        for k, v in values.items():
            if k not in names:
                raise InvalidInput(field, f"unknown joint {k!r}; joints: {', '.join(names)}")
            out[list(names).index(k)] = v
        return out
    if len(values) != len(names):
        raise InvalidInput(field, f"expected {len(names)} values ({', '.join(names)}), got {len(values)}")
    return np.array(values, dtype=np.float64)


def initial_q(cfg: m.ConfigBase, robot: Robot) -> Array:
    """robot.q0 (rad) or the model's home keyframe."""
    if cfg.robot.q0 is None:
        return robot.q_home.copy()
    return joint_vector(cfg.robot.q0, robot.joint_names, robot.q_home, "robot.q0")


def rotation_of(spec: m._Rotation, default: Array) -> Array:
    """The rotation of a quaternion (qw, qx, qy, qz) or rpy (rad) spec, or ``default``."""
    from scipy.spatial.transform import Rotation  # here: scipy only for a config that needs it

    if spec.quaternion is not None:
        q = np.asarray(spec.quaternion, dtype=np.float64)
        return np.asarray(
            Rotation.from_quat(q / np.linalg.norm(q), scalar_first=True).as_matrix(), dtype=np.float64
        )
    if spec.rpy is not None:
        return np.asarray(Rotation.from_euler("xyz", spec.rpy).as_matrix(), dtype=np.float64)
    return np.array(default, dtype=np.float64)


def obstacle_pose(spec: m.ObstacleSpec) -> Array:
    """The configured pose (4×4, m) of an obstacle: position and rotation (default: identity)."""
    return se3.make_pose(rotation_of(spec, np.eye(3)), np.asarray(spec.position, dtype=np.float64))


def build_obstacles(cfg: m.ConfigBase) -> list[Obstacle]:
    """Every configured :class:`qpkin.Obstacle`, at its configured pose, in order."""
    return [Obstacle(o.name, o.shape, o.size, obstacle_pose(o)) for o in cfg.obstacles]


def build_task(spec: Any) -> Task:
    """One task object from its spec: the registered class called with the spec's fields."""
    return kinds.task_class(spec)(**kinds.params(spec))


def build_limit(spec: Any) -> Limit:
    """One limit object from its spec: the registered class called with the spec's fields."""
    return kinds.limit_class(spec)(**kinds.params(spec))


def initial_target(spec: Any, task: Task, robot: Robot, q0: Array) -> dict[str, Any] | None:
    """The ``set_target`` keys of a task's configured initial target (None if it has none).

    ``task`` is bound to ``robot``; a part of a pose target that is left out is taken from the
    task's pose at q0 (:meth:`~qpkin.tasks.PoseReferenced.reference_pose`), posture joints
    left out of a mapping from q0.
    """
    tgt = getattr(spec, "target", None)
    if tgt is None:
        return None
    out: dict[str, Any] = {}
    if isinstance(tgt, m.PoseTarget):
        if tgt.position is not None or tgt.quaternion is not None or tgt.rpy is not None:
            if isinstance(task, PoseReferenced):
                robot.update(q0)
                T0 = task.reference_pose(robot)
            elif tgt.position is None or (tgt.quaternion is None and tgt.rpy is None):
                raise InvalidInput(f"{spec.name}.target", "give both position and a rotation")
            else:
                T0 = np.eye(4)
            p = np.asarray(tgt.position) if tgt.position is not None else T0[:3, 3]
            out["pose"] = se3.make_pose(rotation_of(tgt, T0[:3, :3]), p)
        if tgt.twist is not None:
            out["twist"] = np.asarray(tgt.twist, dtype=np.float64)
    elif isinstance(tgt, m.PositionTarget):
        if tgt.position is not None:
            out["position"] = np.asarray(tgt.position, dtype=np.float64)
        if tgt.velocity is not None:
            out["velocity"] = np.asarray(tgt.velocity, dtype=np.float64)
    elif isinstance(tgt, m.OrientationTarget):
        if tgt.quaternion is not None or tgt.rpy is not None:
            out["rotation"] = rotation_of(tgt, np.eye(3))
        if tgt.angular_velocity is not None:
            out["angular_velocity"] = np.asarray(tgt.angular_velocity, dtype=np.float64)
    elif isinstance(tgt, m.PostureTarget):
        names = task.axes
        idx = [robot.joint_names.index(j) for j in names]
        if tgt.q is not None:
            out["q"] = joint_vector(tgt.q, names, q0[idx], f"{spec.name}.q")
        if tgt.qdot is not None:
            out["qdot"] = joint_vector(tgt.qdot, names, np.zeros(len(names)), f"{spec.name}.qdot")
    else:  # the generic "values" wire kind: each key a number or a list of numbers
        for key, v in tgt.model_dump().items():
            if v is not None:
                out[key] = float(v) if isinstance(v, float) else np.asarray(v, dtype=np.float64)
    return out or None


def build_controller(cfg: m.ConfigBase, robot: Robot | None = None) -> Controller:
    """The controller of the configuration, with the configured initial targets set."""
    robot = build_robot(cfg) if robot is None else robot
    c = cfg.controller
    ctrl = Controller(
        robot,
        tasks=[build_task(t) for t in cfg.tasks],
        limits=[build_limit(lim) for lim in cfg.limits],
        dt=c.dt,
        solver=c.solver,
        damping=c.damping,
        integrate_from=c.integrate_from,
        singular_threshold=c.singular_threshold,
        null_space_fade=c.null_space_fade,
        obstacles=build_obstacles(cfg),
        stall_after=c.stall_after,
    )
    q0 = initial_q(cfg, robot)
    for spec in cfg.tasks:
        target = initial_target(spec, ctrl.task(spec.name), robot, q0)
        if target is not None:
            ctrl.set_target(spec.name, **target)
    return ctrl


def task_spec(cfg: m.ConfigBase, name: str) -> Any:
    """The spec of the task called ``name`` (KeyError if none)."""
    for t in cfg.tasks:
        if t.name == name:
            return t
    raise KeyError(name)


def build_trajectory(spec: Any, start: Array, base_dir: Path) -> Trajectory:
    """A Cartesian trajectory that starts at ``start`` (4×4 pose of the driven frame)."""
    R0 = start[:3, :3]
    if isinstance(spec, m.HoldTrajectorySpec):
        return Hold(start)
    if isinstance(spec, m.MinJerkTrajectorySpec):
        p = np.asarray(spec.position) if spec.position is not None else start[:3, 3] + np.asarray(spec.offset)
        goal = se3.make_pose(rotation_of(spec, R0), p)
        return MinJerk(start, goal, spec.duration, spec.t0)
    if isinstance(spec, (m.CircleTrajectorySpec, m.FigureEightTrajectorySpec)):
        cls: type[Circle] | type[FigureEight] = (
            Circle if isinstance(spec, m.CircleTrajectorySpec) else FigureEight
        )
        size = spec.radius if isinstance(spec, m.CircleTrajectorySpec) else spec.amplitude
        if spec.center is not None:
            return cls(se3.make_pose(R0, np.asarray(spec.center)), size, spec.period, spec.axis)
        return cls.through(start, size, spec.period, spec.axis)
    if isinstance(spec, m.WaypointsTrajectorySpec):
        if spec.path is not None:
            p = Path(spec.path)
            return Waypoints.from_csv(p if p.is_absolute() else base_dir / p)
        assert spec.points is not None
        from scipy.spatial.transform import Rotation

        q0 = Rotation.from_matrix(R0).as_quat(scalar_first=True)
        quats = [
            Rotation.from_matrix(rotation_of(pt, R0)).as_quat(scalar_first=True)
            if (pt.quaternion is not None or pt.rpy is not None)
            else q0
            for pt in spec.points
        ]
        return Waypoints([pt.t for pt in spec.points], [pt.position for pt in spec.points], quats)
    if isinstance(spec, m.MinJerkSequenceTrajectorySpec):
        corners = [start[:3, 3] + np.asarray(o) for o in spec.offsets]
        return MinJerkSequence(start, corners, spec.segment_duration, spec.dwell, spec.repeat)
    raise TypeError(f"not a Cartesian trajectory spec: {spec!r}")


def build_reference(cfg: m.ConfigBase, robot: Robot, q0: Array) -> Reference | References | None:
    """The configured trajectory bound to its task(s), starting from the state q0 (None if none).

    A joint trajectory drives a :class:`~qpkin.tasks.JointReferenced` task on the task's
    joints; a Cartesian one a :class:`~qpkin.tasks.PoseReferenced` task from its pose at q0;
    a multi_task CSV drives each task it has a column group for (:mod:`.multitask`).
    """
    spec = cfg.trajectory
    if spec is None:
        return None
    if isinstance(spec, m.MultiTaskTrajectorySpec):
        p = Path(spec.path)
        return read_multi_task(p if p.is_absolute() else cfg.base_dir / p, cfg, robot, spec.feedforward)
    tspec = task_spec(cfg, spec.task)
    task = build_task(tspec)
    task.bind(robot)
    if isinstance(spec, m.JointSineTrajectorySpec):
        if not isinstance(task, JointReferenced):
            raise InvalidInput(
                "trajectory.kind", f"joint_sine drives a posture task; task {spec.task!r} is {tspec.kind}"
            )
        names = task.axes
        idx = [robot.joint_names.index(j) for j in names]
        amp = np.zeros(len(names))
        a = spec.amplitude if isinstance(spec.amplitude, list) else [spec.amplitude] * len(spec.joints)
        if len(a) != len(spec.joints):
            raise InvalidInput(
                "trajectory.amplitude", f"expected 1 or {len(spec.joints)} values, got {len(a)}"
            )
        for j, aj in zip(spec.joints, a, strict=True):
            amp[list(names).index(j)] = aj
        traj: Trajectory | JointSine = JointSine(q0[idx], amp, spec.period)
    else:
        if not isinstance(task, PoseReferenced):
            raise InvalidInput(
                "trajectory.kind", f"{spec.kind} drives a Cartesian task; task {spec.task!r} is {tspec.kind}"
            )
        robot.update(q0)
        traj = build_trajectory(spec, task.reference_pose(robot), cfg.base_dir)
    return Reference(spec.task, tspec.kind, traj, spec.feedforward)
