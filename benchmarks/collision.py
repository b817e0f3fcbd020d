"""Collision avoidance: qpkin against mink 1.3, on the same geometry, targets and obstacle motion.

The panda's collision capsules (qpkin/models/panda.xml), qpkin's default self-collision pairs
(CollisionAvoidanceLimit().pair_names) plus three balls (radius 5 cm): ``elbow_ball`` sweeps
across the elbow along y (from 0.3 m aside; 0.3 m/s as it passes) 12 cm outside it,
``wrist_ball`` circles 25 cm around the wrist, 35 cm above it, ``static_ball`` sits beside
the forearm. The tcp follows a circle of radius 0.1 m at 0.31 m/s.
Δt = 2 ms, ideal integrator plant, from the home pose.

- ``qpkin``: FrameTask(tcp, gain 25/s) at priority 0, PostureTask(gain 1/s) at priority 1,
  JointPositionLimit, JointVelocityLimit, CollisionAvoidanceLimit(obstacles=the balls,
  d_safe 0.01, d_influence 0.10, gain 0.5), the balls' twists given to ``set_obstacle``;
- ``qpkin-free``: the same without the collision limit (the collision-free tick);
- ``mink``: FrameTask(gain KΔt) + PostureTask(cost 1e-2) on one level, ConfigurationLimit,
  VelocityLimit, CollisionAvoidanceLimit(the same pairs, minimum_distance_from_collisions
  0.01, collision_detection_distance 0.10, default gain 0.85); the balls are mocap bodies of
  its model (mink has no obstacle velocity), solver daqp.

The minimum distance is measured after every step, independently of both libraries, with
``mj_geomDistance`` on the benchmark's own model at the next state and the next ball poses,
in every run (the collision-free one too: the same work between the timed ticks in each run).
Tick times: median and p99 of perf_counter_ns around one ``step`` (qpkin) or
``solve_ik`` + ``integrate_inplace`` (mink); ratios of medians within this run. The three runs
alternate in blocks of ``--block`` ticks (default 50), so that a change of the machine's load
during the benchmark falls on all three alike.

Run:  python -m benchmarks.collision                  (2000 ticks, both libraries, < 1 min)
      python -m benchmarks.collision --ticks 1000000 --no-mink   (the minimum distance over 10⁶)
Writes benchmarks/results/collision.json.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterator
from typing import Any

import mujoco
import numpy as np

from benchmarks.common import RESULTS_DIR, Array, machine

DT = 0.002
GAIN = 25.0
D_SAFE = 0.01
D_INFLUENCE = 0.10
BALL_R = 0.05
BALLS = ("elbow_ball", "wrist_ball", "static_ball")


def ball_motion(t: float, home: dict[str, Array]) -> dict[str, tuple[Array, Array]]:
    """(position, linear velocity) of each ball at time t (s)."""
    e = home["elbow"]
    w = home["wrist"]
    out_dir = home["out"]
    out = {
        "elbow_ball": (
            e + 0.12 * out_dir + np.array([0.0, -0.3 * np.cos(t), 0.0]),
            np.array([0.0, 0.3 * np.sin(t), 0.0]),
        ),
        "wrist_ball": (
            w + np.array([0.25 * np.cos(0.5 * t), 0.25 * np.sin(0.5 * t), 0.35]),
            0.25 * 0.5 * np.array([-np.sin(0.5 * t), np.cos(0.5 * t), 0.0]),
        ),
        "static_ball": (0.5 * (e + w) + np.array([0.0, -0.17, 0.0]), np.zeros(3)),
    }
    return out


def landmarks(robot: Any, q: Array) -> dict[str, Array]:
    """Elbow and wrist positions at q, and the elbow's outward direction (away from the
    shoulder–wrist line), m."""
    e, s, w = (robot.fk(q, f)[:3, 3] for f in ("elbow", "link2", "link6"))
    axis = (w - s) / np.linalg.norm(w - s)
    out = e - s - np.dot(e - s, axis) * axis
    return {"elbow": e, "wrist": w, "out": out / np.linalg.norm(out)}


def target(t: float, p0: Array) -> tuple[Array, Array]:
    """tcp position and velocity on the circle (radius 0.1 m, 3.1 rad/s: 0.31 m/s)."""
    w = 3.1
    p = p0 + 0.1 * np.array([0.0, np.sin(w * t), 1.0 - np.cos(w * t)])
    v = 0.1 * w * np.array([0.0, np.cos(w * t), np.sin(w * t)])
    return p, v


def world_model() -> mujoco.MjModel:
    """The panda MJCF with the balls as mocap bodies; every collision geom collides (mink
    filters pairs by contype/conaffinity)."""
    from qpkin.robot import builtin_model_path

    spec = mujoco.MjSpec.from_file(str(builtin_model_path("panda")))
    for g in spec.geoms:
        if g.contype:
            g.conaffinity = g.contype
    for name in BALLS:
        b = spec.worldbody.add_body(name=name, mocap=True)
        b.add_geom(
            name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL_R, 0, 0], contype=2, conaffinity=2
        )
    return spec.compile()


class Truth:
    """Distances of the monitored pairs on the benchmark's own model."""

    def __init__(self, model: mujoco.MjModel, pairs: tuple[str, ...]) -> None:
        self.m, self.d = model, mujoco.MjData(model)
        self.ids = [(model.geom(a).id, model.geom(b).id) for a, b in (p.split("|") for p in pairs)]

    def min_distance(self, q: Array, balls: dict[str, tuple[Array, Array]]) -> float:
        m, d = self.m, self.d
        d.qpos[:7] = q
        for name, (p, _) in balls.items():
            d.mocap_pos[int(m.body_mocapid[m.body(name).id])] = p
        mujoco.mj_kinematics(m, d)
        return min(mujoco.mj_geomDistance(m, d, a, b, 1.0, None) for a, b in self.ids)


