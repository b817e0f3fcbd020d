"""The files of a run: report.png (matplotlib, Agg backend: no display needed), metrics.json and
trajectory.csv (:func:`write_outputs`).

Layout, top to bottom:

1. task errors over time on a log scale (position in mm, orientation and posture in mrad),
   next to a histogram of the QP solve time and of the whole tick (µs);
2. one panel per joint: θ(t) in rad, the joint range with the damper margin shaded orange and
   the outside of the range shaded red;
3. one panel per joint: commanded θ̇(t) (and the measured one on a dynamic plant) in rad/s, with
   the velocity bound ±θ̇_max dashed.

With a collision limit the top row has one more panel: the smallest distance of any monitored
pair over time (mm; a gap where no pair was within d_influence) against d_safe (red, dashed)
and d_influence (grey, dotted), the ticks where a collision row bound marked below it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .runner import RunResult, channel_values, write_csv

#: Errors below this are drawn at this value on the log axis (mm or mrad).
ERROR_FLOOR = 1e-6


def _figure(n_joints: int, collision: bool = False) -> tuple[Any, Any, Any, Any, list[Any], list[Any], Any]:
    """The figure and its axes, laid out by hand (a fixed grid: no layout engine to solve); the
    last is the distance panel (None without a collision limit)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = max(n_joints, 3)
    fig = plt.figure(figsize=(max(16.0 + 4.0 * collision, 2.3 * cols), 12.0))
    ratios = [2.3, 1.3, 1.0, 1.0] + ([1.8] if collision else [])
    top = fig.add_gridspec(1, len(ratios), width_ratios=ratios, left=0.05, right=0.985,
                           top=0.92, bottom=0.66, wspace=0.3)
    ax_err = fig.add_subplot(top[0, 0])
    ax_hist = fig.add_subplot(top[0, 1])
    ax_path = [fig.add_subplot(top[0, 2]), fig.add_subplot(top[0, 3])]
    ax_dist = fig.add_subplot(top[0, 4]) if collision else None
    mid = fig.add_gridspec(1, n_joints, left=0.05, right=0.985, top=0.59, bottom=0.37, wspace=0.35)
    bot = fig.add_gridspec(1, n_joints, left=0.05, right=0.985, top=0.29, bottom=0.06, wspace=0.35)
    ax_q = [fig.add_subplot(mid[0, i]) for i in range(n_joints)]
    ax_v = [fig.add_subplot(bot[0, i]) for i in range(n_joints)]
    return fig, ax_err, ax_hist, ax_path, ax_q, ax_v, ax_dist


def _distances(result: RunResult, ax: Any) -> None:
    """The smallest monitored distance over time against d_safe and d_influence (mm)."""
    log = result.log
    bounds = result.collision
    assert bounds is not None
    d = 1e3 * log.min_distance
    ax.plot(log.t, d, color="C0", lw=1.3, label="smallest distance (any monitored pair)")
    ax.axhline(1e3 * bounds.d_safe, color="red", ls="--", lw=1.2, label=f"d_safe {1e3 * bounds.d_safe:g} mm")
    ax.axhline(1e3 * bounds.d_influence, color="grey", ls=":", lw=1.2,
               label=f"d_influence {1e3 * bounds.d_influence:g} mm")
    binding = log.collision_binding
    if binding.any():
        y = np.full(log.ticks, 0.25 * 1e3 * bounds.d_safe)
        ax.plot(log.t[binding], y[binding], "|", color="C3", ms=6, alpha=0.5, label="a collision row binds")
    closest = result.metrics.get("collision", {})
    if closest.get("min_distance_m") is not None:
        ax.plot([closest["t_min_s"]], [1e3 * closest["min_distance_m"]], "o", color="C3",
                label=f"min {1e3 * closest['min_distance_m']:.2f} mm ({closest['closest_pair']})")
    ax.set_ylim(0.0, 1.15e3 * bounds.d_influence)
    ax.set_title("Collision: closest distance vs d_safe [mm]", fontsize=10)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("distance [mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)


def _few_ticks(ax: Any) -> None:
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(4))
    ax.yaxis.set_major_locator(MaxNLocator(5))


