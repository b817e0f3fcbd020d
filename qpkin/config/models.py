"""The YAML schema of a qpkin task stack, as pydantic v2 models.

Every model forbids unknown keys (a misspelt key is an error naming its field path) and is
strict about types (``gain: "fast"`` is an error, not a coercion). Every field's description
carries its unit and range; ``qpkin schema`` prints the JSON Schema generated from these models.

Sections: ``robot``, ``controller``, ``tasks`` (a list, discriminated on ``kind``), ``limits``
(a list, discriminated on ``kind``), and for ``qpkin run`` an optional ``trajectory``, ``plant``
and ``run``; the gRPC service reads ``service``. See docs/yaml.md for a tour.
"""

from __future__ import annotations

import hashlib
import inspect
import math
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    PrivateAttr,
    WithJsonSchema,
    field_validator,
    model_validator,
)

from ..controller import Controller
from ..obstacles import SHAPES
from ..robot import BUILTINS, DEFAULT_V_MAX
from ..run.sim import MujocoPlant
from ..service.settings import ServiceSettings

#: The controller's own defaults (the YAML defaults are the constructor's).
_CTRL = inspect.signature(Controller.__init__).parameters
_SVC = ServiceSettings()
#: The simulated plant's own defaults.
_PLANT = inspect.signature(MujocoPlant.__init__).parameters


