"""Peer benchmark: qpkin against mink, pink and placo on the same problems, in the same run.

    python benchmarks/run.py --quick            # < 5 min: all scenarios, JSON + README table
    python benchmarks/run.py                    # the full run (more ticks)
    python benchmarks/run.py --scenarios panda --ticks 3000

For each scenario (benchmarks/scenarios.py):

1. the forward kinematics of every installed library is checked against qpkin's on the
   scenario's robot (benchmarks/fk_check.py, 1e-9); on a disagreement the run stops with exit
   status 2 and nothing is written;
2. every variant (library × solver × options) is set up on the same robot files, start state
   and precomputed target trajectory;
3. the variants tick **interleaved**: the trajectory is cut into blocks of ``--block`` ticks
   and each block is run by every variant in turn, the order rotating by one variant per
   block, so slow drifts of a shared, noisy machine hit every library alike. Each tick
   (target update + solve + integration) is timed alone with ``perf_counter_ns``; the first
   ``--warmup`` ticks of every variant are not counted. The garbage collector stays on (as in
   a user's process);
4. after the run: median, p99, mean, min per tick; tracking error of the tracked frame against
   its target (RMS and max position, max orientation) after the settling time (computed from
   the q each library reached, with qpkin's FK: the check of step 1 makes that exact to 1e-9);
   for qpkin, the median split of a tick from ``ctrl.last_timing`` (tasks / limits / solve /
   post, and "other" = the rest of set_target + step);
5. ``benchmarks/results/<scenario>.json`` (scaling: ``scaling.json``) with the machine and the
   versions, then ``benchmarks/render.py`` writes the README tables.

Absolute times hold for the machine they were taken on; quote the ratios.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path[:] = [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import fk_check, scenarios
from benchmarks.common import (
    README,
    RESULTS_DIR,
    Adapter,
    Scenario,
    Variant,
    installed,
    machine,
    summarize_ns,
    tracking_errors,
)

SERVICE = Path(__file__).resolve().parent / "service.py"
#: (ticks, warm-up) per mode; the scaling cases run fewer ticks each.
TICKS = {"quick": (5000, 500), "full": (20000, 2000)}
SCALING_TICKS = {"quick": (1000, 200), "full": (4000, 400)}
DEFAULT_BLOCK = 25
QPKIN_BACKENDS = ("proxqp", "osqp", "quadprog", "qpsolvers:daqp")


class FkDisagreement(RuntimeError):
    """The libraries' forward kinematics disagree: the benchmark refuses to run."""


# ---------------------------------------------------------------------------- variants
def variants_for(name: str) -> list[Variant]:
    """The variants each scenario compares (qpkin first; "qpkin" is the headline one)."""
    base = [
        Variant("qpkin", "qpkin", {"solver": "daqp", "feedforward": True}),
        Variant("qpkin (no ff)", "qpkin", {"solver": "daqp", "feedforward": False}),
    ]
    peers = [
        Variant("mink", "mink", {"solver": "daqp"}),
        Variant("pink", "pink", {"solver": "daqp"}),
        Variant("placo", "placo", {"gain": "matched"}),
        Variant("placo (dead-beat)", "placo", {"gain": "native"}),
    ]
    if name == "panda":
        # the per-backend split: every level goes to the backend (no unconstrained shortcut)
        forced = {"shortcut": False}
        backends = [Variant(f"qpkin [{b}, QP]", "qpkin",
                            {"solver": b, "feedforward": True, "controller_options": forced})
                    for b in ("daqp", *QPKIN_BACKENDS)]
        mink_proxqp = [Variant("mink [proxqp]", "mink", {"solver": "proxqp"})]
        return base + backends + peers[:1] + mink_proxqp + peers[1:]
    if name == "scaling":
        return base[:1] + peers
    return base + peers


