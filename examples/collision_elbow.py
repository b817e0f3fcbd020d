"""A redundant arm's elbow dodges a moving ball while the tool holds its pose.

The Panda holds its tcp pose (FrameTask, gain 20/s, priority 0) and its home posture
(PostureTask, gain 2/s, priority 1) with joint position, velocity and acceleration (20 rad/s²)
limits and a CollisionAvoidanceLimit (self-collision and the ball; d_safe 1 cm, d_influence
10 cm). A ball of radius 5 cm passes the elbow at 0.3 m/s on a line 8 cm outside it, closer than
the elbow capsule's radius plus the ball's: the elbow must move. It moves in the null space of
the tcp task, so the tool stays put.

It prints the smallest ball–arm distance (measured on its own copy of the model with
``mujoco.mj_geomDistance``), the largest tcp position error and how far the elbow moved, and
writes the plot of the distance against d_safe and the tcp error over time (``--out``, default
``collision_elbow.png``).

Run:  python examples/collision_elbow.py [--out collision_elbow.png]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

import qpkin
from qpkin import limits, tasks
from qpkin.robot import builtin_model_path

DT = 0.002
SPEED = 0.3  # m/s
RADIUS = 0.05  # m
OFFSET = 0.08  # m, the ball's line outside the elbow


def pose(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="collision_elbow.png")
    args = ap.parse_args()

    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    elbow0 = robot.fk(q, "elbow")[:3, 3]
    shoulder, wrist = robot.fk(q, "link2")[:3, 3], robot.fk(q, "link6")[:3, 3]
    axis = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
    out = elbow0 - shoulder - np.dot(elbow0 - shoulder, axis) * axis
    out /= np.linalg.norm(out)
    across = np.cross(axis, out)
    start = elbow0 + OFFSET * out - 0.4 * across
    ball = qpkin.Obstacle("ball", "sphere", [RADIUS], pose(start))
    collision = limits.CollisionAvoidanceLimit(obstacles=("ball",), d_safe=0.01, d_influence=0.10)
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

    # an independent copy: the MJCF plus the ball as a mocap body
    spec = mujoco.MjSpec.from_file(str(builtin_model_path("panda")))
    body = spec.worldbody.add_body(name="ball_body", mocap=True)
    body.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[RADIUS, 0, 0])
    model = spec.compile()
    data = mujoco.MjData(model)
    ball_pairs = [p for p in collision.pair_names if p.endswith("|ball")]
    ids = [(model.geom(p.split("|")[0]).id, model.geom("ball").id) for p in ball_pairs]

    v = SPEED * across
    p = start.copy()
    times, dist, err, elbow = [], [], [], []
    for k in range(int(0.8 / SPEED / DT)):
        ctrl.set_obstacle("ball", pose=pose(p), twist=np.concatenate((v, np.zeros(3))))
        cmd = ctrl.step(q)
        q, p = cmd.q_next, p + v * DT
        data.qpos[:7] = q
        data.mocap_pos[0] = p
        mujoco.mj_kinematics(model, data)
        times.append((k + 1) * DT)
        dist.append(min(mujoco.mj_geomDistance(model, data, a, b, 1.0, None) for a, b in ids))
        err.append(float(np.linalg.norm(cmd.errors["tcp"][:3])))
        elbow.append(float(np.linalg.norm(robot.fk(q, "elbow")[:3, 3] - elbow0)))
    print(
        f"smallest ball-arm distance {min(dist) * 1e3:.3f} mm (d_safe 10 mm), "
        f"largest tcp error {max(err) * 1e3:.4f} mm, elbow moved up to {max(elbow) * 1e3:.1f} mm"
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    a1.plot(times, np.array(dist) * 1e3, label="smallest ball–arm distance")
    a1.axhline(10.0, color="r", ls="--", label="d_safe")
    a1.axhline(100.0, color="grey", ls=":", label="d_influence")
    a1.set_ylabel("distance (mm)")
    a1.set_ylim(0, 150)
    a1.legend(loc="upper right")
    a1.set_title(f"panda: a ball at {SPEED} m/s passes the elbow; the tcp holds its pose")
    a2.plot(times, np.array(err) * 1e3)
    a2.set_ylabel("tcp position error (mm)")
    a3.plot(times, np.array(elbow) * 1e3)
    a3.set_ylabel("elbow displacement (mm)")
    a3.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