class Model(BaseModel):
    """Base of every section: unknown keys are errors, types are strict, no NaN/Inf."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, validate_default=False)


_Model = Model


# ---------------------------------------------------------------------------------------------
# reusable value types (one clean error message each, one clean JSON schema each)
# ---------------------------------------------------------------------------------------------


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    x = float(v)
    return x if math.isfinite(x) else None


def _per_axis_check(positive: bool) -> Callable[[Any], float | list[float]]:
    word = "> 0" if positive else "≥ 0"

    def check(v: Any) -> float | list[float]:
        x = _number(v)
        if x is not None:
            if x < 0 or (positive and x == 0):
                raise ValueError(f"must be {word}, got {v!r}")
            return x
        if isinstance(v, list) and v:
            out = []
            for i, item in enumerate(v):
                y = _number(item)
                if y is None or y < 0 or (positive and y == 0):
                    raise ValueError(f"entry {i} must be a finite number {word}, got {item!r}")
                out.append(y)
            return out
        raise ValueError(
            f"must be a finite number {word} or a non-empty list of them (one per axis), got {v!r}"
        )

    return check


def _per_axis_schema(positive: bool) -> dict[str, Any]:
    item: dict[str, Any] = {"type": "number", ("exclusiveMinimum" if positive else "minimum"): 0}
    return {"anyOf": [item, {"type": "array", "items": item, "minItems": 1}]}


#: A scalar ≥ 0 or one value ≥ 0 per axis.
PerAxis = Annotated[
    float | list[float], PlainValidator(_per_axis_check(False)), WithJsonSchema(_per_axis_schema(False))
]
#: A scalar > 0 or one value > 0 per axis.
PerAxisPositive = Annotated[
    float | list[float], PlainValidator(_per_axis_check(True)), WithJsonSchema(_per_axis_schema(True))
]


def _vector_check(n: int, what: str) -> Callable[[Any], list[float]]:
    def check(v: Any) -> list[float]:
        if not isinstance(v, list) or len(v) != n:
            raise ValueError(f"must be a list of {n} numbers ({what}), got {v!r}")
        return _finite_list(v)

    return check


def _vector_schema(n: int) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n}


Vec3 = Annotated[list[float], PlainValidator(_vector_check(3, "x, y, z")), WithJsonSchema(_vector_schema(3))]
Quaternion = Annotated[
    list[float],
    PlainValidator(_vector_check(4, "qw, qx, qy, qz, scalar first")),
    WithJsonSchema(_vector_schema(4)),
]
Twist = Annotated[
    list[float],
    PlainValidator(_vector_check(6, "vx, vy, vz, wx, wy, wz")),
    WithJsonSchema(_vector_schema(6)),
]


def _finite_list(v: list[Any]) -> list[float]:
    """The entries of a list as finite floats, or ValueError naming the first bad entry."""
    out = []
    for i, item in enumerate(v):
        y = _number(item)
        if y is None:
            raise ValueError(f"entry {i} must be a finite number, got {item!r}")
        out.append(y)
    return out


def _joint_values(v: Any) -> list[float] | dict[str, float]:
    if isinstance(v, list) and v:
        return _finite_list(v)
    if isinstance(v, dict) and v:
        d: dict[str, float] = {}
        for k, item in v.items():
            y = _number(item)
            if not isinstance(k, str) or y is None:
                raise ValueError(f"joint {k!r} must map to a finite number, got {item!r}")
            d[k] = y
        return d
    raise ValueError(f"must be a non-empty list (one value per joint) or a mapping joint → value, got {v!r}")


#: Joint values: a list with one entry per joint, or a mapping joint name → value.
JointValues = Annotated[
    list[float] | dict[str, float],
    PlainValidator(_joint_values),
    WithJsonSchema(
        {
            "anyOf": [
                {"type": "array", "items": {"type": "number"}, "minItems": 1},
                {"type": "object", "additionalProperties": {"type": "number"}, "minProperties": 1},
            ]
        }
    ),
]


def _values(v: Any) -> float | list[float]:
    x = _number(v)
    if x is not None:
        return x
    if isinstance(v, list) and v:
        return _finite_list(v)
    raise ValueError(f"must be a finite number or a non-empty list of them, got {v!r}")


#: A target value of the generic "values" wire kind: a number or a non-empty list of numbers.
Values = Annotated[
    float | list[float],
    PlainValidator(_values),
    WithJsonSchema(
        {"anyOf": [{"type": "number"}, {"type": "array", "items": {"type": "number"}, "minItems": 1}]}
    ),
]


def _mask(v: Any) -> list[bool] | list[str]:
    if isinstance(v, list) and v and all(isinstance(x, bool) for x in v):
        return list(v)
    if isinstance(v, list) and v and all(isinstance(x, str) and x for x in v):
        return list(v)
    raise ValueError(
        f"must be a non-empty list of booleans (one per axis) or of axis names (e.g. [x, y]), got {v!r}"
    )


#: An axis mask: booleans per axis, or the names of the controlled axes.
Mask = Annotated[
    list[bool] | list[str],
    PlainValidator(_mask),
    WithJsonSchema(
        {
            "anyOf": [
                {"type": "array", "items": {"type": "boolean"}, "minItems": 1},
                {"type": "array", "items": {"type": "string", "minLength": 1}, "minItems": 1},
            ]
        }
    ),
]

Name = Annotated[str, Field(min_length=1, max_length=200)]
Gain = Annotated[
    PerAxis,
    Field(
        description="Gain K in 1/s (≥ 0), a scalar or one value per axis: ė = −K e; 1/K is "
        "the closed-loop time constant and does not depend on dt."
    ),
]
Weight = Annotated[
    PerAxis,
    Field(
        description="Weight w (≥ 0, dimensionless), a scalar or one value per axis: the cost "
        "is ½‖w (A θ̇ − b)‖² within the task's priority level."
    ),
]
Priority = Annotated[
    int,
    Field(
        ge=0,
        le=100,
        description="Priority level, 0 is the highest (0 to 100). A lower "
        "level acts only in the null space of the levels above it.",
    ),
]
MaskField = Annotated[
    Mask | None,
    Field(
        description="Controlled axes: booleans per axis or the axis names (frame: x y z rx "
        "ry rz; position: x y z; orientation: rx ry rz; joint tasks: joint names). "
        "Default: every axis."
    ),
]


class _Rotation(_Model):
    """A rotation given as a unit quaternion or roll-pitch-yaw angles (at most one)."""

    quaternion: Quaternion | None = Field(
        default=None, description="Unit quaternion (qw, qx, qy, qz), scalar first (norm 1 ± 1e-3)."
    )
    rpy: Vec3 | None = Field(
        default=None, description="Roll, pitch, yaw in rad: R = Rz(yaw) Ry(pitch) Rx(roll)."
    )

    @model_validator(mode="after")
    def _one_rotation(self) -> _Rotation:
        if self.quaternion is not None and self.rpy is not None:
            raise ValueError("give at most one of quaternion and rpy")
        if self.quaternion is not None:
            norm = math.sqrt(sum(x * x for x in self.quaternion))
            if abs(norm - 1.0) > 1e-3:
                raise ValueError(f"quaternion has norm {norm:.6g}, not 1 (tolerance 1e-3)")
        return self


# ---------------------------------------------------------------------------------------------
# robot and controller
# ---------------------------------------------------------------------------------------------


class RobotSpec(_Model):
    """The robot model: a builtin or an MJCF/URDF file, the controlled joints and their limits."""

    builtin: Literal[BUILTINS] | None = Field(  # type: ignore[valid-type]
        default=None, description=f"A packaged robot: one of {', '.join(BUILTINS)} (`qpkin robots`)."
    )
    model: str | None = Field(
        default=None,
        min_length=1,
        description="Path of an MJCF (.xml) or URDF (.urdf) file, relative to this YAML file.",
    )
    joints: list[Name] | None = Field(
        default=None,
        min_length=1,
        description="The controlled joints (a subset of the model's hinge/slide joints, in "
        "this order; not a coupling's follower). Default: every 1-DoF joint that follows no "
        "other. Limits the file gives for other joints are ignored; the others stay at their "
        "reference position.",
    )
    velocity_limits: dict[str, Annotated[float, Field(gt=0, le=1000)]] = Field(
        default_factory=dict,
        description="Joint velocity limits in rad/s (> 0) by joint name; they override the "
        "model's (URDF <limit velocity>, MJCF numeric qpkin/v_max/<joint>).",
    )
    default_v_max: float = Field(
        default=DEFAULT_V_MAX,
        gt=0,
        le=1000,
        description="Velocity limit in rad/s (> 0) for a joint that has none in the model or "
        "in velocity_limits.",
    )
    package_dirs: list[Annotated[str, Field(min_length=1)]] = Field(
        default_factory=list,
        description="Folders searched first for `package://NAME/...` mesh URIs of a URDF "
        "(relative to this YAML file); then ROS_PACKAGE_PATH, AMENT_PREFIX_PATH and the URDF's "
        "own ancestors.",
    )
    home: JointValues | None = Field(
        default=None,
        description="The home pose in rad (m for slide joints), inside the joint ranges: a "
        "list (one per controlled joint) or a mapping joint → value (the others at the "
        "default). Default: the model's `home` keyframe, else the zero pose clipped into the "
        "ranges and moved off each limit (by the joint_position margin, at least 0.05).",
    )
    q0: JointValues | None = Field(
        default=None,
        description="Initial joint positions in rad for `qpkin run` and for filling partial "
        "initial targets: a list (one per controlled joint) or a mapping joint → rad (the "
        "other joints at home). Default: robot.home.",
    )

    @model_validator(mode="after")
    def _one_source(self) -> RobotSpec:
        if (self.builtin is None) == (self.model is None):
            raise ValueError("give exactly one of builtin (a packaged robot) or model (a file)")
        return self


class ControllerSpec(_Model):
    """The control tick."""

    dt: float = Field(
        default=_CTRL["dt"].default, gt=0, le=1.0, description="Control period Δt in s (0 < dt ≤ 1)."
    )
    solver: str = Field(
        default=_CTRL["solver"].default,
        min_length=1,
        description="QP solver backend: one of `qpkin solvers` (e.g. daqp, proxqp, osqp, "
        "quadprog, qpsolvers:<name>).",
    )
    damping: float = Field(
        default=_CTRL["damping"].default,
        ge=0,
        le=1e3,
        description="Regularisation λ (0 to 1e3, dimensionless): every level adds λ‖θ̇‖² "
        "(θ̇ in rad/s) to its cost; 1e-6 keeps redundant levels well posed.",
    )
    integrate_from: Literal["measured", "reference"] = Field(
        default=_CTRL["integrate_from"].default,
        description="measured: q_next = θ_measured + θ̇ Δt (closed loop); reference: "
        "q_next = θ_ref + θ̇ Δt (for robots that take positions only).",
    )
    singular_threshold: float = Field(
        default=_CTRL["singular_threshold"].default,
        ge=0,
        description="Smallest singular value (≥ 0; m/rad or 1) of a top-level Cartesian "
        "Jacobian below which the status is near_singular; 0 disables the check.",
    )
    null_space_fade: bool = Field(
        default=_CTRL["null_space_fade"].default,
        description="Lower levels do not gain the directions a singularity of the levels above "
        "frees, and fade out near it (docs/derivations.md §9); false: the plain null space.",
    )
    stall_after: float = Field(
        default=_CTRL["stall_after"].default,
        ge=0,
        le=60.0,
        description="Seconds (0 to 60) a Cartesian task must make no progress (achieve less than "
        "half the velocity it asks for) before the command reports it stalled; 0: at once.",
    )

    @field_validator("solver")
    @classmethod
    def _installed(cls, v: str) -> str:
        from ..solvers import available, is_available

        if not is_available(v):  # imports only this backend's library (qpkin.solvers.registry)
            names = available()
            raise ValueError(f"solver {v!r} is not available; installed: {', '.join(names)}")
        return v


# ---------------------------------------------------------------------------------------------
# tasks
# ---------------------------------------------------------------------------------------------


class TaskSpecBase(_Model):
    """The fields every task kind has; the kind's own come from its class (qpkin.config.kinds)."""

    kind: str = Field(description="The task kind (`qpkin schema` lists them).")
    name: Name = Field(description="Unique task name (used by set_target and in reports).")
    gain: Gain = 1.0
    weight: Weight = 1.0
    priority: Priority = 0
    mask: MaskField = None


