"""Time every installed QP backend on a representative controller problem.

Run from the repository root::

    python -m benchmarks.solvers [--ticks 2000] [--seed 0] [--only daqp quadprog]

The problem is the one the controller solves each tick, for a 7-joint arm: n = 7,
``H = JᵀWJ + 1e-6 I + 1e-2 I`` (task term from a 6×7 Jacobian J and weight W, regularisation, and
a posture term), ``g`` from a desired twist and a posture pull, velocity bounds on all 7 joints
(none active in most ticks, 1–2 in the others), and either 0 or 6 general inequality rows
(think collision avoidance, ``nᵀJ_p θ̇ ≤ k·distance``). The data drift slowly over ``--ticks``
ticks, so warm starts matter.

Each backend keeps one solver for the whole sequence. Calls are interleaved: every tick solves the
same problem with every backend, in a rotating order, so that machine noise hits all backends
alike. Reported per backend: median and p99 wall time per ``solve`` call in µs (the first call,
which sets the solver up, included), failed solves, and the largest deviation from quadprog's
answer.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

from qpkin.qp import QP, Array
from qpkin.solvers import DEFAULT, Solver, available, make

N = 7

#: Options so that the qpsolvers-adapted solvers aim at the accuracy of the direct backends.
OPTIONS: dict[str, dict[str, Any]] = {
    "qpsolvers:proxqp": {"eps_abs": 1e-9, "check_duality_gap": True, "eps_duality_gap_abs": 1e-9},
    "qpsolvers:osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True},
}
#: Extra configurations timed alongside the backends: label → (backend, options).
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "osqp polishing=False": ("osqp", {"polishing": False}),
}


def problems(ticks: int, n_ineq: int, seed: int) -> Iterator[QP]:
    """A slowly changing sequence of controller QPs (the slowest drift has period ``ticks``)."""
    rng = np.random.default_rng(seed)
    J0 = rng.normal(scale=0.5, size=(6, N))
    dJ = rng.normal(scale=0.15, size=(6, N))
    phase = rng.uniform(0, 2 * np.pi, size=(6, N))
    W = np.diag([1.0, 1.0, 1.0, 0.3, 0.3, 0.3])
    twist_dir = rng.normal(size=(6, 3))
    posture_dir = rng.normal(size=(N, 2))
    vmax = np.array([1.5, 1.5, 1.7, 1.7, 2.2, 2.2, 2.5])
    normals = rng.normal(size=(n_ineq, 3))  # collision-like rows: normal · link Jacobian
    Jp = rng.normal(scale=0.5, size=(n_ineq, 3, N))
    dist0 = rng.uniform(0.05, 0.4, size=n_ineq)
    reg = (1e-6 + 1e-2) * np.eye(N)
    for k in range(ticks):
        t = 2 * np.pi * k / ticks
        J = J0 + dJ * np.sin(t + phase)
        twist = twist_dir @ np.array([np.sin(3 * t), np.cos(2 * t), np.sin(t + 1.0)]) * 0.6
        posture = posture_dir @ np.array([np.sin(t), np.cos(t)]) * 0.5
        H = J.T @ W @ J + reg
        g = -(J.T @ W @ twist) - 1e-2 * posture
        if n_ineq:
            G = np.einsum("ki,kij->kj", normals, Jp) * (1 + 0.2 * np.sin(t))
            h = 5.0 * dist0 * (1 + 0.8 * np.sin(2 * t + np.arange(n_ineq)))
            yield QP(H=H, g=g, lb=-vmax, ub=vmax, G=G, h=h)
        else:
            yield QP(H=H, g=g, lb=-vmax, ub=vmax)


def n_active(qp: QP, x: Array, tol: float = 1e-6) -> tuple[int, int]:
    """(active box bounds, active general rows) at x."""
    box = int(np.sum(x - qp.lb <= tol) + np.sum(qp.ub - x <= tol))
    rows = int(np.sum(qp.h - qp.G @ x <= tol)) if qp.n_ineq else 0
    return box, rows


@contextlib.contextmanager
def c_stdout_silenced() -> Iterator[None]:
    """Point file descriptor 1 at /dev/null. OSQP 1.1 prints "Polishing not needed" from C on
    every solve that ends with no active constraint, whatever ``verbose`` says (osqp/osqp#785)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(devnull)
        os.close(saved)


def run(ticks: int, n_ineq: int, seed: int, solvers: dict[str, Solver]) -> dict[str, float]:
    """Time the interleaved sequence; print the table; return the median µs per label."""
    labels = list(solvers)
    times = np.zeros((len(labels), ticks))
    fails = dict.fromkeys(labels, 0)
    dev = dict.fromkeys(labels, 0.0)
    box_hist = np.zeros(N + 1, dtype=int)
    rows_active = 0
    clock = time.perf_counter_ns
    with c_stdout_silenced():
        for k, qp in enumerate(problems(ticks, n_ineq, seed)):
            xs: dict[str, Array] = {}
            shift = k % len(labels)
            for i in list(range(shift, len(labels))) + list(range(shift)):
                label = labels[i]
                t0 = clock()
                sol = solvers[label].solve(qp)
                times[i, k] = (clock() - t0) / 1e3
                if sol.ok:
                    xs[label] = sol.x
                else:
                    fails[label] += 1
            ref = xs.get("quadprog")
            if ref is None:
                continue
            box, rows = n_active(qp, ref)
            box_hist[box] += 1
            rows_active += rows > 0
            for label, x in xs.items():
                dev[label] = max(dev[label], float(np.max(np.abs(x - ref))))
    active = ", ".join(f"{c} ticks with {b}" for b, c in enumerate(box_hist) if c)
    print(f"\nn = {N}, {n_ineq} inequality rows, {ticks} ticks")
    print(f"  active box bounds: {active}; some G row active in {rows_active} ticks")
    print(f"{'backend':24s} {'median µs':>10s} {'p99 µs':>10s} {'failed':>7s} {'max |Δx|':>10s}")
    medians: dict[str, float] = {}
    for i, label in enumerate(labels):
        med, p99 = float(np.median(times[i])), float(np.percentile(times[i], 99))
        medians[label] = med
        print(f"{label:24s} {med:10.1f} {p99:10.1f} {fails[label]:7d} {dev[label]:10.1e}")
    return medians


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", nargs="*", help="backends to time (default: all installed)")
    args = parser.parse_args()
    names = args.only or available()
    configs = {name: (name, OPTIONS.get(name, {})) for name in names}
    if not args.only:
        configs.update(VARIANTS)
    warnings.simplefilter("ignore")  # qpsolvers warns about dense→sparse conversions every call
    medians = []
    for n_ineq in (0, 6):
        solvers = {label: make(name, **opts) for label, (name, opts) in configs.items()}
        medians.append(run(args.ticks, n_ineq, args.seed, solvers))
    direct = [name for name in names if ":" not in name]
    if direct:
        fastest = min(direct, key=lambda name: max(m[name] for m in medians))
        print(f"\nfastest direct backend (largest median over both cases): {fastest}")
    print(f"qpkin.solvers.DEFAULT = {DEFAULT!r}")


if __name__ == "__main__":
    main()
