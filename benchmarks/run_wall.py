"""Warm wall time of ``qpkin run``: the default command, a base revision against this tree, in one run.

    python benchmarks/run_wall.py                       # 7 runs of each, base main; results/run_wall.json
    python benchmarks/run_wall.py --reps 11 --base main
    python benchmarks/run_wall.py --base none           # this tree alone

What is timed is exactly what a user types, ``qpkin run`` with no argument (the packaged
``panda_circle``, 10 s simulated, the ideal plant, the three files into ``./qpkin-run``), started
as the installed ``qpkin`` console script (``python -m qpkin.cli`` where there is none) with
``PYTHONPATH`` pointing at the tree under test, from spawn to exit, stdout and stderr to pipes.

1. The base tree is ``git archive <base>`` unpacked into a temporary directory. Each tree runs
   once untimed first (bytecode and numba caches written: "warm" means that, as for a user's
   second run), then the trees alternate, ``--reps`` times each, so a drift of a shared machine
   hits both alike. Each run gets a fresh empty working directory.
2. Per run: the wall time; the CPU time of the command and its report process (user + sys,
   ``RUSAGE_CHILDREN``), which a busy machine inflates less; and where the wall time went,
   read from what the run left behind without instrumenting it: the loop's own wall time
   (``metrics.json`` ``run.wall_time_s``) and the moments each file was complete (its mtime)
   relative to the spawn. ``start → loop end`` is the spawn to ``metrics.json`` (written right
   after the loop and the summary); ``start → first tick`` is that minus the loop (an upper
   bound: it includes the metrics and the printed summary, a few ms).
3. Reported: the median of every quantity per tree, the ratio this / base of the medians, and
   whether this tree's median wall time meets the target (≤ ``--target`` s, default 2).

Times are wall-clock on this machine: on a shared one, quote the ratio and the medians of a
quiet moment; the load average at the start and the end is in the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path[:] = [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import RESULTS_DIR, machine

ROOT = Path(__file__).resolve().parents[1]
RESULTS = RESULTS_DIR / "run_wall.json"
#: The issue's target for the median warm wall time of the default ``qpkin run`` (s).
TARGET_S = 2.0
#: The output directory of the default command, relative to its working directory.
OUT = "qpkin-run"
PHASES = ("start_to_first_tick_s", "loop_s", "start_to_loop_end_s", "start_to_csv_s",
          "start_to_report_s", "wall_s", "cpu_s")


def command() -> list[str]:
    """``qpkin run`` as the installed console script of this interpreter (else ``-m qpkin.cli``)."""
    script = Path(sys.executable).parent / "qpkin"
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script), "run"]
    return [sys.executable, "-m", "qpkin.cli", "run"]


def unpack(rev: str, into: Path) -> Path:
    """The tree of git revision ``rev`` (``git archive``), unpacked into ``into``."""
    into.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    return into


def _mtime_after(path: Path, t0_ns: int) -> float:
    return (path.stat().st_mtime_ns - t0_ns) / 1e9


def once(tree: Path, cwd: Path) -> dict[str, float]:
    """One timed ``qpkin run`` of ``tree`` in the empty directory ``cwd``: module docstring, 2."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0_ns = time.time_ns()
    p0 = time.perf_counter()
    proc = subprocess.run(command(), env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - p0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"qpkin run of {tree} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    out = cwd / OUT
    loop = float(json.loads((out / "metrics.json").read_text())["run"]["wall_time_s"])
    loop_end = _mtime_after(out / "metrics.json", t0_ns)
    return {
        "wall_s": wall,
        "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
        "loop_s": loop,
        "start_to_loop_end_s": loop_end,
        "start_to_first_tick_s": loop_end - loop,
        "start_to_csv_s": _mtime_after(out / "trajectory.csv", t0_ns),
        "start_to_report_s": _mtime_after(out / "report.png", t0_ns),
    }


def measure(trees: dict[str, Path], reps: int, scratch: Path) -> dict[str, list[dict[str, float]]]:
    """``reps`` timed runs of each tree, alternating, after one untimed run of each."""
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in trees}

    def fresh(name: str) -> Path:
        d = scratch / f"cwd-{name}"
        shutil.rmtree(d, ignore_errors=True)
        d.mkdir()
        return d

    for name, tree in trees.items():
        once(tree, fresh(name))  # warm-up: bytecode and numba caches of this tree
    for _ in range(reps):
        for name, tree in trees.items():
            runs[name].append(once(tree, fresh(name)))
    return runs


def medians(runs: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in runs) for k in PHASES}


def table(result: dict[str, Any]) -> str:
    """The markdown table of the medians (s) per tree and the ratio this / base."""
    med = result["median"]
    names = list(med)
    head = "| median over runs [s] | " + " | ".join(names) + (" | this / base |" if "base" in med else " |")
    lines = [head, "|---" * (len(names) + 1 + ("base" in med)) + "|"]
    for key in PHASES:
        label = key.removesuffix("_s").replace("_", " ")
        row = f"| {label} | " + " | ".join(f"{med[n][key]:.3f}" for n in names)
        if "base" in med:
            row += f" | {med['this'][key] / med['base'][key]:.2f} |"
        else:
            row += " |"
        lines.append(row)
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=7, help="timed runs per tree (default 7)")
    ap.add_argument("--base", default="main", help="git revision of the 'before' tree, or 'none'")
    ap.add_argument("--target", type=float, default=TARGET_S, help="target median wall time, s")
    ap.add_argument("--out", type=Path, default=RESULTS, help="the JSON to write")
    args = ap.parse_args()
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="qpkin-run-wall-") as tmp:
        scratch = Path(tmp)
        trees = {"this": ROOT}
        if args.base != "none":
            trees = {"base": unpack(args.base, scratch / "base"), **trees}
        runs = measure(trees, args.reps, scratch)
    base_rev = None
    if args.base != "none":
        base_rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", args.base], check=True,
                                  capture_output=True, text=True).stdout.strip()
    this_rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "qpkin"],
                                check=True, capture_output=True, text=True).stdout.strip())
    med = {name: medians(r) for name, r in runs.items()}
    result: dict[str, Any] = {
        "command": "python benchmarks/run_wall.py " + " ".join(sys.argv[1:]),
        "timed": " ".join(Path(c).name if i == 0 else c for i, c in enumerate(command())),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": {**machine(), "loadavg_at_end": [round(x, 2) for x in os.getloadavg()],
                    "loadavg_at_start": [round(x, 2) for x in load_start]},
        "base": args.base,
        "base_commit": base_rev,
        "this_commit": this_rev + (" + uncommitted changes under qpkin/" if dirty else ""),
        "reps": args.reps,
        "runs": runs,
        "median": med,
        "target_s": args.target,
        "this_meets_target": med["this"]["wall_s"] <= args.target,
    }
    if "base" in med:
        result["ratio_this_vs_base_wall"] = med["this"]["wall_s"] / med["base"]["wall_s"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(table(result))
    verdict = "met" if result["this_meets_target"] else "NOT met"
    print(f"target ≤ {args.target:g} s: {verdict} (median {med['this']['wall_s']:.2f} s; "
          f"load average {load_start[0]:.1f} → {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
