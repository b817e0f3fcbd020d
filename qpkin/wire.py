"""The wire format of the service, shared by the server and the client: protocol buffers ↔ numpy.

Imports neither the controller nor MuJoCo (rotations ↔ quaternions are :mod:`qpkin.se3`'s), so
:mod:`qpkin.client` stays light. The server side
(:mod:`qpkin.service.convert`) adds what needs a controller.

**Wire kinds.** Each task class names the ``TaskTarget`` oneof its targets travel as
(``Task.target_wire``, :mod:`qpkin.kinds`); the server announces it per task
(``TaskInfo.target_kind``, with ``target_keys``) and the client packs by it:

| wire kind     | ``set_target`` keys                                   | message            |
|---------------|-------------------------------------------------------|--------------------|
| frame         | ``pose`` (4×4), ``twist`` (6, (v, ω)), ``twist_frame`` | FrameTarget        |
| position      | ``position`` (3, m), ``velocity`` (3, m/s)            | PositionTarget     |
| orientation   | ``rotation`` (3×3), ``angular_velocity`` (3, rad/s)   | OrientationTarget  |
| posture       | ``q``, ``qdot`` (one per task joint)                  | PostureTarget      |
| values        | the task's own ``target_keys``, each a list of numbers | ValuesTarget       |

A user-defined task with ``target_wire = "values"`` travels without any change to qpkin: its
keys arrive as float64 arrays (a number is a 1-element list) and its ``set_target`` checks them.

Every check raises :class:`qpkin.InvalidInput` whose ``field`` is the path of the offending
proto field, e.g. ``q[3]``, ``targets[0].frame.pose.orientation``. Malformed means: NaN or Inf;
a wrong length; a quaternion with | ‖q‖ − 1 | > :data:`QUAT_TOL`; a missing part of a pose; an
unknown enum value or key; or a huge value, |x| > :data:`MAX_ABS` (m, rad, m/s, rad/s).

Conventions: quaternions are (w, x, y, z); a pose is position + quaternion; twists are
(linear, angular) in m/s and rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInput
from .proto.qpkin.v1 import controller_pb2 as pb
from .se3 import quaternion_to_rotation, rotation_to_quaternion
from .status import Status

Array = NDArray[np.float64]

#: Largest accepted magnitude of any position (m, rad) or velocity (m/s, rad/s) a client sends.
MAX_ABS = 1e3
#: Largest accepted | ‖q‖ − 1 | of a quaternion (it is then normalised).
QUAT_TOL = 1e-6
#: Most targets accepted in one message.
MAX_TARGETS = 64
#: Most numbers in one entry of a ValuesTarget.
MAX_VALUES = 1024
#: The TaskTarget oneofs, and the keys of the fixed ones.
WIRE_KEYS: dict[str, tuple[str, ...]] = {
    "frame": ("pose", "twist", "twist_frame"),
    "position": ("position", "velocity"),
    "orientation": ("rotation", "angular_velocity"),
    "posture": ("q", "qdot"),
    "values": (),
}
_EMPTY = np.zeros(0)
_ZERO3 = (0.0, 0.0, 0.0)
_HOMOGENEOUS_ROW = (0.0, 0.0, 0.0, 1.0)

STATUS_TO_PB: dict[Status, int] = {
    Status.OK: pb.STATUS_OK,
    Status.CONSTRAINED: pb.STATUS_CONSTRAINED,
    Status.NEAR_SINGULAR: pb.STATUS_NEAR_SINGULAR,
    Status.FALLBACK: pb.STATUS_FALLBACK,
    Status.STALE_TARGET: pb.STATUS_STALE_TARGET,
    Status.STALE_STATE: pb.STATUS_STALE_STATE,
    Status.INVALID_INPUT: pb.STATUS_INVALID_INPUT,
}
PB_TO_STATUS: dict[int, Status] = {v: k for k, v in STATUS_TO_PB.items()}


# ---------------------------------------------------------------------- numbers
def _check_finite_bounded(arr: Array, field: str, bound: float) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidInput(f"{field}[{i}]" if arr.ndim else field, f"is {arr.flat[i]!r} (NaN or Inf)")
    big = np.abs(arr) > bound
    if big.any():
        i = int(np.flatnonzero(big)[0])
        raise InvalidInput(
            f"{field}[{i}]" if arr.ndim else field,
            f"|{float(arr.flat[i]):.6g}| exceeds the largest accepted value {bound:g}",
        )


def array(values: Sequence[float], n: int, field: str, bound: float = MAX_ABS) -> Array:
    """A repeated double field as a finite length-``n`` vector with |x| ≤ ``bound``."""
    vals = list(values)
    if len(vals) != n:
        raise InvalidInput(field, f"expected {n} values, got {len(vals)}")
    arr = np.array(vals, dtype=np.float64)
    if not _within(vals, bound):
        _check_finite_bounded(arr, field, bound)
    return arr


def _within(vals: list[float], bound: float) -> bool:
    """True when every value is finite with |v| ≤ ``bound`` (the fast path of the tick).

    A finite sum rules out NaN and ±Inf (either makes it NaN or infinite; finite values within
    ``bound`` cannot overflow it), and then ``min``/``max`` are exact.
    """
    return not vals or (math.isfinite(sum(vals)) and min(vals) >= -bound and max(vals) <= bound)


def scalar(value: float, field: str, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A finite double in [lo, hi]."""
    if not math.isfinite(value):
        raise InvalidInput(field, f"is {value!r} (NaN or Inf)")
    if not lo <= value <= hi:
        raise InvalidInput(field, f"{value!r} is outside [{lo:g}, {hi:g}]")
    return float(value)


