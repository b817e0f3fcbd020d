"""The view never slows the tick, and ``qpkin run`` is fast: both measured in one run.

1. **Tick with and without the view.** The packaged ``panda_circle`` run, in this process, flat
   out (no pacing), alternately without an observer, with ``--view`` (a served live view, its
   drawing process on the other core) and with ``--record`` (a ``.rrd`` file): the p50 of the
   timed ``Controller.step`` of every tick, per repetition. The ratio view / none of the
   medians over repetitions is the figure (target ≤ 1.10).
2. **Warm wall time of ``qpkin run``** (the default command, output to a temporary
   directory): the tree of a base revision (``--base``, default ``main``, checked out with
   ``git archive``) and this tree, alternately, after one untimed warm-up run of each.

    python benchmarks/view.py                  # 3 repetitions of each; writes results/view.json
    python benchmarks/view.py --reps 5 --duration 20 --base main

Times are wall-clock on this machine: quote the ratios, measured in one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "view.json"


def tick_p50s(duration: float, reps: int) -> dict[str, list[float]]:
    """p50 of the tick (µs) per repetition, for no view, a live view and a recording."""
    from qpkin import config
    from qpkin.run.runner import run
    from qpkin.view.publisher import ViewPublisher, spec_for_config

    cfg = config.load(config.packaged(config.DEFAULT))
    out: dict[str, list[float]] = {"none": [], "view": [], "record": []}
    run(cfg, duration=1.0)  # warm-up: kernels loaded, caches filled
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(reps):
            for mode in out:
                publisher = None
                if mode != "none":
                    spec = spec_for_config(
                        cfg,
                        serve=(0, 0) if mode == "view" else None,
                        record=str(Path(tmp) / f"run{r}.rrd") if mode == "record" else None,
                    )
                    publisher = ViewPublisher(spec, cfg.controller.dt)
                    publisher.start()
                try:
                    result = run(cfg, duration=duration, observer=publisher)
                    if publisher is not None:
                        publisher.finish()
                finally:
                    if publisher is not None:
                        publisher.stop()
                out[mode].append(float(result.metrics["tick_time_us"]["p50"]))
    return out


def wall_times(base: str, reps: int) -> dict[str, list[float]]:
    """Warm wall time (s) of ``qpkin run`` per repetition, base tree vs this tree."""
    with tempfile.TemporaryDirectory() as tmp:
        base_dir = Path(tmp) / "base"
        base_dir.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", base], check=True, capture_output=True)
        subprocess.run(["tar", "-x", "-C", str(base_dir)], input=archive.stdout, check=True)
        trees = {"base": base_dir, "this": ROOT}
        out: dict[str, list[float]] = {k: [] for k in trees}

        def once(tree: Path) -> float:
            env = {**os.environ, "PYTHONPATH": str(tree)}
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "qpkin.cli", "run", "--out", str(Path(tmp) / "out")],
                           env=env, cwd=tmp, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            return time.perf_counter() - t0

        for tree in trees.values():
            once(tree)  # warm-up: bytecode and numba caches
        for _ in range(reps):
            for name, tree in trees.items():
                out[name].append(once(tree))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated s per tick measurement")
    ap.add_argument("--base", default="main", help="git revision of the 'before' tree")
    args = ap.parse_args()
    ticks = tick_p50s(args.duration, args.reps)
    walls = wall_times(args.base, args.reps)
    med = {k: statistics.median(v) for k, v in ticks.items()}
    result: dict[str, Any] = {
        "command": "python benchmarks/view.py " + " ".join(sys.argv[1:]),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "load_avg_1min": os.getloadavg()[0]},
        "tick_p50_us": ticks,
        "tick_p50_median_us": med,
        "ratio_view_vs_none": med["view"] / med["none"],
        "ratio_record_vs_none": med["record"] / med["none"],
        "qpkin_run_wall_s": walls,
        "qpkin_run_wall_median_s": {k: statistics.median(v) for k, v in walls.items()},
        "base": args.base,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    keys = ("tick_p50_median_us", "ratio_view_vs_none", "ratio_record_vs_none", "qpkin_run_wall_median_s")
    print(json.dumps({k: result[k] for k in keys}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
