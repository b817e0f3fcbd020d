"""The summary of a batch: one row per (grid point, input), a pivot with one column per grid
point, and the aggregate report figure.

Per-file row (``summary.parquet`` and ``summary.csv``): ``point``, ``input``, ``name``, ``ok``,
``error``, ``skipped`` (done by an earlier run), ``ticks``, ``simulated_s``, ``wall_time_s``
(load + run of the job, s), ``fallback_ticks``, ``limit_active_share`` (ticks with ≥ 1 bound
active / ticks), and per reported error channel ``<task>.<quantity>.rms_<unit>`` and
``.max_<unit>`` (the numbers of ``qpkin run``'s task table).

Pivot (``summary.md`` and the console): rows are measures aggregated over the files of a grid
point (files ok / failed, mean of the per-file RMS, max of the per-file max, fallback ticks,
mean limit-active share, trajectory seconds, summed job wall time), one column per grid point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .execute import JobOutcome

__all__ = ["pivot", "rows", "write_figure", "write_tables"]


def _channels(metrics: dict[str, Any]) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for task, entry in metrics.get("tasks", {}).items():
        for key, value in entry.items():
            if "_rms_" in key or "_max_" in key:
                quantity, _, rest = key.partition("_rms_") if "_rms_" in key else key.partition("_max_")
                stat = "rms" if "_rms_" in key else "max"
                out[f"{task}.{quantity}.{stat}_{rest}"] = value
    return out


def rows(outcomes: Sequence[JobOutcome]) -> list[dict[str, Any]]:
    """One flat record per outcome (module docstring), in the order given."""
    out = []
    for o in outcomes:
        rec: dict[str, Any] = {
            "point": o.point,
            "input": o.input,
            "name": o.name,
            "ok": o.ok,
            "error": o.error,
            "skipped": o.skipped,
        }
        m = o.metrics or {}
        run = m.get("run", {})
        status = m.get("status", {})
        rec["ticks"] = run.get("ticks")
        rec["simulated_s"] = run.get("simulated_s")
        rec["wall_time_s"] = o.wall_time_s
        rec["fallback_ticks"] = status.get("fallback", 0) if m else None
        rec["limit_active_share"] = m.get("batch", {}).get("limit_active_share") if m else None
        rec.update(_channels(m))
        out.append(rec)
    return out


def _num(values: list[Any]) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.array([float(v) for v in values if v is not None and math.isfinite(float(v))], dtype=np.float64)


def pivot(records: Sequence[dict[str, Any]], points: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    """(header, body) of the per-grid-point table: measures down, one column per point."""
    channels = sorted({k for r in records for k in r if k.count(".") >= 2})
    by_point = {p: [r for r in records if r["point"] == p] for p in points}

    def fmt(x: float) -> str:
        if not math.isfinite(x):
            return "—"
        return f"{x:.4g}"

    body: list[list[str]] = []

    def add(label: str, fn: Any) -> None:
        body.append([label] + [fn(by_point[p]) for p in points])

    add("files ok", lambda rs: str(sum(1 for r in rs if r["ok"])))
    add("files failed", lambda rs: str(sum(1 for r in rs if not r["ok"])))
    for ch in channels:
        task, quantity, stat = ch.split(".", 2)
        agg, word = (np.mean, "mean") if stat.startswith("rms") else (np.max, "max")
        unit = stat.partition("_")[2]
        label = f"{task} {quantity} {stat.partition('_')[0].upper()} [{unit}] ({word} over files)"

        def f(rs: list[dict[str, Any]], ch: str = ch, agg: Any = agg) -> str:
            v = _num([r.get(ch) for r in rs if r["ok"]])
            return fmt(float(agg(v))) if v.size else "—"

        add(label, f)
    add("fallback ticks (total)", lambda rs: str(int(sum(r["fallback_ticks"] or 0 for r in rs if r["ok"]))))

    def share(rs: list[dict[str, Any]]) -> str:
        v = _num([r.get("limit_active_share") for r in rs if r["ok"]])
        return f"{100 * float(np.mean(v)):.1f} %" if v.size else "—"

    add("ticks with an active limit (mean share)", share)
    add("trajectory time [s]", lambda rs: fmt(float(np.sum(_num([r["simulated_s"] for r in rs if r["ok"]])))))
    add("job wall time [s] (sum)", lambda rs: fmt(float(np.sum(_num([r["wall_time_s"] for r in rs])))))
    return ["measure", *points], body


def markdown(header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines) + "\n"


def write_tables(records: Sequence[dict[str, Any]], points: Sequence[str], out: Path) -> dict[str, Path]:
    """summary.parquet, summary.csv (per file) and summary.md (pivot) in ``out``."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    out.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for r in records:
        keys += [k for k in r if k not in keys]
    columns: dict[str, Any] = {}
    for k in keys:
        vals = [r.get(k) for r in records]
        if k in ("point", "input", "name", "error"):
            columns[k] = pa.array(vals, pa.string())
        elif k in ("ok", "skipped"):
            columns[k] = pa.array(vals, pa.bool_())
        elif k in ("ticks", "fallback_ticks"):
            columns[k] = pa.array(vals, pa.int64())
        else:
            columns[k] = pa.array([None if v is None else float(v) for v in vals], pa.float64())
    table = pa.table(columns) if columns else pa.table({"point": pa.array([], pa.string())})
    paths = {
        "summary": out / "summary.parquet",
        "summary_csv": out / "summary.csv",
        "pivot": out / "summary.md",
    }
    pq.write_table(table, paths["summary"])
    pacsv.write_csv(table, paths["summary_csv"])
    header, body = pivot(records, points)
    paths["pivot"].write_text(markdown(header, body), encoding="utf-8")
    return paths


