"""A MuJoCo-simulated panda driven through the qpkin service at 500 Hz, with a commander.

Two clients share one session:

- the **driver** (role WRITER) owns the simulated robot: every 2 ms it sends the measured
  joint state, gets the command and applies it to MuJoCo position servos (with velocity
  feedforward), exactly as a robot driver would;
- the **commander** (role COMMANDER, another thread, its own connection) sends the tcp target
  at 20 Hz: a horizontal circle of radius 0.1 m at 0.3 m/s, with its feedforward twist.

When the commander stops (``--commander-stops-after``), the service's watchdog decelerates the
arm to rest within the acceleration bound (status STALE_TARGET).

    python examples/service_sim.py                       # starts its own local server
    python examples/service_sim.py --address host:50051  # or uses a running one
    python examples/service_sim.py --duration 0          # run until Ctrl-C

Prints a summary: ticks, statuses, round-trip percentiles, tcp tracking error of the
simulated arm against the commanded circle. Exit 0.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time
from collections import Counter

import grpc
import numpy as np

import qpkin
from qpkin.client import Client
from qpkin.run.sim import MujocoPlant
from qpkin.service.process import ServerProcess

RADIUS, SPEED = 0.1, 0.3  # m, m/s


def circle(T0: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose and world-aligned twist of the circle through T0's origin at t = 0 (s)."""
    w = SPEED / RADIUS
    T = T0.copy()
    T[:3, 3] += RADIUS * np.array([np.cos(w * t) - 1.0, np.sin(w * t), 0.0])
    V = np.zeros(6)
    V[:3] = SPEED * np.array([-np.sin(w * t), np.cos(w * t), 0.0])
    return T, V


def commander(address: str, session_id: str, T0: np.ndarray, rate: float, t0: float,
              stop: threading.Event, stop_after: float | None) -> None:
    """Send the circle at ``rate`` Hz until ``stop`` (or ``stop_after`` s)."""
    with Client(address, session_id=session_id, role="commander", name="sim-commander") as c:
        k = 0
        while not stop.is_set():
            t = time.monotonic() - t0
            if stop_after is not None and t > stop_after:
                return
            T, V = circle(T0, t)
            c.set_targets(tcp={"pose": T, "twist": V, "twist_frame": "world"})
            k += 1
            stop.wait(max(0.0, t0 + k / rate - time.monotonic()))


def drive(address: str, config: str, duration: float, commander_rate: float,
          stop_after: float | None) -> int:
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with Client(address, config_name=config, name="sim-driver") as drv:
        robot = qpkin.Robot.builtin(drv.info.robot)
        dt = drv.info.dt
        plant = MujocoPlant(robot, robot.q_home, servo="position", velocity_feedforward=True)
        T0 = robot.fk(plant.q, "tcp").copy()
        print(f"session {drv.session_id}: {drv.info.robot}, dt {dt * 1e3:g} ms, "
              f"tasks {', '.join(drv.info.task_names)}")
        cmd = drv.tick(plant.q, plant.qdot)  # the first reply holds the measured state
        t0 = time.monotonic()
        th = threading.Thread(target=commander, daemon=True,
                              args=(address, drv.session_id, T0, commander_rate, t0, stop, stop_after))
        th.start()
        statuses: Counter[str] = Counter()
        rtt: list[float] = []
        track: list[float] = []
        deadline = time.perf_counter()
        k = 0
        while not stop.is_set() and (duration <= 0 or k * dt < duration):
            q, qdot = plant.q, plant.qdot
            t_send = time.perf_counter()
            cmd = drv.tick(q, qdot)
            rtt.append(time.perf_counter() - t_send)
            statuses[cmd.status.value] += 1
            q_cmd = cmd.q_next if cmd.q_next.size else q
            plant.apply(cmd.qdot, q_cmd, dt)
            if cmd.status.value in ("ok", "constrained"):
                T_d, _ = circle(T0, time.monotonic() - t0)
                track.append(float(np.linalg.norm(robot.fk(plant.q, "tcp")[:3, 3] - T_d[:3, 3])))
            k += 1
            if k % 2500 == 0:
                print(f"t = {k * dt:6.1f} s  status {cmd.status.value:13s} "
                      f"|qdot| {np.abs(cmd.qdot).max():.3f} rad/s  "
                      f"rtt p50 {np.median(rtt[-2500:]) * 1e6:.0f} µs")
            deadline += dt
            pause = deadline - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
            else:
                deadline = time.perf_counter()  # fell behind: do not try to catch up
        stop.set()
        th.join(5)
        final = drv.status()
    r = np.array(rtt) * 1e6
    print(f"\n{k} ticks at {1 / dt:.0f} Hz; statuses {dict(statuses)}")
    print(f"round trip p50 {np.percentile(r, 50):.0f} µs, p99 {np.percentile(r, 99):.0f} µs, "
          f"p99.9 {np.percentile(r, 99.9):.0f} µs")
    if track:
        settled = np.array(track[len(track) // 5:])
        print(f"simulated tcp vs commanded circle: RMS {np.sqrt(np.mean(settled**2)) * 1e3:.2f} mm "
              f"(includes the 50 ms latency of a 20 Hz commander's latest value)")
    print(f"watchdog trips {final.watchdog_trips}, last status {final.last_message or 'ok'}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--address", help="host:port of a running server (default: start one)")
    ap.add_argument("--config", default="panda_circle", help="packaged config of the session")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds (0: until Ctrl-C)")
    ap.add_argument("--commander-rate", type=float, default=20.0, help="Hz")
    ap.add_argument("--commander-stops-after", type=float, default=None,
                    help="s; then watch the watchdog bring the arm to rest")
    ap.add_argument("--connect-timeout", type=float, default=60.0, help="s to wait for the server")
    args = ap.parse_args()
    if args.address:
        # in docker compose the server may still be starting: wait for its channel
        with grpc.insecure_channel(args.address) as ch:
            grpc.channel_ready_future(ch).result(timeout=args.connect_timeout)
        return drive(args.address, args.config, args.duration, args.commander_rate,
                     args.commander_stops_after)
    with ServerProcess() as srv:
        return drive(srv.address, args.config, args.duration, args.commander_rate,
                     args.commander_stops_after)


if __name__ == "__main__":
    raise SystemExit(main())
