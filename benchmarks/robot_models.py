"""Every URDF of example-robot-data through qpkin: load, Pinocchio agreement, a closed loop.

For each URDF file the package ships (``example-robot-data`` 6.0, a test extra):

1. ``Robot.load(path)`` either loads it or refuses it with :class:`qpkin.InvalidInput`
   (:data:`REFUSED` lists the files refused and why).
2. **Arm chains** (:func:`arm_chains`): for each leaf link, the controlled joints on its path
   from the base, when there are at least :data:`MIN_CHAIN` of them; one chain per distinct
   joint set, ending at the first such leaf in body order.
3. **Pinocchio** (:func:`pinocchio_errors`): FK and the body Jacobian of the end link against
   ``buildModelFromUrdf``, ``framesForwardKinematics`` and ``computeFrameJacobian`` (LOCAL,
   rows (v, ω)) at :data:`N_CONFIGS` seeded random configurations inside the ranges (±π
   for unlimited joints). Joints are mapped by name; continuous joints are (cos θ, sin θ) in
   Pinocchio. Mimic followers are set from the URDF's own ``<mimic>`` numbers, and the
   reference Jacobian folds their columns into the leader's by the chain rule.
4. **Closed loop** (:func:`closed_loop`): 2 s at Δt = 10 ms on an ideal integrator, from the
   default home: a position task on the end link (K = 20/s, feedforward velocity) tracking a
   circle of radius 2 cm (period 2 s) in the plane of the two largest singular directions of
   J_p at home (a line along the first when J_p has rank 1 there, i.e. a singular home), plus
   a posture task one priority level below (K = 1/s, home); joint position (margin 0, γ = 0.5)
   and velocity limits. Each tick must not be FALLBACK, and every command must be finite,
   |θ̇| ≤ θ̇_max and q_next inside [q_min, q_max] (1e-9).

Run ``python benchmarks/robot_models.py`` for the per-model table and
``benchmarks/results/robot_models.json``; ``tests/test_example_robot_data.py`` asserts the same.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import warnings
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path[:] = [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import qpkin
from qpkin import limits, tasks
from qpkin.errors import ModelWarning

Array = np.ndarray
MIN_CHAIN = 4
N_CONFIGS = 20
DT = 0.01
DURATION = 2.0
RADIUS = 0.02
PERIOD = 2.0
GAIN = 20.0
#: Files that qpkin refuses, and the reason a user can act on (the text the error contains).
REFUSED = {
    "hector_description/robots/quadrotor_base.urdf": "no independent hinge or slide joint",
    "iris_description/robots/iris_simple.urdf": "no independent hinge or slide joint",
    "ur_description/urdf/ur3.urdf": "the model is empty",
}


def robots_dir() -> Path | None:
    """The ``robots`` folder of the installed example-robot-data, or None."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    d = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    return d if d.is_dir() else None


def urdf_files() -> list[str]:
    """Every URDF the package ships, relative to :func:`robots_dir`, sorted."""
    d = robots_dir()
    return [] if d is None else sorted(str(p.relative_to(d)) for p in d.rglob("*.urdf"))


@functools.cache
def load(rel: str) -> qpkin.Robot:
    """``Robot.load`` of one file (cached: each file is compiled once per process)."""
    d = robots_dir()
    assert d is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        return qpkin.Robot.load(d / rel)


@dataclass(frozen=True)
class Chain:
    """Controlled joints (base first) and the link they end at."""

    joints: tuple[str, ...]
    link: str


def arm_chains(robot: qpkin.Robot) -> list[Chain]:
    """The arm chains of a model (module docstring, step 2)."""
    m = robot.model
    has_child = {int(m.body_parentid[b]) for b in range(1, m.nbody)}
    seen: dict[tuple[str, ...], Chain] = {}
    for b in range(1, m.nbody):
        if b in has_child:
            continue
        name = m.body(b).name
        joints = robot.chain(name)
        if len(joints) >= MIN_CHAIN and joints not in seen:
            seen[joints] = Chain(joints, name)
    return list(seen.values())


