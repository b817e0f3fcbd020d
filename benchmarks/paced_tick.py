"""The panda tick back-to-back, paced at 500 Hz with sleeps, and paced by spin-waiting.

    python benchmarks/paced_tick.py [--ticks 2000] [--gaps]

Benchmarks run ticks back-to-back, with warm caches. A robot loop waits between ticks, and on a
VM the wait makes the next tick slower. This script measures all three in one run, on the
scenario of benchmarks/tick.py, and prints median and p99 in µs.

``--gaps`` also spins (the CPU busy, nothing else run) for 0, 20, 100, 300, 1000 and 2000 µs
before each tick: how the tick's cost grows with the time since the last one. On a VM whose
host runs other work, it grows even while this process spins, because the caches are shared.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import qpkin
from qpkin import limits, tasks

DT = 0.002


def one_level_controller() -> qpkin.Controller:
    """benchmarks/tick.py's stack on the panda: FrameTask("tcp", gain 25) + PostureTask
    (weight 1e-2) on one level, position and velocity limits, Δt = :data:`DT`."""
    return qpkin.Controller(
        qpkin.Robot.builtin("panda"),
        tasks=[tasks.FrameTask("tcp", frame="tcp", gain=25.0), tasks.PostureTask("posture", weight=1e-2)],
        limits=[limits.JointPositionLimit(), limits.JointVelocityLimit()],
        dt=DT,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--gaps", action="store_true", help="also the spin-gap sweep (module docstring)")
    args = ap.parse_args()
    ctrl = one_level_controller()
    robot = ctrl.robot
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp")
    w, r = np.pi, 0.1
    k_all = 0

    def run(pace: str, gap_s: float = DT) -> tuple[float, float]:
        nonlocal q, k_all
        times = []
        deadline = time.perf_counter()
        for _ in range(args.ticks):
            k_all += 1
            t = k_all * DT
            Td = T0.copy()
            Td[0, 3] += r * (np.cos(w * t) - 1.0)
            Td[1, 3] += r * np.sin(w * t)
            V = np.array([-r * w * np.sin(w * t), r * w * np.cos(w * t), 0.0, 0.0, 0.0, 0.0])
            if pace == "gap":
                deadline = time.perf_counter() + gap_s
                while time.perf_counter() < deadline:
                    pass
            elif pace != "back-to-back":
                deadline += DT
                while (left := deadline - time.perf_counter()) > 0:
                    if pace == "sleep":
                        time.sleep(left)
            c0 = time.perf_counter()
            ctrl.set_target("tcp", pose=Td, twist=V, twist_frame="world")
            q = ctrl.step(q).q_next
            times.append(time.perf_counter() - c0)
        us = 1e6 * np.array(times[args.ticks // 10 :])
        return float(np.median(us)), float(np.percentile(us, 99))

    run("back-to-back")  # warm-up, kernels compiled
    for pace in ("back-to-back", "sleep", "spin"):
        med, p99 = run(pace)
        print(f"{pace:>13}: median {med:7.1f} µs   p99 {p99:7.1f} µs")
    if args.gaps:
        for gap_us in (0, 20, 100, 300, 1000, 2000):
            med, p99 = run("gap", gap_us * 1e-6)
            print(f"{f'spin {gap_us} µs':>13}: median {med:7.1f} µs   p99 {p99:7.1f} µs")


if __name__ == "__main__":
    main()
