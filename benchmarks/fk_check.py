"""Forward-kinematics agreement across libraries, run before every benchmark.

For each robot (its MJCF and URDF twin) and each installed library, the pose of every frame
the scenarios use is computed by that library's own kinematics at random configurations
inside the joint limits (seeded), and compared with qpkin's:

    max |p_lib − p_qpkin| ≤ tol (m)   and   max |R_lib − R_qpkin| ≤ tol (entrywise)

with tol = 1e-9. qpkin and mink read the MJCF through MuJoCo; pink and placo read the URDF
through Pinocchio (placo adds a floating base, left at identity). If any library disagrees,
the benchmark refuses to run (``run.py`` exits non-zero); standalone::

    python benchmarks/fk_check.py [panda iiwa14 ur5e planar3r chain7 chain14 ...]

exits 1 on a disagreement.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path[:] = [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import LIBRARIES, Array, RobotFiles, builtin_files, installed

TOL = 1e-9
FkFn = Callable[[Array, str], Array]


def _qpkin_fk(robot: RobotFiles) -> FkFn:
    import qpkin

    r = qpkin.Robot.load(robot.mjcf)

    def fk(q: Array, frame: str) -> Array:
        return r.fk(q, frame)

    return fk


def _mink_fk(robot: RobotFiles) -> FkFn:
    import mink
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(robot.mjcf))
    adr = np.array([model.jnt_qposadr[model.joint(j).id] for j in robot.joints])
    cfg = mink.Configuration(model)

    def fk(q: Array, frame: str) -> Array:
        full = model.qpos0.copy()
        full[adr] = q
        cfg.update(full)
        return np.asarray(cfg.get_transform_frame_to_world(frame, "site").as_matrix())

    return fk


def _pink_fk(robot: RobotFiles) -> FkFn:
    import pink
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(robot.urdf))
    idx = np.array([model.joints[model.getJointId(j)].idx_q for j in robot.joints])
    cfg = pink.Configuration(model, model.createData(), pin.neutral(model))

    def fk(q: Array, frame: str) -> Array:
        full = pin.neutral(model)
        full[idx] = q
        cfg.update(full)
        return np.asarray(cfg.get_transform_frame_to_world(frame).homogeneous)

    return fk


def _placo_fk(robot: RobotFiles) -> FkFn:
    import placo

    rw = placo.RobotWrapper(str(robot.urdf), placo.Flags.ignore_collisions)
    idx = np.array([rw.get_joint_offset(j) for j in robot.joints])

    def fk(q: Array, frame: str) -> Array:
        full = rw.state.q.copy()
        full[idx] = q
        rw.state.q = full
        rw.update_kinematics()
        return np.asarray(rw.get_T_world_frame(frame))

    return fk


FK: dict[str, Callable[[RobotFiles], FkFn]] = {
    "qpkin": _qpkin_fk,
    "mink": _mink_fk,
    "pink": _pink_fk,
    "placo": _placo_fk,
}


def check_robot(robot: RobotFiles, libraries: Sequence[str] | None = None, n_configs: int = 20,
                seed: int = 0, tol: float = TOL, frames: Sequence[str] | None = None
                ) -> dict[str, Any]:
    """Compare every installed library's FK with qpkin's on ``robot``.

    Returns ``{"robot", "frames", "n_configs", "tol", "ok", "libraries": {lib: {"pos_err",
    "rot_err", "ok"}}, "skipped": [...]}``; errors are the maxima over configurations and frames.
    """
    libs = [lib for lib in (libraries or LIBRARIES) if lib != "qpkin"]
    present = [lib for lib in libs if installed(lib)]
    skipped = [lib for lib in libs if lib not in present]
    frames = tuple(frames or robot.frames)
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -np.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, np.pi)
    qs = rng.uniform(lo, hi, size=(n_configs, robot.n))
    ref = _qpkin_fk(robot)
    reference = {(i, f): ref(q, f) for i, q in enumerate(qs) for f in frames}
    out: dict[str, Any] = {"robot": robot.name, "frames": list(frames), "n_configs": n_configs,
                           "tol": tol, "libraries": {}, "skipped": skipped}
    ok = True
    for lib in present:
        fk = FK[lib](robot)
        pos_err = rot_err = 0.0
        for i, q in enumerate(qs):
            for f in frames:
                T, T0 = fk(q, f), reference[(i, f)]
                pos_err = max(pos_err, float(np.max(np.abs(T[:3, 3] - T0[:3, 3]))))
                rot_err = max(rot_err, float(np.max(np.abs(T[:3, :3] - T0[:3, :3]))))
        lib_ok = pos_err <= tol and rot_err <= tol
        ok &= lib_ok
        out["libraries"][lib] = {"pos_err": pos_err, "rot_err": rot_err, "ok": lib_ok}
    out["ok"] = ok
    return out


def check(robots: Sequence[RobotFiles], libraries: Sequence[str] | None = None,
          n_configs: int = 20, seed: int = 0, tol: float = TOL) -> tuple[bool, list[dict[str, Any]]]:
    """:func:`check_robot` for each robot; (all agree, reports)."""
    reports = [check_robot(r, libraries, n_configs, seed, tol) for r in robots]
    return all(r["ok"] for r in reports), reports


def format_report(report: dict[str, Any]) -> str:
    parts = [f"{lib}: {v['pos_err']:.1e} m / {v['rot_err']:.1e}"
             + ("" if v["ok"] else "  DISAGREES") for lib, v in report["libraries"].items()]
    if report["skipped"]:
        parts.append(f"not installed: {', '.join(report['skipped'])}")
    return f"fk_check {report['robot']} ({len(report['frames'])} frames × " \
           f"{report['n_configs']} q): " + "; ".join(parts)


def resolve(name: str, directory: Path | None = None) -> RobotFiles:
    """A builtin robot name, or ``chain<n>`` (generated into ``directory``, default a temp dir)."""
    if name.startswith("chain"):
        from benchmarks import chain

        return chain.write(int(name[len("chain"):]), directory)
    return builtin_files(name)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("robots", nargs="*", default=["panda", "iiwa14", "ur5e", "planar3r"])
    parser.add_argument("--configs", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    import tempfile

    with tempfile.TemporaryDirectory(prefix="qpkin-chain-") as tmp:
        robots = [resolve(r, Path(tmp)) for r in args.robots]
        ok, reports = check(robots, n_configs=args.configs, seed=args.seed)
    for report in reports:
        print(format_report(report))
    print("fk_check: all libraries agree" if ok else "fk_check: DISAGREEMENT (benchmark refused)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
