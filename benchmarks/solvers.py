"""Time every installed QP backend on a representative controller problem.

Run from the repository root::

    python -m benchmarks.solvers [--ticks 2000] [--seed 0]

The problem is the one the controller solves each tick, for a 7-joint arm: n = 7,
``H = JᵀWJ + 1e-6 I + 1e-2 I`` (task term from a 6×7 Jacobian J, weight W, regularisation and a
posture term), ``g`` from a desired twist and a posture pull, velocity bounds on all 7 joints (1–2
of them active in part of the ticks), and either 0 or 6 general inequality rows (think collision
avoidance: ``nᵀJ_p θ̇ ≤ k·distance``). The data drift slowly over ``--ticks`` ticks, so warm starts
matter. Each backend keeps one solver for the whole sequence; calls are interleaved (every tick
solves the same problem with every backend, in a rotating order) so that machine noise hits all
backends alike. Reported: median and p99 wall time per ``solve`` call in µs, including the first
(setup) call, plus failures and the largest deviation from a KKT-checked reference.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

from qpkin.qp import QP, Array
from qpkin.solvers import DEFAULT, available, make

N = 7
#: Options so that the qpsolvers-adapted solvers aim at the same accuracy as the direct backends.
OPTIONS: dict[str, dict[str, Any]] = {
    "qpsolvers:proxqp": {"eps_abs": 1e-9},
    "qpsolvers:osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True},
}


def problems(ticks: int, n_ineq: int, seed: int) -> Iterator[QP]:
    """A slowly changing sequence of controller QPs (period of the slowest drift ≈ ticks)."""
    rng = np.random.default_rng(seed)
    J0 = rng.normal(scale=0.5, size=(6, N))
    dJ = rng.normal(scale=0.15, size=(6, N))
    phase = rng.uniform(0, 2 * np.pi, size=(6, N))
    W = np.diag([1.0, 1.0, 1.0, 0.3, 0.3, 0.3])
    twist_dir = rng.normal(size=(6, 3))
    posture_dir = rng.normal(size=(N, 2))
    vmax = np.array([1.5, 1.5, 1.7, 1.7, 2.2, 2.2, 2.5])
    # collision-like rows: normal · position Jacobian of some link, slowly turning
    normals = rng.normal(size=(n_ineq, 3))
    Jp = rng.normal(scale=0.5, size=(n_ineq, 3, N))
    dist0 = rng.uniform(0.05, 0.4, size=n_ineq)
    reg = (1e-6 + 1e-2) * np.eye(N)
    for k in range(ticks):
        t = 2 * np.pi * k / ticks
        J = J0 + dJ * np.sin(t + phase)
        twist = twist_dir @ np.array([np.sin(3 * t), np.cos(2 * t), np.sin(t + 1.0)]) * 0.9
        posture = posture_dir @ np.array([np.sin(t), np.cos(t)]) * 0.5
        H = J.T @ W @ J + reg
        g = -(J.T @ W @ twist) - 1e-2 * posture
        if n_ineq:
            G = np.einsum("ki,kij->kj", normals, Jp) * (1 + 0.2 * np.sin(t))
            h = 5.0 * dist0 * (1 + 0.8 * np.sin(2 * t + np.arange(n_ineq)))
            yield QP(H=H, g=g, lb=-vmax, ub=vmax, G=G, h=h)
        else:
            yield QP(H=H, g=g, lb=-vmax, ub=vmax)


def active_count(qp: QP, x: Array, tol: float = 1e-6) -> tuple[int, int]:
    """(active box bounds, active general rows) at x."""
    box = int(np.sum(x - qp.lb <= tol) + np.sum(qp.ub - x <= tol))
    rows = int(np.sum(qp.h - qp.G @ x <= tol)) if qp.n_ineq else 0
    return box, rows


def run(ticks: int, n_ineq: int, seed: int, names: list[str]) -> dict[str, dict[str, float]]:
    solvers = {name: make(name, **OPTIONS.get(name, {})) for name in names}
    times: dict[str, list[float]] = {name: [] for name in names}
    fails = dict.fromkeys(names, 0)
    dev = dict.fromkeys(names, 0.0)
    n_box_active = n_row_active = 0
    clock = time.perf_counter_ns
    for k, qp in enumerate(problems(ticks, n_ineq, seed)):
        xs: dict[str, Array] = {}
        order = names[k % len(names) :] + names[: k % len(names)]
        for name in order:
            solver = solvers[name]
            t0 = clock()
            sol = solver.solve(qp)
            t1 = clock()
            times[name].append((t1 - t0) / 1e3)
            if sol.ok:
                xs[name] = sol.x
            else:
                fails[name] += 1
        ref = xs.get("quadprog", next(iter(xs.values()), None))
        if ref is None:
            continue
        box, rows = active_count(qp, ref)
        n_box_active += box > 0
        n_row_active += rows > 0
        for name, x in xs.items():
            dev[name] = max(dev[name], float(np.max(np.abs(x - ref))))
    print(
        f"\nn = {N}, {n_ineq} inequality rows, {ticks} ticks: "
        f"box bound active in {n_box_active} ticks, some G row active in {n_row_active} ticks"
    )
    print(f"{'backend':22s} {'median µs':>10s} {'p99 µs':>10s} {'failed':>7s} {'max |Δx|':>10s}")
    out: dict[str, dict[str, float]] = {}
    for name in names:
        arr = np.asarray(times[name])
        med, p99 = float(np.median(arr)), float(np.percentile(arr, 99))
        out[name] = {"median": med, "p99": p99, "failed": fails[name], "dev": dev[name]}
        print(f"{name:22s} {med:10.1f} {p99:10.1f} {fails[name]:7d} {dev[name]:10.1e}")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", nargs="*", help="backends to time (default: all installed)")
    args = parser.parse_args()
    names = args.only or available()
    warnings.simplefilter("ignore")  # qpsolvers warns about dense→sparse conversions every call
    results = [run(args.ticks, m, args.seed, names) for m in (0, 6)]
    direct = [n for n in names if ":" not in n]
    if direct:
        fastest = min(direct, key=lambda n: max(r[n]["median"] for r in results))
        print(f"\nfastest direct backend (worst-case median over both cases): {fastest}")
    print(f"qpkin.solvers.DEFAULT = {DEFAULT!r}")


if __name__ == "__main__":
    main()