def write_figure(records: Sequence[dict[str, Any]], points: Sequence[str], path: Path, title: str) -> None:
    """report.png: per-file RMS error per channel and grid point (log scale), limit-active share,
    fallbacks, and job wall time against trajectory length (the throughput of the batch)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in records if r["ok"]]
    channels = sorted({k for r in ok for k in r if k.count(".") >= 2 and ".rms_" in k})
    fig, axes = plt.subplots(2, 2, figsize=(15, 9.5), layout="constrained")
    ax_e, ax_s, ax_f, ax_w = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
    n_pts = max(1, len(points))
    width = 0.8 / max(1, len(channels))
    for ci, ch in enumerate(channels):
        data, pos = [], []
        for pi, p in enumerate(points):
            v = _num([r.get(ch) for r in ok if r["point"] == p])
            if v.size:
                data.append(np.maximum(v, 1e-9))
                pos.append(pi + (ci - (len(channels) - 1) / 2) * width)
        if data:
            bp = ax_e.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True, manage_ticks=False)
            for patch in bp["boxes"]:
                patch.set_facecolor(f"C{ci}")
                patch.set_alpha(0.6)
            task, quantity, stat = ch.split(".", 2)
            ax_e.plot(
                [], [], color=f"C{ci}", lw=6, alpha=0.6, label=f"{task} {quantity} [{stat.partition('_')[2]}]"
            )
    ax_e.set_yscale("log")
    ax_e.set_title("Per-file RMS task error (box: quartiles, whiskers 1.5 IQR)")
    ax_e.set_ylabel("RMS error [mm] (position) / [mrad] (orientation, joint)")
    if channels:
        ax_e.legend(fontsize=9)
    for ax in (ax_e, ax_s, ax_f):
        ax.set_xticks(
            range(n_pts), [p if len(p) < 40 else p[:37] + "…" for p in points], rotation=15, fontsize=8
        )
        ax.grid(True, alpha=0.3)
    rng = np.random.default_rng(0)  # jitter only, seeded so the figure is reproducible
    for pi, p in enumerate(points):
        v = _num([r.get("limit_active_share") for r in ok if r["point"] == p]) * 100
        ax_s.scatter(pi + rng.uniform(-0.2, 0.2, v.size), v, s=10, alpha=0.6, color="C0")
        fb = _num([r.get("fallback_ticks") for r in ok if r["point"] == p])
        failed = sum(1 for r in records if r["point"] == p and not r["ok"])
        ax_f.bar(
            pi - 0.2, float(fb.sum()), width=0.4, color="C3", label="fallback ticks" if pi == 0 else None
        )
        ax_f.bar(pi + 0.2, failed, width=0.4, color="k", label="failed files" if pi == 0 else None)
    ax_s.set_ylim(-3.0, 103.0)
    ax_f.set_ylim(bottom=0.0, top=max(1.0, ax_f.get_ylim()[1]))
    ax_s.set_title("Ticks with at least one active limit, per file")
    ax_s.set_ylabel("share of ticks [%]")
    ax_f.set_title("Fallback ticks (all files) and failed files, per grid point")
    ax_f.set_ylabel("count")
    ax_f.legend(fontsize=9)
    for pi, p in enumerate(points):
        sim = [(r["simulated_s"], r["wall_time_s"]) for r in ok if r["point"] == p and not r["skipped"]]
        if sim:
            a = np.array(sim, dtype=np.float64)
            ax_w.scatter(a[:, 0], a[:, 1], s=10, alpha=0.6, color=f"C{pi % 10}", label=p[:40])
    ax_w.set_title("Job wall time against trajectory length (files run by this invocation)")
    ax_w.set_xlabel("trajectory time [s]")
    ax_w.set_ylabel("job wall time [s]")
    ax_w.grid(True, alpha=0.3)
    if len(points) > 1:
        ax_w.legend(fontsize=8)
    fig.suptitle(title, fontsize=13)
    fig.savefig(path, dpi=90)
    plt.close(fig)
