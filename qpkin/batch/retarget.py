"""``qpkin.batch.run``: a configuration over many trajectory files (and a sweep grid), on Ray.

>>> import qpkin.batch
>>> res = qpkin.batch.run("configs/panda_circle.yaml", ["data/*.csv"], "out", workers=2)
>>> res.failed, res.summary_path

Output directory::

    OUT/batch.json                    what ran: counts, workers, start-up, wall time, throughput
    OUT/summary.parquet|csv           one row per (grid point, input)    (qpkin.batch.summary)
    OUT/summary.md                    the pivot: one column per grid point
    OUT/report.png                    the aggregate figure
    OUT/runs/<point>/<input>/         trajectory.parquet, metrics.json, config.yaml | error.json

``<point>`` is ``base`` without a sweep, else the grid point's settings (e.g.
``tasks.tcp.gain=10_controller.solver=daqp``).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .. import config as cfgmod
from ..errors import ConfigError, InvalidInput
from .engine import RayPool
from .execute import JobOutcome, is_done, read_outcome
from .jobs import Job, expand_inputs, grid, load_document, make_jobs, parse_override
from .summary import rows, write_figure, write_tables

__all__ = ["BatchResult", "guided_chunk", "run"]

#: Most files per Ray call chosen by :func:`guided_chunk`.
MAX_CHUNK = 8


def guided_chunk(remaining: int, workers: int) -> int:
    """Files in the next Ray call when ``remaining`` files are unsent: ⌊remaining / (4 ·
    workers)⌋, between 1 and :data:`MAX_CHUNK`. Large calls while there is much left share
    Ray's per-call cost; single files at the end keep the workers finishing together (a
    fixed large chunk would leave one worker idle while another runs its last call)."""
    return max(1, min(MAX_CHUNK, remaining // (4 * max(1, workers))))


@dataclass
class BatchResult:
    """A finished batch: every outcome (grid point major, input order), files and timings."""

    out: Path
    outcomes: list[JobOutcome]
    points: list[str]
    paths: dict[str, Path] = field(default_factory=dict)
    wall_time_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> list[JobOutcome]:
        """The outcomes with an error."""
        return [o for o in self.outcomes if not o.ok]

    @property
    def ran(self) -> list[JobOutcome]:
        """The outcomes this invocation computed (not skipped as already done)."""
        return [o for o in self.outcomes if not o.skipped]

    @property
    def summary_path(self) -> Path:
        """OUT/summary.parquet."""
        return self.out / "summary.parquet"


def _validate_points(jobs: Sequence[Job], points: Sequence[Any]) -> None:
    """Validate each grid point's configuration without its inputs (ConfigError on a bad one).

    The trajectory section is left out: it is replaced by each input, and an input that does
    not fit is that file's failure, not the batch's.
    """
    for point in points:
        job = next(j for j in jobs if j.point == point)
        doc = load_document(job.config_text, job.input)
        doc.pop("trajectory", None)
        text = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
        try:
            cfgmod.loads(text, f"{point.label}", Path(job.base_dir))
        except ConfigError as exc:
            where = f"grid point {point.label}" if point.settings else "configuration"
            raise ConfigError([f"{where}: {p}" for p in exc.problems], exc.source) from None


def run(
    config: str | Path,
    inputs: Sequence[str | Path],
    out: str | Path,
    *,
    workers: int | None = None,
    address: str | None = None,
    sets: Sequence[str] = (),
    task: str | None = None,
    duration: float | None = None,
    force: bool = False,
    on_progress: Callable[[JobOutcome], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    ray_init: dict[str, Any] | None = None,
    figure: bool = True,
    chunk: int | None = None,
) -> BatchResult:
    """Run ``config`` over every input (files or globs) and every grid point of ``sets``.

    ``sets``: ``"PATH=V1,V2"`` sweeps (:func:`~qpkin.batch.jobs.parse_override`); the grid is
    their product. ``task``: the task a waypoints CSV drives (default ``trajectory.task``).
    ``duration``: run length in s (default: each input's last time). ``workers``: local Ray
    CPUs and worker actors (default: all CPUs); ``address``: an existing Ray cluster.
    ``force``: redo inputs whose outputs exist for the same key. ``on_start(total, todo)`` is
    called before the first job, ``on_progress(outcome)`` after each one (skipped ones too).
    ``ray_init``: extra keyword arguments for ``ray.init`` (e.g. ``runtime_env``).
    ``chunk``: files per Ray call (default: :func:`guided_chunk`, 8 down to 1 as the batch
    ends); a call's outcomes arrive together, and a call lost with its worker is retried whole.

    Raises :class:`~qpkin.ConfigError` for an invalid configuration or sweep (before Ray
    starts) and :class:`~qpkin.errors.InvalidInput` for an input pattern that matches no file;
    a bad *file* never raises, it is a failed outcome.
    """
    if workers is not None and workers < 1:
        raise InvalidInput("workers", f"must be ≥ 1, got {workers}")
    if chunk is not None and chunk < 1:
        raise InvalidInput("chunk", f"must be ≥ 1 file per call, got {chunk}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InvalidInput("duration", f"must be a finite number of seconds > 0, got {duration!r}")
    t_start = time.perf_counter()
    cfg_path = Path(config)
    text = cfgmod.read_text(cfg_path)
    base_dir = cfg_path.resolve().parent
    out_dir = Path(out).resolve()
    files = expand_inputs(inputs)
    points = grid([parse_override(s) for s in sets])
    jobs = make_jobs(text, str(cfg_path), base_dir, files, points, out_dir, task, duration)
    _validate_points(jobs, points)

    outcomes: dict[int, JobOutcome] = {}
    todo = []
    for i, job in enumerate(jobs):
        if not force and is_done(job):
            outcomes[i] = read_outcome(job)
        else:
            todo.append(i)
    if on_start is not None:
        on_start(len(jobs), len(todo))
    for i in sorted(outcomes):
        if on_progress is not None:
            on_progress(outcomes[i])

    info: dict[str, Any] = {"jobs": len(jobs), "ran": len(todo), "skipped": len(jobs) - len(todo)}
    if todo:
        pool = RayPool(workers, address, warm_job=jobs[todo[0]], init_kwargs=ray_init)
        t_pool = time.perf_counter()
        with pool:
            ready = time.perf_counter()
            assert pool.stats is not None
            info["ray"] = {
                "address": pool.stats.address,
                "workers": pool.stats.workers,
                "connect_s": pool.stats.connect_s,
                "worker_startup_s": pool.stats.startup_s[:-1],
                "pool_ready_s": ready - t_pool,
                "pids": pool.stats.pids,
            }

            n_workers = pool.stats.workers
            info["files_per_call"] = chunk if chunk is not None else f"guided (1..{MAX_CHUNK})"

            def size(remaining: int) -> int:
                return chunk if chunk is not None else guided_chunk(remaining, n_workers)

            def done(k: int, value: JobOutcome) -> None:
                outcomes[todo[k]] = value
                if on_progress is not None:
                    on_progress(value)

            def error(k: int, exc: BaseException) -> None:
                msg = f"worker lost: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
                j = jobs[todo[k]]
                done(k, JobOutcome(j.name, j.input, j.point.label, j.key, None, msg, math.nan))

            t_run = time.perf_counter()
            pool.map_batched("run_many", [jobs[i] for i in todo], size, done, error)
            info["run_wall_s"] = time.perf_counter() - t_run
            info["workers_after"] = pool.worker_infos()
    ordered = [outcomes[i] for i in range(len(jobs))]
    records = rows(ordered)
    labels = [p.label for p in points]
    paths = write_tables(records, labels, out_dir)
    if figure:
        paths["report"] = out_dir / "report.png"
        n_bad = sum(1 for o in ordered if not o.ok)
        write_figure(
            records,
            labels,
            paths["report"],
            f"qpkin batch: {cfg_path.name}, {len(files)} file(s) × "
            f"{len(points)} grid point(s), {n_bad} failed",
        )
    wall = time.perf_counter() - t_start
    sim = sum(float(o.metrics["run"]["simulated_s"]) for o in ordered if o.ok and not o.skipped and o.metrics)
    info.update(
        {
            "config": str(cfg_path),
            "config_sha256": cfgmod.config_hash(text),
            "inputs": len(files),
            "points": labels,
            "failed": [
                {"name": o.name, "input": o.input, "point": o.point, "error": o.error}
                for o in ordered
                if not o.ok
            ],
            "wall_time_s": wall,
            "trajectory_s_ran": sim,
            "throughput_traj_s_per_s": sim / info["run_wall_s"] if info.get("run_wall_s") else None,
        }
    )
    paths["batch"] = out_dir / "batch.json"
    paths["batch"].write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    return BatchResult(out_dir, ordered, labels, paths, wall, info)
