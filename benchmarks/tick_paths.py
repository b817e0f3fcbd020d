"""The tick on every path a task stack can take, against the one-level tick and mink, in one run.

    python benchmarks/tick_paths.py [--ticks 5000] [--warmup 500] [--block 25] [--no-startup]

Cases (all Δt = 2 ms, solver daqp, interleaved in blocks of ``--block`` ticks, the order
rotating per block, warm-up excluded; timed per tick: ``set_target`` of the moving targets +
``step`` + taking ``q_next``, as in ``benchmarks/tick.py``):

- ``one_level``: ``benchmarks/tick.py``'s problem (panda, FrameTask + weighted PostureTask on
  one level, joint position + velocity limits, tcp on a circle r = 0.1 m at 0.31 m/s);
- ``one_level_frame_speed``: the same plus ``FrameSpeedLimit("tcp", 1.0 m/s)`` (six inequality
  rows G θ̇ ≤ h, not active: the circle is at 0.31 m/s);
- ``one_level_velocity_active``: the same as ``one_level`` with ``JointVelocityLimit(0.05)``:
  the circle needs more, so a velocity bound is active on every tick (the fraction is reported);
- ``panda_circle_served``: ``qpkin/configs/panda_circle.yaml`` as ``qpkin run`` and
  ``qpkin serve`` build it (two strict levels + the acceleration limit), driven by the
  configuration's own trajectory (precomputed targets);
- ``iiwa14_nullspace`` and ``iiwa14_mink``: ``benchmarks/scenarios.py`` ``iiwa14`` (the posture
  strictly in the null space of the tcp for qpkin; weighted for mink);
- ``one_level_mink``: mink 1.3 (daqp) on ``one_level``'s problem.

The ratios of issue 9 are taken from the medians of this one run. Then, unless
``--no-startup``: the time from a fresh interpreter's start to the first ``Command`` of
``panda_circle`` (import, config, controller, first ``step``), with numba's cache empty (cold,
a new ``NUMBA_CACHE_DIR``) and then filled by that run (warm), ``--startup-runs`` times each.

Writes ``benchmarks/results/tick_paths.json``; ``benchmarks/render.py`` renders it.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path[:] = [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from benchmarks import scenarios
from benchmarks.common import RESULTS_DIR, Scenario, Variant, installed, machine, summarize_ns

#: Issue 9's bounds on the ratios of medians (case / reference case).
TARGETS: dict[str, tuple[str, str, float]] = {
    "served/one_level": ("panda_circle_served", "one_level", 1.5),
    "frame_speed/one_level": ("one_level_frame_speed", "one_level", 1.3),
    "velocity_active/one_level": ("one_level_velocity_active", "one_level", 2.0),
    "iiwa14_nullspace/mink": ("iiwa14_nullspace", "iiwa14_mink", 0.25),
    "one_level/mink": ("one_level", "one_level_mink", 0.2),
}
FRAME_SPEED_V_MAX = 1.0  # m/s, above the circle's 0.31 m/s
ACTIVE_V_MAX = 0.05  # rad/s, below what the circle needs

STARTUP = r"""
import time
t0 = time.perf_counter()
import qpkin, qpkin.config
t1 = time.perf_counter()
cfg = qpkin.config.load(qpkin.config.packaged("panda_circle"))
ctrl = cfg.build_controller()
q0 = cfg.initial_q(ctrl.robot)
ref = cfg.build_reference(cfg.build_robot(), q0)
if ref is not None:
    ref.apply(ctrl, 0.0)
