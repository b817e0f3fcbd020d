"""Batch throughput on Ray: 1 and 2 workers over one generated dataset, in one run.

    python benchmarks/batch.py                            # 200 files of ~2 s; workers 1, 2, 1, 2
    python benchmarks/batch.py --files 40 --inline 10 --repeats 1     # a quick look

Each worker count runs ``--repeats`` times (default 2, in turn: 1, 2, 1, 2) and the best run of
each is kept for the efficiency, so a burst of other work on a shared machine hits one run, not
the ratio; every run is in the JSON.

Measured, per worker count w (a fresh local Ray with ``num_cpus = w`` each time):

- **throughput**: trajectory seconds simulated per wall second of the batch's run phase
  (from the first call submitted to the last result: Ray's start, the actors' start-up and the
  summary excluded), and the same over the whole pool's life (Ray connect + actors ready + run
  phase, ``startup_and_run_wall_s``: start-up included); **scaling efficiency** =
  throughput(w) / (w · throughput(1)), for both windows;
- **worker start-up**: Ray connect time (``ray_connect_s``), and the time from creating the
  actors to all of them answering (``actors_ready_s``; ``pool_ready_s`` is the sum): process
  spawn, imports, building and checking the first configuration's parts, the warm-up ticks
  that load numba's compiled kernels; with each actor's own part of it;
- **CPU**: the job's CPU time (``time.process_time`` in the worker), trajectory seconds per CPU
  second, and the share of the workers' wall time they got a CPU for (Σ job CPU / (w · run
  wall)): on a machine shared with other work this is what separates Ray's overhead from a
  worker waiting for a core;
- **per-file overhead**: the job's wall time minus the runner's control-loop time (the job's
  configuration rendered, parsed and validated, the parts built or restored, the metrics),
  median over files; the time the job's files take to write (Parquet, JSON), median; and the
  worker time per file outside the job, (w · run wall − Σ job and write wall) / files: Ray's
  call overhead (serialising jobs and outcomes) and any idle time between calls.

Without Ray, in this process, over the first ``--inline`` files, one after another: every file
on a fresh build (``run_job(job)``, how a worker ran before it kept its parts: **before**) and on
kept parts (``run_job(job, WarmParts())``: **after**), interleaved file by file so both see the
same machine; the per-file overhead of each is the before/after of keeping the parts. And the
same files split over w plain processes (``multiprocessing``, no Ray, kept parts) started
together: the scaling this machine allows at all, the ceiling for Ray's.

The dataset comes from ``benchmarks/batch_dataset.py`` (seeded; written to a temporary
directory, not committed). Results: ``benchmarks/results/batch.json``.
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


def _median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else float("nan")


def one(config: Path, files: list[Path], out: Path, workers: int, chunk: int | None) -> dict[str, Any]:
    import qpkin.batch

    t0 = time.perf_counter()
    res = qpkin.batch.run(config, files, out, workers=workers, force=True, figure=False, chunk=chunk)
    if res.failed:
        raise SystemExit(f"{len(res.failed)} file(s) failed: {res.failed[0].error}")
    info = res.info
    ok = [o for o in res.outcomes if o.metrics]
    loop = [float(o.metrics["run"]["wall_time_s"]) for o in ok if o.metrics]
    job = [o.wall_time_s for o in ok]
    write = [o.write_time_s for o in ok]
    cpu = [float(o.metrics["batch"]["cpu_time_s"]) for o in ok if o.metrics]
    warm = sum(1 for o in ok if o.metrics and o.metrics["batch"].get("warm"))
    sim = sum(float(o.metrics["run"]["simulated_s"]) for o in ok if o.metrics)
    run_wall = float(info["run_wall_s"])
    ray_info = info["ray"]
    life = float(ray_info["pool_ready_s"]) + run_wall  # pool_ready_s includes Ray's connect
    return {
        "workers": workers,
        "files": len(files),
        "files_per_call": info.get("files_per_call"),
        "trajectory_s": sim,
        "run_wall_s": run_wall,
        "throughput_traj_s_per_s": sim / run_wall,
        "startup_and_run_wall_s": life,
        "throughput_with_startup_traj_s_per_s": sim / life,
        "files_per_s": len(files) / run_wall,
        "ray_connect_s": ray_info["connect_s"],
        "pool_ready_s": ray_info["pool_ready_s"],  # Ray connect + actors ready
        "actors_ready_s": float(ray_info["pool_ready_s"]) - float(ray_info["connect_s"]),
        "worker_warmup_s": ray_info["worker_startup_s"],
        "files_on_kept_parts": warm,
        "worker_niceness": [w.get("niceness") for w in info.get("workers_after", [])],
        "job_wall_median_s": _median(job),
        "job_cpu_median_s": _median(cpu),
        "cpu_throughput_traj_s_per_cpu_s": sim / sum(cpu),
        "cpu_share_of_wall": sum(cpu) / (workers * run_wall),
        "loadavg_after": list(os.getloadavg()),
        "loop_wall_median_s": _median(loop),
        "per_file_overhead_median_s": _median([j - lp for j, lp in zip(job, loop, strict=True)]),
        "write_median_s": _median(write),
        "outside_job_per_file_s": (workers * run_wall - sum(job) - sum(write)) / len(files),
        "total_wall_s": time.perf_counter() - t0,
    }


def _jobs(config: Path, files: list[Path], out: Path) -> list[Any]:
    from qpkin import config as cfgmod
    from qpkin.batch.jobs import grid, make_jobs

    text = cfgmod.read_text(config)
    return make_jobs(text, str(config), config.resolve().parent, files, grid([]), out)


def _costs(outs: list[Any], wall: float) -> dict[str, Any]:
    sim = sum(float(o.metrics["run"]["simulated_s"]) for o in outs if o.metrics)
    loop = [float(o.metrics["run"]["wall_time_s"]) for o in outs if o.metrics]
    return {
        "files": len(outs),
        "wall_s": wall,
        "per_file_s": wall / len(outs),
        "throughput_traj_s_per_s": sim / wall,
        "per_file_overhead_median_s": _median([o.wall_time_s - lp for o, lp in zip(outs, loop, strict=True)]),
        "write_median_s": _median([o.write_time_s for o in outs]),
        "loop_wall_median_s": _median(loop),
    }


def inline(config: Path, files: list[Path], out: Path) -> dict[str, Any]:
    """The jobs run one after another in this process, without Ray: each file on a fresh build
    (before) and on kept parts (after), interleaved file by file."""
    from qpkin.batch.execute import run_job
    from qpkin.batch.warm import WarmParts

    jobs = _jobs(config, files, out)
    parts = WarmParts()
    run_job(jobs[0])  # warm (numba, imports), not counted
    run_job(jobs[0], parts)  # builds and checks the kept parts, not counted
    cold: list[Any] = []
    warm: list[Any] = []
    t_cold = t_warm = 0.0
    for j in jobs:
        t0 = time.perf_counter()
        cold.append(run_job(j))
        t1 = time.perf_counter()
        warm.append(run_job(j, parts))
        t_cold += t1 - t0
        t_warm += time.perf_counter() - t1
    return {"fresh_build": _costs(cold, t_cold), "kept_parts": _costs(warm, t_warm)}


def _plain_worker(config: str, files: list[str], out: str, barrier: Any, queue: Any) -> None:
    """One plain process: warm up, wait for the others, run its files on kept parts."""
    from qpkin.batch.execute import run_job
    from qpkin.batch.warm import WarmParts

    jobs = _jobs(Path(config), [Path(f) for f in files], Path(out))
    parts = WarmParts()
    run_job(jobs[0], parts)
    barrier.wait()
    t0 = time.perf_counter()
    sim = 0.0
    for j in jobs:
        o = run_job(j, parts)
        sim += float(o.metrics["run"]["simulated_s"]) if o.metrics else 0.0
    queue.put((t0, time.perf_counter(), sim))


def plain_processes(config: Path, files: list[Path], out: Path, n: int) -> dict[str, Any]:
    """``files`` split over ``n`` plain processes started together (no Ray)."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(n), ctx.Queue()
    shares = [[str(f) for f in files[k::n]] for k in range(n)]
    procs = [
        ctx.Process(target=_plain_worker, args=(str(config), shares[k], str(out / f"p{k}"), barrier, queue))
        for k in range(n)
    ]
    for pr in procs:
        pr.start()
    got = [queue.get() for _ in procs]
    for pr in procs:
        pr.join()
    wall = max(g[1] for g in got) - min(g[0] for g in got)
    sim = sum(g[2] for g in got)
    return {"processes": n, "files": len(files), "wall_s": wall, "throughput_traj_s_per_s": sim / wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--files", type=int, default=200)
    ap.add_argument("--length", type=float, default=2.0, help="trajectory length, s")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=2, help="rounds over --workers; the best of each is kept")
    ap.add_argument("--chunk", type=int, default=None, help="files per Ray call (default: automatic)")
    ap.add_argument("--inline", type=int, default=40, help="files for the in-process and plain-process runs")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "panda_circle.yaml")
    ap.add_argument("--out", type=Path, default=RESULTS_DIR / "batch.json")
    a = ap.parse_args()
    meta = machine()
    with tempfile.TemporaryDirectory(prefix="qpkin-batch-bench-") as tmp:
        data = Path(tmp) / "data"
        files = generate(data, a.files, a.seed, a.config, length=a.length)
        print(f"dataset: {len(files)} files of ~{a.length} s in {data}", flush=True)
        ref = inline(a.config, files[: a.inline], Path(tmp) / "inline")
        for name, r in ref.items():
            print(
                f"in-process, {name}: {r['per_file_s'] * 1e3:.1f} ms/file, "
                f"{r['throughput_traj_s_per_s']:.2f} traj-s/s, "
                f"per-file overhead {r['per_file_overhead_median_s'] * 1e3:.1f} ms "
                f"+ write {r['write_median_s'] * 1e3:.1f} ms",
                flush=True,
            )
        plain = [plain_processes(a.config, files[: a.inline], Path(tmp) / f"plain{w}", w) for w in a.workers]
        for r in plain:
            tp = r["throughput_traj_s_per_s"]
            print(f"plain processes {r['processes']}: {tp:.2f} traj-s/s", flush=True)
        rows = []
        for rep in range(a.repeats):
            for w in a.workers:
                r = one(a.config, files, Path(tmp) / f"out-{w}", w, a.chunk)
                r["round"] = rep
                rows.append(r)
                print(
                    f"workers {w}: {r['throughput_traj_s_per_s']:.2f} traj-s/s "
                    f"({r['throughput_with_startup_traj_s_per_s']:.2f} with start-up), "
                    f"{r['files_per_s']:.2f} files/s, actors ready {r['actors_ready_s']:.1f} s "
                    f"(Ray connect {r['ray_connect_s']:.1f} s), "
                    f"per-file overhead {r['per_file_overhead_median_s'] * 1e3:.1f} ms "
                    f"+ write {r['write_median_s'] * 1e3:.1f} ms, "
                    f"outside the job {r['outside_job_per_file_s'] * 1e3:.1f} ms/file, "
                    f"CPU share {r['cpu_share_of_wall'] * 100:.0f} %",
                    flush=True,
                )
    best = {
        w: max((r for r in rows if r["workers"] == w), key=lambda r: r["throughput_traj_s_per_s"])
        for w in a.workers
    }
    base = best.get(1)
    plain_base = next((r for r in plain if r["processes"] == 1), None)
    for r in plain:
        r["scaling_efficiency"] = (
            r["throughput_traj_s_per_s"] / (r["processes"] * plain_base["throughput_traj_s_per_s"])
            if plain_base
            else None
        )
    for r in rows:
        r["scaling_efficiency"] = (
            r["throughput_traj_s_per_s"] / (r["workers"] * base["throughput_traj_s_per_s"]) if base else None
        )
        r["scaling_efficiency_with_startup"] = (
            r["throughput_with_startup_traj_s_per_s"]
            / (r["workers"] * base["throughput_with_startup_traj_s_per_s"])
            if base
            else None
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
        "plain_processes": plain,
        "runs": rows,
        "best": {str(w): r for w, r in best.items()},
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=2) + "\n")
    for r in plain:
        print(f"plain processes {r['processes']}: scaling efficiency {r['scaling_efficiency'] * 100:.0f} %")
    for w, r in best.items():
        eff, eff_s = r["scaling_efficiency"], r["scaling_efficiency_with_startup"]
        if eff:
            print(f"workers {w}: scaling efficiency {eff * 100:.0f} % ({eff_s * 100:.0f} % with start-up)")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