def _summary(ns: list[int]) -> dict[str, float]:
    a = np.asarray(ns, dtype=np.float64) / 1e3
    return {
        "median_us": float(np.median(a)),
        "p99_us": float(np.percentile(a, 99)),
        "mean_us": float(a.mean()),
    }


def run_qpkin(ticks: int, collision: bool, truth: Truth | None, out: dict[str, Any]) -> Iterator[None]:
    """qpkin's run, one tick per ``next``; its results go into ``out`` when it ends."""
    import qpkin
    from qpkin import limits, tasks

    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    home = landmarks(robot, q)
    T0 = robot.fk(q, "tcp")
    balls0 = ball_motion(0.0, home)
    obstacles = [qpkin.Obstacle(n, "sphere", [BALL_R], _pose(balls0[n][0])) for n in BALLS]
    lims: list[limits.Limit] = [limits.JointPositionLimit(), limits.JointVelocityLimit()]
    if collision:
        lims.append(limits.CollisionAvoidanceLimit(obstacles=BALLS, d_safe=D_SAFE, d_influence=D_INFLUENCE))
    ts = [tasks.FrameTask("tcp", frame="tcp", gain=GAIN), tasks.PostureTask("posture", gain=1.0, priority=1)]
    ctrl = qpkin.Controller(robot, ts, lims, dt=DT, obstacles=obstacles if collision else ())
    ns: list[int] = []
    d_min, err_max, statuses = np.inf, 0.0, {}
    clock = time.perf_counter_ns
    for k in range(ticks):
        t = k * DT
        p, v = target(t, T0[:3, 3])
        Td = T0.copy()
        Td[:3, 3] = p
        ctrl.set_target("tcp", pose=Td, twist=np.concatenate((v, np.zeros(3))))
        balls = ball_motion(t, home)
        if collision:
            for name, (bp, bv) in balls.items():
                ctrl.set_obstacle(name, pose=_pose(bp), twist=np.concatenate((bv, np.zeros(3))))
        t0 = clock()
        cmd = ctrl.step(q)
        ns.append(clock() - t0)
        q = cmd.q_next
        statuses[cmd.status.value] = statuses.get(cmd.status.value, 0) + 1
        if k > 50:
            err_max = max(err_max, float(np.linalg.norm(cmd.errors["tcp"][:3])))
        if truth is not None:
            d_min = min(d_min, truth.min_distance(q, ball_motion(t + DT, home)))
        yield
    out.update({
        "tick": _summary(ns),
        "min_distance_m": d_min if truth is not None else None,
        "max_tcp_error_m": err_max,
        "statuses": statuses,
    })  # fmt: skip


