"""From a validated :class:`~qpkin.config.models.QpkinConfig` to qpkin objects.

Everything here is a plain function of the configuration; the same objects can be built by hand
with the Python API (``tests/test_config.py`` checks that both give the same command to 1e-12).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .. import se3
from ..controller import Controller
from ..errors import InvalidInput
from ..limits import (
    FrameSpeedLimit,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
)
from ..robot import HOME_MARGIN, Robot, builtin_model_path
from ..tasks import (
    DampingTask,
    FrameTask,
    JointLimitCenteringTask,
    ManipulabilityTask,
    OrientationTask,
    PositionTask,
    PostureTask,
    RelativeFrameTask,
    Task,
)
from ..trajectory import Circle, FigureEight, Hold, MinJerk, Trajectory, Waypoints
from . import models as m
from .references import JointSine, MinJerkSequence, Reference

Array = NDArray[np.float64]


def model_path(cfg: m.QpkinConfig) -> Path:
    """The robot model file: the builtin's packaged MJCF, or robot.model relative to the YAML."""
    spec = cfg.robot
    if spec.builtin is not None:
        return builtin_model_path(spec.builtin)
    assert spec.model is not None  # the schema requires exactly one of builtin/model
    p = Path(spec.model)
    return p if p.is_absolute() else cfg.base_dir / p


def package_dirs(cfg: m.QpkinConfig) -> tuple[str, ...]:
    """robot.package_dirs, each relative to the YAML file's folder."""
    return tuple(str(p if (p := Path(d)).is_absolute() else cfg.base_dir / p) for d in cfg.robot.package_dirs)


def home_margin(cfg: m.QpkinConfig) -> float:
    """How far (rad, m) the default home sits off each limit: the joint_position margin, ≥ 0.05."""
    margins = [lim.margin for lim in cfg.limits if isinstance(lim, m.JointPositionLimitSpec)]
    return max([HOME_MARGIN, *margins])


def build_robot(cfg: m.QpkinConfig) -> Robot:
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


def initial_q(cfg: m.QpkinConfig, robot: Robot) -> Array:
    """robot.q0 (rad) or the model's home keyframe."""
    if cfg.robot.q0 is None:
        return robot.q_home.copy()
    return joint_vector(cfg.robot.q0, robot.joint_names, robot.q_home, "robot.q0")


def rotation_of(spec: m._Rotation, default: Array) -> Array:
    """The rotation of a quaternion (qw, qx, qy, qz) or rpy (rad) spec, or ``default``."""
    if spec.quaternion is not None:
        q = np.asarray(spec.quaternion, dtype=np.float64)
        return np.asarray(
            Rotation.from_quat(q / np.linalg.norm(q), scalar_first=True).as_matrix(), dtype=np.float64
        )
    if spec.rpy is not None:
        return np.asarray(Rotation.from_euler("xyz", spec.rpy).as_matrix(), dtype=np.float64)
    return np.array(default, dtype=np.float64)


def task_axes(spec: Any, robot: Robot) -> tuple[str, ...]:
    """The axis names of a task spec (before masking)."""
    if isinstance(spec, (m.FrameTaskSpec, m.RelativeFrameTaskSpec)):
        return m.AXIS_NAMES_POSE
    if isinstance(spec, m.PositionTaskSpec):
        return m.AXIS_NAMES_POSE[:3]
    if isinstance(spec, m.OrientationTaskSpec):
        return m.AXIS_NAMES_POSE[3:]
    joints = getattr(spec, "joints", None)
    return tuple(joints) if joints is not None else robot.joint_names


def mask_bools(spec: Any, robot: Robot) -> list[bool] | None:
    """The task mask as booleans per axis (axis names converted), or None for every axis."""
    mask = spec.mask
    if mask is None:
        return None
    if all(isinstance(x, bool) for x in mask):
        return [bool(x) for x in mask]
    axes = task_axes(spec, robot)
    return [a in mask for a in axes]


