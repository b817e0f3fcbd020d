"""Batch throughput on Ray: 1 and 2 workers over one generated dataset, in one run.

    python benchmarks/batch.py                       # 200 files of ~2 s, workers 1 and 2
    python benchmarks/batch.py --files 40 --workers 1 2   # a quick look

Measured, per worker count w (a fresh local Ray with ``num_cpus = w`` each time):

- **throughput**: trajectory seconds simulated per wall second of the batch's run phase
  (from the first job submitted to the last result; Ray start-up and the summary excluded);
  **scaling efficiency** = throughput(w) / (w · throughput(1));
- **worker start-up**: Ray connect time, and the time from creating the actors to all of them
  answering (process spawn, imports, the warm-up run that loads numba's compiled kernels and
  the model), with each actor's own warm-up time;
- **CPU**: the job's CPU time (``time.process_time`` in the worker), trajectory seconds per CPU
  second, and the share of the workers' wall time they got a CPU for (Σ job CPU / (w · run
  wall)): on a machine shared with other work this is what separates Ray's overhead from a
  worker waiting for a core;
- **per-file overhead**: the job's wall time minus the runner's control-loop time
  (the job's configuration rendered, parsed and validated, the controller, plant and reference
  built, the metrics computed), median over files; and the worker time per file outside the measured job,
  (w · run wall − Σ job wall) / files: writing the Parquet and JSON files, Ray's call overhead
  (serialising the job and the outcome) and any idle time between files.

A sequential in-process loop over the first ``--inline`` files (``qpkin.batch.execute.run_job``
without Ray) gives the per-file cost without any Ray machinery. The dataset comes from
``benchmarks/batch_dataset.py`` (seeded; written to a temporary directory, not committed).
Results: ``benchmarks/results/batch.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.batch_dataset import generate  # noqa: E402
from benchmarks.common import RESULTS_DIR, machine  # noqa: E402


def one(config: Path, files: list[Path], out: Path, workers: int) -> dict[str, Any]:
    import qpkin.batch

    res = qpkin.batch.run(config, files, out, workers=workers, force=True, figure=False)
    if res.failed:
        raise SystemExit(f"{len(res.failed)} file(s) failed: {res.failed[0].error}")
    info = res.info
    ok = [o for o in res.outcomes if o.metrics]
    loop = [float(o.metrics["run"]["wall_time_s"]) for o in ok if o.metrics]
    job = [o.wall_time_s for o in ok]
    cpu = [float(o.metrics["batch"]["cpu_time_s"]) for o in ok if o.metrics]
    sim = sum(float(o.metrics["run"]["simulated_s"]) for o in ok if o.metrics)
    run_wall = float(info["run_wall_s"])
    return {
        "workers": workers,
        "files": len(files),
        "trajectory_s": sim,
        "run_wall_s": run_wall,
        "throughput_traj_s_per_s": sim / run_wall,
        "files_per_s": len(files) / run_wall,
        "ray_connect_s": info["ray"]["connect_s"],
        "pool_ready_s": info["ray"]["pool_ready_s"],
        "worker_warmup_s": info["ray"]["worker_startup_s"],
        "job_wall_median_s": statistics.median(job),
        "job_cpu_median_s": statistics.median(cpu),
        "cpu_throughput_traj_s_per_cpu_s": sim / sum(cpu),
        "cpu_share_of_wall": sum(cpu) / (workers * run_wall),
        "loadavg_after": list(os.getloadavg()),
        "loop_wall_median_s": statistics.median(loop),
        "per_file_overhead_median_s": statistics.median(j - lp for j, lp in zip(job, loop, strict=True)),
        "outside_job_per_file_s": (workers * run_wall - sum(job)) / len(files),
        "total_wall_s": res.wall_time_s,
    }


def inline(config: Path, files: list[Path], out: Path) -> dict[str, Any]:
    """The same jobs run one after another in this process, without Ray."""
    from qpkin import config as cfgmod
    from qpkin.batch.execute import run_job
    from qpkin.batch.jobs import grid, make_jobs

    text = cfgmod.read_text(config)
    jobs = make_jobs(text, str(config), config.resolve().parent, files, grid([]), out)
    run_job(jobs[0])  # warm (numba, imports), not counted
    t0 = time.perf_counter()
    outs = [run_job(j) for j in jobs]
    wall = time.perf_counter() - t0
    sim = sum(float(o.metrics["run"]["simulated_s"]) for o in outs if o.metrics)
    return {
        "files": len(files),
        "wall_s": wall,
        "per_file_s": wall / len(files),
        "throughput_traj_s_per_s": sim / wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--files", type=int, default=200)
    ap.add_argument("--length", type=float, default=2.0, help="trajectory length, s")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--inline", type=int, default=40, help="files for the in-process reference")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "panda_circle.yaml")
    ap.add_argument("--out", type=Path, default=RESULTS_DIR / "batch.json")
    a = ap.parse_args()
    meta = machine()
    with tempfile.TemporaryDirectory(prefix="qpkin-batch-bench-") as tmp:
        data = Path(tmp) / "data"
        files = generate(data, a.files, a.seed, a.config, length=a.length)
        print(f"dataset: {len(files)} files of ~{a.length} s in {data}", flush=True)
        ref = inline(a.config, files[: a.inline], Path(tmp) / "inline")
        print(
            f"in-process: {ref['per_file_s'] * 1e3:.1f} ms/file, "
            f"{ref['throughput_traj_s_per_s']:.2f} traj-s/s",
            flush=True,
        )
        rows = []
        for w in a.workers:
            r = one(a.config, files, Path(tmp) / f"out-{w}", w)
            rows.append(r)
            print(
                f"workers {w}: {r['throughput_traj_s_per_s']:.2f} traj-s/s, {r['files_per_s']:.2f} files/s, "
                f"pool ready {r['pool_ready_s']:.1f} s (Ray connect {r['ray_connect_s']:.1f} s), "
                f"per-file overhead {r['per_file_overhead_median_s'] * 1e3:.1f} ms, "
                f"outside the job {r['outside_job_per_file_s'] * 1e3:.1f} ms/file, "
                f"CPU share {r['cpu_share_of_wall'] * 100:.0f} %",
                flush=True,
            )
    base = next((r for r in rows if r["workers"] == 1), None)
    for r in rows:
        r["scaling_efficiency"] = (
            r["throughput_traj_s_per_s"] / (r["workers"] * base["throughput_traj_s_per_s"]) if base else None
        )
    result = {
        "benchmark": "batch",
        "command": "python benchmarks/batch.py " + " ".join(sys.argv[1:]),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": meta,
        "loadavg_at_end": list(os.getloadavg()),
        "config": str(a.config.relative_to(ROOT)) if a.config.is_relative_to(ROOT) else str(a.config),
        "dataset": {
            "files": a.files,
            "length_s": a.length,
            "seed": a.seed,
            "generator": "benchmarks/batch_dataset.py",
        },
        "inline": ref,
        "runs": rows,
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=2) + "\n")
    for r in rows:
        eff = r["scaling_efficiency"]
        print(f"workers {r['workers']}: scaling efficiency {eff * 100:.0f} %" if eff else "", flush=True)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
