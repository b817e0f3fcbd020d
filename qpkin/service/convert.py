"""Protocol buffers ↔ numpy, and the validation of everything a client sends.

Every check raises :class:`qpkin.InvalidInput` whose ``field`` is the path of the offending
proto field, e.g. ``q[3]``, ``targets[0].frame.pose.orientation`` or ``targets[1].task``. The
server turns it into a reply with status INVALID_INPUT and a hold; nothing of the message is
applied.

Malformed means: NaN or Inf; a wrong length; an unknown task or a target kind the task does
not take; a quaternion with | ‖q‖ − 1 | > :data:`QUAT_TOL`; a missing part of a pose; an
unknown enum value; or a huge value, |x| > :data:`MAX_ABS` (m, rad, m/s, rad/s).

Conventions: quaternions are (w, x, y, z); a pose is position + quaternion; twists are
(linear, angular) in m/s and rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..controller import Controller
from ..errors import InvalidInput, UnknownTask
from ..proto.qpkin.v1 import controller_pb2 as pb
from ..status import Status
from ..tasks import FrameTask, OrientationTask, PositionTask, PostureTask, RelativeFrameTask, Task

if TYPE_CHECKING:
    from .session import Session, Snapshot, TickResult

Array = NDArray[np.float64]

#: Largest accepted magnitude of any position (m, rad) or velocity (m/s, rad/s) a client sends.
MAX_ABS = 1e3
#: Largest accepted | ‖q‖ − 1 | of a quaternion (it is then normalised).
QUAT_TOL = 1e-6
#: Most targets accepted in one message.
MAX_TARGETS = 64
_EMPTY = np.zeros(0)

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


@dataclass(frozen=True)
class TargetUpdate:
    """A validated target: ``Controller.set_target(task, **kwargs)`` accepts it as is."""

    task: str
    kwargs: Mapping[str, Any]


@dataclass(frozen=True)
class ControlInput:
    """One validated ControlRequest. ``error`` is set when it was malformed (``q`` is then the
    measured q if that part was valid, else None)."""

    seq: int
    timestamp_s: float
    q: Array | None
    qdot: Array | None
    targets: tuple[TargetUpdate, ...]
    error: InvalidInput | None = None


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
    if not all(-bound <= v <= bound for v in vals):  # fast path; NaN fails every comparison
        _check_finite_bounded(arr, field, bound)
    return arr


def scalar(value: float, field: str, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A finite double in [lo, hi]."""
    if not math.isfinite(value):
        raise InvalidInput(field, f"is {value!r} (NaN or Inf)")
    if not lo <= value <= hi:
        raise InvalidInput(field, f"{value!r} is outside [{lo:g}, {hi:g}]")
    return float(value)


def vector3(msg: pb.Vector3, field: str, bound: float = MAX_ABS) -> Array:
    """A Vector3 as a finite (3,) array with |x| ≤ bound."""
    xyz = (msg.x, msg.y, msg.z)
    if not all(-bound <= c <= bound for c in xyz):
        for axis, c in zip("xyz", xyz, strict=True):
            if not math.isfinite(c):
                raise InvalidInput(f"{field}.{axis}", f"is {c!r} (NaN or Inf)")
            if abs(c) > bound:
                raise InvalidInput(
                    f"{field}.{axis}", f"|{c:.6g}| exceeds the largest accepted value {bound:g}"
                )
    return np.array(xyz, dtype=np.float64)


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
    """3×3 rotation of a unit quaternion (w, x, y, z) (MuJoCo's ``mju_quat2Mat``)."""
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.ascontiguousarray(qv, dtype=np.float64))
    return R.reshape(3, 3)


