"""Off the tick path: a child process draws the frames, the run loop only hands them over.

The run loop calls :meth:`ViewPublisher.tick` after every tick. On all but every ``every``-th
tick (and the last) it returns at once; on those it copies θ, the errors, the targets and the
status into a :class:`~qpkin.view.frame.ViewFrame` and puts it on a bounded
``multiprocessing`` queue. The child process (``spawn``: nothing of the parent's threads or
solver state is inherited) owns the rerun recording stream: FK of the geoms, encoding and
serving happen there, on the other core, never inside a tick.

A live view drops a frame when the queue is full (the view falls behind, the robot does not);
a recording waits instead, so a ``.rrd`` file holds every frame. ``every`` is
``max(1, round(1 / (rate_hz · Δt)))`` ticks.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import socket
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .frame import (
    Array,
    ObstacleShape,
    TaskFrame,
    ViewFrame,
    obstacle_poses,
    obstacle_shapes,
    segments,
    task_targets,
)

#: Default drawing rate (frames per simulated second).
DEFAULT_RATE_HZ = 30.0
#: Frames the queue holds before a live view starts dropping.
QUEUE_FRAMES = 64
#: Seconds to wait for the child to come up (import rerun, load the model, bind ports).
START_TIMEOUT_S = 60.0
#: How often (s) the drawing process, waiting for a frame, checks that its parent still runs.
PARENT_POLL_S = 0.5


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free now (bind to port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class ViewSpec:
    """Everything the drawing process needs, picklable: the model file, joints, tasks, sink.

    ``serve`` = (web port, gRPC port) for a live viewer, ``record`` a ``.rrd`` path; either or
    both. A port 0 is replaced by a free one.
    """

    model_path: str
    joints: tuple[str, ...]
    q_min: Array
    q_max: Array
    margin: float
    frames: tuple[TaskFrame, ...]
    kinds: Mapping[str, str]
    title: str = "qpkin"
    serve: tuple[int, int] | None = None
    record: str | None = None
    host: str = "127.0.0.1"
    obstacles: tuple[ObstacleShape, ...] = ()

    def with_ports(self) -> ViewSpec:
        """This spec with free ports in place of 0."""
        if self.serve is None:
            return self
        web, grpc = self.serve
        return replace(self, serve=(web or free_port(self.host), grpc or free_port(self.host)))

    @property
    def url(self) -> str | None:
        """The page of the live viewer (None without ``serve``)."""
        if self.serve is None:
            return None
        web, grpc = self.serve
        return f"http://{self.host}:{web}/?url=rerun%2Bhttp://{self.host}:{grpc}/proxy"


def open_stream(spec: ViewSpec) -> Any:
    """A rerun recording stream with the sinks of ``spec`` (served and/or saved)."""
    import rerun as rr

    rec = rr.RecordingStream(f"qpkin_{spec.title}".replace(" ", "_"), recording_id=None)
    sinks: list[Any] = []
    if spec.record is not None:
        Path(spec.record).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(spec.record))
    if spec.serve is not None:
        sinks.append(rr.GrpcServerSink(bind_ip=spec.host, port=spec.serve[1]))
    rec.set_sinks(*sinks)
    if spec.serve is not None:
        rr.serve_web_viewer(web_port=spec.serve[0], open_browser=False,
                            connect_to=f"rerun+http://{spec.host}:{spec.serve[1]}/proxy")
    return rec


def make_scene(spec: ViewSpec, rec: Any) -> Any:
    """The :class:`~qpkin.view.rerun_scene.RerunScene` of ``spec`` on ``rec``."""
    from ..robot import Robot
    from .rerun_scene import RerunScene

    robot = Robot.load(spec.model_path, spec.joints)
    return RerunScene(rec, robot.model, spec.joints, spec.q_min, spec.q_max, spec.margin,
                      spec.frames, spec.kinds, spec.obstacles)


def _child(spec: ViewSpec, frames: Any, ready: Any, done: Any) -> None:  # pragma: no cover - child
    """The drawing process: frames from the queue until None, then (live view) serve until the
    parent ends it. It also ends when the parent is gone, however the parent ended (a SIGKILL
    runs none of the parent's clean-up), so a view never outlives its run."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when the view ends
    parent = mp.parent_process()
    rec = open_stream(spec)
    scene = make_scene(spec, rec)
    scene.log_static()
    ready.set()
    while True:
        try:
            fr = frames.get(timeout=PARENT_POLL_S)
        except queue.Empty:
            if parent is not None and not parent.is_alive():
                return
            continue
        if fr is None:
            break
        scene.log(fr)
    rec.flush()
    if spec.record is not None and spec.serve is None:
        rec.disconnect()
    done.set()
    if spec.serve is not None and parent is not None:  # serve until the parent ends or ends us
        parent.join()


class ViewPublisher:
    """Hands decimated frames of a run to the drawing process (see the module docstring).

    Use as a context manager, or :meth:`start` / :meth:`finish` / :meth:`stop`.
    """

    def __init__(self, spec: ViewSpec, dt: float, rate_hz: float = DEFAULT_RATE_HZ) -> None:
        if not (rate_hz > 0 and np.isfinite(rate_hz)):
            raise ValueError(f"view rate must be a finite number of frames per second > 0, got {rate_hz!r}")
        self.spec = spec.with_ports()
        self.every = max(1, round(1.0 / (rate_hz * dt)))
        self.lossless = self.spec.serve is None
        ctx = mp.get_context("spawn")
        self._queue: Any = ctx.Queue(maxsize=0 if self.lossless else QUEUE_FRAMES)
        self._ready = ctx.Event()
        self._done = ctx.Event()
        self._proc = ctx.Process(target=_child, args=(self.spec, self._queue, self._ready, self._done),
                                 daemon=True, name="qpkin-view")
        self.sent = 0
        self.dropped = 0

    @property
    def url(self) -> str | None:
        return self.spec.url

    def start(self, timeout: float = START_TIMEOUT_S) -> None:
        """Start the drawing process and wait until it serves (or has opened its file)."""
        self._proc.start()
        if not self._ready.wait(timeout):
            self.stop()
            raise RuntimeError(f"the view process did not start within {timeout:g} s")

    def tick(
        self,
        k: int,
        t: float,
        q: Array,
        cmd: Any,
        tasks: Mapping[str, Any],
        last: bool = False,
        *,
        scene: Any = None,
    ) -> None:
        """Called after tick k (t in s) with the measured θ and the tick's command; ``scene``
        (the controller's collision scene) gives the obstacles' poses and the witness points
        of ``cmd.distances``."""
        if k % self.every and not last:
            return
        distances = getattr(cmd, "distances", {})
        fr = ViewFrame(
            tick=k,
            t=t,
            q=np.array(q, dtype=np.float64),
            status=cmd.status.value,
            solve_time_s=float(cmd.solve_time_s),
            errors={n: np.array(e) for n, e in cmd.errors.items()},
            targets=task_targets(tasks),
            active_limits=tuple(cmd.active_limits),
            segments=segments(scene, distances) if scene is not None and distances else {},
            final=last,
            obstacles=obstacle_poses(scene) if scene is not None else {},
            stalled=dict(cmd.stalled),
        )
        self.put(fr)

    def put(self, fr: ViewFrame) -> None:
        """Queue one frame (a live view drops it when the queue is full)."""
        if self.lossless:
            self._queue.put(fr)
        else:
            try:
                self._queue.put_nowait(fr)
            except queue.Full:
                self.dropped += 1
                return
        self.sent += 1

    def finish(self, timeout: float = 120.0) -> bool:
        """No more frames: wait until the child has drawn (and, recording, written) them all."""
        self._queue.put(None)
        return bool(self._done.wait(timeout))

    def stop(self) -> None:
        """End the drawing process (a live view stops serving)."""
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join(10)
        self._queue.close()

    def __enter__(self) -> ViewPublisher:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def spec_for_controller(
    ctrl: Any,
    kinds: Mapping[str, str],
    margin: float,
    title: str,
    serve: tuple[int, int] | None = None,
    record: str | None = None,
    host: str = "127.0.0.1",
) -> ViewSpec:
    """The :class:`ViewSpec` of a controller whose robot was loaded from a file."""
    from .frame import task_frames

    robot = ctrl.robot
    if robot.source_path is None:
        raise ValueError("the view needs a robot loaded from a model file (Robot.load / builtin)")
    return ViewSpec(
        model_path=str(robot.source_path),
        joints=tuple(robot.joint_names),
        q_min=np.array(robot.q_min),
        q_max=np.array(robot.q_max),
        margin=float(margin),
        frames=task_frames(ctrl.tasks),
        kinds=dict(kinds),
        title=title,
        serve=serve,
        record=record,
        host=host,
        obstacles=obstacle_shapes(ctrl.scene),
    )



def spec_for_config(
    cfg: Any,
    serve: tuple[int, int] | None = None,
    record: str | None = None,
    host: str = "127.0.0.1",
) -> ViewSpec:
    """The :class:`ViewSpec` of a :class:`~qpkin.config.models.QpkinConfig` (its robot and tasks)."""
    from ..run.runner import joint_bounds

    ctrl = cfg.build_controller()
    margin = joint_bounds(ctrl).margin or 0.0
    kinds = {t.name: t.kind for t in cfg.tasks}
    return spec_for_controller(ctrl, kinds, margin, cfg.name or "run", serve, record, host)
