"""The ``qpkin batch`` and ``qpkin reach`` commands (the CLI in :mod:`qpkin.cli` delegates here).

Exit codes as ``qpkin run``: 0 every file ok, 1 some file failed (the others are complete),
2 invalid configuration, sweep or input pattern, 130 interrupted (done files are kept; a re-run
resumes).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ..errors import ConfigError, InvalidInput

EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_INTERRUPTED = 0, 1, 2, 130

__all__ = ["batch", "reach"]

T = TypeVar("T")


def _problems(exc: ConfigError) -> str:
    head = f" {exc.source}:" if exc.source else ""
    return "\n".join(
        [f"invalid configuration{head} {len(exc.problems)} problem(s)", *(f"  {p}" for p in exc.problems)]
    )


def _guarded(call: Callable[[], T], bars: dict[str, Any], interrupted: str) -> T | int:
    """``call()``, closing the progress bar in ``bars`` after it; a ConfigError, InvalidInput or
    Ctrl-C becomes its message on stderr and the exit code (2, 2, 130)."""
    err = Console(stderr=True)
    try:
        try:
            return call()
        finally:
            if "bar" in bars:
                bars["bar"].__exit__(None, None, None)
    except ConfigError as exc:
        err.print(_problems(exc), highlight=False, markup=False)
        return EXIT_INVALID
    except InvalidInput as exc:
        err.print(f"invalid input: {exc}", highlight=False, markup=False)
        return EXIT_INVALID
    except KeyboardInterrupt:
        err.print(interrupted, highlight=False, markup=False)
        return EXIT_INTERRUPTED


def _pivot_table(header: Sequence[str], body: Sequence[Sequence[str]], title: str) -> Table:
    t = Table(title=title, title_justify="left")
    for i, col in enumerate(header):
        t.add_column(col, justify="left" if i == 0 else "right", overflow="fold")
    for row in body:
        t.add_row(*(escape(c) for c in row))
    return t


def batch(
    config: Path,
    inputs: Sequence[str],
    out: Path,
    workers: int | None,
    address: str | None,
    sets: Sequence[str],
    task: str | None,
    duration: float | None,
    force: bool,
    quiet: bool,
    console: Console,
) -> int:
    """Run ``qpkin batch``; returns the exit code."""
    from . import retarget
    from .progress import BatchProgress
    from .summary import pivot

    state: dict[str, Any] = {}

    def on_start(total: int, todo: int) -> None:
        if not quiet:
            console.print(
                f"qpkin batch {config}: {total} job(s), {total - todo} already done, {todo} to run",
                highlight=False,
            )
        bar = BatchProgress(total, quiet=quiet)
        bar.__enter__()
        state["bar"] = bar

    def on_progress(o: Any) -> None:
        sim = float(o.metrics["run"]["simulated_s"]) if o.ok and o.metrics else 0.0
        state["bar"].advance(o.ok, sim, o.skipped)

    res = _guarded(
        lambda: retarget.run(
            config,
            list(inputs),
            out,
            workers=workers,
            address=address,
            sets=list(sets),
            task=task,
            duration=duration,
            force=force,
            on_progress=on_progress,
            on_start=on_start,
        ),
        state,
        "interrupted; finished files are kept, run the same command again to resume",
    )
    if isinstance(res, int):
        return res
    from .summary import rows

    header, body = pivot(rows(res.outcomes), res.points)
    console.print(_pivot_table(header, body, "Batch summary (one column per grid point)"))
    for o in res.failed:
        console.print(f"[red]failed[/] {o.name}: {o.error}", highlight=False)
    info = res.info
    tp = info.get("throughput_traj_s_per_s")
    console.print(
        f"{len(res.outcomes)} job(s), {len(res.ran)} run, {len(res.failed)} failed, "
        f"{res.wall_time_s:.1f} s wall"
        + (f", {tp:.2f} trajectory-s per wall-s" if tp else "")
        + f"; wrote {res.out}/summary.parquet, summary.md, report.png, runs/",
        highlight=False,
    )
    return EXIT_FAILED if res.failed else EXIT_OK


def reach(
    config: Path,
    frame: str,
    grid_spec: Sequence[str],
    out: Path,
    orientation: str,
    seeds: int,
    workers: int | None,
    address: str | None,
    quiet: bool,
    console: Console,
) -> int:
    """Run ``qpkin reach``; returns the exit code."""
    from . import reachability
    from .progress import BatchProgress

    err = Console(stderr=True)
    try:
        spec = reachability.parse_grid(grid_spec)
    except InvalidInput as exc:
        err.print(f"invalid --grid: {exc}", highlight=False, markup=False)
        return EXIT_INVALID
    state: dict[str, Any] = {}

    def on_start(total: int) -> None:
        bar = BatchProgress(total, quiet=quiet, what="chunks")
        bar.__enter__()
        state["bar"] = bar

    def on_chunk(n_ok: int) -> None:
        state["bar"].advance(True)

    res = _guarded(
        lambda: reachability.reach(
            config,
            frame,
            spec,
            out,
            orientation=orientation,
            seeds=seeds,
            workers=workers,
            address=address,
            on_start=on_start,
            on_chunk=on_chunk,
        ),
        state,
        "interrupted",
    )
    if isinstance(res, int):
        return res
    console.print(
        f"{res.cells} cell(s), {res.reachable} reachable ({100 * res.reachable / max(1, res.cells):.1f} %), "
        f"{res.wall_time_s:.1f} s wall; wrote {res.paths['map']} and {res.paths['figure']}",
        highlight=False,
    )
    return EXIT_OK
