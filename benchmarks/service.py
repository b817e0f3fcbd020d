"""Round-trip latency of the qpkin service at 500 Hz, next to the in-process tick, same run.

    python benchmarks/service.py [--ticks 5000] [--warmup 250] [--modes default,realtime]
                                 [--scenarios panda_circle,one_level] [--json F]

Two task stacks, both on the panda with Δt = 2 ms and the tcp target moving on a circle
(r = 0.1 m, 0.30 m/s), sent with its feedforward twist *in every Control message*, so every
tick solves the QP:

- ``panda_circle``: the packaged config the Docker image serves: FrameTask at priority 0, the
  posture at priority 1 (two strict levels), position, velocity and acceleration limits;
- ``one_level``: the task stack of benchmarks/tick.py: FrameTask + PostureTask (weight 1e-2)
  on one weighted level, position and velocity limits.

Two modes, each a fresh server process on loopback:

- ``default``: ``qpkin serve`` as it ships;
- ``realtime``: ``qpkin serve --realtime --cpus <last CPU>``, and this client process under
  the same :class:`qpkin.realtime.RealtimeTuning` (SCHED_FIFO 50 on every thread, a 0 µs CPU
  latency request) on the first CPU, as a robot driver would run its own loop. What the
  machine refuses is printed and recorded.

Per mode and stack:

1. **service**: one :class:`qpkin.client.Client`, paced at 500 Hz. Timed per tick on the
   client: ``tick()`` from packing the request to the unpacked reply (serialisation, gRPC both
   ways, parsing and validation, the controller's step, the reply). The server's own solve
   time comes back in every reply.
2. **in-process**: a controller built from the same config, fed the same q sequence and the
   same targets, paced at 500 Hz too. Timed per tick: ``set_target`` + ``step``.
3. **floor**: the same stream with no QP: every message repeats the previous ``seq``, so each
   reply is a STALE_STATE hold (validation, the task errors at q, gRPC both ways).

Prints p50 / p99 / p99.9 of each. Target on the 2-core machine: service p99 ≤ 1 ms. A
benchmark, not a timed test: the machine is shared and noisy, quote the numbers with the
machine they came from.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml

if __package__ in (None, ""):  # run as a script from a checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import contextlib
import functools

from qpkin import config as qconfig
from qpkin.client import Client
from qpkin.realtime import RealtimeTuning
from qpkin.service.configs import load_session_config
from qpkin.service.convert import matrix_to_quat, quat_to_matrix
from qpkin.service.process import ServerProcess

RADIUS, PERIOD = 0.1, 2.1
TARGET_P99_US = 1000.0
MODES = ("default", "realtime")

#: Puts this process under a mode's tuning while entered (entered after the Client exists, so
#: its gRPC threads are included).
Tune = Callable[[], contextlib.AbstractContextManager[object]]


def one_level_yaml() -> str:
    """The packaged panda_circle with benchmarks/tick.py's task stack (one weighted level)."""
    text = qconfig.read_text(qconfig.packaged("panda_circle"))
    cfg = qconfig.loads(text, "panda_circle")
    data = cfg.model_dump(mode="json", exclude_none=True)
    for t in data["tasks"]:
        t["priority"] = 0
        if t["kind"] == "posture":
            t["weight"] = 1e-2
    data["limits"] = [lim for lim in data["limits"] if lim["kind"] != "joint_acceleration"]
    data["name"] = "one_level"
    return str(yaml.safe_dump(data, sort_keys=False))


def scenarios() -> dict[str, dict[str, str]]:
    """name → Client/config keyword (``config_name`` or ``config_yaml``)."""
    return {"panda_circle": {"config_name": "panda_circle"}, "one_level": {"config_yaml": one_level_yaml()}}