class PoseTarget(_Rotation):
    """An initial pose target. A part that is left out is taken from the frame at robot.q0."""

    position: Vec3 | None = Field(default=None, description="Target position (x, y, z) in m.")
    twist: Twist | None = Field(
        default=None,
        description="Feedforward twist (v in m/s, ω in rad/s) in the task's twist_frame.",
    )


class PositionTarget(_Model):
    """An initial position target (world coordinates)."""

    position: Vec3 | None = Field(default=None, description="Target position (x, y, z) in m, world.")
    velocity: Vec3 | None = Field(default=None, description="Feedforward velocity in m/s, world.")


class OrientationTarget(_Rotation):
    """An initial orientation target."""

    angular_velocity: Vec3 | None = Field(
        default=None, description="Feedforward angular velocity ω_d in rad/s, world."
    )


class PostureTarget(_Model):
    """An initial posture target."""

    q: JointValues | None = Field(
        default=None,
        description="Target joint positions in rad: a list (one per task joint) or a mapping "
        "joint → rad (the other task joints at robot.q0).",
    )
    qdot: JointValues | None = Field(
        default=None, description="Feedforward joint velocities in rad/s (list or mapping, default 0)."
    )


# ---------------------------------------------------------------------------------------------
# trajectory (for qpkin run)
# ---------------------------------------------------------------------------------------------


