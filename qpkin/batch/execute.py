"""One job, start to finish, in whatever process runs it: config text → ``runner.run`` → files.

This is the only place a batch runs a trajectory, and it runs it through
:func:`qpkin.run.runner.run`, the function behind ``qpkin run``: same controller, same plant, same
loop, so the joint trajectory is bit for bit the one ``qpkin run OUT/runs/<point>/<name>/config.yaml``
produces.

Files of a job's output directory (written to a temporary name, then renamed; ``metrics.json``
last, so its presence with the job's key means the job is complete):

- ``trajectory.parquet``: one row per tick, the columns of ``qpkin run``'s trajectory.csv at
  full float64 precision: ``t_s``, ``q_<joint>_rad``, ``qdot_cmd_<joint>_rad_s``,
  ``qdot_meas_<joint>_rad_s``, ``status``, ``solve_time_us``, ``active_limits`` (number of
  bounds held with equality), ``err_<task>_<quantity>_<unit>``; the joint names, dt and the
  job key in the schema metadata;
- ``config.yaml``: the configuration that ran;
- ``metrics.json``: ``qpkin run``'s metrics plus a ``batch`` section (key, input, grid point,
  limit-active share, the job's wall and CPU time in s (load and run, before the files are
  written), whether it ran on a worker's kept parts (``warm``), worker pid and host).

A failure (a malformed, unreadable or non-finite input, a configuration the input breaks, a
simulation that goes unstable) is returned as a :class:`JobOutcome` with ``error`` set and
``error.json`` written; it never raises.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .jobs import Job, job_config_text
from .warm import WarmParts

__all__ = ["JobOutcome", "is_done", "run_job", "trajectory_table"]


@dataclass(frozen=True)
class JobOutcome:
    """What a job produced: its metrics (None on failure), the error, the wall time (s) of its
    load and run, and the time its files took to write."""

    name: str
    input: str
    point: str
    key: str
    metrics: dict[str, Any] | None
    error: str | None
    wall_time_s: float
    worker: dict[str, Any] = field(default_factory=dict)
    skipped: bool = False
    #: s spent writing the job's files (after ``wall_time_s``)
    write_time_s: float = 0.0

    @property
    def ok(self) -> bool:
        """True when the run completed (not interrupted, no failure)."""
        return self.error is None


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def trajectory_table(result: Any, key: str) -> Any:
    """The joint trajectory of a :class:`~qpkin.run.runner.RunResult` as a pyarrow Table (module doc)."""
    import pyarrow as pa

    from ..run.runner import channel_values

    log = result.log
    cols: dict[str, Any] = {"t_s": pa.array(log.t, pa.float64())}
    for i, j in enumerate(log.joint_names):
        cols[f"q_{j}_rad"] = pa.array(log.q[:, i], pa.float64())
    for i, j in enumerate(log.joint_names):
        cols[f"qdot_cmd_{j}_rad_s"] = pa.array(log.qdot_cmd[:, i], pa.float64())
    for i, j in enumerate(log.joint_names):
        cols[f"qdot_meas_{j}_rad_s"] = pa.array(log.qdot_meas[:, i], pa.float64())
    cols["status"] = pa.array(log.status, pa.string()).dictionary_encode()
    cols["solve_time_us"] = pa.array(log.solve_time_s * 1e6, pa.float64())
    cols["active_limits"] = pa.array(log.active_limits, pa.int32())
    for ch in result.channels:
        cols[f"err_{ch.task}_{ch.quantity}_{ch.unit}"] = pa.array(channel_values(log, ch), pa.float64())
    meta = {
        "qpkin.joint_names": json.dumps(list(log.joint_names)),
        "qpkin.dt_s": repr(log.dt),
        "qpkin.job_key": key,
    }
    return pa.table(cols).replace_schema_metadata(meta)


def is_done(job: Job) -> bool:
    """True when the job's ``metrics.json`` exists and carries the job's key."""
    path = Path(job.out_dir) / "metrics.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return (
        bool(data.get("batch", {}).get("key") == job.key)
        and (Path(job.out_dir) / "trajectory.parquet").is_file()
    )


def read_outcome(job: Job) -> JobOutcome:
    """The outcome of a completed job, read back from its ``metrics.json``."""
    data = json.loads((Path(job.out_dir) / "metrics.json").read_text(encoding="utf-8"))
    b = data.get("batch", {})
    return JobOutcome(
        job.name,
        job.input,
        job.point.label,
        job.key,
        data,
        None,
        float(b.get("wall_time_s", math.nan)),
        dict(b.get("worker", {})),
        skipped=True,
    )


def _worker_info() -> dict[str, Any]:
    return {"pid": os.getpid(), "host": socket.gethostname()}


def _fail(job: Job, out: Path, error: str, t0: float) -> JobOutcome:
    wall = time.perf_counter() - t0
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").unlink(missing_ok=True)
        payload = {"key": job.key, "input": job.input, "point": job.point.label, "error": error}
        _atomic_write(out / "error.json", (json.dumps(payload, indent=2) + "\n").encode())
    except OSError:
        pass
    return JobOutcome(job.name, job.input, job.point.label, job.key, None, error, wall, _worker_info())


def run_job(job: Job, warm: WarmParts | None = None) -> JobOutcome:
    """Run one job through :func:`qpkin.run.runner.run` and write its files (module docstring).

    ``warm``: the worker's kept parts (:mod:`.warm`); the job runs on them, restored to their
    as-built state, instead of on a fresh build (the trajectory is the same, bit for bit).
    """
    from .. import config as cfgmod
    from ..errors import ConfigError, QpkinError
    from ..run.runner import run

    t0 = time.perf_counter()
    cpu0 = time.process_time()
    out = Path(job.out_dir)
    try:
        text = job_config_text(job)
        cfg = cfgmod.loads(text, f"{job.input} ({job.point.label})", Path(job.base_dir))
        parts, reused = warm.get(cfg) if warm is not None else (None, False)
        result = run(cfg, parts=parts)
    except ConfigError as exc:
        return _fail(job, out, "input rejected: " + "; ".join(exc.problems), t0)
    except QpkinError as exc:
        return _fail(job, out, f"{type(exc).__name__}: {exc}", t0)
    except Exception as exc:  # a bug must not stop the batch: record it with its traceback
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return _fail(job, out, f"unexpected {tb}", t0)
    if result.failure is not None or result.interrupted:
        return _fail(job, out, result.failure or "interrupted", t0)
    import pyarrow.parquet as pq

    log = result.log
    metrics = dict(result.metrics)
    share = float(np.mean(log.active_limits > 0)) if log.ticks else math.nan
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
    metrics["batch"] = {
        "key": job.key,
        "input": job.input,
        "point": job.point.label,
        "settings": {k: v for k, v in job.point.settings},
        "limit_active_share": share if math.isfinite(share) else None,
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "warm": reused,
        "worker": _worker_info(),
    }
    t_write = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    (out / "error.json").unlink(missing_ok=True)
    _atomic_write(out / "config.yaml", text.encode("utf-8"))
    tmp = out / f".trajectory.parquet.{os.getpid()}.tmp"
    pq.write_table(trajectory_table(result, job.key), tmp)
    os.replace(tmp, out / "trajectory.parquet")
    _atomic_write(out / "metrics.json", (json.dumps(metrics, indent=2, allow_nan=False) + "\n").encode())
    written = time.perf_counter() - t_write
    return JobOutcome(
        job.name, job.input, job.point.label, job.key, metrics, None, wall, _worker_info(),
        write_time_s=written,
    )