def run_mink(ticks: int, pairs: tuple[str, ...], truth: Truth, out: dict[str, Any]) -> Iterator[None]:
    """mink's run, one tick per ``next``; its results go into ``out`` when it ends."""
    import mink

    model = world_model()
    cfg = mink.Configuration(model)
    import qpkin

    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    home = landmarks(robot, q)
    T0 = robot.fk(q, "tcp")
    cfg.update(q)
    frame = mink.FrameTask("tcp", "site", position_cost=1.0, orientation_cost=1.0, gain=GAIN * DT)
    posture = mink.PostureTask(model, cost=1e-2, gain=1.0 * DT)
    posture.set_target(q)
    geom_pairs = [([a], [b]) for a, b in (p.split("|") for p in pairs)]
    lims = [
        mink.ConfigurationLimit(model, gain=0.95),
        mink.VelocityLimit(model, dict(zip(robot.joint_names, robot.v_max.tolist(), strict=True))),
        mink.CollisionAvoidanceLimit(
            model,
            geom_pairs,
            minimum_distance_from_collisions=D_SAFE,
            collision_detection_distance=D_INFLUENCE,
        ),
    ]
    ns: list[int] = []
    d_min, err_max = np.inf, 0.0
    clock = time.perf_counter_ns
    data = cfg.data
    for k in range(ticks):
        t = k * DT
        p, _ = target(t, T0[:3, 3])
        Td = T0.copy()
        Td[:3, 3] = p
        frame.set_target(mink.SE3.from_matrix(Td))
        for name, (bp, _) in ball_motion(t, home).items():
            data.mocap_pos[int(model.body_mocapid[model.body(name).id])] = bp
        cfg.update(q)
        t0 = clock()
        vel = mink.solve_ik(cfg, [frame, posture], DT, "daqp", damping=1e-6, limits=lims)
        cfg.integrate_inplace(vel, DT)
        ns.append(clock() - t0)
        q = cfg.q[:7].copy()
        if k > 50:
            err_max = max(
                err_max,
                float(np.linalg.norm(cfg.get_transform_frame_to_world("tcp", "site").translation() - p)),
            )
        d_min = min(d_min, truth.min_distance(q, ball_motion(t + DT, home)))
        yield
    out.update({"tick": _summary(ns), "min_distance_m": d_min, "max_tcp_error_m": err_max})


def interleave(runs: list[Iterator[None]], block: int) -> None:
    """Advance the runs in turn, ``block`` ticks each, until every one has ended: a change of
    the machine's load during the benchmark falls on all of them alike."""
    active = list(runs)
    while active:
        for run in tuple(active):
            for _ in range(block):
                if next(run, StopIteration) is StopIteration:
                    active.remove(run)
                    break


def _pose(p: Array) -> Array:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ticks", type=int, default=2000)
    ap.add_argument("--no-mink", action="store_true", help="qpkin only (for the 10⁶-tick run)")
    ap.add_argument("--block", type=int, default=50, help="ticks of one run before the next run's turn")
    ap.add_argument("--out", default=str(RESULTS_DIR / "collision.json"))
    args = ap.parse_args()
    import qpkin
    from qpkin import limits, tasks

    robot = qpkin.Robot.builtin("panda")
    probe = limits.CollisionAvoidanceLimit(obstacles=BALLS)
    obstacles = [qpkin.Obstacle(n, "sphere", [BALL_R], np.eye(4)) for n in BALLS]
    qpkin.Controller(robot, [tasks.PostureTask("p")], [probe], obstacles=obstacles)
    pairs = probe.pair_names
    truth = Truth(world_model(), pairs)
    out: dict[str, Any] = {
        "command": "python -m benchmarks.collision "
        + " ".join(
            f"--ticks {args.ticks}" if a == "--ticks" else a
            for a in ["--ticks"] + (["--no-mink"] if args.no_mink else [])
        ),
        "machine": machine(),
        "ticks": args.ticks,
        "dt": DT,
        "pairs": len(pairs),
        "d_safe": D_SAFE,
        "d_influence": D_INFLUENCE,
    }
    interleave([run_qpkin(200, True, None, {})], 200)  # warm-up: numba kernels compiled or loaded
    out["qpkin"], out["qpkin_free"] = {}, {}
    runs = [
        run_qpkin(args.ticks, True, truth, out["qpkin"]),
        run_qpkin(args.ticks, False, truth, out["qpkin_free"]),
    ]
    if not args.no_mink:
        out["mink"] = {}
        runs.append(run_mink(args.ticks, pairs, truth, out["mink"]))
    out["block"] = args.block
    interleave(runs, args.block)
    qc, qf = out["qpkin"]["tick"]["median_us"], out["qpkin_free"]["tick"]["median_us"]
    out["ratio_collision_over_free"] = qc / qf
    if "mink" in out:
        out["ratio_qpkin_over_mink"] = qc / out["mink"]["tick"]["median_us"]
    path = RESULTS_DIR / "collision.json" if args.out is None else args.out
    with open(path, "w") as f:
        json.dump(out, f, indent=2)
    print(json.dumps({k: v for k, v in out.items() if k != "machine"}, indent=2))


if __name__ == "__main__":
    main()