class _TrajectorySpec(_Model):
    task: Name = Field(description="The name of the task this trajectory drives.")
    feedforward: bool = Field(
        default=True,
        description="Send the analytic derivative (twist / velocity) as feedforward; false "
        "sends only the pose and leaves the error to the gain K.",
    )


class HoldTrajectorySpec(_TrajectorySpec):
    """Hold the start pose."""

    kind: Literal["hold"] = Field(description="hold: the pose at the start of the run.")


class MinJerkTrajectorySpec(_TrajectorySpec, _Rotation):
    """Minimum-jerk point to point from the start pose to a goal (exactly one of position/offset).

    ``quaternion``/``rpy`` set the goal rotation (default: the start rotation).
    """

    kind: Literal["min_jerk"] = Field(description="min_jerk: point to point, zero end velocity.")
    duration: float = Field(gt=0, le=3600, description="Motion time T in s (> 0).")
    t0: float = Field(default=0.0, ge=0, description="Start time of the motion in s (≥ 0).")
    position: Vec3 | None = Field(default=None, description="Goal position in m, world.")
    offset: Vec3 | None = Field(default=None, description="Goal displacement from the start in m, world.")

    @model_validator(mode="after")
    def _one_goal(self) -> MinJerkTrajectorySpec:
        if (self.position is None) == (self.offset is None):
            raise ValueError("give exactly one of position (m, world) or offset (m, world)")
        return self