def vector3(msg: pb.Vector3, field: str, bound: float = MAX_ABS) -> Array:
    """A Vector3 as a finite (3,) array with |x| ≤ bound."""
    return np.array(_xyz(msg, field, bound), dtype=np.float64)


def _xyz(msg: pb.Vector3, field: str, bound: float = MAX_ABS) -> tuple[float, float, float]:
    """The checked components of a Vector3 (:func:`vector3`)."""
    x, y, z = xyz = (msg.x, msg.y, msg.z)
    if not (-bound <= x <= bound and -bound <= y <= bound and -bound <= z <= bound):  # NaN fails
        for axis, c in zip("xyz", xyz, strict=True):
            if not math.isfinite(c):
                raise InvalidInput(f"{field}.{axis}", f"is {c!r} (NaN or Inf)")
            if abs(c) > bound:
                raise InvalidInput(
                    f"{field}.{axis}", f"|{c:.6g}| exceeds the largest accepted value {bound:g}"
                )
    return xyz


def quaternion(msg: pb.Quaternion, field: str) -> Array:
    """A unit quaternion (w, x, y, z), checked to :data:`QUAT_TOL` and then normalised."""
    w, x, y, z = msg.w, msg.x, msg.y, msg.z
    norm = math.sqrt(w * w + x * x + y * y + z * z)  # NaN/Inf-propagating
    if not math.isfinite(norm):
        for name, c in zip("wxyz", (w, x, y, z), strict=True):
            if not math.isfinite(c):
                raise InvalidInput(f"{field}.{name}", f"is {c!r} (NaN or Inf)")
        raise InvalidInput(field, f"not a unit quaternion: norm overflows (must be 1 within {QUAT_TOL:g})")
    if not abs(norm - 1.0) <= QUAT_TOL:
        raise InvalidInput(
            field, f"not a unit quaternion: norm {norm:.9g} (must be 1 within {QUAT_TOL:g})"
        )
    return np.array((w / norm, x / norm, y / norm, z / norm))


def quat_to_matrix(qv: Array) -> Array:
    """3×3 rotation of a unit quaternion (w, x, y, z) (:func:`qpkin.se3.quaternion_to_rotation`)."""
    return quaternion_to_rotation(qv)


def matrix_to_quat(R: Any) -> Array:
    """Unit quaternion (w, x, y, z) with w ≥ 0 of a rotation matrix
    (:func:`qpkin.se3.rotation_to_quaternion`)."""
    return rotation_to_quaternion(R)


