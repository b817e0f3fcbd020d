"""The batch progress bar (rich): files done of total, failures, throughput and ETA.

Throughput is trajectory seconds per wall second over the files this invocation ran (files
skipped by a resume count as done but not toward throughput). No bar when ``quiet`` or when
the console is not a terminal; :meth:`BatchProgress.advance` is then a counter only.
"""

from __future__ import annotations

import time
from types import TracebackType

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

__all__ = ["BatchProgress"]


class BatchProgress:
    """A context manager around a rich Progress for ``total`` files."""

    def __init__(
        self, total: int, quiet: bool = False, console: Console | None = None, what: str = "files"
    ) -> None:
        self.console = console or Console(stderr=True)
        self.enabled = not quiet and self.console.is_terminal
        self.total = total
        self.failed = 0
        self.done = 0
        self.sim_s = 0.0
        self._t0 = time.perf_counter()
        self._progress = Progress(
            TextColumn("[progress.description]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn(what),
            TextColumn("[red]{task.fields[failed]} failed[/]"),
            TextColumn("{task.fields[rate]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=self.console,
            disable=not self.enabled,
        )
        self._task = self._progress.add_task("batch", total=total, failed=0, rate="")

    def __enter__(self) -> BatchProgress:
        self._t0 = time.perf_counter()
        self._progress.__enter__()
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._progress.__exit__(et, ev, tb)

    @property
    def throughput(self) -> float:
        """Trajectory seconds per wall second so far (0 before the first file)."""
        wall = time.perf_counter() - self._t0
        return self.sim_s / wall if wall > 0 else 0.0

    def advance(self, ok: bool, simulated_s: float = 0.0, skipped: bool = False) -> None:
        """One more file finished (ok or failed; ``skipped``: done by an earlier run)."""
        self.done += 1
        if not ok:
            self.failed += 1
        if not skipped:
            self.sim_s += simulated_s
        rate = f"{self.throughput:.2f} traj-s/s" if self.sim_s else ""
        self._progress.update(self._task, advance=1, failed=self.failed, rate=rate)
