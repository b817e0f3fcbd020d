"""The files of a run: report.png (matplotlib, Agg backend: no display needed), metrics.json and
trajectory.csv (:func:`write_outputs`).

Layout, top to bottom:

1. task errors over time on a log scale (position in mm, orientation and posture in mrad),
   next to a histogram of the QP solve time and of the whole tick (µs) and the desired vs
   actual path of each Cartesian task (top and side views, mm);
2. one panel per joint: θ(t) in rad, the joint range with the damper margin shaded orange and
   the outside of the range shaded red;
3. one panel per joint: commanded θ̇(t) (and the measured one on a dynamic plant) in rad/s, with
   the velocity bound ±θ̇_max dashed.

With a collision limit the top row has one more panel: the smallest distance of any monitored
pair over time (mm; a gap where no pair was within d_influence) against d_safe (red, dashed)
and d_influence (grey, dotted), the ticks where a collision row bound marked below it.

**Drawn in two steps** (:class:`ReportFigure`). Most of the figure is known before the first
tick from the :class:`~qpkin.run.runner.RunStart` (the joints, their bounds, the planned time
axis): every joint panel whose axis limits are fixed by bounds (a finite range; a velocity
bound) is drawn then, everything but its curves, into the Agg canvas, and that background is
kept. Once the run is done only the curves are drawn over it, then the legends and the axes'
frames again (so they stay on top, as in one drawing), and the panels whose limits depend on the
data (the top row; a joint panel without a finite range or bound) are drawn whole into their
blank places. A test checks the result against one complete drawing of the same figure
(``savefig``). The time axes span the planned run, so an interrupted run shows where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .runner import RunResult, RunStart

# The runner (and with it the config models, the controller and MuJoCo) is imported where it is
# used, not here: `qpkin run` forks its report process (BackgroundReport) right after importing
# this module, before it loads that stack, so that matplotlib loads on the other core meanwhile.

#: Errors below this are drawn at this value on the log axis (mm or mrad).
ERROR_FLOOR = 1e-6
#: The joint curves are drawn over the bound lines (zorder 2) and under the axes' frames (2.5).
CURVE_Z = 2.1
#: Resolution of report.png (dots per inch of its 16 × 12 in figure, or wider for many joints).
DPI = 90
#: zlib level of report.png: 3 encodes ~30 % faster than Pillow's default 6, for a 1 % larger file.
PNG_COMPRESSION = 3


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _few_ticks(ax: Any) -> None:
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(4))
    ax.yaxis.set_major_locator(MaxNLocator(5))


def time_limits(start: RunStart) -> tuple[float, float]:
    """The time axis of every panel over t (s): the planned run with 5 % margins (matplotlib's
    default autoscale margins for a complete run)."""
    span = max(start.t_end, start.dt)
    return -0.05 * span, start.t_end + 0.05 * span


class ReportFigure:
    """The report of one run, laid out from its :class:`RunStart` and finished with its result
    (module docstring: the two steps).

    ``ReportFigure(start)`` builds the figure and draws its static part (``background=False``:
    not yet); :meth:`finish` adds a result of that start and writes the PNG; :meth:`save_full`
    writes the same figure with one complete drawing instead (the reference the tests compare
    with, on a figure built with ``background=False``).
    """

    def __init__(self, start: RunStart, background: bool = True) -> None:
        plt = _pyplot()
        self.start = start
        n = len(start.joint_names)
        cols = max(n, 3)
        collision = start.collision is not None
        fig = plt.figure(figsize=(max(16.0 + 4.0 * collision, 2.3 * cols), 12.0), dpi=DPI)
        ratios = [2.3, 1.3, 1.0, 1.0] + ([1.8] if collision else [])
        top = fig.add_gridspec(1, len(ratios), width_ratios=ratios, left=0.05, right=0.985,
                               top=0.92, bottom=0.66, wspace=0.3)
        mid = fig.add_gridspec(1, n, left=0.05, right=0.985, top=0.59, bottom=0.37, wspace=0.35)
        bot = fig.add_gridspec(1, n, left=0.05, right=0.985, top=0.29, bottom=0.06, wspace=0.35)
        self.fig = fig
        self.ax_err = fig.add_subplot(top[0, 0])
        self.ax_hist = fig.add_subplot(top[0, 1])
        self.ax_path = [fig.add_subplot(top[0, 2]), fig.add_subplot(top[0, 3])]
        #: The closest-distance panel (None without a collision limit).
        self.ax_dist = fig.add_subplot(top[0, 4]) if collision else None
        self.ax_q = [fig.add_subplot(mid[0, i]) for i in range(n)]
        self.ax_v = [fig.add_subplot(bot[0, i]) for i in range(n)]
        self.title = fig.suptitle("", fontsize=13)
        #: (axes, line, what it shows: "q", "qdot_cmd" or "qdot_meas", joint index)
        self.curves: list[tuple[Any, Any, str, int]] = []
        self.static: list[Any] = []  # joint panels whose limits the start fixes
        self._joint_panels()
        self._background: Any = None
        self._finished = False
        if background:
            self._draw_background()
            self._make_ticks()

    # -- the part known before the run ----------------------------------------------------------

    def _joint_panels(self) -> None:
        """Joint positions with their range and margin band; joint velocities with their bound."""
        start, bd = self.start, self.start.bounds
        xlim = time_limits(start)
        for i, ax in enumerate(self.ax_q):
            lo, hi = float(bd.q_min[i]), float(bd.q_max[i])
            (line,) = ax.plot([], [], lw=1.3, color="C0", zorder=CURVE_Z, label=r"$\theta$ measured")
            self.curves.append((ax, line, "q", i))
            if math.isfinite(lo) and math.isfinite(hi):
                pad = 0.08 * (hi - lo)
                ax.set_ylim(lo - pad, hi + pad)
                ax.axhspan(lo - pad, lo, color="red", alpha=0.18, label="outside range")
                ax.axhspan(hi, hi + pad, color="red", alpha=0.18)
                if bd.margin:
                    ax.axhspan(lo, lo + bd.margin, color="orange", alpha=0.3, label="margin band")
                    ax.axhspan(hi - bd.margin, hi, color="orange", alpha=0.3)
                self.static.append(ax)
            self._joint_axis(ax, i, xlim)
        self.ax_q[0].set_ylabel(r"joint position $\theta$ [rad]")
        self.ax_q[0].legend(loc="lower left", fontsize=8)
        dynamic = start.plant != "ideal"
        for i, ax in enumerate(self.ax_v):
            (line,) = ax.plot([], [], lw=1.2, color="C2", zorder=CURVE_Z, label=r"$\dot\theta$ commanded")
            self.curves.append((ax, line, "qdot_cmd", i))
            if dynamic:
                (meas,) = ax.plot([], [], lw=0.8, color="C1", alpha=0.8, zorder=CURVE_Z,
                                  label=r"$\dot\theta$ measured")
                self.curves.append((ax, meas, "qdot_meas", i))
            if bd.v_max is not None:
                v = float(bd.v_max[i])
                ax.axhline(v, color="red", ls="--", lw=1, label=r"$\pm\dot\theta_{max}$")
                ax.axhline(-v, color="red", ls="--", lw=1)
                ax.set_ylim(-1.15 * v, 1.15 * v)
                self.static.append(ax)
            self._joint_axis(ax, i, xlim)
        self.ax_v[0].set_ylabel(r"joint velocity $\dot\theta$ [rad/s]")
        self.ax_v[0].legend(loc="lower left", fontsize=8)

    def _joint_axis(self, ax: Any, i: int, xlim: tuple[float, float]) -> None:
        ax.set_xlim(*xlim)
        ax.set_title(self.start.joint_names[i], fontsize=10)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        _few_ticks(ax)

    def _dynamic_axes(self) -> list[Any]:
        """The axes drawn only once the data is in: the top row and the joint panels whose limits
        the data sets."""
        dist = [self.ax_dist] if self.ax_dist is not None else []
        return [self.ax_err, self.ax_hist, *self.ax_path, *dist,
                *(ax for ax in (*self.ax_q, *self.ax_v) if ax not in self.static)]

    def _draw_background(self) -> None:
        """Draw everything known now (the static panels without their curves and legends) and
        keep those pixels."""
        hidden = [*self._dynamic_axes(), *(line for _, line, _, _ in self.curves)]
        hidden += [ax.get_legend() for ax in self.static if ax.get_legend() is not None]
        for artist in hidden:
            artist.set_visible(False)
        self.fig.canvas.draw()
        self._background = self.fig.canvas.copy_from_bbox(self.fig.bbox)
        for artist in hidden:
            artist.set_visible(True)

    def _make_ticks(self) -> None:
        """Create the tick objects the data-dependent panels will need (matplotlib creates them
        on their first drawing and reuses them; making them now takes that off the drawing
        after the run). The error panel is logarithmic: ~8 minor ticks per decade."""
        self.ax_err.set_yscale("log")
        self.ax_err.yaxis.get_major_ticks(16)
        self.ax_err.yaxis.get_minor_ticks(128)
        for ax in (self.ax_err, self.ax_hist, *self.ax_path):
            ax.xaxis.get_major_ticks(10)
        for ax in (self.ax_hist, *self.ax_path):
            ax.yaxis.get_major_ticks(10)

    # -- the data --------------------------------------------------------------------------------

    def _add_data(self, result: RunResult) -> None:
        """Fill in the curves, the title and the data-dependent panels."""
        log = result.log
        series = {"q": log.q, "qdot_cmd": log.qdot_cmd, "qdot_meas": log.qdot_meas}
        for _, line, what, i in self.curves:
            line.set_data(log.t, series[what][:, i])
        for ax in (*self.ax_q, *self.ax_v):
            if ax not in self.static:
                ax.relim()
                ax.autoscale_view(scalex=False)
        self._title(result)
        t_tr = float(result.metrics.get("run", {}).get("transient_s") or 0.0)
        self._errors(result, t_tr)
        self._histogram(result)
        self._paths(result, t_tr)
        if self.ax_dist is not None:
            self._distances(result, self.ax_dist)

    def _title(self, result: RunResult) -> None:
        self.title.set_text(report_title(result))

    def _errors(self, result: RunResult, t_tr: float) -> None:
        """Task errors over time, log scale, the start transient shaded."""
        from .runner import channel_values

        ax = self.ax_err
        t = result.log.t
        lows: list[float] = []
        for ch in result.channels:
            e = channel_values(result.log, ch)
            rms = float(np.sqrt(np.mean(e * e))) if e.size else math.nan
            pos = e[e > ERROR_FLOOR]
            if pos.size:
                lows.append(float(np.percentile(pos, 1)))
            label = f"{ch.label} [{ch.unit}] (RMS {rms:.3g})"
            ax.semilogy(t, np.maximum(e, ERROR_FLOOR), lw=1.2, label=label)
        if lows:
            ax.set_ylim(bottom=max(ERROR_FLOOR, 0.3 * min(lows)))
        ax.set_xlim(*time_limits(self.start))
        if t_tr > 0:
            ax.axvspan(0.0, t_tr, color="grey", alpha=0.18, label=f"start transient (0–{t_tr:.3g} s)")
        ax.set_title("Task error (norm over the controlled axes, log scale)")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("error [mm] (position), [mrad] (orientation, posture)")
        ax.grid(True, which="both", alpha=0.3)
        if result.channels:
            ax.legend(loc="best", fontsize=9)

    def _histogram(self, result: RunResult) -> None:
        """Histogram of the QP solve time and of the whole controller step (µs)."""
        ax = self.ax_hist
        log = result.log
        solve = log.solve_time_s * 1e6
        tick = log.tick_time_s * 1e6
        if log.ticks:
            hi = float(np.percentile(tick, 99.5)) * 1.2
            bins = np.linspace(0.0, max(hi, 1.0), 60)
            for data, label, alpha in ((tick, "whole tick (step)", 0.55), (solve, "QP solve", 0.75)):
                counts_k, _ = np.histogram(np.clip(data, 0, bins[-1]), bins=bins)
                ax.stairs(counts_k, bins, fill=True, alpha=alpha, label=label)
            for x, style in ((np.percentile(solve, 50), "-"), (np.percentile(solve, 99), "--")):
                ax.axvline(float(x), color="k", ls=style, lw=1)
            ax.text(
                0.98,
                0.95,
                f"solve p50 {np.percentile(solve, 50):.0f} µs (—)\n"
                f"solve p99 {np.percentile(solve, 99):.0f} µs (--)"
                f"\ntick p50 {np.percentile(tick, 50):.0f} µs",
                transform=ax.transAxes,
                ha="right",
                va="top",
                fontsize=9,
                bbox={"boxstyle": "round", "fc": "white", "alpha": 0.8},
            )
        ax.set_title("Time per tick: QP solve and whole controller step")
        ax.set_xlabel("time [µs] (the last bin collects everything beyond it)")
        ax.set_ylabel("ticks")
        ax.legend(loc="center right", fontsize=9)

    def _paths(self, result: RunResult, t_tr: float) -> None:
        """Desired vs actual path of each Cartesian task: top view (x, y) and side view (x, z), mm."""
        log = result.log
        axes = self.ax_path
        k_tr = round(t_tr / log.dt) if log.dt > 0 else 0
        for ax, (i, j, title) in zip(axes, ((0, 1, "top view"), (0, 2, "side view")), strict=True):
            for n, (task, actual) in enumerate(log.path.items()):
                desired = log.target_path[task]
                a, d = 1e3 * actual, 1e3 * desired
                ax.plot(d[:, i], d[:, j], color="C1", lw=2.2, alpha=0.8,
                        label=f"{task} desired" if not n else None)
                ax.plot(a[k_tr:, i], a[k_tr:, j], color="C0", lw=0.9,
                        label=f"{task} actual" if not n else None)
                if k_tr:
                    ax.plot(a[: k_tr + 1, i], a[: k_tr + 1, j], color="C3", lw=1.2,
                            label="actual, start transient" if not n else None)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"Path, {title} [mm]", fontsize=10)
            ax.set_xlabel("xyz"[i] + " [mm]")
            ax.set_ylabel("xyz"[j] + " [mm]")
            ax.grid(True, alpha=0.3)
            _few_ticks(ax)
        if log.path:
            axes[0].legend(loc="best", fontsize=8)
        else:
            for ax in axes:
                ax.text(0.5, 0.5, "no Cartesian task", ha="center", va="center", transform=ax.transAxes)

    def _distances(self, result: RunResult, ax: Any) -> None:
        """The smallest monitored distance over time against d_safe and d_influence (mm)."""
        log = result.log
        bounds = result.collision
        assert bounds is not None  # the panel exists only with a collision limit
        d = 1e3 * log.min_distance
        ax.plot(log.t, d, color="C0", lw=1.3, label="smallest distance (any monitored pair)")
        ax.axhline(1e3 * bounds.d_safe, color="red", ls="--", lw=1.2,
                   label=f"d_safe {1e3 * bounds.d_safe:g} mm")
        ax.axhline(1e3 * bounds.d_influence, color="grey", ls=":", lw=1.2,
                   label=f"d_influence {1e3 * bounds.d_influence:g} mm")
        binding = log.collision_binding
        if binding.any():
            y = np.full(log.ticks, 0.25 * 1e3 * bounds.d_safe)
            ax.plot(log.t[binding], y[binding], "|", color="C3", ms=6, alpha=0.5,
                    label="a collision row binds")
        closest = result.metrics.get("collision", {})
        if closest.get("min_distance_m") is not None:
            ax.plot([closest["t_min_s"]], [1e3 * closest["min_distance_m"]], "o", color="C3",
                    label=f"min {1e3 * closest['min_distance_m']:.2f} mm ({closest['closest_pair']})")
        ax.set_ylim(0.0, 1.15e3 * bounds.d_influence)
        ax.set_xlim(*time_limits(self.start))
        ax.set_title("Collision: closest distance vs d_safe [mm]", fontsize=10)
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("distance [mm]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)

    # -- writing ---------------------------------------------------------------------------------

    def _check(self, result: RunResult) -> None:
        from .runner import RunStart

        if self._finished:
            raise RuntimeError("a ReportFigure draws one run; build another for the next")
        if not RunStart.of(result).same_as(self.start):
            raise ValueError("the result is not of the run this report was laid out for")
        self._finished = True

    def finish(self, result: RunResult, path: Path) -> None:
        """Draw ``result`` (a run of this figure's start) over the kept background into ``path``."""
        import matplotlib.image

        self._check(result)
        if self._background is None:
            self._draw_background()
        self._add_data(result)
        fig = self.fig
        canvas = fig.canvas
        canvas.restore_region(self._background)
        for ax, line, _, _ in self.curves:
            if ax in self.static:
                ax.draw_artist(line)
        for ax in self.static:  # what one drawing puts over the curves: frames, legends
            for spine in ax.spines.values():
                ax.draw_artist(spine)
            if ax.get_legend() is not None:
                ax.draw_artist(ax.get_legend())
        for ax in self._dynamic_axes():
            fig.draw_artist(ax)
        fig.draw_artist(self.title)
        matplotlib.image.imsave(path, np.asarray(canvas.buffer_rgba()), format="png", dpi=fig.dpi,
                                pil_kwargs={"compress_level": PNG_COMPRESSION})
        self.close()

    def save_full(self, result: RunResult, path: Path) -> None:
        """Draw ``result`` the plain way: one complete drawing of the figure (``savefig``)."""
        self._check(result)
        self._add_data(result)
        self.fig.savefig(path, dpi=self.fig.dpi, pil_kwargs={"compress_level": PNG_COMPRESSION})
        self.close()

    def close(self) -> None:
        """Release the figure."""
        _pyplot().close(self.fig)


def report_title(result: RunResult) -> str:
    """The report's title: config, plant, dt, simulated time, ticks per status and, per task that
    made no progress on some ticks, how many (per reason in metrics.json and the summary)."""
    log, cfg = result.log, result.config
    counts = ", ".join(f"{k} {v}" for k, v in result.metrics.get("status", {}).items() if v)
    stalled = result.metrics.get("stalled", {})
    if stalled:
        counts += "; no progress: " + ", ".join(f"{k} {sum(v.values())}" for k, v in stalled.items())
    state = " (interrupted)" if result.interrupted else (" (FAILED)" if result.failure else "")
    return (
        f"qpkin run: {cfg.name or cfg.source}{state} — plant {result.plant}"
        f"{f' ({result.servo} servo)' if result.servo else ''}, "
        f"dt {log.dt * 1e3:g} ms, {log.ticks * log.dt:.2f} s simulated; status: {counts}"
    )


def write_report(result: RunResult, path: Path) -> None:
    """Draw the report of ``result`` into ``path`` (PNG)."""
    from .runner import RunStart

    ReportFigure(RunStart.of(result)).finish(result, path)


def write_outputs(result: RunResult, out: Path, report: BackgroundReport | None = None) -> dict[str, Path]:
    """Write report.png, metrics.json and trajectory.csv into ``out`` (created if needed).

    ``report`` is a started :class:`BackgroundReport` that draws report.png while the other files
    are written (``report.submit`` may have been called already); without it the report is
    drawn here.
    """
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "metrics": out / "metrics.json",
        "trajectory": out / "trajectory.csv",
        "report": out / "report.png",
    }
    drawer = report if report is not None else BackgroundReport()
    if not drawer.submitted:
        drawer.submit(result, paths["report"])
    from .runner import write_csv

    paths["metrics"].write_text(json.dumps(result.metrics, indent=2, allow_nan=False) + "\n")
    write_csv(result, paths["trajectory"])
    drawer.wait()
    return paths