class CircleTrajectorySpec(_TrajectorySpec):
    """The frame origin on a circle (speed 2π·radius/period), orientation held."""

    kind: Literal["circle"] = Field(description="circle: constant speed, orientation held.")
    radius: float = Field(gt=0, le=10, description="Radius in m (> 0).")
    period: float = Field(gt=0, le=3600, description="Time of one revolution in s (> 0).")
    axis: Literal["x", "y", "z"] = Field(
        default="z", description="World axis normal to the circle's plane (counter-clockwise about it)."
    )
    center: Vec3 | None = Field(
        default=None, description="Centre in m, world. Default: the circle passes through the start."
    )


class FigureEightTrajectorySpec(_TrajectorySpec):
    """A figure eight (±amplitude along e1, ±amplitude/2 along e2), orientation held."""

    kind: Literal["figure_eight"] = Field(description="figure_eight: a 1:2 Lissajous figure.")
    amplitude: float = Field(gt=0, le=10, description="Half-width along e1 in m (> 0).")
    period: float = Field(gt=0, le=3600, description="Time of one figure in s (> 0).")
    axis: Literal["x", "y", "z"] = Field(default="z", description="World axis normal to the plane.")
    center: Vec3 | None = Field(
        default=None, description="Crossing point in m, world. Default: the start position."
    )


class WaypointSpec(_Rotation):
    """One timed waypoint."""

    t: float = Field(ge=0, description="Time in s (≥ 0, strictly increasing).")
    position: Vec3 = Field(description="Position in m, world.")


class WaypointsTrajectorySpec(_TrajectorySpec):
    """A C² spline through timed waypoints (inline ``points`` or a CSV ``path``)."""

    kind: Literal["waypoints"] = Field(description="waypoints: a cubic spline through points.")
    path: str | None = Field(
        default=None,
        min_length=1,
        description="CSV file (header t,x,y,z,qw,qx,qy,qz; s, m, unit quaternion), relative "
        "to this YAML file.",
    )
    points: list[WaypointSpec] | None = Field(
        default=None,
        min_length=2,
        description="Inline waypoints (≥ 2). A point without rotation keeps the start rotation.",
    )

    @model_validator(mode="after")
    def _one_source(self) -> WaypointsTrajectorySpec:
        if (self.path is None) == (self.points is None):
            raise ValueError("give exactly one of path (a CSV file) or points (inline)")
        return self


class MinJerkSequenceTrajectorySpec(_TrajectorySpec):
    """Minimum-jerk segments through a list of offsets: stops at every corner (e.g. a square)."""

    kind: Literal["min_jerk_sequence"] = Field(
        description="min_jerk_sequence: straight segments, zero velocity at each corner."
    )
    offsets: list[Vec3] = Field(
        min_length=1,
        description="Corner positions relative to the start position, m, world (≥ 1). The "
        "path goes start → offsets[0] → offsets[1] → …; orientation is held.",
    )
    segment_duration: float = Field(gt=0, le=3600, description="Time of each segment in s (> 0).")
    dwell: float = Field(default=0.0, ge=0, le=3600, description="Pause at each corner in s (≥ 0).")
    repeat: bool = Field(default=False, description="Start over at the first corner after the last one.")