def pose_matrix(msg: pb.Pose, field: str) -> Array:
    """A Pose (both parts required) as a 4×4 homogeneous transform."""
    if not msg.HasField("position"):
        raise InvalidInput(f"{field}.position", "missing (a pose needs a position and an orientation)")
    if not msg.HasField("orientation"):
        raise InvalidInput(f"{field}.orientation", "missing (a pose needs a position and an orientation)")
    p = _xyz(msg.position, f"{field}.position")
    R = quat_to_matrix(quaternion(msg.orientation, f"{field}.orientation"))
    T = np.empty((4, 4))
    T[:3, :3] = R
    T[:3, 3] = p
    T[3] = _HOMOGENEOUS_ROW
    return T


def as_array(values: Sequence[float]) -> Array:
    """A repeated double field as a float64 array."""
    return np.array(list(values), dtype=np.float64) if len(values) else _EMPTY.copy()


def errors_from_proto(msgs: Iterable[pb.TaskError]) -> dict[str, Array]:
    """Per-task error vectors of a reply."""
    return {m.task: np.array(list(m.error), dtype=np.float64) for m in msgs}


# ---------------------------------------------------------------------- targets: wire → kwargs
def _twist(msg: pb.Twist, field: str, allow_frame: bool) -> tuple[Array, str | None]:
    lin = _xyz(msg.linear, f"{field}.linear") if msg.HasField("linear") else _ZERO3
    ang = _xyz(msg.angular, f"{field}.angular") if msg.HasField("angular") else _ZERO3
    frame: str | None = None
    if msg.frame == pb.TWIST_FRAME_WORLD:
        frame = "world"
    elif msg.frame == pb.TWIST_FRAME_BODY:
        frame = "body"
    elif msg.frame != pb.TWIST_FRAME_UNSPECIFIED:
        raise InvalidInput(f"{field}.frame", f"unknown TwistFrame value {msg.frame}")
    if frame is not None and not allow_frame:
        raise InvalidInput(f"{field}.frame", "this task takes no twist frame")
    return np.array(lin + ang, dtype=np.float64), frame


def target_kwargs(msg: pb.TaskTarget, keys: Sequence[str], dim: int, field: str) -> dict[str, Any]:
    """The ``set_target`` keyword arguments of the oneof set in ``msg``, checked.

    ``keys`` are the task's target keys (a frame twist frame is accepted only when they include
    ``twist_frame``; a values entry only when its key is one of them), ``dim`` its number of
    axes (the length of posture vectors). ``field`` is the path of ``msg``.
    """
    kind = msg.WhichOneof("target")
    kw: dict[str, Any] = {}
    f = f"{field}.{kind}"
    if kind == "frame":
        fr = msg.frame
        if fr.HasField("pose"):
            kw["pose"] = pose_matrix(fr.pose, f"{f}.pose")
        if fr.HasField("twist"):
            V, tf = _twist(fr.twist, f"{f}.twist", allow_frame="twist_frame" in keys)
            kw["twist"] = V
            if tf is not None:
                kw["twist_frame"] = tf
    elif kind == "position":
        pm = msg.position
        if pm.HasField("position"):
            kw["position"] = vector3(pm.position, f"{f}.position")
        if pm.HasField("velocity"):
            kw["velocity"] = vector3(pm.velocity, f"{f}.velocity")
    elif kind == "orientation":
        om = msg.orientation
        if om.HasField("rotation"):
            kw["rotation"] = quat_to_matrix(quaternion(om.rotation, f"{f}.rotation"))
        if om.HasField("angular_velocity"):
            kw["angular_velocity"] = vector3(om.angular_velocity, f"{f}.angular_velocity")
    elif kind == "posture":
        ps = msg.posture
        if len(ps.q):
            kw["q"] = array(ps.q, dim, f"{f}.q")
        if len(ps.qdot):
            kw["qdot"] = array(ps.qdot, dim, f"{f}.qdot")
    elif kind == "values":
        for i, entry in enumerate(msg.values.entries):
            at = f"{f}.entries[{i}]"
            if entry.key not in keys:
                raise InvalidInput(f"{at}.key", f"unknown key {entry.key!r}; keys: {', '.join(keys)}")
            if entry.key in kw:
                raise InvalidInput(f"{at}.key", f"key {entry.key!r} given twice")
            n = len(entry.values)
            if not 1 <= n <= MAX_VALUES:
                raise InvalidInput(f"{at}.values", f"expected 1 to {MAX_VALUES} values, got {n}")
            kw[entry.key] = array(entry.values, n, f"{at}.values")
    return kw


