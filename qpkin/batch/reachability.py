"""``qpkin.batch.reach``: which positions a frame reaches, and how well-conditioned it is there.

Over a grid of positions p (m, world) — the product of up to three axes, an axis left out is
held at the frame's coordinate at ``robot.q0`` — each cell is solved by the chapter's
Newton–Raphson IK (:func:`qpkin.laws.newton_raphson_ik`, θ ← θ + J_b⁺ e_b) from ``seeds``
starting points: ``robot.q0`` and ``seeds − 1`` points drawn uniformly inside the joint
ranges (seeded per cell, so a map is reproducible and independent of how it is chunked).

- ``orientation="fixed"``: T_d = (R_0, p) with R_0 the frame's rotation at robot.q0;
  ``"free"``: position only. That uses the same law on a pose whose rotation is pinned to
  R_0: fk'(θ) = (R_0, p(θ)), J_b' = [R_0ᵀ J_v; 0], so e_b = (R_0ᵀ(p − p(θ)), 0) and the update
  is θ ← θ + J_v⁺ (p − p(θ)).
- A seed **converges** when ‖e_b‖ < ``tol`` (m and rad mixed, as in the law) within
  ``max_iter`` updates. A converged θ is a **solution** when it lies inside the joint ranges
  q_min ≤ θ ≤ q_max, after each hinge angle outside its range is moved by the multiple of 2π
  that brings it inside, if one does (the same pose). A cell is **reachable** when at least
  one seed gives a solution; seeds stop after ``stop_after`` solutions. (Collision checks
  join here once collision models exist.)
- **Manipulability** at a solution: w = ∏_{i≤r} σ_i(J), the product of the r largest singular
  values of J (J_v for free orientation, the 6×n world-aligned J for fixed), r = rank of J at
  robot.q0 (for a full-rank J this is Yoshikawa's √det(J Jᵀ); for a planar arm r = 2).
  The map keeps the best (largest w) solution found for a cell, with its σ_r (the smallest of
  the r) and its joint angles.

Cells are sent to the batch's Ray workers in chunks (:class:`~.engine.RayPool`), so a map
runs on a laptop or a cluster the same way.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .. import config as cfgmod
from ..errors import InvalidInput
from ..laws import newton_raphson_ik

Array = NDArray[np.float64]
Orientation = Literal["fixed", "free"]

__all__ = ["GridSpec", "ReachResult", "parse_grid", "reach", "solve_cells"]

AXES = ("x", "y", "z")
#: Cells per remote call.
CHUNK = 48


@dataclass(frozen=True)
class GridSpec:
    """Per axis either (start, stop, n) for ``np.linspace(start, stop, n)`` or one value (m)."""

    axes: dict[str, tuple[float, float, int] | float]

    def values(self, default: Array) -> list[Array]:
        """The coordinates of x, y, z (``default`` for an axis not given)."""
        out = []
        for i, a in enumerate(AXES):
            spec = self.axes.get(a)
            if spec is None:
                out.append(np.array([float(default[i])]))
            elif isinstance(spec, tuple):
                out.append(np.linspace(spec[0], spec[1], spec[2]))
            else:
                out.append(np.array([float(spec)]))
        return out


def parse_grid(items: Sequence[str]) -> GridSpec:
    """``["x=0.2:0.8:25", "y=-0.5:0.5:41", "z=0.4"]`` → GridSpec (m; n ≥ 2 for a range)."""
    axes: dict[str, tuple[float, float, int] | float] = {}
    for item in items:
        m = re.fullmatch(r"\s*([xyz])\s*=\s*(.+)", item)
        if not m:
            raise InvalidInput(
                "--grid", f"expected AXIS=START:STOP:N or AXIS=VALUE with AXIS x, y or z; got {item!r}"
            )
        axis, rest = m.group(1), m.group(2)
        if axis in axes:
            raise InvalidInput("--grid", f"axis {axis} given twice")
        parts = rest.split(":")
        try:
            if len(parts) == 1:
                v = float(parts[0])
                if not math.isfinite(v):
                    raise ValueError
                axes[axis] = v
            elif len(parts) == 3:
                a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
                if not (math.isfinite(a) and math.isfinite(b)) or n < 2 or n > 10_000 or b <= a:
                    raise ValueError
                axes[axis] = (a, b, n)
            else:
                raise ValueError
        except ValueError:
            raise InvalidInput(
                "--grid",
                f"{item!r}: expected START:STOP:N (finite, START < STOP, 2 ≤ N ≤ 10000) or one value",
            ) from None
    if not axes:
        raise InvalidInput("--grid", "give at least one axis, e.g. --grid x=0.2:0.8:25")
    return GridSpec(axes)


@dataclass
class ReachResult:
    """A finished map: the table (one row per cell), counts, files and timings."""

    table: Any
    cells: int
    reachable: int
    paths: dict[str, Path] = field(default_factory=dict)
    wall_time_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)


_ROBOTS: dict[tuple[str, str], Any] = {}


def _robot(config_text: str, base_dir: str) -> Any:
    """The configuration's robot, built once per worker process and configuration."""
    key = (config_text, base_dir)
    if key not in _ROBOTS:
        cfg = cfgmod.loads(config_text, "<reach>", Path(base_dir))
        robot = cfg.build_robot()
        _ROBOTS[key] = (robot, cfg.initial_q(robot))
    return _ROBOTS[key]