# ---------------------------------------------------------------------------- the run
def fk_gate(scenario: Scenario) -> dict[str, Any]:
    """FK agreement of every installed library on the scenario's robot and frames.

    All installed libraries are checked, not only those of the variants: a chain on which
    any two of them disagree is not benchmarked. Raises FkDisagreement.
    """
    frames = sorted({f.frame for f in scenario.frames} | {"tcp"})
    report = fk_check.check_robot(scenario.robot, frames=frames)
    print("  " + fk_check.format_report(report), flush=True)
    if not report["ok"]:
        raise FkDisagreement(fk_check.format_report(report))
    return report


def run_variants(scenario: Scenario, variants: Sequence[Variant], warmup: int,
                 block: int = DEFAULT_BLOCK) -> list[dict[str, Any]]:
    """Set up every installed variant, tick them interleaved, and summarise (module docstring)."""
    n = scenario.n_ticks
    active: list[tuple[Variant, Adapter]] = []
    results: dict[str, dict[str, Any]] = {}
    for v in variants:
        if not installed(v.library):
            results[v.label] = {"label": v.label, "library": v.library, "skipped": "not installed"}
            continue
        adapter = v.make()
        try:
            adapter.setup(scenario.robot, scenario)
        except Exception as exc:  # a peer that cannot state the problem: reported, not fatal
            results[v.label] = {"label": v.label, "library": v.library,
                                "skipped": f"setup failed: {type(exc).__name__}: {exc}"}
            continue
        active.append((v, adapter))
    times: dict[str, list[int]] = {v.label: [] for v, _ in active}
    splits: dict[str, list[tuple[dict[str, float], int]]] = {v.label: [] for v, _ in active}
    qs = {v.label: np.full((n, scenario.robot.n), np.nan) for v, _ in active}
    failed: dict[str, str] = {}
    m = len(active)
    clock = time.perf_counter_ns
    gc.collect()
    for b, k0 in enumerate(range(0, n, block)):
        k1 = min(k0 + block, n)
        for j in range(m):
            v, adapter = active[(j + b) % m]
            label = v.label
            if label in failed:
                continue
            t_list, s_list, q_arr = times[label], splits[label], qs[label]
            for k in range(k0, k1):
                t0 = clock()
                try:
                    adapter.tick(k)
                except Exception as exc:  # a peer's solver error: recorded, that variant stops
                    failed[label] = f"tick {k}: {type(exc).__name__}: {exc}"
                    break
                dt_ns = clock() - t0
                if k >= warmup:
                    t_list.append(dt_ns)
                    s = adapter.split()
                    if s is not None:
                        s_list.append((dict(s), dt_ns))
                q_arr[k] = adapter.q()
    import qpkin

    fk_robot = qpkin.Robot.load(scenario.robot.mjcf)
    tracked = scenario.tracked
    settle = min(scenario.settle_ticks, n - 1)
    for v, adapter in active:
        label = v.label
        q_arr = qs[label]
        ok_rows = [k for k in range(settle, n) if np.all(np.isfinite(q_arr[k]))]
        poses = np.array([fk_robot.fk(q_arr[k], tracked.frame) for k in ok_rows]).reshape(-1, 4, 4)
        targets = tracked.poses[[k + 1 for k in ok_rows]].reshape(-1, 4, 4)
        res: dict[str, Any] = {
            "label": label,
            "library": v.library,
            "options": v.options,
            "describe": adapter.describe(),
            "timing": summarize_ns(times[label]),
            "tracking": tracking_errors(poses, targets),
            "tracking_ticks": len(ok_rows),
            "failure": failed.get(label),
        }
        if scenario.posture is not None and ok_rows:
            q_end = q_arr[ok_rows[-1]]
            res["posture_error_final_rad"] = float(np.linalg.norm(q_end - scenario.posture.q))
        if splits[label]:
            res["split_us"] = _split_summary(splits[label])
        results[label] = res
    return [results[v.label] for v in variants]


def _split_summary(samples: list[tuple[dict[str, float], int]]) -> dict[str, float]:
    """Median of each part of a qpkin tick (µs); "other" = tick − (tasks+limits+solve+post)."""
    keys = list(samples[0][0])
    out = {k: float(np.median([s[k] for s, _ in samples]) * 1e6) for k in keys}
    out["other"] = float(np.median([t * 1e-3 - sum(s.values()) * 1e6 for s, t in samples]))
    return out