class JointSineTrajectorySpec(_TrajectorySpec):
    """For a posture task: θ_d,j(t) = θ0_j + A_j sin(2π t / period) on the listed joints."""

    kind: Literal["joint_sine"] = Field(description="joint_sine: a posture target that oscillates.")
    joints: list[Name] = Field(min_length=1, description="The oscillating joints (task joints).")
    amplitude: PerAxisPositive = Field(
        description="Amplitude A in rad (> 0), a scalar or one per listed joint."
    )
    period: float = Field(gt=0, le=3600, description="Period in s (> 0).")


class MultiTaskTrajectorySpec(_Model):
    """Several tasks driven at once from one CSV file: a time column and one column group per task."""

    kind: Literal["multi_task"] = Field(
        description="multi_task: header t,<task>.<key>,...; frame: x y z qw qx qy qz, position: "
        "x y z, orientation: qw qx qy qz, posture: one column per joint (docs/batch.md)."
    )
    path: str = Field(
        min_length=1, description="CSV file (s, m, unit quaternion, rad), relative to this YAML."
    )
    feedforward: bool = Field(
        default=True,
        description="Send the splines' analytic derivatives as feedforward; false sends only the targets.",
    )


TrajectorySpec = Annotated[
    HoldTrajectorySpec
    | MinJerkTrajectorySpec
    | CircleTrajectorySpec
    | FigureEightTrajectorySpec
    | WaypointsTrajectorySpec
    | MinJerkSequenceTrajectorySpec
    | JointSineTrajectorySpec
    | MultiTaskTrajectorySpec,
    Field(discriminator="kind"),
]
#: Trajectory kinds for Cartesian tasks, and for posture tasks.
CARTESIAN_TRAJECTORY_KINDS = (
    "hold",
    "min_jerk",
    "circle",
    "figure_eight",
    "waypoints",
    "min_jerk_sequence",
)
JOINT_TRAJECTORY_KINDS = ("joint_sine",)
#: Trajectory kinds that drive several tasks.
MULTI_TASK_TRAJECTORY_KINDS = ("multi_task",)

# ---------------------------------------------------------------------------------------------
# obstacles
# ---------------------------------------------------------------------------------------------

class TwistMotionSpec(_Model):
    """The obstacle moves at a constant world-aligned twist from t0 for a duration.

    Its origin moves at ``twist[:3]`` and it turns at ``twist[3:]``, both in world coordinates:
    p(t) = p0 + v τ, R(t) = exp([ω] τ) R0 with τ = clip(t − t0, 0, duration); before t0 and
    after t0 + duration it is at rest.
    """

    kind: Literal["twist"] = Field(description="twist: a constant velocity over a time window.")
    twist: Twist = Field(
        description="(vx, vy, vz) in m/s of the obstacle's origin and (wx, wy, wz) in rad/s, world."
    )
    t0: float = Field(default=0.0, ge=0, le=86400, description="Start of the motion in s (≥ 0).")
    duration: float | None = Field(
        default=None, gt=0, le=86400, description="Length of the motion in s (> 0). Default: forever."
    )


class WaypointsMotionSpec(_Model):
    """The obstacle follows a C² spline from its pose at t = 0 through timed waypoints, then
    holds the last one (the twist is the spline's analytic derivative)."""

    kind: Literal["waypoints"] = Field(description="waypoints: a cubic spline through timed points.")
    points: list[WaypointSpec] = Field(
        min_length=1,
        description="Waypoints after t = 0 (≥ 1, times strictly increasing, position in m, world); "
        "a point without rotation keeps the obstacle's rotation.",
    )


ObstacleMotionSpec = Annotated[TwistMotionSpec | WaypointsMotionSpec, Field(discriminator="kind")]
#: The motion kinds of an obstacle in a `qpkin run`.
OBSTACLE_MOTION_KINDS = ("twist", "waypoints")


