"""Unreachable targets: residual joint speed and sign changes, qpkin against mink, in one run.

Every builtin robot, the four targets of tests/test_convergence.py (1.5 m further out, 2 m up,
1.5 m behind the base, a reachable position with an orientation the wrist cannot reach; see
:func:`targets`), 10 s at Δt = 2 ms from the home pose, ideal integrator plant. Per run: max_i
|θ̇_i| over the last 2 s (rad/s), the number of sign changes of the joint velocities over the
last 2 s (values with |θ̇| ≤ 1e-6 rad/s are round-off and not counted), and the tcp position
error at the end (mm).

Stacks (the same tasks and gains in both libraries, as far as each can express them):

- ``qpkin``: the README's stack: FrameTask(gain 25/s) at priority 0, PostureTask(gain 1/s) at
  priority 1, JointPositionLimit(margin 0.05), JointVelocityLimit(), JointAccelerationLimit(20).
- ``qpkin-legacy``: the same with the round-1 options (residual_damping=0,
  braking_damper=False, null_space_fade=False).
- ``mink-lm0`` / ``mink-lm1``: mink 1.3 FrameTask(gain α = KΔt = 0.05, lm_damping 0 or 1) +
  PostureTask(cost 1e-2, gain 1/s·Δt) on one weighted level (mink has no priorities),
  ConfigurationLimit (gain 0.95) and VelocityLimit (the model's v_max); mink has no
  acceleration limit. Solver daqp, damping 1e-6.

Run:  python -m benchmarks.unreachable   (writes benchmarks/results/unreachable.json)
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from benchmarks.common import RESULTS_DIR, Array, machine

if TYPE_CHECKING:
    from qpkin import Robot

DT = 0.002
SECONDS = 10.0
WINDOW_S = 2.0
NOISE_FLOOR = 1e-6
GAIN = 25.0
ROBOTS = ("panda", "iiwa14", "ur5e", "planar3r")
TARGETS = ("out", "up", "behind", "wrist")


#: How far the tcp reaches (m) along the horizontal ray from the base axis through the tcp at
#: home, at the height of the tcp at home, with its orientation free and the joints inside the
#: 0.05 rad margins: the largest d·(p(q) − c) over the joint box with the tcp on the ray, from 32
#: seeds (L-BFGS-B), rounded down to the cm. The wrist target sits WRIST_INSET inside it.
REACH_ALONG_RAY = {"panda": 0.93, "iiwa14": 0.92, "ur5e": 0.91, "planar3r": 0.90}
#: The wrist target's position lies this far (m) inside REACH_ALONG_RAY.
WRIST_INSET = 0.10


def _rotation_onto(a: Array, b: Array) -> Array:
    """The smallest rotation taking the unit vector a onto the unit vector b (a ≠ ±b)."""
    from qpkin import se3

    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    return se3.so3_exp(axis / s * np.arctan2(s, float(a @ b)))


def approach_axis(robot: Robot) -> int:
    """The tcp axis (0: x, 2: z) that points from the wrist to the tcp: z on the spatial arms,
    x (along the last link) on the planar arm, whose tool z is normal to its plane."""
    return 0 if robot.n == 3 else 2


def targets(robot: Robot) -> dict[str, Array]:
    """The four unreachable targets, from the tcp pose at home (as tests/test_convergence.py).

    - ``out``: 1.5 m further out along the horizontal radial direction d;
    - ``up``: 2 m up;
    - ``behind``: 1.5 m beyond the reach on the far side of the base;
    - ``wrist``: a reachable position with an orientation that is not: the tcp WRIST_INSET inside
      the reach along d, its approach axis turned (the smallest rotation) to point back at the
      base, −d. The wrist would have to lie beyond the tcp, further out than the arm reaches
      (the wrist-to-tcp offset is ≥ 0.1 m on every builtin arm, so ≥ 2·0.1 m would be needed).
      tests/test_convergence.py checks that the position alone is reachable and the pose is not.
    """
    T0 = robot.fk(robot.q_home, "tcp")
    p = T0[:3, 3]
    radial = p[:2] / np.linalg.norm(p[:2])
    d = np.r_[radial, 0.0]
    out = T0.copy()
    out[:2, 3] += 1.5 * radial
    up = T0.copy()
    up[2, 3] += 2.0
    behind = T0.copy()
    behind[:2, 3] = -(np.linalg.norm(p[:2]) + 1.5) * radial
    wrist = T0.copy()
    wrist[:3, :3] = _rotation_onto(T0[:3, approach_axis(robot)], -d) @ T0[:3, :3]
    wrist[:3, 3] = np.r_[0.0, 0.0, p[2]] + (REACH_ALONG_RAY[robot.name] - WRIST_INSET) * d
    return {"out": out, "up": up, "behind": behind, "wrist": wrist}


Tick = Callable[[], tuple[Array, Array]]  # one tick: (θ̇ in rad/s, tcp position in m)
Start = Callable[[Array], Tick]  # a fresh controller at home with the target T


def qpkin_runner(name: str, legacy: bool) -> tuple[Robot, Start]:
    import qpkin
    from qpkin import limits, tasks

    robot = qpkin.Robot.builtin(name)

    def start(T: Array) -> Tick:
        kw: dict[str, Any] = {"residual_damping": 0.0} if legacy else {}
        ctrl = qpkin.Controller(
            robot,
            [tasks.FrameTask("tcp", frame="tcp", gain=GAIN, **kw),
             tasks.PostureTask("posture", gain=1.0, priority=1)],
            [limits.JointPositionLimit(margin=0.05, braking_damper=not legacy),
             limits.JointVelocityLimit(), limits.JointAccelerationLimit(20.0)],
            dt=DT, null_space_fade=not legacy,
        )
        ctrl.set_target("tcp", pose=T)
        state = {"q": robot.q_home.copy()}

        def tick() -> tuple[Array, Array]:
            cmd = ctrl.step(state["q"])
            state["q"] = cmd.q_next
            return cmd.qdot, robot.fk(cmd.q_next, "tcp")[:3, 3]

        return tick

    return robot, start


def mink_runner(name: str, lm_damping: float) -> tuple[Robot, Start]:
    import mink
    import mujoco

    import qpkin
    from qpkin.robot import builtin_model_path

    robot = qpkin.Robot.builtin(name)
    model = mujoco.MjModel.from_xml_path(str(builtin_model_path(name, "xml")))
    qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in robot.joint_names])
    dofadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in robot.joint_names])

    def start(T: Array) -> Tick:
        q_full = model.qpos0.copy()
        q_full[qadr] = robot.q_home
        conf = mink.Configuration(model, q=q_full)
        frame = mink.FrameTask(frame_name="tcp", frame_type="site", position_cost=1.0,
                               orientation_cost=1.0, gain=GAIN * DT, lm_damping=lm_damping)
        frame.set_target(mink.SE3.from_matrix(T))
        posture = mink.PostureTask(model, cost=1e-2, gain=1.0 * DT)
        posture.set_target(q_full.copy())
        lims = [mink.ConfigurationLimit(model, gain=0.95),
                mink.VelocityLimit(model, dict(zip(robot.joint_names, robot.v_max.tolist(), strict=True)))]

        def tick() -> tuple[Array, Array]:
            v = mink.solve_ik(conf, [frame, posture], DT, "daqp", damping=1e-6, safety_break=False,
                              limits=lims)
            conf.integrate_inplace(v, DT)
            p = conf.get_transform_frame_to_world("tcp", "site").translation()
            return np.asarray(v)[dofadr], np.asarray(p)

        return tick

    return robot, start


def sign_changes(qdot: Array) -> int:
    total = 0
    for j in range(qdot.shape[1]):
        s = np.sign(qdot[np.abs(qdot[:, j]) > NOISE_FLOOR, j])
        total += int(np.sum(s[1:] != s[:-1]))
    return total


def measure(start: Start, T: Array, seconds: float = SECONDS) -> dict[str, float]:
    tick = start(T)
    n = round(seconds / DT)
    qd = []
    p = np.zeros(3)
    t0 = time.perf_counter()
    for _ in range(n):
        v, p = tick()
        qd.append(v)
    wall = time.perf_counter() - t0
    w = np.array(qd[-round(WINDOW_S / DT):])
    return {"residual_speed_rad_s": float(np.abs(w).max()), "sign_changes": sign_changes(w),
            "final_error_mm": float(np.linalg.norm(T[:3, 3] - p) * 1e3), "wall_s": wall}


STACKS: dict[str, Callable[[str], tuple[Robot, Start]]] = {
    "qpkin": lambda name: qpkin_runner(name, legacy=False),
    "qpkin-legacy": lambda name: qpkin_runner(name, legacy=True),
    "mink-lm0": lambda name: mink_runner(name, 0.0),
    "mink-lm1": lambda name: mink_runner(name, 1.0),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--seconds", type=float, default=SECONDS, help="length of each run, s")
    parser.add_argument("--out", default=str(RESULTS_DIR / "unreachable.json"))
    args = parser.parse_args(argv)
    results: dict[str, Any] = {"machine": machine(), "dt_s": DT, "seconds": args.seconds,
                               "window_s": WINDOW_S, "noise_floor_rad_s": NOISE_FLOOR, "runs": []}
    print(f"{'robot':9s} {'target':7s} " + " ".join(f"{s:>24s}" for s in STACKS))
    for name in args.robots.split(","):
        made = {label: make(name) for label, make in STACKS.items()}
        for tname, T in targets(made["qpkin"][0]).items():
            row = {}
            for label, (_, start) in made.items():
                row[label] = measure(start, T, args.seconds)
                results["runs"].append({"robot": name, "target": tname, "stack": label, **row[label]})
            print(f"{name:9s} {tname:7s} " + " ".join(
                f"{r['residual_speed_rad_s']:10.2e} rad/s {r['sign_changes']:5d} sc" for r in row.values()),
                flush=True)
    with open(args.out, "w") as f:
        json.dump(results, f, indent=1)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