@dataclasses.dataclass(frozen=True)
class ConfigLabel:
    """What the report shows of a configuration: its name and source."""

    name: str | None
    source: str | None


class BackgroundReport:
    """Draws report.png in a forked process that loads matplotlib while the run goes.

    Started before the run (:meth:`start`), it imports matplotlib and warms its font and
    renderer caches on the other core; :meth:`prepare` hands it the run's start (it then lays
    out the figure and draws its static part while the loop runs, :class:`ReportFigure`);
    :meth:`submit` hands it the finished run, and :meth:`wait` returns once the PNG is written
    (the caller writes the other files meanwhile). Where ``fork`` is not available the report
    is drawn in the calling process instead, in :meth:`wait`.
    """

    def __init__(self) -> None:
        self._conn: Any = None
        self._proc: Any = None
        self._inline: tuple[RunResult, Path] | None = None
        #: True once a run was handed over (:meth:`submit`).
        self.submitted = False

    def start(self) -> BackgroundReport:
        import multiprocessing as mp

        if "fork" not in mp.get_all_start_methods():
            return self
        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_report_worker, args=(child, self._conn), daemon=True,
                                 name="qpkin-report")
        self._proc.start()
        child.close()
        return self

    def prepare(self, start: RunStart) -> None:
        """Lay out the report of the run that starts now (``runner.run(on_start=...)``)."""
        if self._conn is not None:
            self._conn.send(("start", start))

    def submit(self, result: RunResult, path: Path) -> None:
        """Start drawing ``result`` into ``path``.

        The configuration travels as its name and source only (all the report shows of it): the
        config model is rebuilt whenever a kind registers, so it does not pickle by class.
        """
        self.submitted = True
        if self._conn is None:
            self._inline = (result, path)
            return
        label = ConfigLabel(result.config.name, result.config.source)
        self._conn.send(("draw", dataclasses.replace(result, config=label), Path(path)))  # type: ignore[arg-type]

    def wait(self, timeout: float = 300.0) -> None:
        """Block until the submitted report is written; re-raises a drawing error."""
        if self._inline is not None:
            write_report(*self._inline)
            self._inline = None
            return
        if self._conn is None:
            return
        if not self._conn.poll(timeout):
            self.close()
            raise TimeoutError(f"report.png was not drawn within {timeout:g} s")
        error = self._conn.recv()
        self.close()
        if error:
            raise RuntimeError(f"drawing report.png failed: {error}")

    def close(self) -> None:
        """End the worker (nothing submitted: it just exits)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._proc is not None:
            self._proc.join(5)
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc = None


def _warm_up() -> None:
    """Import matplotlib and draw a small figure with text once (font and renderer caches)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.semilogy([0.0, 1.0], [1.0, 10.0], label="θ̇ µs")
    ax.set_title("warm up")
    ax.legend()
    fig.canvas.draw()
    plt.close(fig)


