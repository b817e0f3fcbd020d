"""Round-trip latency of the qpkin service at 500 Hz, next to the in-process tick, same run.

    python benchmarks/service.py [--ticks 5000] [--warmup 250] [--address HOST:PORT] [--json F]

Scenario: the packaged ``panda_circle`` config (FrameTask tcp + PostureTask, position,
velocity and acceleration limits, Δt = 2 ms); the tcp target moves on a circle (r = 0.1 m,
0.30 m/s) and is sent with its feedforward twist *in every Control message*, so every tick
solves the QP.

1. **service**: a real server process on loopback (started here unless ``--address``), one
   :class:`qpkin.client.Client`, paced at 500 Hz. Timed per tick on the client: ``tick()``
   from packing the request to the unpacked reply (serialisation, gRPC both ways, parsing and
   validation, the controller's step, the reply). The server's own solve time comes back in
   every reply.
2. **in-process**: a controller built from the same config, fed the same q sequence and the
   same targets, paced at 500 Hz too. Timed per tick: ``set_target`` + ``step``.
3. **floor**: the same stream with no QP: every message repeats the previous ``seq``, so each
   reply is a STALE_STATE hold (validation, the task errors at q, gRPC both ways).

Prints p50 / p99 / p99.9 of both and their difference (the cost of the service). Target on
the 2-core machine: service p99 ≤ 1 ms. A benchmark, not a timed test: the machine is shared
and noisy, quote the numbers with the machine they came from.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script from a checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from qpkin.client import Client
from qpkin.service.configs import load_session_config
from qpkin.service.convert import matrix_to_quat, quat_to_matrix
from qpkin.service.process import ServerProcess

CONFIG = "panda_circle"
RADIUS, PERIOD = 0.1, 2.1
TARGET_P99_US = 1000.0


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


def run(address: str, ticks: int, warmup: int) -> dict[str, object]:
    ref = load_session_config(name=CONFIG).build()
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
    with Client(address, config_name=CONFIG, name="bench") as client:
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
    with Client(address, config_name=CONFIG, name="floor") as client:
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
        "ticks": ticks,
        "warmup": warmup,
        "rate_hz": 1.0 / dt,
        "statuses": statuses,
        "service_round_trip": svc,
        "server_solve": percentiles([s for s in solve[warmup:] if s > 0]),
        "in_process_tick": inproc,
        "service_floor_hold": percentiles(floor[warmup:]),
        "service_overhead_p50_us": svc["p50_us"] - inproc["p50_us"],
        "target_p99_us": TARGET_P99_US,
        "meets_target": svc["p99_us"] <= TARGET_P99_US,
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": os.cpu_count(), "load_avg": os.getloadavg()},
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=250)
    ap.add_argument("--address", help="a running server (default: start one here)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    args = ap.parse_args()
    if args.address:
        res = run(args.address, args.ticks, args.warmup)
    else:
        with ServerProcess(metrics_port=-1) as srv:
            res = run(srv.address, args.ticks, args.warmup)
    rows = [("service round trip (Client.tick)", res["service_round_trip"]),
            ("  of which: server QP solve", res["server_solve"]),
            ("in-process tick (set_target + step)", res["in_process_tick"]),
            ("service floor (hold reply, no QP)", res["service_floor_hold"])]
    print(f"{res['ticks']} ticks at {res['rate_hz']:.0f} Hz (first {res['warmup']} excluded), "
          f"statuses {res['statuses']}; load average {res['machine']['load_avg']}")  # type: ignore[index]
    print(f"{'':38s} {'p50':>9s} {'p99':>9s} {'p99.9':>9s} {'max':>9s}   (µs)")
    for name, p in rows:
        assert isinstance(p, dict)
        print(f"{name:38s} {p['p50_us']:9.0f} {p['p99_us']:9.0f} {p['p99.9_us']:9.0f} {p['max_us']:9.0f}")
    verdict = "meets" if res["meets_target"] else "MISSES"
    print(f"service overhead at p50: {res['service_overhead_p50_us']:.0f} µs; "
          f"p99 {verdict} the {TARGET_P99_US:.0f} µs target")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