def add_ratios(results: list[dict[str, Any]]) -> dict[str, float]:
    """Per variant: median / mink's median; headline: qpkin's median over each peer's."""
    med = {r["label"]: r["timing"]["median_us"] for r in results if "timing" in r}
    mink = med.get("mink", math.nan)
    for r in results:
        if "timing" in r:
            r["ratio_to_mink"] = r["timing"]["median_us"] / mink if mink == mink else math.nan
    q = med.get("qpkin", math.nan)
    return {f"qpkin/{label}": q / t for label, t in med.items()
            if not label.startswith("qpkin") and t > 0}


def run_scenario(scenario: Scenario, variants: Sequence[Variant], warmup: int, block: int
                 ) -> dict[str, Any]:
    fk = fk_gate(scenario)
    t0 = time.perf_counter()
    results = run_variants(scenario, variants, warmup, block)
    ratios = add_ratios(results)
    return {
        "scenario": scenario.name,
        "title": scenario.title,
        "robot": scenario.robot.name,
        "n_joints": scenario.robot.n,
        "frames": [f.frame for f in scenario.frames],
        "dt_s": scenario.dt,
        "gain_per_s": scenario.gain,
        "alpha_per_tick": scenario.alpha,
        "frame_weight": list(scenario.frame_weight),
        "posture": None if scenario.posture is None else {
            "gain_per_s": scenario.posture.gain, "weight": scenario.posture.weight,
            "null_space": scenario.posture.null_space},
        "position_limit_gain": scenario.position_limit_gain,
        "damping": scenario.damping,
        "ticks": scenario.n_ticks,
        "warmup": warmup,
        "block": block,
        "settle_ticks": scenario.settle_ticks,
        "info": scenario.info,
        "fk_check": fk,
        "variants": results,
        "ratios": ratios,
        "wall_s": time.perf_counter() - t0,
    }


def _print(result: dict[str, Any]) -> None:
    print(f"  {'variant':22s} {'median':>9s} {'p99':>9s} {'×mink':>6s} {'rms mm':>8s} "
          f"{'max mm':>8s}  split (tasks/limits/solve/post/other µs)")
    for r in result["variants"]:
        if "timing" not in r:
            print(f"  {r['label']:22s} skipped: {r.get('skipped')}")
            continue
        t, e = r["timing"], r["tracking"]
        split = r.get("split_us")
        s = "/".join(f"{split[k]:.0f}" for k in ("tasks", "limits", "solve", "post", "other")) \
            if split else ""
        fail = f"  FAILED {r['failure']}" if r["failure"] else ""
        print(f"  {r['label']:22s} {t['median_us']:8.1f}µ {t['p99_us']:8.1f}µ "
              f"{r.get('ratio_to_mink', math.nan):6.2f} {e['pos_rms_mm']:8.3f} "
              f"{e['pos_max_mm']:8.3f}  {s}{fail}", flush=True)
    if result["ratios"]:
        print("  " + ", ".join(f"{k} = {v:.2f}" for k, v in result["ratios"].items()))