def matrix_to_quat(R: Any) -> Array:
    """Unit quaternion (w, x, y, z) with w ≥ 0 of a rotation matrix (MuJoCo's ``mju_mat2Quat``)."""
    qv = np.empty(4)
    mujoco.mju_mat2Quat(qv, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    if qv[0] < 0.0:
        np.negative(qv, out=qv)
    return qv


def pose_matrix(msg: pb.Pose, field: str) -> Array:
    """A Pose (both parts required) as a 4×4 homogeneous transform."""
    if not msg.HasField("position"):
        raise InvalidInput(f"{field}.position", "missing (a pose needs a position and an orientation)")
    if not msg.HasField("orientation"):
        raise InvalidInput(f"{field}.orientation", "missing (a pose needs a position and an orientation)")
    p = vector3(msg.position, f"{field}.position")
    R = quat_to_matrix(quaternion(msg.orientation, f"{field}.orientation"))
    T = np.zeros((4, 4))
    T[:3, :3] = R
    T[:3, 3] = p
    T[3, 3] = 1.0
    return T


# ---------------------------------------------------------------------- targets
_KIND_OF: tuple[tuple[type[Task], str], ...] = (
    (FrameTask, "frame"),
    (RelativeFrameTask, "frame"),
    (PositionTask, "position"),
    (OrientationTask, "orientation"),
    (PostureTask, "posture"),
)


def target_kind(task: Task) -> str | None:
    """The TaskTarget oneof a task takes ("frame", "position", "orientation", "posture")."""
    for cls, kind in _KIND_OF:
        if isinstance(task, cls):
            return kind
    return None


def _twist(msg: pb.Twist, field: str, allow_frame: bool) -> tuple[Array, str | None]:
    lin = vector3(msg.linear, f"{field}.linear") if msg.HasField("linear") else np.zeros(3)
    ang = vector3(msg.angular, f"{field}.angular") if msg.HasField("angular") else np.zeros(3)
    frame: str | None = None
    if msg.frame == pb.TWIST_FRAME_WORLD:
        frame = "world"
    elif msg.frame == pb.TWIST_FRAME_BODY:
        frame = "body"
    elif msg.frame != pb.TWIST_FRAME_UNSPECIFIED:
        raise InvalidInput(f"{field}.frame", f"unknown TwistFrame value {msg.frame}")
    if frame is not None and not allow_frame:
        raise InvalidInput(f"{field}.frame", "this task takes no twist frame")
    return np.concatenate((lin, ang)), frame


def parse_target(msg: pb.TaskTarget, ctrl: Controller, field: str) -> TargetUpdate:
    """Validate one TaskTarget against the controller's tasks."""
    task = ctrl.tasks.get(msg.task)
    if task is None:
        raise InvalidInput(f"{field}.task", str(UnknownTask(msg.task, ctrl.tasks)))
    expected = target_kind(task)
    kind = msg.WhichOneof("target")
    if expected is None:
        raise InvalidInput(f"{field}.task", f"task {msg.task!r} ({type(task).__name__}) takes no target")
    if kind is None:
        raise InvalidInput(field, f"no target given; task {msg.task!r} takes a {expected} target")
    if kind != expected:
        raise InvalidInput(
            f"{field}.{kind}",
            f"task {msg.task!r} is a {type(task).__name__}; it takes a {expected} target",
        )
    kw: dict[str, Any] = {}
    f = f"{field}.{kind}"
    if kind == "frame":
        fr = msg.frame
        if fr.HasField("pose"):
            kw["pose"] = pose_matrix(fr.pose, f"{f}.pose")
        if fr.HasField("twist"):
            V, tf = _twist(fr.twist, f"{f}.twist", allow_frame=isinstance(task, FrameTask))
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
    else:
        ps = msg.posture
        if len(ps.q):
            kw["q"] = array(ps.q, task.dim, f"{f}.q")
        if len(ps.qdot):
            kw["qdot"] = array(ps.qdot, task.dim, f"{f}.qdot")
    return TargetUpdate(msg.task, kw)


def parse_targets(
    msgs: Sequence[pb.TaskTarget], ctrl: Controller, field: str = "targets"
) -> tuple[TargetUpdate, ...]:
    """Validate every target of a message (all or nothing)."""
    if len(msgs) > MAX_TARGETS:
        raise InvalidInput(field, f"{len(msgs)} targets in one message; at most {MAX_TARGETS}")
    return tuple(parse_target(m, ctrl, f"{field}[{i}]") for i, m in enumerate(msgs))


def parse_control(req: pb.ControlRequest, ctrl: Controller) -> ControlInput:
    """Validate a ControlRequest. Never raises: a malformed message comes back with ``error``."""
    n = ctrl.robot.n
    q: Array | None = None
    try:
        ts = scalar(req.timestamp_s, "timestamp_s", lo=0.0)
        q = array(req.q, n, "q")
        qdot = array(req.qdot, n, "qdot") if len(req.qdot) else None
        targets = parse_targets(req.targets, ctrl) if len(req.targets) else ()
    except InvalidInput as exc:
        return ControlInput(req.seq, 0.0, q, None, (), exc)
    return ControlInput(req.seq, ts, q, qdot, targets)


# ---------------------------------------------------------------------- client side
def _vec3_msg(v: Any) -> pb.Vector3:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,):
        raise InvalidInput("vector", f"expected 3 values, got {a.shape[0]}")
    x, y, z = a.tolist()
    return pb.Vector3(x=x, y=y, z=z)