# ---------------------------------------------------------------------- targets: kwargs → wire
def _vec3_msg(v: Any) -> pb.Vector3:
    out = pb.Vector3()
    _set_vec3(out, v)
    return out


def _quat_msg(R: Any) -> pb.Quaternion:
    out = pb.Quaternion()
    _set_quat(out, R)
    return out


def _set_vec3(dst: pb.Vector3, v: Any) -> None:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,):
        raise InvalidInput("vector", f"expected 3 values, got {a.shape[0]}")
    dst.x, dst.y, dst.z = a.tolist()


def _set_quat(dst: pb.Quaternion, R: Any) -> None:
    dst.w, dst.x, dst.y, dst.z = matrix_to_quat(R).tolist()


_TWIST_FRAMES = {"world": pb.TWIST_FRAME_WORLD, "body": pb.TWIST_FRAME_BODY}


def target_to_proto(
    task: str, kind: str, target: Mapping[str, Any], keys: Sequence[str] | None = None
) -> pb.TaskTarget:
    """Pack ``Controller.set_target`` keyword arguments into a TaskTarget of wire kind ``kind``.

    ``keys``: the task's target keys (as the server announced them); default: the wire kind's
    (every key is accepted for ``values`` then). Values are not validated here (the server
    does that); unknown keys raise InvalidInput.
    """
    if kind not in WIRE_KEYS:
        raise InvalidInput(f"{task}", f"task kind {kind!r} takes no target")
    allowed = tuple(keys) if keys is not None else WIRE_KEYS[kind]
    extra = [k for k in target if k not in allowed] if (allowed or kind != "values") else []
    if extra:
        raise InvalidInput(f"{task}.{extra[0]}", f"unknown target field; takes {', '.join(allowed)}")
    out = pb.TaskTarget(task=task)
    if kind == "frame":  # filled in place: nested constructors copy every submessage
        fr = out.frame
        fr.SetInParent()
        if "pose" in target:
            T = np.asarray(target["pose"], dtype=np.float64)
            _set_vec3(fr.pose.position, T[:3, 3])
            _set_quat(fr.pose.orientation, T[:3, :3])
        if "twist" in target or "twist_frame" in target:
            fr.twist.SetInParent()
            if "twist" in target:
                V = np.asarray(target["twist"], dtype=np.float64).reshape(-1)
                _set_vec3(fr.twist.linear, V[:3])
                _set_vec3(fr.twist.angular, V[3:])
            tf = target.get("twist_frame")
            if tf is not None:
                if tf not in _TWIST_FRAMES:
                    raise InvalidInput(f"{task}.twist_frame", f"must be 'world' or 'body', got {tf!r}")
                fr.twist.frame = _TWIST_FRAMES[tf]
    elif kind == "position":
        out.position.SetInParent()
        if "position" in target:
            _set_vec3(out.position.position, target["position"])
        if "velocity" in target:
            _set_vec3(out.position.velocity, target["velocity"])
    elif kind == "orientation":
        out.orientation.SetInParent()
        if "rotation" in target:
            _set_quat(out.orientation.rotation, target["rotation"])
        if "angular_velocity" in target:
            _set_vec3(out.orientation.angular_velocity, target["angular_velocity"])
    elif kind == "posture":
        out.posture.SetInParent()
        if "q" in target:
            out.posture.q.extend(np.asarray(target["q"], dtype=np.float64).reshape(-1).tolist())
        if "qdot" in target:
            out.posture.qdot.extend(np.asarray(target["qdot"], dtype=np.float64).reshape(-1).tolist())
    else:
        out.values.SetInParent()
        for key, v in target.items():
            try:
                vals = np.asarray(v, dtype=np.float64).reshape(-1).tolist()
            except (TypeError, ValueError):
                raise InvalidInput(f"{task}.{key}", f"not numeric: {v!r}") from None
            out.values.entries.add(key=key, values=vals)
    return out


