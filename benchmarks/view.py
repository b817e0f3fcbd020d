"""The view never slows the tick: the tick with and without it, measured in one run.

The packaged ``panda_circle`` run, in this process, flat out (no pacing), alternately without
an observer, with ``--view`` (a served live view, its drawing process on the other core) and
with ``--record`` (a ``.rrd`` file): the p50 of the timed ``Controller.step`` of every tick, per
repetition. The ratio view / none of the medians over repetitions is the figure (target ≤ 1.10).

    python benchmarks/view.py                  # 3 repetitions of each; writes results/view.json
    python benchmarks/view.py --reps 5 --duration 20

The warm wall time of ``qpkin run`` before/after is ``benchmarks/run_wall.py``.
Times are wall-clock on this machine: quote the ratios, measured in one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated s per tick measurement")
    args = ap.parse_args()
    ticks = tick_p50s(args.duration, args.reps)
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
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")
    keys = ("tick_p50_median_us", "ratio_view_vs_none", "ratio_record_vs_none")
    print(json.dumps({k: result[k] for k in keys}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