def _quat_msg(R: Any) -> pb.Quaternion:
    w, x, y, z = matrix_to_quat(R).tolist()
    return pb.Quaternion(w=w, x=x, y=y, z=z)


_TWIST_FRAMES = {"world": pb.TWIST_FRAME_WORLD, "body": pb.TWIST_FRAME_BODY}


def target_to_proto(task: str, kind: str, target: Mapping[str, Any]) -> pb.TaskTarget:
    """Pack ``Controller.set_target`` keyword arguments into a TaskTarget of ``kind``.

    frame: ``pose`` (4×4), ``twist`` (6, (v, ω)), ``twist_frame`` ("world"/"body");
    position: ``position``, ``velocity``; orientation: ``rotation`` (3×3),
    ``angular_velocity``; posture: ``q``, ``qdot``. Values are not validated here (the server
    does that); unknown keys raise InvalidInput.
    """
    allowed = {
        "frame": ("pose", "twist", "twist_frame"),
        "position": ("position", "velocity"),
        "orientation": ("rotation", "angular_velocity"),
        "posture": ("q", "qdot"),
    }
    if kind not in allowed:
        raise InvalidInput(f"{task}", f"task kind {kind!r} takes no target")
    extra = [k for k in target if k not in allowed[kind]]
    if extra:
        raise InvalidInput(f"{task}.{extra[0]}", f"unknown target field; takes {', '.join(allowed[kind])}")
    if kind == "frame":
        pose: pb.Pose | None = None
        twist: pb.Twist | None = None
        if "pose" in target:
            T = np.asarray(target["pose"], dtype=np.float64)
            pose = pb.Pose(position=_vec3_msg(T[:3, 3]), orientation=_quat_msg(T[:3, :3]))
        if "twist" in target or "twist_frame" in target:
            twist = pb.Twist()
            if "twist" in target:
                V = np.asarray(target["twist"], dtype=np.float64).reshape(-1)
                twist = pb.Twist(linear=_vec3_msg(V[:3]), angular=_vec3_msg(V[3:]))
            tf = target.get("twist_frame")
            if tf is not None:
                if tf not in _TWIST_FRAMES:
                    raise InvalidInput(f"{task}.twist_frame", f"must be 'world' or 'body', got {tf!r}")
                twist.frame = _TWIST_FRAMES[tf]
        return pb.TaskTarget(task=task, frame=pb.FrameTarget(pose=pose, twist=twist))
    out = pb.TaskTarget(task=task)
    if kind == "position":
        out.position.SetInParent()
        if "position" in target:
            out.position.position.CopyFrom(_vec3_msg(target["position"]))
        if "velocity" in target:
            out.position.velocity.CopyFrom(_vec3_msg(target["velocity"]))
    elif kind == "orientation":
        out.orientation.SetInParent()
        if "rotation" in target:
            out.orientation.rotation.CopyFrom(_quat_msg(target["rotation"]))
        if "angular_velocity" in target:
            out.orientation.angular_velocity.CopyFrom(_vec3_msg(target["angular_velocity"]))
    else:
        out.posture.SetInParent()
        if "q" in target:
            out.posture.q.extend(np.asarray(target["q"], dtype=np.float64).reshape(-1).tolist())
        if "qdot" in target:
            out.posture.qdot.extend(np.asarray(target["qdot"], dtype=np.float64).reshape(-1).tolist())
    return out