def _rank_rows(J: Array) -> int:
    s = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(s > 1e-9 * max(float(s[0]), 1e-300)))


def solve_cells(
    config_text: str,
    base_dir: str,
    frame: str,
    orientation: Orientation,
    seeds: int,
    cells: Array,
    first_index: int,
    seed: int = 0,
    tol: float = 1e-6,
    max_iter: int = 60,
    stop_after: int = 3,
) -> dict[str, Any]:
    """Solve the cells (rows of (x, y, z), m) numbered from ``first_index`` (module docstring).

    Returns columns: reachable, solutions, converged (seed counts), manipulability, sigma_min,
    error (smallest ‖e_b‖ over seeds), q (best solution, NaN when none), by cell.
    """
    robot, q0 = _robot(config_text, base_dir)
    T0 = robot.fk(q0, frame)
    R0 = T0[:3, :3].copy()
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -math.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, math.pi)
    free = orientation == "free"
    hinge = hinge_mask(robot)

    def fk(q: Array) -> Array:
        T = robot.fk(q, frame)
        if free:
            T = T.copy()
            T[:3, :3] = R0
        return np.asarray(T, dtype=np.float64)

    def jac(q: Array) -> Array:
        if free:
            Jv = robot.jacobian(q, frame)[:3]
            return np.vstack((R0.T @ Jv, np.zeros_like(Jv)))
        return np.asarray(robot.jacobian(q, frame, "body"), dtype=np.float64)

    def measure_jac(q: Array) -> Array:
        J = robot.jacobian(q, frame)
        return np.asarray(J[:3] if free else J, dtype=np.float64)

    r = _rank_rows(measure_jac(q0))
    n = cells.shape[0]
    out: dict[str, Any] = {
        "reachable": np.zeros(n, dtype=bool),
        "solutions": np.zeros(n, dtype=np.int64),
        "converged": np.zeros(n, dtype=np.int64),
        "manipulability": np.full(n, np.nan),
        "sigma_min": np.full(n, np.nan),
        "error": np.full(n, np.inf),
        "q": np.full((n, robot.n), np.nan),
    }
    from ..laws import se3_error

    for k in range(n):
        T_d = np.eye(4)
        T_d[:3, :3] = R0
        T_d[:3, 3] = cells[k]
        rng = np.random.default_rng([seed, first_index + k])
        starts = [q0] + [rng.uniform(lo, hi) for _ in range(seeds - 1)]
        for start in starts:
            q, ok = newton_raphson_ik(fk, jac, T_d, start, tol=tol, max_iter=max_iter)
            err = float(np.linalg.norm(se3_error(fk(q), T_d))) if np.all(np.isfinite(q)) else math.inf
            out["error"][k] = min(out["error"][k], err)
            if not ok:
                continue
            out["converged"][k] += 1
            q = wrap_into_range(q, robot.q_min, robot.q_max, hinge)
            if np.any(q < robot.q_min) or np.any(q > robot.q_max):
                continue
            out["solutions"][k] += 1
            s = np.linalg.svd(measure_jac(q), compute_uv=False)[:r]
            w = float(np.prod(s))
            if not out["reachable"][k] or w > out["manipulability"][k]:
                out["reachable"][k] = True
                out["manipulability"][k] = w
                out["sigma_min"][k] = float(s[-1])
                out["q"][k] = q
            if out["solutions"][k] >= stop_after:
                break
    return out


