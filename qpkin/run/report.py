"""The files of a run: report.png (matplotlib, Agg backend: no display needed), metrics.json and
trajectory.csv (:func:`write_outputs`).

Layout, top to bottom:

1. task errors over time on a log scale (position in mm, orientation and posture in mrad),
   next to a histogram of the QP solve time and of the whole tick (µs);
2. one panel per joint: θ(t) in rad, the joint range with the damper margin shaded orange and
   the outside of the range shaded red;
3. one panel per joint: commanded θ̇(t) (and the measured one on a dynamic plant) in rad/s, with
   the velocity bound ±θ̇_max dashed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .runner import RunResult, channel_values, write_csv

#: Errors below this are drawn at this value on the log axis (mm or mrad).
ERROR_FLOOR = 1e-6


def _figure(n_joints: int) -> tuple[Any, Any, Any, list[Any], list[Any]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = max(n_joints, 3)
    fig = plt.figure(figsize=(max(14.0, 2.3 * cols), 11.0), layout="constrained")
    subs: Any = fig.subfigures(3, 1, height_ratios=[1.35, 1.0, 1.0])
    top, mid, bot = subs[0], subs[1], subs[2]
    ax_err, ax_hist = top.subplots(1, 2, width_ratios=[2.2, 1.0])
    ax_q = list(np.atleast_1d(mid.subplots(1, n_joints, sharex=True)))
    ax_v = list(np.atleast_1d(bot.subplots(1, n_joints, sharex=True)))
    return fig, ax_err, ax_hist, ax_q, ax_v


def write_report(result: RunResult, path: Path) -> None:
    """Draw the report of ``result`` into ``path`` (PNG)."""
    log = result.log
    names = log.joint_names
    n = len(names)
    fig, ax_err, ax_hist, ax_q, ax_v = _figure(n)
    t = log.t
    cfg = result.config
    counts = ", ".join(f"{k} {v}" for k, v in result.metrics.get("status", {}).items() if v)
    state = " (interrupted)" if result.interrupted else (" (FAILED)" if result.failure else "")
    fig.suptitle(
        f"qpkin run: {cfg.name or cfg.source}{state} — plant {result.plant}"
        f"{f' ({result.servo} servo)' if result.servo else ''}, "
        f"dt {log.dt * 1e3:g} ms, {log.ticks * log.dt:.2f} s simulated; status: {counts}",
        fontsize=13,
    )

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
        ax_hist.hist(np.clip(tick, 0, bins[-1]), bins=bins, alpha=0.55, label="whole tick (step)")
        ax_hist.hist(np.clip(solve, 0, bins[-1]), bins=bins, alpha=0.75, label="QP solve")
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
    ax_v[0].set_ylabel(r"joint velocity $\dot\theta$ [rad/s]")
    ax_v[0].legend(loc="lower left", fontsize=8)

    fig.savefig(path, dpi=90)
    import matplotlib.pyplot as plt

    plt.close(fig)


def write_outputs(result: RunResult, out: Path) -> dict[str, Path]:
    """Write report.png, metrics.json and trajectory.csv into ``out`` (created if needed)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "metrics": out / "metrics.json",
        "trajectory": out / "trajectory.csv",
        "report": out / "report.png",
    }
    paths["metrics"].write_text(json.dumps(result.metrics, indent=2, allow_nan=False) + "\n")
    write_csv(result, paths["trajectory"])
    write_report(result, paths["report"])
    return paths
