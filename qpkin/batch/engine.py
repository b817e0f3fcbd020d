"""Ray underneath a batch: a pool of long-lived worker actors and a driver loop that feeds them.

- **Where**: ``address`` (``"auto"``, ``"ray://head:10001"``, ...) joins an existing cluster;
  without it a local Ray is started with ``workers`` CPUs (no dashboard, workers at
  :data:`LOCAL_WORKER_NICENESS`) and shut down at the end. When Ray is
  already initialised in this process (a notebook, a test), that session is used and left up.
- **Workers**: one :class:`BatchWorker` actor per worker (1 CPU each). Its constructor imports
  qpkin, builds the parts of the batch's first configuration and runs a few ticks on them, so
  numba's compiled kernels, the solver backend and the models are loaded once per worker
  process, not once per file; the actor keeps the built parts of each configuration and
  reuses them for its next files (:mod:`.warm`).
- **Feeding**: each actor has at most ``depth`` calls in flight (2: the next call is already
  queued while one runs); a call carries one or more files (``run_many``); a finished call
  frees its actor for the next.
- **Faults**: a job that fails returns an outcome with its error (see :mod:`.execute`); it never
  stops the batch. An actor whose process dies (killed, out of memory, node lost) is restarted by
  Ray (``max_restarts``) and its unfinished jobs are retried there (``max_task_retries``); a job
  is deterministic and writes its files atomically, so the retried result is the same. A job
  that still cannot finish is recorded as failed with Ray's error.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .execute import JobOutcome, run_job
from .jobs import Job, job_config_text
from .warm import WarmParts

__all__ = ["BatchWorker", "PoolStats", "RayPool"]

#: Restarts of a dead worker actor, and retries of each of its unfinished calls.
MAX_RESTARTS = 4
MAX_TASK_RETRIES = 4
#: Ticks of the warm-up run a worker does at start.
WARMUP_TICKS = 20
#: Niceness of the worker processes of a local Ray this module starts. Ray's default (15)
#: keeps its own daemons responsive on a busy node, but in a batch the workers are the work:
#: niced, they lose every core to anything else on the machine (measured on a shared 2-core
#: machine at a load average of 9-10: a niced worker got a core 26-39 % of its wall time). A
#: cluster keeps its own setting.
LOCAL_WORKER_NICENESS = 0


class BatchWorker:
    """The body of a worker actor: warm state once, then jobs and reachability chunks on demand.

    ``parts`` keeps the built controller, plant and robot of every configuration (grid point)
    this worker has run, reused for its next files (:mod:`.warm`).
    """

    def __init__(self, warm_job: Job | None) -> None:
        t0 = time.perf_counter()
        self.pid = os.getpid()
        self.parts = WarmParts()
        self.warm_error: str | None = None
        if warm_job is not None:
            self.warm_error = _warm(warm_job, self.parts)
        self.startup_s = time.perf_counter() - t0

    def info(self) -> dict[str, Any]:
        """pid, niceness, the warm-up time in s (imports, build, a short run), a warm-up error, and
        the kept parts: configurations kept, files run on kept / fresh parts, refused ones."""
        return {
            "pid": self.pid,
            "niceness": os.nice(0),
            "startup_s": self.startup_s,
            "warm_error": self.warm_error,
            "configs_kept": len(self.parts),
            "reused": self.parts.hits,
            "built": self.parts.builds,
            "refused": list(self.parts.refused),
        }

    def run(self, job: Job) -> JobOutcome:
        """Run one job (never raises for a bad input: the outcome carries the error)."""
        return run_job(job, self.parts)

    def run_many(self, *jobs: Job) -> list[JobOutcome]:
        """Run several jobs in order, in one call (one Ray task for the lot)."""
        return [run_job(job, self.parts) for job in jobs]

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run ``fn(*args)`` here (the reachability map sends its chunks this way)."""
        return fn(*args)