class ObstacleSpec(_Rotation):
    """An obstacle the collision limit keeps the robot away from (``qpkin.Obstacle``).

    Its pose is ``position`` and ``quaternion`` or ``rpy`` (default: the world's axes). In a
    `qpkin run` an optional ``motion`` moves it; through the service a commander moves it
    (docs/service.md, "Obstacles"), and ``max_age_s`` is the staleness rule there.
    """

    name: Name = Field(description="Unique obstacle name (collision limits and updates name it).")
    shape: Literal[tuple(SHAPES)] = Field(  # type: ignore[valid-type]
        description="sphere, capsule, cylinder, box or plane (MuJoCo's geom types)."
    )
    size: list[float] = Field(
        description="MuJoCo's size convention, m (> 0; plane half-sizes may be 0 = infinite): "
        "sphere [radius]; capsule and cylinder [radius, half-length along z]; box [hx, hy, hz]; "
        "plane [hx, hy] or [hx, hy, grid spacing] (its free side is +z)."
    )
    position: Vec3 = Field(description="Position (x, y, z) of the obstacle's origin in m, world.")
    motion: ObstacleMotionSpec | None = Field(
        default=None, description="For `qpkin run`: how the obstacle moves. Default: it stays."
    )
    max_age_s: float | None = Field(
        default=None,
        gt=0,
        le=3600,
        description="For `qpkin serve`: an obstacle whose last update is older than this (s, > 0) "
        "stops the robot (decelerating, status stale_target). Default: never stale (a fixture).",
    )

    @field_validator("size", mode="plain")
    @classmethod
    def _size_numbers(cls, v: Any) -> list[float]:
        if not isinstance(v, list) or not 1 <= len(v) <= 3:
            raise ValueError(f"must be a list of 1 to 3 numbers (m), got {v!r}")
        return _finite_list(v)  # the count and the signs per shape: qpkin.Obstacle


# ---------------------------------------------------------------------------------------------
# plant, run, service
# ---------------------------------------------------------------------------------------------


class IdealPlantSpec(_Model):
    """θ integrates the commanded θ̇ exactly."""

    kind: Literal["ideal"] = Field(description="ideal: θ_{k+1} = θ_k + θ̇ Δt.")


class MujocoPlantSpec(_Model):
    """The arm simulated by MuJoCo physics, with joint servos tracking the command (qpkin.run.sim)."""

    kind: Literal["mujoco"] = Field(description="mujoco: rigid-body dynamics with joint servos.")
    servo: Literal["auto", "position", "velocity"] = Field(
        default="auto",
        description="position: τ = kp(q_cmd − q) − kv q̇ (tracks q_next); velocity: "
        "τ = kv(q̇_cmd − q̇) (tracks qdot); auto: velocity when controller.integrate_from is "
        "measured, position when it is reference (docs/plant.md explains why).",
    )
    kp: PerAxisPositive | None = Field(
        default=None,
        description="Position gain in N·m/rad (> 0), scalar or per joint; position servo only. "
        "Default: bandwidth² × the joint's inertia at q0.",
    )
    kv: PerAxisPositive | None = Field(
        default=None,
        description="Velocity gain in N·m·s/rad (> 0), scalar or per joint. Default: "
        "2 ζ bandwidth × inertia (position servo), bandwidth × inertia (velocity servo).",
    )
    bandwidth: float = Field(
        default=_PLANT["bandwidth"].default,
        gt=0,
        le=1e5,
        description="Servo natural frequency ω_n in rad/s (> 0) used for the default gains.",
    )
    damping_ratio: float = Field(
        default=_PLANT["damping_ratio"].default,
        gt=0,
        le=100,
        description="Servo damping ratio ζ (> 0) used for the default kv.",
    )
    velocity_feedforward: bool = Field(
        default=_PLANT["velocity_feedforward"].default,
        description="Position servo: also track q̇_cmd (τ = kp(q_cmd − q) + kv(q̇_cmd − q̇)).",
    )
    timestep: float = Field(
        default=_PLANT["timestep"].default,
        gt=0,
        le=0.1,
        description="Physics timestep in s (> 0, ≤ controller.dt; round(dt/timestep) physics "
        "steps per tick).",
    )
    gravity_compensation: bool = Field(
        default=_PLANT["gravity_compensation"].default,
        description="Cancel gravity with a passive force (as the robot's own servo does).",
    )
    contacts: bool = Field(
        default=_PLANT["contacts"].default, description="Simulate contacts (the controller ignores them)."
    )


