"""qpkin's tick against mink 1.3 (daqp) in ONE run, interleaved, with qpkin's split.

    python benchmarks/profile_tick.py [--ticks 5000] [--warmup 500] [--block 25] [--accel]
                                      [--solver daqp] [--no-mink]

Scenario (issue 2's benchmarks/tick.py): panda, ``FrameTask("tcp", gain=25, weight=1)`` +
``PostureTask(gain=1, weight=1e-2)`` on one level, ``JointPositionLimit`` + ``JointVelocityLimit``
(``--accel`` adds ``JointAccelerationLimit(20)``; mink has no acceleration limit), Δt = 2 ms, the
tcp target on a circle of radius 0.1 m at π rad/s (0.31 m/s), with the world-aligned feedforward
twist. Each library integrates its own command (ideal integrator plant: q ← q_next).

Timed per tick with ``time.perf_counter_ns`` (wall clock):

- qpkin: ``ctrl.set_target("tcp", pose=T, twist=V, twist_frame="world")`` + ``ctrl.step(q)``;
- mink: ``FrameTask.set_target(SE3.from_matrix(T))`` + ``solve_ik(…, "daqp")`` +
  ``Configuration.integrate_inplace`` (gain α = K Δt, the same weights and damping).

The two run alternately in blocks of ``--block`` ticks after ``--warmup`` ticks each, so machine
noise hits both alike. Prints the median and p99 of each, the ratio qpkin / mink, and qpkin's
split: set_target, and step = tasks + limits + solve + post (``ctrl.last_timing``) + the rest of
step (input check, kinematics update, status, Command). ``QPKIN_NO_NUMBA=1`` runs qpkin's kernels
as plain Python (the same code, uncompiled), for comparison.
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

TARGET_US = 40.0
TARGET_RATIO = 0.25
DT = 0.002
GAIN = 25.0
RADIUS = 0.1
OMEGA = math.pi  # rad/s: 0.31 m/s on r = 0.1 m


def circle(T0: np.ndarray, n: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Poses T_d(t_k) and world-aligned twists (ṗ_d, 0) of the circle through T0's origin."""
    poses, twists = [], []
    for k in range(n):
        t = k * DT
        T = T0.copy()
        T[0, 3] += RADIUS * (math.cos(OMEGA * t) - 1.0)
        T[1, 3] += RADIUS * math.sin(OMEGA * t)
        poses.append(T)
        twists.append(np.array([-RADIUS * OMEGA * math.sin(OMEGA * t),
                                RADIUS * OMEGA * math.cos(OMEGA * t), 0.0, 0.0, 0.0, 0.0]))
    return poses, twists


class QpkinTick:
    def __init__(self, n: int, accel: bool, solver: str) -> None:
        import qpkin
        from qpkin import limits, tasks

        self.robot = qpkin.Robot.builtin("panda")
        lims: list[Any] = [limits.JointPositionLimit(), limits.JointVelocityLimit()]
        if accel:
            lims.append(limits.JointAccelerationLimit(20.0))
        self.ctrl = qpkin.Controller(
            self.robot,
            tasks=[tasks.FrameTask("tcp", frame="tcp", gain=GAIN, weight=1.0, priority=0),
                   tasks.PostureTask("posture", gain=1.0, weight=1e-2, priority=0)],
            limits=lims, dt=DT, solver=solver)
        self.q = self.robot.q_home.copy()
        self.poses, self.twists = circle(self.robot.fk(self.q, "tcp"), n)
        self.split: list[tuple[float, ...]] = []
        self.err: list[float] = []

    def tick(self, k: int) -> int:
        clock = time.perf_counter_ns
        ctrl = self.ctrl
        c0 = clock()
        ctrl.set_target("tcp", pose=self.poses[k], twist=self.twists[k], twist_frame="world")
        c1 = clock()
        cmd = ctrl.step(self.q)
        c2 = clock()
        self.q = cmd.q_next
        s = ctrl.last_timing
        self.split.append(((c1 - c0) * 1e-3, (c2 - c1) * 1e-3, s["tasks"] * 1e6, s["limits"] * 1e6,
                           s["solve"] * 1e6, s["post"] * 1e6))
        self.err.append(float(np.linalg.norm(cmd.errors["tcp"][:3])))
        return c2 - c0