def _warm(job: Job, parts: WarmParts) -> str | None:
    """Build (and keep) the parts of the job's configuration and run a few ticks on them; the
    error text if that fails (the job itself then reports it)."""
    from .. import config as cfgmod
    from ..errors import QpkinError
    from ..run.runner import run

    try:
        cfg = cfgmod.loads(job_config_text(job), job.input, Path(job.base_dir))
        run(cfg, duration=WARMUP_TICKS * cfg.controller.dt, parts=parts.get(cfg)[0])
    except (QpkinError, OSError, ValueError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


@dataclass
class PoolStats:
    """How the pool started: the workers' pids, Ray connect time and actor start-up times (s)."""

    address: str
    started_local: bool
    connect_s: float
    workers: int
    startup_s: list[float]
    pids: list[int]


class RayPool:
    """A context manager: connect (or start) Ray, start ``workers`` actors, shut down on exit."""

    def __init__(
        self,
        workers: int | None,
        address: str | None = None,
        warm_job: Job | None = None,
        depth: int = 2,
        init_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.requested = workers
        self.address = address
        self.warm_job = warm_job
        self.depth = max(1, int(depth))
        self.init_kwargs = dict(init_kwargs or {})
        self.actors: list[Any] = []
        self.stats: PoolStats | None = None
        self._started = False

    def __enter__(self) -> RayPool:
        import ray

        t0 = time.perf_counter()
        if ray.is_initialized():
            pass
        elif self.address is not None:
            ray.init(address=self.address, log_to_driver=False, **self.init_kwargs)
            self._started = True
        else:
            n = self.requested or os.cpu_count() or 1
            kw = {
                "include_dashboard": False,
                "log_to_driver": False,
                "_system_config": {"worker_niceness": LOCAL_WORKER_NICENESS},
                **self.init_kwargs,
            }
            ray.init(num_cpus=n, **kw)
            self._started = True
        connect = time.perf_counter() - t0
        resources: dict[str, float] = ray.cluster_resources()
        n_workers = self.requested or max(1, int(resources.get("CPU", 1)))
        cls = ray.remote(num_cpus=1, max_restarts=MAX_RESTARTS, max_task_retries=MAX_TASK_RETRIES)(
            BatchWorker
        )
        t1 = time.perf_counter()
        self.actors = [cls.remote(self.warm_job) for _ in range(n_workers)]
        infos = ray.get([a.info.remote() for a in self.actors])
        ready = time.perf_counter() - t1
        self.stats = PoolStats(
            address=str(self.address or "local"),
            started_local=self._started and self.address is None,
            connect_s=connect,
            workers=n_workers,
            startup_s=[float(i["startup_s"]) for i in infos] + [ready],
            pids=[int(i["pid"]) for i in infos],
        )
        return self

    def worker_infos(self) -> list[dict[str, Any]]:
        """:meth:`BatchWorker.info` of every worker actor now (a restarted actor has a new pid);
        ``{"error": ...}`` for an actor that is gone for good."""
        import ray

        out: list[dict[str, Any]] = []
        for ref in [a.info.remote() for a in self.actors]:
            try:
                out.append(dict(ray.get(ref)))
            except ray.exceptions.RayError as exc:
                out.append({"error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"})
        return out

    def map(
        self,
        method: str,
        items: Sequence[Any],
        on_result: Callable[[int, Any], None],
        on_error: Callable[[int, BaseException], None],
    ) -> None:
        """Call ``actor.<method>(*item)`` for every item on the pool, ``depth`` in flight per actor.

        ``on_result(i, value)`` or ``on_error(i, exc)`` is called on the driver as each item
        ends (in completion order). Items are handed to whichever actor frees up first.
        """
        self._dispatch(method, items, None, on_result, on_error)

    def map_batched(
        self,
        method: str,
        items: Sequence[Any],
        size: Callable[[int], int],
        on_result: Callable[[int, Any], None],
        on_error: Callable[[int, BaseException], None],
    ) -> None:
        """Like :meth:`map`, several items per call: ``actor.<method>(*items[i:i+k])`` returns
        one value per item, ``k = size(items still unsent)``; the callbacks get each item's
        index. A call that fails gives ``on_error`` for each of its items."""
        self._dispatch(method, items, size, on_result, on_error)

    def _dispatch(
        self,
        method: str,
        items: Sequence[Any],
        size: Callable[[int], int] | None,
        on_result: Callable[[int, Any], None],
        on_error: Callable[[int, BaseException], None],
    ) -> None:
        """The loop of :meth:`map` (``size`` None: one item per call, its arguments splatted,
        one value back) and :meth:`map_batched` (``size``: several items per call, one value
        back per item)."""
        import ray

        queue = deque(range(len(items)))
        pending: dict[Any, tuple[list[int], Any]] = {}

        def submit(actor: Any) -> None:
            if not queue:
                return
            call = getattr(actor, method).remote
            if size is None:
                take = [queue.popleft()]
                ref = call(*items[take[0]])
            else:
                take = [queue.popleft() for _ in range(min(len(queue), max(1, size(len(queue)))))]
                ref = call(*(items[i] for i in take))
            pending[ref] = (take, actor)

        for _ in range(self.depth):
            for a in self.actors:
                submit(a)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                take, actor = pending.pop(ref)
                try:
                    value = ray.get(ref)
                except (ray.exceptions.RayError, OSError) as exc:
                    for i in take:
                        on_error(i, exc)
                else:
                    values = [value] if size is None else value
                    for i, v in zip(take, values, strict=True):
                        on_result(i, v)
                submit(actor)

    def __exit__(self, *exc: object) -> None:
        import ray

        for a in self.actors:
            with contextlib.suppress(Exception):  # an actor already gone: nothing to stop
                ray.kill(a)
        self.actors = []
        if self._started:
            ray.shutdown()