PlantSpec = Annotated[IdealPlantSpec | MujocoPlantSpec, Field(discriminator="kind")]


class RunSpec(_Model):
    """Defaults for `qpkin run` (the command line overrides them)."""

    duration: float = Field(default=10.0, gt=0, le=86400, description="Length of the run in s (> 0).")


class ServiceSpec(_Model):
    """Settings of the gRPC service (`qpkin serve`)."""

    target_timeout_s: float = Field(
        default=_SVC.target_timeout_s,
        gt=0,
        le=3600,
        description="A target older than this (s, > 0) makes the tick stale_target.",
    )
    state_timeout_s: float = Field(
        default=_SVC.state_timeout_s,
        gt=0,
        le=3600,
        description="A measured state older than this (s, > 0) makes the tick stale_state.",
    )
    telemetry_decimation: int = Field(
        default=_SVC.telemetry_decimation,
        ge=1,
        le=100000,
        description="Publish telemetry every N ticks (N ≥ 1).",
    )


def config_hash(text: str) -> str:
    """sha256 hex digest of the configuration text (UTF-8)."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


class ConfigBase(_Model):
    """The sections of a qpkin task stack: the robot, the controller, its tasks and limits, and
    a run.

    ``tasks`` and ``limits`` hold the models of the registered kinds in
    :class:`qpkin.config.QpkinConfig` (:func:`qpkin.config.schema.config_model`), which adds the
    builders.
    """

    name: str | None = Field(default=None, description="A short name for reports.")
    description: str | None = Field(default=None, description="What this configuration does.")
    robot: RobotSpec = Field(description="The robot model and its joints.")
    controller: ControllerSpec = Field(
        default_factory=ControllerSpec, description="The control tick (dt, solver, ...)."
    )
    tasks: list[Any] = Field(min_length=1, description="The task stack (≥ 1 task).")
    limits: list[Any] = Field(
        default_factory=list, description="Limits on θ̇ (position, velocity, acceleration, ...)."
    )
    obstacles: list[ObstacleSpec] = Field(
        default_factory=list,
        description="Obstacles for the collision limits (name, shape, size, pose; a motion for `qpkin run`).",
    )
    trajectory: TrajectorySpec | None = Field(
        default=None,
        description="For `qpkin run`: a reference that drives one task (or, multi_task, several) over time.",
    )
    plant: PlantSpec = Field(
        default_factory=lambda: IdealPlantSpec(kind="ideal"),
        description="For `qpkin run`: what executes the command.",
    )
    run: RunSpec = Field(default_factory=RunSpec, description="For `qpkin run`: its defaults.")
    service: ServiceSpec = Field(
        default_factory=ServiceSpec, description="For `qpkin serve`: watchdog and telemetry."
    )

    _source: str = PrivateAttr("<string>")
    _base_dir: Path | None = PrivateAttr(None)
    _text: str | None = PrivateAttr(None)

    @property
    def source(self) -> str:
        """Where this configuration came from (a path or ``"<string>"``)."""
        return self._source

    @property
    def base_dir(self) -> Path:
        """The directory relative paths (robot.model, trajectory.path) are resolved against."""
        return self._base_dir if self._base_dir is not None else Path.cwd()

    @property
    def text(self) -> str | None:
        """The YAML text this configuration was loaded from, if any."""
        return self._text

    @property
    def hash(self) -> str | None:
        """sha256 hex of :attr:`text` (None when built without text)."""
        return None if self._text is None else config_hash(self._text)
