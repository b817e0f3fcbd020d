"""Reading a ``.rrd`` recording of ``qpkin run --record`` back, and playing it in the viewer.

:func:`joint_states` returns the tick, time and θ of every recorded frame (the
``plots/joints/q`` entity), read with rerun's own RRD reader: what a test compares with
``trajectory.csv``. :func:`serve_recording` hosts the web viewer with a recording loaded (the
same page as a live run, with the time scrubber at the bottom).
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInput
from .rerun_scene import TICK_TIMELINE, TIME_TIMELINE

Array = NDArray[np.float64]
JOINTS_ENTITY = "/plots/joints/q"


@dataclass(frozen=True)
class JointStates:
    """θ of every recorded frame: ``tick`` (k), ``t`` (s), ``q`` (frames × joints, rad)."""

    tick: NDArray[np.int64]
    t: Array
    q: Array


def joint_states(path: str | Path) -> JointStates:
    """The recorded joint states of a ``.rrd`` file, ordered by tick."""
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise InvalidInput("recording", f"no such file: {p}")
    ticks: list[int] = []
    times: list[float] = []
    qs: list[list[float]] = []
    for chunk in RrdReader(p).stream():
        if chunk.entity_path != JOINTS_ENTITY or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        ticks += [int(x) for x in rb.column(TICK_TIMELINE).to_pylist()]
        times += [x * 1e-9 for x in rb.column(TIME_TIMELINE).cast("int64").to_pylist()]
        qs += rb.column("Scalars:scalars").to_pylist()
    order = np.argsort(ticks, kind="stable")
    return JointStates(
        np.asarray(ticks, dtype=np.int64)[order],
        np.asarray(times, dtype=np.float64)[order],
        np.asarray(qs, dtype=np.float64).reshape(len(ticks), -1)[order],
    )


def serve_recording(
    path: str | Path, web_port: int, grpc_port: int, host: str = "127.0.0.1"
) -> subprocess.Popen[bytes]:
    """Host the web viewer with the recording loaded (the rerun command line of the
    ``rerun-sdk`` package); returns the server process. Page: :func:`recording_url`."""
    p = Path(path)
    if not p.is_file():
        raise InvalidInput("recording", f"no such file: {p}")
    cmd = [rerun_executable(), "--serve-web", "--bind", host, "--web-viewer-port", str(web_port),
           "--port", str(grpc_port), str(p)]
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL)


def rerun_executable() -> str:
    """The ``rerun`` binary that ``rerun-sdk`` ships (``RERUN_CLI_PATH`` overrides it, as in
    ``python -m rerun_cli``). It is started directly, not through ``python -m rerun``: that
    wrapper runs the binary as its own child and does not pass SIGTERM on, so terminating it
    would leave the viewer's server running."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return override
    import rerun_cli  # type: ignore[import-untyped]

    return str(Path(rerun_cli.__file__).with_name("rerun"))


def recording_url(web_port: int, grpc_port: int, host: str = "127.0.0.1") -> str:
    """The page of :func:`serve_recording`."""
    return f"http://{host}:{web_port}/?url=rerun%2Bhttp://{host}:{grpc_port}/proxy"
