"""A redundant arm's elbow dodges a moving ball while the tool holds its pose (panda and iiwa14).

Each arm holds its tcp pose (FrameTask, gain 20/s, priority 0) and its start posture
(PostureTask, gain 2/s, priority 1) with joint position, velocity and acceleration (20 rad/s²)
limits and a CollisionAvoidanceLimit (self-collision and the ball; d_safe 1 cm, d_influence
10 cm, damper gain 0.01 per tick, i.e. 5/s at 2 ms). A ball of radius 5 cm flies at 0.3 m/s
parallel to the shoulder–wrist line, 8 cm beside the elbow along the elbow's self-motion
direction: without the limit it would cut 9–11 cm into the elbow's capsule. The elbow gets
out of its way sideways, in the null space of the tcp task, so the tool stays put.

Both arms start elbow up in their vertical plane with the tool pointing down: the panda at
its home, the iiwa14 with joint 2 at 0.9 rad and the elbow at −1.6 rad (its home, joint 2 at
0.5 rad, is close to the shoulder singularity: there its self-motion moves the elbow at
0.22 m/s at most, slower than the ball).

It prints, per arm, the smallest ball–arm distance (measured on its own copy of the model with
``mujoco.mj_geomDistance``), the largest tcp position error, how far the elbow moved and the
largest |θ̇_i|/θ̇_max,i, and writes the plot of the distance against d_safe, the tcp error and
the elbow's displacement over time (``--out``, default ``collision_elbow.png``).

Run:  python examples/collision_elbow.py [--robots panda iiwa14] [--out collision_elbow.png]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field

import mujoco
import numpy as np

import qpkin
from qpkin import limits, tasks
from qpkin.robot import builtin_model_path

DT = 0.002
SPEED = 0.3  # m/s
RADIUS = 0.05  # m
OFFSET = 0.08  # m, the ball's line beside the elbow
D_SAFE = 0.01  # m
GAIN = 0.01  # collision damper γ per tick: the gap closes at most at γ/Δt·(d − d_safe) = 5/s·(…)
#: The start postures (rad): elbow up, tool down; None: the robot's home.
START: dict[str, tuple[float, ...] | None] = {
    "panda": None,
    "iiwa14": (0.0, 0.9, 0.0, -1.6, 0.0, np.pi - 2.5, 0.0),
}


def pose(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


@dataclass
class Run:
    """One arm's pass, per tick: time (s), smallest ball–arm distance (m), tcp position error
    (m), elbow displacement (m) and max_i |θ̇_i|/θ̇_max,i."""

    times: list[float] = field(default_factory=list)
    dist: list[float] = field(default_factory=list)
    err: list[float] = field(default_factory=list)
    elbow: list[float] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)


def ball_line(robot: qpkin.Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start, velocity) of the ball: along the shoulder (link2) → wrist (link6) line, OFFSET
    from the elbow along its self-motion direction (the tangent of the elbow circle), from
    0.4 m before the elbow."""
    elbow = robot.fk(q, "elbow")[:3, 3]
    shoulder, wrist = robot.fk(q, "link2")[:3, 3], robot.fk(q, "link6")[:3, 3]
    axis = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
    out = elbow - shoulder - np.dot(elbow - shoulder, axis) * axis
    out /= np.linalg.norm(out)
    side = np.cross(axis, out)
    return elbow + OFFSET * side - 0.4 * axis, SPEED * axis


def dodge(name: str) -> Run:
    robot = qpkin.Robot.builtin(name)
    start_q = START[name]
    q = robot.q_home.copy() if start_q is None else np.array(start_q)
    elbow0 = robot.fk(q, "elbow")[:3, 3]
    start, v = ball_line(robot, q)
    ball = qpkin.Obstacle("ball", "sphere", [RADIUS], pose(start))
    collision = limits.CollisionAvoidanceLimit(
        obstacles=("ball",), d_safe=D_SAFE, d_influence=0.10, gain=GAIN
    )
    ctrl = qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=20.0), tasks.PostureTask("posture", gain=2.0, priority=1)],
        [
            limits.JointPositionLimit(margin=0.05),
            limits.JointVelocityLimit(),
            limits.JointAccelerationLimit(20.0),
            collision,
        ],
        dt=DT,
        obstacles=[ball],
    )
    ctrl.set_target("tcp", pose=robot.fk(q, "tcp"))
    ctrl.set_target("posture", q=q.copy())

    # an independent copy: the MJCF plus the ball as a mocap body
    spec = mujoco.MjSpec.from_file(str(builtin_model_path(name)))
    body = spec.worldbody.add_body(name="ball_body", mocap=True)
    body.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[RADIUS, 0, 0])
    model = spec.compile()
    data = mujoco.MjData(model)
    ball_pairs = [p for p in collision.pair_names if p.endswith("|ball")]
    ids = [(model.geom(p.split("|")[0]).id, model.geom("ball").id) for p in ball_pairs]

    run = Run()
    p = start.copy()
    for k in range(int(0.8 / SPEED / DT)):
        ctrl.set_obstacle("ball", pose=pose(p), twist=np.concatenate((v, np.zeros(3))))
        cmd = ctrl.step(q)
        q, p = cmd.q_next, p + v * DT
        data.qpos[: q.shape[0]] = q
        data.mocap_pos[0] = p
        mujoco.mj_kinematics(model, data)
        run.times.append((k + 1) * DT)
        run.dist.append(min(mujoco.mj_geomDistance(model, data, a, b, 1.0, None) for a, b in ids))
        run.err.append(float(np.linalg.norm(cmd.errors["tcp"][:3])))
        run.elbow.append(float(np.linalg.norm(robot.fk(q, "elbow")[:3, 3] - elbow0)))
        run.speed.append(float(np.max(np.abs(cmd.qdot) / robot.v_max)))
    print(
        f"{name}: smallest ball-arm distance {min(run.dist) * 1e3:.3f} mm (d_safe 10 mm), "
        f"largest tcp error {max(run.err) * 1e3:.4f} mm, elbow moved up to {max(run.elbow) * 1e3:.1f} mm, "
        f"peak |qdot|/v_max {max(run.speed):.3f}"
    )
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", nargs="+", choices=sorted(START), default=["panda", "iiwa14"])
    ap.add_argument("--out", default="collision_elbow.png")
    args = ap.parse_args()
    runs = {name: dodge(name) for name in args.robots}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3, a4) = plt.subplots(4, 1, figsize=(8, 9.5), sharex=True)
    for name, run in runs.items():
        a1.plot(run.times, np.array(run.dist) * 1e3, label=name)
        a2.plot(run.times, np.array(run.err) * 1e3, label=name)
        a3.plot(run.times, np.array(run.elbow) * 1e3, label=name)
        a4.plot(run.times, run.speed, label=name)
    a1.axhline(D_SAFE * 1e3, color="r", ls="--", label="d_safe")
    a1.axhline(100.0, color="grey", ls=":", label="d_influence")
    a1.set_ylabel("smallest ball–arm\ndistance (mm)")
    a1.set_ylim(0, 150)
    a1.legend(loc="upper right")
    a1.set_title(f"a ball at {SPEED} m/s passes 8 cm beside the elbow; the tcp holds its pose")
    a2.set_ylabel("tcp position\nerror (mm)")
    a2.legend(loc="upper right")
    a3.set_ylabel("elbow\ndisplacement (mm)")
    a4.axhline(1.0, color="r", ls="--", label="velocity limit")
    a4.set_ylabel("max |q̇ᵢ| / q̇_max,i")
    a4.set_ylim(0, 1.1)
    a4.set_xlabel("time (s)")
    a4.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