t2 = time.perf_counter()
cmd = ctrl.step(q0)
t3 = time.perf_counter()
assert cmd.status.value != "fallback", cmd
print(f"{t1 - t0} {t2 - t1} {t3 - t2}")
"""


@dataclass
class Case:
    """One timed tick: ``tick(k)`` runs tick k; ``active(k)`` after it tells if a bound held."""

    name: str
    n_ticks: int
    tick: Callable[[int], None]
    active: Callable[[], bool] = lambda: False
    times: list[int] = field(default_factory=list)
    n_active: int = 0
    describe: dict[str, Any] = field(default_factory=dict)


def _adapter_case(name: str, scenario: Scenario, variant: Variant,
                  extra_limits: Callable[[], list[Any]] | None = None) -> Case | None:
    if not installed(variant.library):
        return None
    adapter = variant.make()
    adapter.setup(scenario.robot, scenario)
    ctrl = getattr(adapter, "ctrl", None)
    if extra_limits is not None:
        import qpkin

        assert ctrl is not None
        ctrl = qpkin.Controller(ctrl.robot, list(ctrl.tasks.values()), extra_limits(), dt=ctrl.dt,
                                solver=ctrl.solver_name, damping=ctrl.damping)
        adapter.ctrl = ctrl  # type: ignore[attr-defined]

    def active() -> bool:
        cmd = getattr(adapter, "ctrl", None) and adapter.ctrl.last_command  # type: ignore[attr-defined]
        return cmd is not None and bool(cmd.active_limits)

    def tick(k: int) -> None:
        adapter.tick(k)

    desc = {"library": variant.library, "scenario": scenario.name}
    if ctrl is not None:
        desc |= {"tasks": [repr(t) for t in ctrl.tasks.values()],
                 "limits": [type(lim).__name__ for lim in ctrl.limits]}
    return Case(name, scenario.n_ticks, tick, active, describe=desc)


def _served_case(n_ticks: int) -> Case:
    import qpkin.config

    cfg = qpkin.config.load(qpkin.config.packaged("panda_circle"))
    ctrl = cfg.build_controller()
    q0 = cfg.initial_q(ctrl.robot)
    ref = cfg.build_reference(cfg.build_robot(), q0)
    assert ref is not None
    targets = [ref.targets(k * ctrl.dt) for k in range(n_ticks)]
    state = {"q": q0.copy()}
    task = ref.task

    def tick(k: int) -> None:
        ctrl.set_target(task, **targets[k])
        state["q"] = ctrl.step(state["q"]).q_next

    def active() -> bool:
        return ctrl.last_command is not None and bool(ctrl.last_command.active_limits)

    return Case("panda_circle_served", n_ticks, tick, active,
                describe={"config": "panda_circle", "tasks": [repr(t) for t in ctrl.tasks.values()],
                          "limits": [type(lim).__name__ for lim in ctrl.limits]})


def build_cases(ticks: int, warmup: int) -> list[Case]:
    from qpkin import limits

    panda = scenarios.panda(ticks, warmup)
    iiwa = scenarios.iiwa14(ticks, warmup)
    qp = Variant("qpkin", "qpkin", {"solver": "daqp", "feedforward": True})
    mink = Variant("mink", "mink", {"solver": "daqp"})
    gamma = panda.position_limit_gain
    made = [
        _adapter_case("one_level", panda, qp),
        _adapter_case("one_level_frame_speed", panda, qp, lambda: [
            limits.JointPositionLimit(margin=0.0, gain=gamma), limits.JointVelocityLimit(),
            limits.FrameSpeedLimit("tcp", FRAME_SPEED_V_MAX)]),
        _adapter_case("one_level_velocity_active", panda, qp, lambda: [
            limits.JointPositionLimit(margin=0.0, gain=gamma), limits.JointVelocityLimit(ACTIVE_V_MAX)]),
        _served_case(ticks),
        _adapter_case("iiwa14_nullspace", iiwa, qp),
        _adapter_case("iiwa14_mink", iiwa, mink),
        _adapter_case("one_level_mink", panda, mink),
    ]
    return [c for c in made if c is not None]


def run_cases(cases: Sequence[Case], warmup: int, block: int) -> None:
    """Interleave the cases in blocks (the order rotating per block); time each tick alone."""
    n = min(c.n_ticks for c in cases)
    clock = time.perf_counter_ns
    gc.collect()
    m = len(cases)
    for b, k0 in enumerate(range(0, n, block)):
        for j in range(m):
            c = cases[(j + b) % m]
            tick, times = c.tick, c.times
            for k in range(k0, min(k0 + block, n)):
                t0 = clock()
                tick(k)
                dt_ns = clock() - t0
                if k >= warmup:
                    times.append(dt_ns)
                    c.n_active += c.active()


def startup(runs: int) -> dict[str, Any]:
    """Seconds from a fresh interpreter to the first Command, cold and warm numba cache."""
    out: dict[str, Any] = {"cold": [], "warm": []}
    for _ in range(runs):
        with tempfile.TemporaryDirectory(prefix="qpkin-numba-") as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            for kind in ("cold", "warm"):
                t0 = time.perf_counter()
                res = subprocess.run([sys.executable, "-c", STARTUP], env=env, capture_output=True,
                                     text=True, check=True, timeout=600)
                wall = time.perf_counter() - t0
                imp, build, step = (float(x) for x in res.stdout.split())
                out[kind].append({"process_s": wall, "import_s": imp, "build_s": build,
                                  "first_step_s": step})
    for kind in ("cold", "warm"):
        rows = out[kind]
        out[f"{kind}_median"] = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=500)
    ap.add_argument("--block", type=int, default=25)
    ap.add_argument("--startup-runs", type=int, default=3)
    ap.add_argument("--no-startup", action="store_true")
    ap.add_argument("--out", type=Path, default=RESULTS_DIR / "tick_paths.json")
    args = ap.parse_args(argv)
    cases = build_cases(args.ticks, args.warmup)
    run_cases(cases, args.warmup, args.block)
    results: dict[str, Any] = {}
    for c in cases:
        t = summarize_ns(c.times)
        t["active_fraction"] = c.n_active / max(len(c.times), 1)
        results[c.name] = {"timing": t, "describe": c.describe}
        print(f"{c.name:28s} median {t['median_us']:7.1f} µs   p99 {t['p99_us']:7.1f} µs   "
              f"bound active on {100 * t['active_fraction']:5.1f} % of ticks")
    ratios: dict[str, Any] = {}
    for key, (a, b, bound) in TARGETS.items():
        if a in results and b in results:
            r = results[a]["timing"]["median_us"] / results[b]["timing"]["median_us"]
            ratios[key] = {"ratio": r, "bound": bound, "met": r <= bound}
            print(f"{key:28s} {r:5.2f}  (≤ {bound}: {'met' if r <= bound else 'MISSED'})")
    data: dict[str, Any] = {
        "scenario": "tick_paths",
        "ticks": args.ticks, "warmup": args.warmup, "block": args.block,
        "cases": results, "ratios": ratios,
        "command": " ".join(["python benchmarks/tick_paths.py",
                             *(argv if argv is not None else sys.argv[1:])]),
        "machine": machine(),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if not args.no_startup:
        data["startup"] = st = startup(args.startup_runs)
        for kind in ("cold", "warm"):
            s = st[f"{kind}_median"]
            print(f"first command, {kind} cache: {s['process_s']:.2f} s in a fresh process "
                  f"(import {s['import_s']:.2f}, build {s['build_s']:.2f}, "
                  f"first step {s['first_step_s']:.2f})")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