def errors_from_proto(msgs: Iterable[pb.TaskError]) -> dict[str, Array]:
    """Per-task error vectors of a reply."""
    return {m.task: np.array(list(m.error), dtype=np.float64) for m in msgs}


def as_array(values: Sequence[float]) -> Array:
    """A repeated double field as a float64 array."""
    return np.array(list(values), dtype=np.float64) if len(values) else _EMPTY.copy()


# ---------------------------------------------------------------------- server side
def _fill_errors(dst: Any, errors: Mapping[str, Array]) -> None:
    for name, e in errors.items():
        dst.add(task=name, error=e.tolist())


def control_reply(r: TickResult) -> pb.ControlReply:
    """A TickResult as the wire reply."""
    out = pb.ControlReply(
        seq=r.seq,
        status=STATUS_TO_PB[r.status],  # type: ignore[arg-type]
        message=r.message,
        solve_time_us=r.solve_time_s * 1e6,
        field=r.field,
        tick=r.tick,
        final=r.final,
    )
    out.qdot.extend(r.qdot.tolist())
    out.q_next.extend(r.q_next.tolist())
    _fill_errors(out.errors, r.errors)
    if r.active_limits:
        out.active_limits.extend(r.active_limits)
    return out


def telemetry(r: TickResult, session: Session, now: float) -> pb.Telemetry:
    """One telemetry frame of a tick."""
    q = session.last_q
    writer = session.clients.get(session.writer or "")
    out = pb.Telemetry(
        tick=r.tick,
        seq=r.seq,
        server_time_s=now,
        status=STATUS_TO_PB[r.status],  # type: ignore[arg-type]
        message=r.message,
        solve_time_us=r.solve_time_s * 1e6,
        target_age_s=session.target_age(now),
        writer=writer.name if writer else "",
    )
    if q is not None:
        out.q.extend(q.tolist())
    out.qdot.extend(r.qdot.tolist())
    out.q_next.extend(r.q_next.tolist())
    _fill_errors(out.errors, r.errors)
    return out


def status_response(snap: Snapshot, roles: Mapping[Any, int]) -> pb.GetStatusResponse:
    """A session snapshot as GetStatusResponse (``roles``: Role → pb.Role value)."""
    out = pb.GetStatusResponse(
        session_id=snap.session_id,
        config_hash=snap.config_hash,
        tick=snap.tick,
        last_seq=snap.last_seq,
        last_status=STATUS_TO_PB[snap.last_status] if snap.last_status else pb.STATUS_UNSPECIFIED,  # type: ignore[arg-type]
        last_message=snap.last_message,
        writer=snap.writer,
        lease_held=snap.lease_held,
        target_age_s=snap.target_age_s,
        watchdog_trips=snap.watchdog_trips,
        targets_version=snap.targets_version,
        streaming=snap.streaming,
    )
    out.q.extend(snap.q.tolist())
    out.qdot.extend(snap.qdot.tolist())
    for cid, name, role, idle in snap.clients:
        out.clients.add(client_id=cid, name=name, role=roles[role], idle_s=idle)
    return out