def urdf_mimics(path: Path) -> dict[str, tuple[str, float, float]]:
    """follower → (leader, multiplier, offset) read from the file's ``<mimic>`` tags."""
    root = ET.parse(path).getroot()
    types = {j.get("name", ""): j.get("type", "") for j in root.findall("joint")}
    one_dof = ("revolute", "continuous", "prismatic")
    out: dict[str, tuple[str, float, float]] = {}
    for j in root.findall("joint"):
        mim = j.find("mimic")
        name = j.get("name", "")
        if mim is None or types.get(name) not in one_dof or types.get(mim.get("joint", "")) not in one_dof:
            continue
        out[name] = (mim.get("joint", ""), float(mim.get("multiplier", "1")), float(mim.get("offset", "0")))
    return out


def _urdf_positions(
    controlled: dict[str, float], mimics: dict[str, tuple[str, float, float]]
) -> tuple[dict[str, float], dict[str, tuple[str, float]]]:
    """Joint values with followers from the URDF formula q_F = m q_L + o, and dq_F/dq_root."""
    values = dict(controlled)
    slope: dict[str, tuple[str, float]] = {j: (j, 1.0) for j in controlled}

    def value(j: str) -> float:
        if j not in values:
            if j in mimics:
                lead, mult, off = mimics[j]
                values[j] = mult * value(lead) + off
                root, s = slope.get(lead, ("", 0.0))
                slope[j] = (root, mult * s)
            else:
                values[j] = 0.0  # a joint that is not controlled sits at its reference, 0
        return values[j]

    for f in mimics:
        value(f)
    return values, slope


@functools.cache
def _pinocchio(rel: str) -> tuple[Any, Any]:
    import pinocchio as pin

    d = robots_dir()
    assert d is not None
    model = pin.buildModelFromUrdf(str(d / rel))
    return model, model.createData()


def random_q(robot: qpkin.Robot, rng: np.random.Generator) -> Array:
    """Uniform inside [q_min, q_max]; ±π for unlimited joints."""
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -np.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, np.pi)
    return rng.uniform(lo, hi)


def pinocchio_errors(rel: str, chain: Chain, seed: int = 0) -> tuple[float, float]:
    """(max FK error, max body-Jacobian error) of a chain against Pinocchio (step 3)."""
    import pinocchio as pin

    d = robots_dir()
    assert d is not None
    robot = load(rel).subset(chain.joints)
    pm, pd = _pinocchio(rel)
    mimics = urdf_mimics(d / rel)
    fid = pm.getFrameId(chain.link)
    rng = np.random.default_rng(seed)
    fk_err = jac_err = 0.0
    for _ in range(N_CONFIGS):
        q = random_q(robot, rng)
        values, slope = _urdf_positions(dict(zip(robot.joint_names, q.tolist(), strict=True)), mimics)
        qp = pin.neutral(pm)
        for jid in range(1, pm.njoints):
            jm = pm.joints[jid]
            v = values.get(pm.names[jid], 0.0)
            if jm.nq == 2:
                qp[jm.idx_q : jm.idx_q + 2] = (np.cos(v), np.sin(v))
            elif jm.nq == 1:
                qp[jm.idx_q] = v
        pin.framesForwardKinematics(pm, pd, qp)
        J_all = pin.computeFrameJacobian(pm, pd, qp, fid, pin.LOCAL)
        J_ref = np.zeros((6, robot.n))
        col = {nm: k for k, nm in enumerate(robot.joint_names)}
        for jid in range(1, pm.njoints):
            nm = pm.names[jid]
            root, s = slope.get(nm, ("", 0.0))
            if root in col and pm.joints[jid].nv == 1:
                J_ref[:, col[root]] += s * J_all[:, pm.joints[jid].idx_v]
        T = robot.fk(q, chain.link)
        J = robot.jacobian(q, chain.link, "body")
        M = pd.oMf[fid]
        fk_err = max(fk_err, float(np.abs(T[:3, 3] - M.translation).max()))
        fk_err = max(fk_err, float(np.abs(T[:3, :3] - M.rotation).max()))
        jac_err = max(jac_err, float(np.abs(J - J_ref).max()))
    return fk_err, jac_err


@dataclass(frozen=True)
class LoopResult:
    """One closed loop (step 4): position error RMS and max (m), and what went wrong."""

    file: str
    link: str
    n: int
    path: str
    rms_m: float
    max_m: float
    fallback_ticks: int
    bad_commands: int


