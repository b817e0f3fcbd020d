"""The server's side of the wire: validating what a client sends against a controller, and
packing replies, telemetry and status.

The conversions themselves (numbers, quaternions, the target oneofs by wire kind) are in
:mod:`qpkin.wire`, shared with the client. Every check raises :class:`qpkin.InvalidInput`
whose ``field`` is the path of the offending proto field, e.g. ``q[3]``,
``targets[0].frame.pose.orientation`` or ``targets[1].task``. The server turns it into a reply
with status INVALID_INPUT and a hold; nothing of the message is applied.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .. import wire
from ..controller import Controller
from ..errors import InvalidInput, UnknownTask
from ..obstacles import UnknownObstacle
from ..proto.qpkin.v1 import controller_pb2 as pb
from ..view.frame import segments
from ..wire import (
    MAX_ABS,
    MAX_TARGETS,
    PB_TO_STATUS,
    QUAT_TOL,
    STATUS_TO_PB,
    Array,
    array,
    as_array,
    errors_from_proto,
    matrix_to_quat,
    pose_matrix,
    quat_to_matrix,
    quaternion,
    scalar,
    target_kwargs,
    target_to_proto,
    vector3,
)
from .session import ControlInput, ObstacleUpdate, Session, Snapshot, TargetUpdate, TickResult

__all__ = [
    "MAX_ABS",
    "MAX_TARGETS",
    "PB_TO_STATUS",
    "QUAT_TOL",
    "STATUS_TO_PB",
    "Array",
    "ControlInput",
    "TargetUpdate",
    "array",
    "as_array",
    "control_reply",
    "errors_from_proto",
    "matrix_to_quat",
    "parse_control",
    "parse_obstacle",
    "parse_obstacles",
    "parse_target",
    "parse_targets",
    "pose_matrix",
    "quat_to_matrix",
    "quaternion",
    "scalar",
    "status_response",
    "target_to_proto",
    "telemetry",
    "vector3",
]


def parse_target(msg: pb.TaskTarget, ctrl: Controller, field: str) -> TargetUpdate:
    """Validate one TaskTarget against the controller's tasks: the task exists, takes targets,
    and the oneof set is its wire kind (``Task.target_wire``)."""
    task = ctrl.tasks.get(msg.task)
    if task is None:
        raise InvalidInput(f"{field}.task", str(UnknownTask(msg.task, ctrl.tasks)))
    expected = task.target_wire
    kind = msg.WhichOneof("target")
    if not expected:
        raise InvalidInput(f"{field}.task", f"task {msg.task!r} ({type(task).__name__}) takes no target")
    if kind is None:
        raise InvalidInput(field, f"no target given; task {msg.task!r} takes a {expected} target")
    if kind != expected:
        raise InvalidInput(
            f"{field}.{kind}",
            f"task {msg.task!r} is a {type(task).__name__}; it takes a {expected} target",
        )
    return TargetUpdate(msg.task, target_kwargs(msg, task.target_keys, task.dim, field))


def parse_targets(
    msgs: Sequence[pb.TaskTarget], ctrl: Controller, field: str = "targets"
) -> tuple[TargetUpdate, ...]:
    """Validate every target of a message (all or nothing)."""
    if len(msgs) > MAX_TARGETS:
        raise InvalidInput(field, f"{len(msgs)} targets in one message; at most {MAX_TARGETS}")
    return tuple(parse_target(m, ctrl, f"{field}[{i}]") for i, m in enumerate(msgs))


def parse_obstacle(msg: pb.ObstacleUpdate, ctrl: Controller, field: str) -> ObstacleUpdate:
    """Validate one ObstacleUpdate: the obstacle exists, the pose is finite and bounded with a
    unit quaternion, the twist finite and bounded, its frame WORLD, BODY or UNSPECIFIED."""
    known = ctrl.scene.obstacles if ctrl.scene is not None else {}
    if msg.name not in known:
        raise InvalidInput(f"{field}.name", str(UnknownObstacle(msg.name, known)))
    return ObstacleUpdate(msg.name, wire.obstacle_kwargs(msg, field))


def parse_obstacles(
    msgs: Sequence[pb.ObstacleUpdate], ctrl: Controller, field: str = "obstacles"
) -> tuple[ObstacleUpdate, ...]:
    """Validate every obstacle update of a message (all or nothing)."""
    if len(msgs) > wire.MAX_OBSTACLES:
        raise InvalidInput(
            field, f"{len(msgs)} obstacle updates in one message; at most {wire.MAX_OBSTACLES}"
        )
    return tuple(parse_obstacle(m, ctrl, f"{field}[{i}]") for i, m in enumerate(msgs))


def parse_control(req: pb.ControlRequest, ctrl: Controller) -> ControlInput:
    """Validate a ControlRequest. Never raises: a malformed message comes back with ``error``."""
    n = ctrl.robot.n
    q: Array | None = None
    try:
        ts = scalar(req.timestamp_s, "timestamp_s", lo=0.0)
        q = array(req.q, n, "q")
        qdot = array(req.qdot, n, "qdot") if len(req.qdot) else None
        targets = parse_targets(req.targets, ctrl) if len(req.targets) else ()
        obstacles = parse_obstacles(req.obstacles, ctrl) if len(req.obstacles) else ()
    except InvalidInput as exc:
        return ControlInput(req.seq, 0.0, q, None, (), exc)
    return ControlInput(req.seq, ts, q, qdot, targets, obstacles=obstacles)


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
    for pair, d in r.distances.items():
        out.distances.add(pair=pair, distance=d)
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
    out.targets.extend(current_targets(session.ctrl))
    out.active_limits.extend(r.active_limits)
    scene = session.ctrl.scene
    witness = segments(scene, r.distances) if scene is not None and r.distances else {}
    for pair, d in r.distances.items():
        pd = out.distances.add(pair=pair, distance=d)
        seg = witness.get(pair)
        if seg is not None:
            pd.point_a.CopyFrom(wire.vector3_to_proto(seg.p_a))
            pd.point_b.CopyFrom(wire.vector3_to_proto(seg.p_b))
    for name, o in session.obstacles.items():
        out.obstacles.add(name=name, pose=wire.pose_to_proto(o.pose), age_s=session.obstacle_age(name, now))
    return out


def current_targets(ctrl: Controller) -> list[pb.TaskTarget]:
    """The targets the Cartesian tasks hold now (frame: pose; position; orientation: rotation),
    for viewers; tasks without such a target yet are left out."""
    held = {"frame": ("pose", "target_pose"), "position": ("position", "target_position"),
            "orientation": ("rotation", "target_rotation")}
    out = []
    for name, task in ctrl.tasks.items():
        key_attr = held.get(task.target_wire)
        value = getattr(task, key_attr[1], None) if key_attr else None
        if key_attr is not None and value is not None:
            out.append(wire.target_to_proto(name, task.target_wire, {key_attr[0]: value}))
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
        obstacles_version=snap.obstacles_version,
    )
    for name, T, age in snap.obstacles:
        out.obstacles.add(name=name, pose=wire.pose_to_proto(T), age_s=age)
    out.q.extend(snap.q.tolist())
    out.qdot.extend(snap.qdot.tolist())
    for cid, name, role, idle in snap.clients:
        out.clients.add(client_id=cid, name=name, role=roles[role], idle_s=idle)
    return out
