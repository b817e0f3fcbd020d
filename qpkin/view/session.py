"""Watching a served session: its telemetry (``WatchTelemetry``) → frames → the live view.

The viewer joins the session as an observer (it never holds the writer lease), reads the
session's robot, joints, limits and task frames from ``OpenSession``, loads the same model
(the builtin of that name, or ``model``), and draws every telemetry frame. The telemetry is
already decimated by the server (``decimation`` ticks per frame), so the session's tick never
waits for the view.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidInput
from ..robot import BUILTINS, builtin_model_path
from ..status import stalled_from_message
from .frame import ObstacleShape, Segment, TaskFrame, ViewFrame, position_pose
from .publisher import ViewSpec, make_scene, open_stream

#: How a telemetry status (the proto enum) is named in the view (``qpkin.Status`` values).
_STATUS_NAMES: dict[int, str] = {}


def _status_name(value: int) -> str:
    if not _STATUS_NAMES:
        from ..wire import PB_TO_STATUS

        _STATUS_NAMES.update({k: v.value for k, v in PB_TO_STATUS.items()})
    return _STATUS_NAMES.get(value, "unknown")


def session_spec(info: Any, model: str | Path | None, serve: tuple[int, int], host: str) -> ViewSpec:
    """The :class:`ViewSpec` of a session from its ``SessionInfo`` (``qpkin.client``)."""
    if model is not None:
        path = Path(model)
    elif info.robot in BUILTINS:
        path = builtin_model_path(info.robot)
    else:
        raise InvalidInput(
            "model", f"the session's robot {info.robot!r} is not a builtin ({', '.join(BUILTINS)}): "
            "give its model file (--model PATH)"
        )
    raw = info.raw
    frames = tuple(TaskFrame(t.name, t.frame, t.root or None) for t in raw.tasks if t.frame)
    return ViewSpec(
        model_path=str(path),
        joints=tuple(info.joint_names),
        q_min=np.array(info.q_min),
        q_max=np.array(info.q_max),
        margin=0.0,
        frames=frames,
        kinds=dict(info.task_kinds),
        title=f"session_{info.session_id}",
        serve=serve,
        host=host,
        obstacles=tuple(ObstacleShape(o.name, o.shape, tuple(o.size)) for o in raw.obstacles),
    ).with_ports()


def frame_from_telemetry(msg: Any, dt: float) -> ViewFrame | None:
    """One telemetry message as a frame (None before the session had a measured θ)."""
    from .. import wire as convert

    if not msg.q:
        return None
    targets = {}
    for tt in msg.targets:
        which = tt.WhichOneof("target")
        if which == "frame" and tt.frame.HasField("pose"):
            targets[tt.task] = convert.pose_matrix(tt.frame.pose, f"targets.{tt.task}")
        elif which == "position" and tt.position.HasField("position"):
            targets[tt.task] = position_pose(convert.vector3(tt.position.position, tt.task))
        elif which == "orientation" and tt.orientation.HasField("rotation"):
            T = np.eye(4)
            T[:3, :3] = convert.quat_to_matrix(convert.quaternion(tt.orientation.rotation, tt.task))
            T[:3, 3] = np.nan
            targets[tt.task] = T
    segments = {
        pd.pair: Segment(
            convert.vector3(pd.point_a, pd.pair), convert.vector3(pd.point_b, pd.pair), pd.distance
        )
        for pd in msg.distances
        if pd.HasField("point_a") and pd.HasField("point_b")
    }
    return ViewFrame(
        tick=int(msg.tick),
        t=float(msg.tick) * dt,
        q=convert.as_array(msg.q),
        status=_status_name(int(msg.status)),
        solve_time_s=float(msg.solve_time_us) * 1e-6,
        errors=convert.errors_from_proto(msg.errors),
        targets=targets,
        active_limits=tuple(msg.active_limits),
        segments=segments,
        obstacles={o.name: convert.pose_matrix(o.pose, f"obstacles.{o.name}") for o in msg.obstacles},
        stalled=stalled_from_message(msg.message),
    )


def watch(
    address: str,
    session_id: str,
    web_port: int = 9090,
    model: str | Path | None = None,
    decimation: int = 0,
    host: str = "127.0.0.1",
    on_ready: Callable[[str], None] | None = None,
    max_frames: int | None = None,
) -> int:
    """Serve the live view of a session until its telemetry ends; returns the frames drawn.

    ``on_ready(url)`` is called once the page is served. Raises ``grpc.RpcError`` when the
    server refuses (e.g. NOT_FOUND for an unknown session).
    """
    from ..client import Client

    with Client(address, session_id=session_id, role="observer", name="qpkin-view") as client:
        spec = session_spec(client.info, model, (web_port, 0), host)
        rec = open_stream(spec)
        scene = make_scene(spec, rec)
        scene.log_static()
        if on_ready is not None and spec.url is not None:
            on_ready(spec.url)
        drawn = 0
        for msg in client.telemetry(decimation=decimation, max_frames=max_frames):
            fr = frame_from_telemetry(msg, client.info.dt)
            if fr is not None:
                scene.log(fr)
                drawn += 1
        rec.flush()
        return drawn