def closed_loop(rel: str, chain: Chain) -> LoopResult:
    """The closed loop of the module docstring, step 4."""
    robot = load(rel).subset(chain.joints)
    q = robot.q_home.copy()
    p0 = robot.fk(q, chain.link)[:3, 3].copy()
    U, S, _ = np.linalg.svd(robot.jacobian(q, chain.link)[:3])
    u = U[:, 0]
    circle = bool(S[1] > 1e-3 * S[0])
    v = U[:, 1] if circle else np.zeros(3)
    ee = tasks.PositionTask("ee", frame=chain.link, gain=GAIN)
    posture = tasks.PostureTask("posture", gain=1.0, priority=1)
    ctrl = qpkin.Controller(
        robot, [ee, posture], [limits.JointPositionLimit(), limits.JointVelocityLimit()], dt=DT
    )
    posture.set_target(q=robot.q_home)
    w = 2 * np.pi / PERIOD
    errs: list[float] = []
    fallback = bad = 0
    tol = 1e-9
    for k in range(round(DURATION / DT)):
        t = k * DT
        ee.set_target(
            position=p0 + RADIUS * ((np.cos(w * t) - 1.0) * u + np.sin(w * t) * v),
            velocity=RADIUS * w * (-np.sin(w * t) * u + np.cos(w * t) * v),
        )
        cmd = ctrl.step(q)
        errs.append(float(np.linalg.norm(cmd.errors["ee"])))
        fallback += cmd.status is qpkin.Status.FALLBACK
        ok = (
            np.all(np.isfinite(cmd.qdot))
            and np.all(np.isfinite(cmd.q_next))
            and np.all(np.abs(cmd.qdot) <= robot.v_max * (1 + tol))
            and np.all(cmd.q_next >= robot.q_min - tol)
            and np.all(cmd.q_next <= robot.q_max + tol)
        )
        bad += not ok
        q = cmd.q_next
    e = np.asarray(errs)
    return LoopResult(
        rel, chain.link, robot.n, "circle" if circle else "line",
        float(np.sqrt(np.mean(e**2))), float(e.max()), fallback, bad,
    )  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "robot_models.json"))
    args = ap.parse_args(argv)
    files = urdf_files()
    if not files:
        print("example-robot-data is not installed (python -m pip install example-robot-data)")
        return 2
    loaded, refused, rows, pin_max = [], {}, [], [0.0, 0.0]
    for rel in files:
        try:
            robot = load(rel)
        except qpkin.InvalidInput as exc:
            refused[rel] = str(exc)
            continue
        loaded.append(rel)
        for chain in arm_chains(robot):
            fk, jac = pinocchio_errors(rel, chain)
            pin_max = [max(pin_max[0], fk), max(pin_max[1], jac)]
            rows.append(asdict(closed_loop(rel, chain)) | {"fk_err": fk, "jac_err": jac})
    per_model: dict[str, list[dict[str, object]]] = {}
    for r in rows:
        per_model.setdefault(str(r["file"]), []).append(r)
    print(f"{len(loaded)} of {len(files)} URDFs load; refused: {refused}")
    print(f"{len(rows)} chains; Pinocchio max |ΔFK| = {pin_max[0]:.2e}, max |ΔJ_b| = {pin_max[1]:.2e}")
    print(
        "| model | chains | DoF | RMS median (mm) | RMS worst (mm), chain end | max (mm) | FALLBACK | bad |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for f, rs in per_model.items():
        rms = [float(str(r["rms_m"])) for r in rs]
        worst = rs[int(np.argmax(rms))]
        dofs = sorted({int(str(r["n"])) for r in rs})
        print(
            f"| {f} | {len(rs)} | {dofs[0]}–{dofs[-1]} | {1e3 * float(np.median(rms)):.3f} "
            f"| {1e3 * max(rms):.3f} ({worst['link']}) | {1e3 * max(float(str(r['max_m'])) for r in rs):.3f} "
            f"| {sum(int(str(r['fallback_ticks'])) for r in rs)} "
            f"| {sum(int(str(r['bad_commands'])) for r in rs)} |"
        )
    out = {
        "command": "python benchmarks/robot_models.py",
        "files": len(files),
        "loaded": loaded,
        "refused": refused,
        "pinocchio_max": {"fk": pin_max[0], "body_jacobian": pin_max[1]},
        "chains": rows,
    }
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