class MinkTick:
    def __init__(self, n: int) -> None:
        import mink
        import mujoco

        import qpkin
        from qpkin.robot import builtin_model_path

        robot = qpkin.Robot.builtin("panda")
        model = mujoco.MjModel.from_xml_path(str(builtin_model_path("panda")))
        self.mink = mink
        self.cfg = mink.Configuration(model)
        self.cfg.update(robot.q_home.copy())
        self.task = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0,
                                   gain=GAIN * DT, lm_damping=0.0)
        self.posture = mink.PostureTask(model, cost=1e-2, gain=1.0 * DT)
        self.posture.set_target_from_configuration(self.cfg)
        self.limits = [mink.ConfigurationLimit(model),
                       mink.VelocityLimit(model, dict(zip(robot.joint_names, robot.v_max.tolist(),
                                                          strict=True)))]
        self.poses, _ = circle(robot.fk(robot.q_home, "tcp"), n)

    def tick(self, k: int) -> int:
        clock = time.perf_counter_ns
        mink = self.mink
        c0 = clock()
        self.task.set_target(mink.SE3.from_matrix(self.poses[k]))
        v = mink.solve_ik(self.cfg, [self.task, self.posture], DT, "daqp", damping=1e-6,
                          limits=self.limits)
        self.cfg.integrate_inplace(v, DT)
        return clock() - c0


def run(ticks: int, warmup: int, block: int, runners: dict[str, Callable[[int], int]]
        ) -> dict[str, np.ndarray]:
    """Warm up each runner, then run them in alternating blocks; per-tick times in µs."""
    for tick in runners.values():
        for k in range(warmup):
            tick(k)
    times: dict[str, list[int]] = {name: [] for name in runners}
    k = warmup
    while k < warmup + ticks:
        stop = min(k + block, warmup + ticks)
        for name, tick in runners.items():
            times[name] += [tick(j) for j in range(k, stop)]
        k = stop
    return {name: np.array(t) * 1e-3 for name, t in times.items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--warmup", type=int, default=500)
    parser.add_argument("--block", type=int, default=25)
    parser.add_argument("--accel", action="store_true", help="add JointAccelerationLimit(20)")
    parser.add_argument("--solver", default="daqp", help="qpkin backend (when a limit is active)")
    parser.add_argument("--no-mink", action="store_true", help="time qpkin alone")
    args = parser.parse_args(argv)
    n = args.warmup + args.ticks
    t0 = time.perf_counter()
    qp = QpkinTick(n, args.accel, args.solver)
    qp.tick(0)  # first tick: compiles the kernels, or loads them from numba's cache
    first = time.perf_counter() - t0
    qp.split.clear()
    qp.err.clear()
    qp.q = qp.robot.q_home.copy()
    runners: dict[str, Callable[[int], int]] = {"qpkin": qp.tick}
    if not args.no_mink:
        try:
            runners["mink"] = MinkTick(n).tick
        except ImportError as exc:
            print(f"mink not installed ({exc}); timing qpkin alone")
    import qpkin
    import qpkin.controller

    try:
        from qpkin import jit as kernels
    except ImportError:  # a qpkin from before qpkin.jit
        kernels = getattr(qpkin.controller, "kernels", None)
    if kernels is None:  # a qpkin from before the kernels
        mode = "none (numpy tick)"
    else:
        mode = "compiled (numba)" if kernels.compiled() else "plain Python (QPKIN_NO_NUMBA)"
    print(f"qpkin from {Path(qpkin.__file__).parent}; kernels: {mode}")
    print(f"panda circle, dt {DT * 1e3:g} ms, K {GAIN:g}/s, limits: position + velocity"
          f"{' + acceleration' if args.accel else ''}; qpkin solver {args.solver}; first qpkin "
          f"tick (construction, kernel load or compile) {first:.2f} s")
    gc.collect()
    res = run(args.ticks, args.warmup, args.block, runners)
    med = {k: float(np.median(v)) for k, v in res.items()}
    for name, t in res.items():
        print(f"{name:6s} median {med[name]:7.1f} µs   p99 {np.percentile(t, 99):7.1f} µs   "
              f"mean {t.mean():7.1f} µs   ({t.size} ticks)")
    if "mink" in med:
        r = med["qpkin"] / med["mink"]
        print(f"ratio qpkin / mink (median) = {r:.3f}   target ≤ {TARGET_RATIO}: "
              f"{'met' if r <= TARGET_RATIO else 'missed'};  qpkin ≤ {TARGET_US:.0f} µs: "
              f"{'met' if med['qpkin'] <= TARGET_US else 'missed'}")
    a = np.median(np.array(qp.split[args.warmup:]), axis=0)
    rest = a[1] - a[2:].sum()
    print(f"qpkin split (medians, µs): set_target {a[0]:.1f} | step {a[1]:.1f} = tasks {a[2]:.1f}"
          f" + limits {a[3]:.1f} + solve {a[4]:.1f} + post {a[5]:.1f} + rest {rest:.1f} "
          "(input check, kinematics update, status, Command)")
    err = np.array(qp.err[args.warmup:])
    print(f"qpkin tcp position error: RMS {np.sqrt(np.mean(err**2)) * 1e3:.4f} mm, "
          f"max {err.max() * 1e3:.4f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