def hinge_mask(robot: Any) -> NDArray[np.bool_]:
    """True for each controlled joint that is a hinge (its angle is defined modulo 2π)."""
    import mujoco

    m = robot.model
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in robot.joint_names]
    return np.array([int(m.jnt_type[i]) == int(mujoco.mjtJoint.mjJNT_HINGE) for i in ids], dtype=bool)


def wrap_into_range(q: Array, lo: Array, hi: Array, hinge: NDArray[np.bool_]) -> Array:
    """q with each hinge angle outside [lo, hi] shifted by the multiple of 2π that puts it at or
    above lo, when that is also ≤ hi (else left as it is). Slide joints are never shifted."""
    out = np.array(q, dtype=np.float64)
    two_pi = 2.0 * math.pi
    for i in np.flatnonzero(hinge & ((out < lo) | (out > hi))):
        shifted = out[i] + two_pi * math.ceil((lo[i] - out[i]) / two_pi)
        if lo[i] <= shifted <= hi[i]:
            out[i] = shifted
    return out


def _table(cells: Array, cols: dict[str, Any], joint_names: Sequence[str]) -> Any:
    import pyarrow as pa

    data: dict[str, Any] = {
        "x_m": pa.array(cells[:, 0]),
        "y_m": pa.array(cells[:, 1]),
        "z_m": pa.array(cells[:, 2]),
        "reachable": pa.array(cols["reachable"]),
        "solutions": pa.array(cols["solutions"]),
        "converged": pa.array(cols["converged"]),
        "manipulability": pa.array(cols["manipulability"]),
        "sigma_min": pa.array(cols["sigma_min"]),
        "ik_error": pa.array(cols["error"]),
    }
    for i, j in enumerate(joint_names):
        data[f"q_{j}_rad"] = pa.array(cols["q"][:, i])
    return pa.table(data)


def reach(
    config: str | Path,
    frame: str,
    grid: GridSpec | Sequence[str],
    out: str | Path,
    *,
    orientation: Orientation | str = "fixed",
    seeds: int = 16,
    workers: int | None = None,
    address: str | None = None,
    seed: int = 0,
    on_start: Callable[[int], None] | None = None,
    on_chunk: Callable[[int], None] | None = None,
    ray_init: dict[str, Any] | None = None,
) -> ReachResult:
    """Map the reachability and manipulability of ``frame`` (module docstring).

    Writes ``OUT/reach.parquet`` (columns x_m, y_m, z_m, reachable, solutions, converged,
    manipulability, sigma_min, ik_error, q_<joint>_rad; one row per cell, x slowest) and
    ``OUT/reach.png``. Raises ConfigError / InvalidInput for a bad configuration, frame, grid
    or orientation, before Ray starts.
    """
    from .engine import RayPool

    t0 = time.perf_counter()
    if orientation not in ("fixed", "free"):
        raise InvalidInput("orientation", f"use fixed or free, got {orientation!r}")
    if seeds < 1:
        raise InvalidInput("seeds", f"must be ≥ 1, got {seeds}")
    spec = grid if isinstance(grid, GridSpec) else parse_grid(grid)
    cfg_path = Path(config)
    text = cfgmod.read_text(cfg_path)
    base_dir = str(cfg_path.resolve().parent)
    cfg = cfgmod.loads(text, str(cfg_path), Path(base_dir))
    robot = cfg.build_robot()
    if frame not in robot.frames:
        raise InvalidInput("frame", f"unknown frame {frame!r}; frames: {', '.join(robot.frames)}")
    p0 = robot.fk(cfg.initial_q(robot), frame)[:3, 3]
    xs, ys, zs = spec.values(p0)
    cells = np.array([(x, y, z) for x in xs for y in ys for z in zs], dtype=np.float64)
    chunks = [(i, cells[i : i + CHUNK]) for i in range(0, cells.shape[0], CHUNK)]
    cols: dict[str, Any] = {}
    results: dict[int, dict[str, Any]] = {}
    if on_start is not None:
        on_start(len(chunks))
    items = [(solve_cells, text, base_dir, frame, orientation, seeds, c, i, seed) for i, c in chunks]
    failures: list[str] = []
    with RayPool(workers, address, init_kwargs=ray_init) as pool:

        def done(k: int, value: Any) -> None:
            results[k] = value
            if on_chunk is not None:
                on_chunk(int(np.sum(value["reachable"])))

        def error(k: int, exc: BaseException) -> None:
            failures.append(f"chunk {k}: {type(exc).__name__}: {exc}")

        pool.map("call", items, done, error)
    if failures:
        raise RuntimeError("reachability chunks failed: " + "; ".join(failures))
    for key in ("reachable", "solutions", "converged", "manipulability", "sigma_min", "error", "q"):
        cols[key] = np.concatenate([results[k][key] for k in range(len(chunks))])
    table = _table(cells, cols, robot.joint_names)
    import pyarrow.parquet as pq

    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"map": out_dir / "reach.parquet", "figure": out_dir / "reach.png"}
    pq.write_table(table, paths["map"])
    n_reach = int(np.sum(cols["reachable"]))
    write_heatmap(
        xs,
        ys,
        zs,
        cols,
        paths["figure"],
        f"qpkin reach: {cfg.name or cfg_path.name}, frame {frame}, orientation {orientation}, {seeds} seeds; "
        f"{n_reach}/{cells.shape[0]} cells reachable",
    )
    return ReachResult(
        table, int(cells.shape[0]), n_reach, paths, time.perf_counter() - t0, {"chunks": len(chunks)}
    )