def circle(T0: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    w = 2 * np.pi / PERIOD
    T = T0.copy()
    T[:3, 3] += RADIUS * np.array([np.cos(w * t) - 1.0, np.sin(w * t), 0.0])
    V = np.zeros(6)
    V[:3] = RADIUS * w * np.array([-np.sin(w * t), np.cos(w * t), 0.0])
    return T, V


def pace(deadline: float, dt: float) -> float:
    deadline += dt
    pause = deadline - time.perf_counter()
    if pause > 0:
        time.sleep(pause)
        return deadline
    return time.perf_counter()


def percentiles(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e6
    return {
        "p50_us": float(np.percentile(a, 50)),
        "p99_us": float(np.percentile(a, 99)),
        "p99.9_us": float(np.percentile(a, 99.9)),
        "max_us": float(a.max()),
        "mean_us": float(a.mean()),
    }


def run_scenario(address: str, source: dict[str, str], ticks: int, warmup: int,
                 tune: Tune) -> dict[str, object]:
    """Service, in-process and floor of one task stack against the server at ``address``."""
    if "config_name" in source:
        ref = load_session_config(name=source["config_name"]).build()
    else:
        ref = load_session_config(yaml_text=source["config_yaml"]).build()
    robot, dt = ref.robot, ref.dt
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp").copy()
    T0[:3, :3] = quat_to_matrix(matrix_to_quat(T0[:3, :3]))
    targets = [circle(T0, k * dt) for k in range(ticks)]

    # 1. through the service
    rtt: list[float] = []
    solve: list[float] = []
    qs: list[np.ndarray] = []
    statuses: dict[str, int] = {}
    yaml_text, name = source.get("config_yaml"), source.get("config_name")
    with Client(address, yaml_text, name, name="bench") as client, tune():
        deadline = time.perf_counter()
        for k in range(ticks):
            T_d, V_d = targets[k]
            qs.append(q)
            t0 = time.perf_counter()
            cmd = client.tick(q, targets={"tcp": {"pose": T_d, "twist": V_d, "twist_frame": "world"}})
            rtt.append(time.perf_counter() - t0)
            solve.append(cmd.solve_time_s)
            statuses[cmd.status.value] = statuses.get(cmd.status.value, 0) + 1
            q = cmd.q_next
            deadline = pace(deadline, dt)

    # 2. in process, same inputs
    local: list[float] = []
    ref.set_target("tcp", pose=targets[0][0], twist=targets[0][1], twist_frame="world")
    with tune():
        deadline = time.perf_counter()
        for k in range(1, ticks):
            T_d, V_d = targets[k]
            t0 = time.perf_counter()
            ref.set_target("tcp", pose=T_d, twist=V_d, twist_frame="world")
            ref.step(qs[k])
            local.append(time.perf_counter() - t0)
            deadline = pace(deadline, dt)

    # 3. the floor: holds only (a repeated seq), no QP
    floor: list[float] = []
    yaml_text, name = source.get("config_yaml"), source.get("config_name")
    with Client(address, yaml_text, name, name="floor") as client, tune():
        client.tick(qs[0])
        deadline = time.perf_counter()
        for _ in range(max(warmup + 500, ticks // 4)):
            t0 = time.perf_counter()
            client.tick(qs[0], seq=1)
            floor.append(time.perf_counter() - t0)
            deadline = pace(deadline, dt)

    svc = percentiles(rtt[warmup:])
    inproc = percentiles(local[warmup:])
    return {
        "statuses": statuses,
        "service_round_trip": svc,
        "server_solve": percentiles([s for s in solve[warmup:] if s > 0]),
        "in_process_tick": inproc,
        "service_floor_hold": percentiles(floor[warmup:]),
        "service_overhead_p50_us": svc["p50_us"] - inproc["p50_us"],
        "meets_target": svc["p99_us"] <= TARGET_P99_US,
    }


def cpu_split() -> tuple[str | None, tuple[int, ...] | None]:
    """(server ``--cpus``, client CPUs): the last and the first allowed CPU (None with one CPU)."""
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) < 2:
        return None, None
    return str(allowed[-1]), (allowed[0],)


def run(modes: list[str], names: list[str], ticks: int, warmup: int) -> dict[str, object]:
    """Every mode × task stack, each mode against its own fresh server process."""
    stacks = scenarios()
    results: dict[str, object] = {}
    problems: dict[str, list[str]] = {}
    for mode in modes:
        realtime = mode == "realtime"
        server_cpus, client_cpus = cpu_split() if realtime else (None, None)
        tune: Tune = contextlib.nullcontext
        if realtime:
            tune = functools.partial(RealtimeTuning, cpus=client_cpus)
        if realtime:
            with RealtimeTuning(cpus=client_cpus) as probe:  # what this machine allows, recorded
                problems["client"] = list(probe.problems)
        with ServerProcess(metrics_port=-1, realtime=realtime, cpus=server_cpus) as srv:
            results[mode] = {n: run_scenario(srv.address, stacks[n], ticks, warmup, tune) for n in names}
            if realtime:
                problems["server"] = [str(p) for e in srv.logs if e.get("event") == "realtime_unavailable"
                                      for p in e.get("problems", [])]
    return {
        "ticks": ticks,
        "warmup": warmup,
        "rate_hz": 500.0,
        "results": results,
        "realtime_problems": problems,
        "target_p99_us": TARGET_P99_US,
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": os.cpu_count(), "load_avg": os.getloadavg()},
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }


def report(res: dict[str, object]) -> str:
    """The results as a text table (µs)."""
    lines = [f"{res['ticks']} ticks at 500 Hz per run (first {res['warmup']} excluded); "
             f"load average {res['machine']['load_avg']}"]  # type: ignore[index]
    lines.append(f"{'':48s} {'p50':>7s} {'p99':>7s} {'p99.9':>7s} {'max':>7s}   (µs)")
    results = res["results"]
    assert isinstance(results, dict)
    for mode, by_stack in results.items():
        for name, r in by_stack.items():
            rows = [("service round trip (Client.tick)", r["service_round_trip"]),
                    ("  of which: server QP solve", r["server_solve"]),
                    ("in-process tick (set_target + step)", r["in_process_tick"]),
                    ("service floor (hold reply, no QP)", r["service_floor_hold"])]
            verdict = "meets" if r["meets_target"] else "MISSES"
            lines.append(f"[{mode}] {name}: statuses {r['statuses']}; p99 {verdict} the "
                         f"{TARGET_P99_US:.0f} µs target")
            for label, p in rows:
                lines.append(f"  {label:46s} {p['p50_us']:7.0f} {p['p99_us']:7.0f} "
                             f"{p['p99.9_us']:7.0f} {p['max_us']:7.0f}")
    for who, probs in res["realtime_problems"].items():  # type: ignore[attr-defined]
        for prob in probs:
            lines.append(f"realtime not fully applied ({who}): {prob}")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=250)
    ap.add_argument("--modes", default=",".join(MODES), help="comma-separated: default, realtime")
    ap.add_argument("--scenarios", default="panda_circle,one_level", help="comma-separated task stacks")
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    modes = [m for m in args.modes.split(",") if m]
    names = [n for n in args.scenarios.split(",") if n]
    stacks = ("panda_circle", "one_level")
    unknown = [m for m in modes if m not in MODES] + [n for n in names if n not in stacks]
    if unknown:
        ap.error(f"unknown mode or scenario: {', '.join(unknown)}")
    res = run(modes, names, args.ticks, args.warmup)
    print(report(res))
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