def _paths(result: RunResult, axes: list[Any], t_tr: float) -> None:
    """Desired vs actual path of each Cartesian task: top view (x, y) and side view (x, z), mm."""
    log = result.log
    k_tr = round(t_tr / log.dt) if log.dt > 0 else 0
    for ax, (i, j, title) in zip(axes, ((0, 1, "top view"), (0, 2, "side view")), strict=True):
        for n, (task, actual) in enumerate(log.path.items()):
            desired = log.target_path[task]
            a, d = 1e3 * actual, 1e3 * desired
            ax.plot(d[:, i], d[:, j], color="C1", lw=2.2, alpha=0.8,
                    label=f"{task} desired" if not n else None)
            ax.plot(a[k_tr:, i], a[k_tr:, j], color="C0", lw=0.9, label=f"{task} actual" if not n else None)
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
    log = result.log
    names = log.joint_names
    n = len(names)
    fig, ax_err, ax_hist, ax_path, ax_q, ax_v, ax_dist = _figure(n, result.collision is not None)
    t = log.t
    t_tr = float(result.metrics.get("run", {}).get("transient_s") or 0.0)
    fig.suptitle(report_title(result), fontsize=13)

    # 1. task errors
    lows: list[float] = []
    for ch in result.channels:
        e = channel_values(log, ch)
        rms = float(np.sqrt(np.mean(e * e))) if e.size else math.nan
        pos = e[e > ERROR_FLOOR]
        if pos.size:
            lows.append(float(np.percentile(pos, 1)))
        ax_err.semilogy(
            t, np.maximum(e, ERROR_FLOOR), lw=1.2, label=f"{ch.label} [{ch.unit}] (RMS {rms:.3g})"
        )
    if lows:
        ax_err.set_ylim(bottom=max(ERROR_FLOOR, 0.3 * min(lows)))
    if t_tr > 0:
        ax_err.axvspan(0.0, t_tr, color="grey", alpha=0.18, label=f"start transient (0–{t_tr:.3g} s)")
    ax_err.set_title("Task error (norm over the controlled axes, log scale)")
    ax_err.set_xlabel("time t [s]")
    ax_err.set_ylabel("error [mm] (position), [mrad] (orientation, posture)")
    ax_err.grid(True, which="both", alpha=0.3)
    if result.channels:
        ax_err.legend(loc="best", fontsize=9)

    # solve-time histogram
    solve = log.solve_time_s * 1e6
    tick = log.tick_time_s * 1e6
    if log.ticks:
        hi = float(np.percentile(tick, 99.5)) * 1.2
        bins = np.linspace(0.0, max(hi, 1.0), 60)
        for data, label, alpha in ((tick, "whole tick (step)", 0.55), (solve, "QP solve", 0.75)):
            counts_k, _ = np.histogram(np.clip(data, 0, bins[-1]), bins=bins)
            ax_hist.stairs(counts_k, bins, fill=True, alpha=alpha, label=label)
        for x, style in ((np.percentile(solve, 50), "-"), (np.percentile(solve, 99), "--")):
            ax_hist.axvline(float(x), color="k", ls=style, lw=1)
        ax_hist.text(
            0.98,
            0.95,
            f"solve p50 {np.percentile(solve, 50):.0f} µs (—)\n"
            f"solve p99 {np.percentile(solve, 99):.0f} µs (--)"
            f"\ntick p50 {np.percentile(tick, 50):.0f} µs",
            transform=ax_hist.transAxes,
            ha="right",
            va="top",
            fontsize=9,
            bbox={"boxstyle": "round", "fc": "white", "alpha": 0.8},
        )
    ax_hist.set_title("Time per tick: QP solve and whole controller step")
    ax_hist.set_xlabel("time [µs] (the last bin collects everything beyond it)")
    ax_hist.set_ylabel("ticks")
    ax_hist.legend(loc="center right", fontsize=9)
    _paths(result, ax_path, t_tr)
    if ax_dist is not None:
        _distances(result, ax_dist)

    # 2. joint positions with limits
    bd = result.bounds
    for i, ax in enumerate(ax_q):
        lo, hi = float(bd.q_min[i]), float(bd.q_max[i])
        ax.plot(t, log.q[:, i], lw=1.3, color="C0", label=r"$\theta$ measured")
        if math.isfinite(lo) and math.isfinite(hi):
            pad = 0.08 * (hi - lo)
            ax.set_ylim(lo - pad, hi + pad)
            ax.axhspan(lo - pad, lo, color="red", alpha=0.18, label="outside range")
            ax.axhspan(hi, hi + pad, color="red", alpha=0.18)
            if bd.margin:
                ax.axhspan(lo, lo + bd.margin, color="orange", alpha=0.3, label="margin band")
                ax.axhspan(hi - bd.margin, hi, color="orange", alpha=0.3)
        ax.set_title(names[i], fontsize=10)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        _few_ticks(ax)
    ax_q[0].set_ylabel(r"joint position $\theta$ [rad]")
    ax_q[0].legend(loc="lower left", fontsize=8)

    # 3. joint velocities with bounds
    dynamic = result.plant != "ideal"
    for i, ax in enumerate(ax_v):
        ax.plot(t, log.qdot_cmd[:, i], lw=1.2, color="C2", label=r"$\dot\theta$ commanded")
        if dynamic:
            ax.plot(t, log.qdot_meas[:, i], lw=0.8, color="C1", alpha=0.8, label=r"$\dot\theta$ measured")
        if bd.v_max is not None:
            v = float(bd.v_max[i])
            ax.axhline(v, color="red", ls="--", lw=1, label=r"$\pm\dot\theta_{max}$")
            ax.axhline(-v, color="red", ls="--", lw=1)
            ax.set_ylim(-1.15 * v, 1.15 * v)
        ax.set_title(names[i], fontsize=10)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        _few_ticks(ax)
    ax_v[0].set_ylabel(r"joint velocity $\dot\theta$ [rad/s]")
    ax_v[0].legend(loc="lower left", fontsize=8)

    fig.savefig(path, dpi=90)
    import matplotlib.pyplot as plt

    plt.close(fig)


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
    renderer caches on the other core; :meth:`submit` hands it the finished run, and
    :meth:`wait` returns once the PNG is written (the caller writes the other files meanwhile).
    Where ``fork`` is not available the report is drawn in the calling process instead.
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
        self._proc = ctx.Process(target=_report_worker, args=(child,), daemon=True, name="qpkin-report")
        self._proc.start()
        child.close()
        return self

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
        self._conn.send((dataclasses.replace(result, config=label), Path(path)))  # type: ignore[arg-type]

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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.semilogy([0.0, 1.0], [1.0, 10.0], label="θ̇ µs")
    ax.set_title("warm up")
    ax.legend()
    fig.canvas.draw()
    plt.close(fig)


def _report_worker(conn: Any) -> None:  # pragma: no cover - runs in the forked child
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    _warm_up()
    try:
        job = conn.recv()
    except EOFError:
        return
    try:
        write_report(*job)
        conn.send("")
    except Exception as exc:  # reported to the parent, which raises it
        conn.send(f"{type(exc).__name__}: {exc}")
    finally:
        conn.close()