def write_heatmap(xs: Array, ys: Array, zs: Array, cols: dict[str, Any], path: Path, title: str) -> None:
    """reach.png: manipulability over the two widest grid axes (unreachable cells grey), one
    panel per value of the third axis (at most 8, evenly picked); one axis only: a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vals = {"x": xs, "y": ys, "z": zs}
    shape = (xs.size, ys.size, zs.size)
    w = np.where(cols["reachable"], cols["manipulability"], np.nan).reshape(shape)
    varying = [a for a in AXES if vals[a].size > 1]
    if len(varying) <= 1:
        a = varying[0] if varying else "x"
        fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
        ax.plot(vals[a], w.reshape(-1), marker="o")
        ax.set_xlabel(f"{a} [m]")
        ax.set_ylabel("manipulability w (NaN: unreachable)")
        ax.grid(True, alpha=0.3)
    else:
        order = sorted(varying, key=lambda a: -vals[a].size)
        u, v = order[0], order[1]
        rest = next(a for a in AXES if a not in (u, v))
        picks = np.unique(np.linspace(0, vals[rest].size - 1, min(8, vals[rest].size)).round().astype(int))
        ncol = min(4, picks.size)
        nrow = math.ceil(picks.size / ncol)
        fig, axes = plt.subplots(
            nrow, ncol, figsize=(4.6 * ncol + 1.2, 4.2 * nrow + 0.6), layout="constrained", squeeze=False
        )
        idx = {a: i for i, a in enumerate(AXES)}
        vmax = float(np.nanmax(w)) if np.any(np.isfinite(w)) else 1.0
        im = None
        for n_ax, pick in enumerate(picks):
            ax = axes[n_ax // ncol][n_ax % ncol]
            sl: list[Any] = [slice(None)] * 3
            sl[idx[rest]] = int(pick)
            plane = w[tuple(sl)]
            if idx[u] > idx[v]:
                plane = plane.T
            ax.set_facecolor("0.8")
            im = ax.pcolormesh(
                vals[u], vals[v], plane.T, shading="nearest", cmap="viridis", vmin=0.0, vmax=vmax
            )
            ax.set_aspect("equal")
            ax.set_xlabel(f"{u} [m]")
            ax.set_ylabel(f"{v} [m]")
            ax.set_title(f"{rest} = {vals[rest][pick]:.3g} m", fontsize=10)
        for n_ax in range(picks.size, nrow * ncol):
            axes[n_ax // ncol][n_ax % ncol].set_visible(False)
        if im is not None:
            fig.colorbar(im, ax=axes, label="manipulability w = ∏ σᵢ(J) (grey: unreachable)")
    fig.suptitle(title.replace("; ", "\n", 1), fontsize=10)
    fig.savefig(path, dpi=90)
    plt.close(fig)