def write_json(result: dict[str, Any], path: Path) -> None:
    """Strict JSON (NaN/inf written as null)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_plain(result), indent=1, allow_nan=False) + "\n")


def _plain(obj: Any) -> Any:
    """obj with numpy values, paths and non-finite floats made JSON-safe."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return _plain(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def run_service_hook(quick: bool) -> int:
    """``--service``: run benchmarks/service.py (owned by the service issue) if it exists."""
    if not SERVICE.is_file():
        print("--service: benchmarks/service.py does not exist yet; nothing to run")
        return 0
    out = Path(__file__).resolve().parent / "results" / "service.json"
    cmd = [sys.executable, str(SERVICE), "--json", str(out)] + (["--ticks", "2500"] if quick else [])
    print("--service: " + " ".join(cmd), flush=True)
    return subprocess.run(cmd, check=False).returncode


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer ticks (< 5 min in all)")
    parser.add_argument("--scenarios", nargs="+", default=list(scenarios.NAMES),
                        choices=list(scenarios.NAMES))
    parser.add_argument("--ticks", type=int, help="ticks per scenario (overrides the mode)")
    parser.add_argument("--warmup", type=int, help="untimed warm-up ticks per variant")
    parser.add_argument("--block", type=int, default=DEFAULT_BLOCK,
                        help="ticks per interleaving block")
    parser.add_argument("--scaling-joints", type=int, nargs="+",
                        default=list(scenarios.SCALING_JOINTS))
    parser.add_argument("--scaling-tasks", type=int, nargs="+",
                        default=list(scenarios.SCALING_TASKS))
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="results directory")
    parser.add_argument("--readme", type=Path, default=README)
    parser.add_argument("--no-readme", action="store_true", help="do not render the README")
    parser.add_argument("--service", action="store_true",
                        help="also run the service round-trip benchmark (benchmarks/service.py)")
    args = parser.parse_args(argv)
    mode = "quick" if args.quick else "full"
    command = "python benchmarks/run.py" + (" " + " ".join(argv if argv is not None
                                                           else sys.argv[1:])).rstrip()
    info = machine()
    print(f"machine: {info['cpu']}, {info['cores']} cores, Python {info['python']}; "
          f"load {info['loadavg_at_start']}", flush=True)
    started = time.perf_counter()
    written: list[Path] = []
    try:
        for name in args.scenarios:
            if name == "scaling":
                ticks, warmup = SCALING_TICKS[mode]
            else:
                ticks, warmup = TICKS[mode]
            ticks = args.ticks or ticks
            warmup = min(args.warmup if args.warmup is not None else warmup, ticks // 2)
            common = {"mode": mode, "command": command, "machine": info,
                      "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
            if name == "scaling":
                result = _run_scaling(args, ticks, warmup) | common
            else:
                print(f"[{name}] {ticks} ticks, warm-up {warmup}, block {args.block}", flush=True)
                scenario = scenarios.BUILDERS[name](ticks, warmup)
                result = run_scenario(scenario, variants_for(name), warmup, args.block) | common
                _print(result)
            path = args.out / f"{name}.json"
            write_json(result, path)
            written.append(path)
    except FkDisagreement as exc:
        print(f"fk_check failed, the benchmark refuses to run: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {', '.join(str(p) for p in written)} in {time.perf_counter() - started:.0f} s")
    if not args.no_readme:
        from benchmarks import render

        render.render(args.out, args.readme)
        print(f"rendered {args.readme}")
    if args.service:
        return run_service_hook(args.quick)
    return 0


def _run_scaling(args: argparse.Namespace, ticks: int, warmup: int) -> dict[str, Any]:
    import tempfile

    from benchmarks import chain

    cases = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="qpkin-chain-") as tmp:
        cases = _scaling_cases(args, ticks, warmup, Path(tmp), chain)
    return {
        "scenario": "scaling",
        "title": "scaling: chain of 7/14/28/56 panda-like joints × 1/3/6 frame tasks + posture",
        "ticks": ticks,
        "warmup": warmup,
        "block": args.block,
        "cases": cases,
        "wall_s": time.perf_counter() - t0,
    }


def _scaling_cases(args: argparse.Namespace, ticks: int, warmup: int, tmp: Path, chain: Any
                   ) -> list[dict[str, Any]]:
    """One run_scenario per (chain size, number of frame tasks); models written into tmp."""
    cases = []
    for n_joints in args.scaling_joints:
        robot = chain.write(n_joints, tmp)
        for n_tasks in args.scaling_tasks:
            scenario = scenarios.scaling(n_joints, n_tasks, ticks, warmup, robot=robot)
            print(f"[{scenario.name}] {ticks} ticks, warm-up {warmup}", flush=True)
            result = run_scenario(scenario, variants_for("scaling"), warmup, args.block)
            _print(result)
            cases.append(result)
    return cases


if __name__ == "__main__":
    sys.exit(main())