# ---------------------------------------------------------------------- obstacles
#: Most obstacle updates accepted in one message.
MAX_OBSTACLES = 64
#: The ``twist_frame`` of an obstacle update (``Controller.set_obstacle``) ↔ TwistFrame: "local"
#: is the obstacle's own axes (BODY on the wire).
OBSTACLE_TWIST_FRAMES = {"world": pb.TWIST_FRAME_WORLD, "local": pb.TWIST_FRAME_BODY}


def obstacle_kwargs(msg: pb.ObstacleUpdate, field: str) -> dict[str, Any]:
    """The ``Controller.set_obstacle`` keyword arguments of one ObstacleUpdate, checked.

    ``pose`` (4×4, when the pose is set), ``twist`` (6, (v, ω) in m/s, rad/s) and
    ``twist_frame`` (``"world"`` when the frame is UNSPECIFIED or WORLD, ``"local"`` for BODY:
    the obstacle's own axes), when the twist is set. The name is not checked here (the server
    knows the obstacles).
    """
    kw: dict[str, Any] = {}
    if msg.HasField("pose"):
        kw["pose"] = pose_matrix(msg.pose, f"{field}.pose")
    if msg.HasField("twist"):
        V, frame = _twist(msg.twist, f"{field}.twist", allow_frame=True)
        kw["twist"] = V
        kw["twist_frame"] = "local" if frame == "body" else "world"
    return kw


def _pose_msg(T: Any, field: str) -> pb.Pose:
    """A 4×4 pose as a Pose message (the shape is checked; the values are the server's)."""
    try:
        M = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInput(field, f"not numeric: {T!r}") from None
    if M.shape != (4, 4):
        raise InvalidInput(field, f"expected a 4×4 homogeneous transform, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise InvalidInput(field, "has NaN or Inf entries")
    return pb.Pose(position=_vec3_msg(M[:3, 3]), orientation=_quat_msg(M[:3, :3]))


def obstacle_to_proto(
    name: str, pose: Any = None, twist: Any = None, twist_frame: str | None = None
) -> pb.ObstacleUpdate:
    """Pack ``Controller.set_obstacle(name, pose=, twist=, twist_frame=)`` into an
    ObstacleUpdate. Shapes are checked here (pose 4×4 and finite, twist 6 values, twist_frame
    ``"world"`` or ``"local"``: InvalidInput naming ``obstacles.<name>.<key>``); the values
    (unit rotation, bounds) by the server."""
    at = f"obstacles.{name}"
    out = pb.ObstacleUpdate(name=name)
    if pose is not None:
        out.pose.CopyFrom(_pose_msg(pose, f"{at}.pose"))
    if twist_frame is not None and twist_frame not in OBSTACLE_TWIST_FRAMES:
        raise InvalidInput(f"{at}.twist_frame", f"must be 'world' or 'local', got {twist_frame!r}")
    if twist is not None:
        try:
            V = np.asarray(twist, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidInput(f"{at}.twist", f"not numeric: {twist!r}") from None
        if V.shape != (6,):
            raise InvalidInput(f"{at}.twist", f"expected 6 values (vx, vy, vz, wx, wy, wz), got {V.size}")
        out.twist.SetInParent()  # a zero twist is still sent (it stops the obstacle)
        _set_vec3(out.twist.linear, V[:3])
        _set_vec3(out.twist.angular, V[3:])
        out.twist.frame = OBSTACLE_TWIST_FRAMES[twist_frame or "world"]
    elif twist_frame is not None:
        raise InvalidInput(f"{at}.twist_frame", "given without a twist")
    return out


def distances_from_proto(msgs: Iterable[pb.PairDistance]) -> dict[str, float]:
    """``"geomA|geomB"`` → distance (m) of a reply or a telemetry frame."""
    return {m.pair: float(m.distance) for m in msgs}


def pose_to_proto(T: Any) -> pb.Pose:
    """A finite 4×4 pose as a Pose message."""
    return _pose_msg(T, "pose")


def vector3_to_proto(v: Any) -> pb.Vector3:
    """A 3-vector as a Vector3 message."""
    return _vec3_msg(v)
