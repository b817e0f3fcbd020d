"""What a call costs right after its thread slept, against back to back: the floor under any
tick that waits for its next request.

    python benchmarks/cold_calls.py [--calls 2000] [--sleep-us 2000]

Each operation runs ``--calls`` times back to back, then as often with a ``--sleep-us`` sleep
before each call (a tick thread blocked in ``recv`` between two 500 Hz requests), then with a
spin of the same length instead of the sleep. Median and p99 in µs, the first tenth of each
series left out. On a virtual machine the sleeping vCPU halts, the host runs other work on its
core, and the caches and TLB the call needs are gone when it wakes; a spin keeps the vCPU
running.

The operations, smallest first:

- ``no-op``: a Python call of a function that does nothing;
- ``np.empty(7)``: one small numpy allocation;
- ``trivial kernel``: a compiled (numba) function of one array, returning its first element + 1;
- ``mj_kinematics+mj_comPos``: MuJoCo's forward kinematics of the panda (the Python bindings);
- ``compiled tick``: one compiled function doing what a one-level tick of the panda needs at
  least, with no Python in between: MuJoCo's kinematics and the tcp Jacobian through MuJoCo's C
  API (ctypes function pointers called from numba), a 13×7 least-squares step with a posture
  row block, its normal equations solved, the velocity and position box applied. It is not
  qpkin's controller (no hierarchy, no limits objects, no checks): a lower bound on the cost
  of any tick of this size compiled into one call;
- ``qpkin tick``: ``set_target`` + ``Controller.step`` on benchmarks/tick.py's stack
  (:func:`benchmarks.paced_tick.one_level_controller`).

A benchmark, not a test: quote the numbers with the machine's load (printed first).
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

if __package__ in (None, ""):  # run as a script from a checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import qpkin
from benchmarks.paced_tick import DT, one_level_controller

GAIN, POSTURE_WEIGHT, DAMPING = 25.0, 0.1, 1e-6  # the compiled tick's (GAIN as the qpkin tick's)


def series(call: Callable[[], object], calls: int, pause_s: float, spin: bool) -> tuple[float, float]:
    """Median and p99 (µs) of ``call`` after a pause of ``pause_s`` (sleeping, or spinning)."""
    clock = time.perf_counter
    times = []
    for _ in range(calls):
        if pause_s > 0.0:
            if spin:
                end = clock() + pause_s
                while clock() < end:
                    pass
            else:
                time.sleep(pause_s)
        t0 = clock()
        call()
        times.append(clock() - t0)
    us = 1e6 * np.asarray(times[calls // 10:])
    return float(np.median(us)), float(np.percentile(us, 99))


def compiled_tick(robot: qpkin.Robot) -> Callable[[], object]:
    """The ``compiled tick`` of the module docstring, bound to ``robot`` (the panda)."""
    from numba import njit

    lib = ctypes.CDLL(sorted(glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*")))[0])
    vp = ctypes.c_void_p
    kinematics = ctypes.CFUNCTYPE(None, vp, vp)(("mj_kinematics", lib))
    com_pos = ctypes.CFUNCTYPE(None, vp, vp)(("mj_comPos", lib))
    jac_site = ctypes.CFUNCTYPE(None, vp, vp, vp, vp, ctypes.c_int)(("mj_jacSite", lib))
    m, d, n = robot.model, robot.data, robot.n
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    if site < 0:
        raise SystemExit("the panda model has no tcp site")
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    q = robot.q_home.copy()
    target = d.site_xpos[site].copy()
    v_max = np.full(n, 2.0)
    qdot = np.zeros(n)

    @njit(cache=False)
    def tick(m_addr: int, d_addr: int, qpos: np.ndarray, q: np.ndarray, target: np.ndarray,
             q_min: np.ndarray, q_max: np.ndarray, v_max: np.ndarray, site: int, site_xpos: np.ndarray,
             jp: np.ndarray, jr: np.ndarray, qdot: np.ndarray) -> bool:  # pragma: no cover (compiled)
        for i in range(n):
            qpos[i] = q[i]
        kinematics(m_addr, d_addr)
        com_pos(m_addr, d_addr)
        jac_site(m_addr, d_addr, jp.ctypes.data, jr.ctypes.data, site)
        A = np.zeros((6 + n, n))
        b = np.zeros(6 + n)
        for r in range(3):
            b[r] = GAIN * (target[r] - site_xpos[site, r])
            for c in range(n):
                A[r, c] = jp[r, c]
                A[3 + r, c] = jr[r, c]
        for r in range(n):
            A[6 + r, r] = POSTURE_WEIGHT
        x = np.linalg.solve(A.T @ A + DAMPING * np.eye(n), A.T @ b)
        for i in range(n):
            lo = max(-v_max[i], (q_min[i] - q[i]) / DT)
            hi = min(v_max[i], (q_max[i] - q[i]) / DT)
            qdot[i] = min(max(x[i], lo), hi)
        return True

    args = (m._address, d._address, d.qpos, q, target, robot.q_min, robot.q_max, v_max, site, d.site_xpos,
            jp, jr, qdot)
    tick(*args)  # compiled here, off the timed calls
    return lambda: tick(*args)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--sleep-us", type=float, default=2000.0)
    args = ap.parse_args()
    from numba import njit

    @njit(cache=False)
    def trivial(x: np.ndarray) -> float:  # pragma: no cover (compiled)
        return float(x[0] + 1.0)

    ctrl = one_level_controller()
    robot = ctrl.robot
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp")
    small = np.zeros(3)
    trivial(small)
    m, d = robot.model, robot.data

    def qpkin_tick() -> None:
        ctrl.set_target("tcp", pose=T0)
        ctrl.step(q)

    def no_op() -> None:
        return None

    operations: dict[str, Callable[[], object]] = {
        "no-op": no_op,
        "np.empty(7)": lambda: np.empty(7),
        "trivial kernel": lambda: trivial(small),
        "mj_kinematics+mj_comPos": lambda: (mujoco.mj_kinematics(m, d), mujoco.mj_comPos(m, d)),
        "compiled tick": compiled_tick(robot),
        "qpkin tick": qpkin_tick,
    }
    qpkin_tick()
    pause = args.sleep_us * 1e-6
    print(f"load average {os.getloadavg()}; {args.calls} calls a series; median / p99 in µs")
    print(f"{'':26s} {'back to back':>15s} {f'after {args.sleep_us:g} µs sleep':>22s} "
          f"{f'after {args.sleep_us:g} µs spin':>22s}")
    for name, call in operations.items():
        cells = [series(call, args.calls, 0.0, False), series(call, args.calls, pause, False),
                 series(call, args.calls, pause, True)]
        print(f"{name:26s} " + " ".join(f"{f'{a:7.1f} / {b:6.1f}':>{w}s}"
                                        for (a, b), w in zip(cells, (15, 22, 22), strict=True)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