def build_task(spec: Any, robot: Robot) -> Task:
    """One task object from its spec."""
    kw: dict[str, Any] = {
        "gain": spec.gain,
        "weight": spec.weight,
        "priority": spec.priority,
        "mask": mask_bools(spec, robot),
    }
    if isinstance(spec, m.FrameTaskSpec):
        return FrameTask(spec.name, frame=spec.frame, error=spec.error, twist_frame=spec.twist_frame, **kw)
    if isinstance(spec, m.PositionTaskSpec):
        return PositionTask(spec.name, frame=spec.frame, **kw)
    if isinstance(spec, m.OrientationTaskSpec):
        return OrientationTask(spec.name, frame=spec.frame, **kw)
    if isinstance(spec, m.PostureTaskSpec):
        return PostureTask(spec.name, joints=spec.joints, **kw)
    if isinstance(spec, m.RelativeFrameTaskSpec):
        return RelativeFrameTask(spec.name, frame=spec.frame, root=spec.root, **kw)
    if isinstance(spec, m.JointLimitCenteringTaskSpec):
        return JointLimitCenteringTask(spec.name, joints=spec.joints, **kw)
    if isinstance(spec, m.ManipulabilityTaskSpec):
        return ManipulabilityTask(spec.name, frame=spec.frame, **kw)
    if isinstance(spec, m.DampingTaskSpec):
        return DampingTask(spec.name, joints=spec.joints, **kw)
    raise TypeError(f"not a task spec: {spec!r}")  # unreachable: the schema is a closed union


def build_limit(spec: Any) -> Limit:
    """One limit object from its spec."""
    if isinstance(spec, m.JointPositionLimitSpec):
        return JointPositionLimit(margin=spec.margin, gain=spec.gain)
    if isinstance(spec, m.JointVelocityLimitSpec):
        return JointVelocityLimit(spec.v_max)
    if isinstance(spec, m.JointAccelerationLimitSpec):
        return JointAccelerationLimit(spec.a_max)
    if isinstance(spec, m.FrameSpeedLimitSpec):
        return FrameSpeedLimit(spec.frame, spec.v_max)
    raise TypeError(f"not a limit spec: {spec!r}")  # unreachable


def _frame_pose(robot: Robot, q: Array, frame: str) -> Array:
    return robot.fk(q, frame)


def task_frame_pose(spec: Any, robot: Robot, q: Array) -> Array:
    """The pose a Cartesian task reads at q: T_wf, or T_rf for a relative_frame task."""
    T = _frame_pose(robot, q, spec.frame)
    if isinstance(spec, m.RelativeFrameTaskSpec):
        return se3.inv(_frame_pose(robot, q, spec.root)) @ T
    return T


def initial_target(spec: Any, robot: Robot, q0: Array) -> dict[str, Any] | None:
    """The ``set_target`` keys of a task's configured initial target (None if it has none)."""
    tgt = getattr(spec, "target", None)
    if tgt is None:
        return None
    out: dict[str, Any] = {}
    if isinstance(tgt, m.PoseTarget):
        T0 = task_frame_pose(spec, robot, q0)
        if tgt.position is not None or tgt.quaternion is not None or tgt.rpy is not None:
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
        names = task_axes(spec, robot)
        idx = [robot.joint_names.index(j) for j in names]
        if tgt.q is not None:
            out["q"] = joint_vector(tgt.q, names, q0[idx], f"{spec.name}.q")
        if tgt.qdot is not None:
            out["qdot"] = joint_vector(tgt.qdot, names, np.zeros(len(names)), f"{spec.name}.qdot")
    return out or None


def build_controller(cfg: m.QpkinConfig, robot: Robot | None = None) -> Controller:
    """The controller of the configuration, with the configured initial targets set."""
    robot = build_robot(cfg) if robot is None else robot
    c = cfg.controller
    ctrl = Controller(
        robot,
        tasks=[build_task(t, robot) for t in cfg.tasks],
        limits=[build_limit(lim) for lim in cfg.limits],
        dt=c.dt,
        solver=c.solver,
        damping=c.damping,
        integrate_from=c.integrate_from,
        singular_threshold=c.singular_threshold,
    )
    q0 = initial_q(cfg, robot)
    for spec in cfg.tasks:
        target = initial_target(spec, robot, q0)
        if target is not None:
            ctrl.set_target(spec.name, **target)
    return ctrl


def task_spec(cfg: m.QpkinConfig, name: str) -> Any:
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


def build_reference(cfg: m.QpkinConfig, robot: Robot, q0: Array) -> Reference | None:
    """The configured trajectory bound to its task, starting from the state q0 (None if none)."""
    spec = cfg.trajectory
    if spec is None:
        return None
    task = task_spec(cfg, spec.task)
    if isinstance(spec, m.JointSineTrajectorySpec):
        names = task_axes(task, robot)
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
        traj = build_trajectory(spec, task_frame_pose(task, robot, q0), cfg.base_dir)
    return Reference(spec.task, task.kind, traj, spec.feedforward)