def _report_worker(conn: Any, parent_end: Any = None) -> None:  # pragma: no cover - forked child
    """Draw one report: ``("start", RunStart)`` (optional) lays it out, ``("draw", result, path)``
    finishes it (laid out anew if it is not of that start) and answers "" or the error.

    ``parent_end``, the parent's end of the pipe that the fork copied here, is closed first: then
    the parent's end lives only in the parent, and a parent that dies however it dies (a SIGKILL
    too) gives this process end-of-file, and it exits.

    The garbage collector stays off: a one-shot process whose drawing makes little garbage,
    where collections walking the inherited heap cost ~15 % of the drawing. It runs at a lower
    priority (nice +10): it draws on a core the loop leaves free, and on a machine without one it
    yields to the loop instead of slowing it.
    """
    import contextlib
    import gc
    import os
    import signal

    if parent_end is not None:
        parent_end.close()
    gc.disable()
    with contextlib.suppress(OSError):  # not allowed here: draw at the caller's priority
        os.nice(10)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    _warm_up()
    from .runner import RunStart  # what the messages unpickle to, imported while the run starts

    figure: ReportFigure | None = None
    try:
        while True:
            try:
                message = conn.recv()
            except EOFError:
                return
            if message[0] == "start":
                if figure is not None and figure.start.same_as(message[1]):
                    continue  # laid out for this run already
                if figure is not None:
                    figure.close()
                try:
                    figure = ReportFigure(message[1])
                except Exception:  # laid out again with the result; an error that persists is sent then
                    figure = None
                continue
            _, result, path = message
            try:
                start = RunStart.of(result)
                if figure is None or not figure.start.same_as(start):
                    if figure is not None:
                        figure.close()
                    figure = ReportFigure(start)
                figure.finish(result, path)
                conn.send("")
            except Exception as exc:  # reported to the parent, which raises it
                conn.send(f"{type(exc).__name__}: {exc}")
            return
    finally:
        conn.close()
