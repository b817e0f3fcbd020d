"""The issue-2 tick benchmark: qpkin against mink 1.3 (daqp) on the panda circle, same run.

    python benchmarks/tick.py [--ticks 5000] [--warmup 500] [--profile]

Scenario (benchmarks/scenarios.py ``panda``): FrameTask on ``tcp`` + PostureTask, joint
position + velocity limits, Δt = 2 ms, target on a circle r = 0.1 m at 0.31 m/s, K = 25/s
(mink: α = K·Δt). Timed per tick: for qpkin ``set_target`` + ``step`` (+ taking ``q_next``),
for mink ``set_target`` + ``solve_ik`` + ``integrate_inplace``; interleaved in blocks, warm-up
excluded. Prints the median and p99 of each, and the ratio qpkin / mink. Target: qpkin
≤ 40 µs and ≤ 0.25× mink on the 2-core machine. A benchmark, not a timed test.

``--profile`` runs the qpkin tick alone under cProfile and prints where its time goes (the
functions with the most own time, and the cumulative time of the controller's stages).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
from collections.abc import Sequence
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path[:] = [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import scenarios
from benchmarks.common import Variant
from benchmarks.run import fk_gate, run_variants

TARGET_US = 40.0
TARGET_RATIO = 0.25


def profile(ticks: int, solver: str = "daqp", top: int = 25) -> str:
    """cProfile of ``ticks`` qpkin ticks on the panda scenario; the report as text."""
    scenario = scenarios.panda(ticks)
    adapter = Variant("qpkin", "qpkin", {"solver": solver}).make()
    adapter.setup(scenario.robot, scenario)
    for k in range(min(200, ticks)):  # warm-up outside the profile
        adapter.tick(k)
    prof = cProfile.Profile()
    prof.enable()
    for k in range(ticks):
        adapter.tick(k)
    prof.disable()
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out)
    out.write(f"{ticks} qpkin ticks ({solver}) under cProfile: "
              f"{stats.total_tt / ticks * 1e6:.0f} µs per "
              "tick with profiling overhead (cProfile inflates many small calls)\n\n")
    stats.sort_stats("tottime").print_stats(top)
    stats.sort_stats("cumulative").print_stats(top)
    return out.getvalue()


def direct_split(ticks: int, solver: str = "daqp") -> str:
    """Without a profiler: median set_target, step, and step's own split (µs)."""
    import time

    import numpy as np

    scenario = scenarios.panda(ticks)
    adapter = Variant("qpkin", "qpkin", {"solver": solver}).make()
    adapter.setup(scenario.robot, scenario)
    ctrl = adapter.ctrl  # type: ignore[attr-defined]
    frame = scenario.tracked
    q = scenario.q0.copy()
    rows: list[list[float]] = []
    clock = time.perf_counter
    for k in range(ticks):
        t0 = clock()
        ctrl.set_target(frame.frame, pose=frame.poses[k], twist=frame.twists[k],
                        twist_frame="world")
        t1 = clock()
        cmd = ctrl.step(q)
        t2 = clock()
        q = cmd.q_next
        s = ctrl.last_timing
        rows.append([t1 - t0, t2 - t1, *(s[key] for key in ("tasks", "limits", "solve", "post"))])
    a = np.median(np.array(rows[min(200, ticks // 2):]), axis=0) * 1e6
    inside = a[1] - a[2:].sum()
    robot = adapter.robot  # type: ignore[attr-defined]
    fk = []
    for k in range(2000):  # the kinematics alone (mj_kinematics + mj_comPos), alternating q
        qk = scenario.q0 + (1e-3 if k % 2 else -1e-3)
        t0 = clock()
        robot.update(qk)
        fk.append(clock() - t0)
    return (f"direct medians over {ticks} ticks ({solver}), µs: set_target {a[0]:.1f} | step "
            f"{a[1]:.1f} = tasks {a[2]:.1f} + limits {a[3]:.1f} + solve {a[4]:.1f} + post "
            f"{a[5]:.1f} + rest of step {inside:.1f} (check_q, robot.update, active set, "
            f"singularity check, Command); robot.update alone {np.median(fk) * 1e6:.1f}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--warmup", type=int, default=500)
    parser.add_argument("--block", type=int, default=25)
    parser.add_argument("--solver", default="daqp", help="qpkin backend")
    parser.add_argument("--profile", action="store_true", help="cProfile the qpkin tick")
    args = parser.parse_args(argv)
    if args.profile:
        print(profile(args.ticks, args.solver))
        print(direct_split(args.ticks, args.solver))
        return 0
    scenario = scenarios.panda(args.ticks, args.warmup)
    variants = [Variant("qpkin", "qpkin", {"solver": args.solver, "feedforward": True}),
                Variant("mink", "mink", {"solver": "daqp"})]
    fk_gate(scenario)
    results = {r["label"]: r for r in run_variants(scenario, variants, args.warmup, args.block)}
    for label, r in results.items():
        if "timing" not in r:
            print(f"{label:6s} skipped: {r.get('skipped')}")
            continue
        t = r["timing"]
        print(f"{label:6s} median {t['median_us']:7.1f} µs   p99 {t['p99_us']:7.1f} µs   "
              f"({t['n']} ticks)   tracking RMS {r['tracking']['pos_rms_mm']:.3f} mm")
    if "timing" in results.get("mink", {}):
        q = results["qpkin"]["timing"]["median_us"]
        m = results["mink"]["timing"]["median_us"]
        print(f"ratio qpkin / mink (median) = {q / m:.2f}   "
              f"target ≤ {TARGET_RATIO}: {'met' if q / m <= TARGET_RATIO else 'missed'}; "
              f"≤ {TARGET_US:.0f} µs: {'met' if q <= TARGET_US else 'missed'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
