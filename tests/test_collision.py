"""Collision avoidance, workspace and half-space limits (qpkin.limits.collision, .workspace).

Truths used here, independent of the limit's code:

- distances: the tests' own MuJoCo model (the builtin MJCF loaded again with ``MjSpec``, the
  obstacles added as mocap bodies), its own ``mj_kinematics`` and ``mj_geomDistance``; and the
  analytic sphere–capsule distance (segment–point distance minus the radii);
- positions for the workspace limits: ``robot.fk`` after the step;
- joint limits: the model's ranges.

Tolerances: the guarantee is d ≥ d_safe − 1e-4 m after every step, fallback or not (the issue's
figure; the limit's own margin δ makes it hold with d ≥ d_safe up to round-off), except on a
tick whose evasion is infeasible (the pinned stop) and where the tests' own first-order check
(:func:`_best_first_order_distance`, their own Jacobians at their own witness points) shows that
no θ̇ within the joint velocity and position limits keeps some pair that ended below at
d_safe; distances agree with the tests' own ``mj_geomDistance`` to 1e-9 m (same library, same
poses).
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpkin
from qpkin import limits, tasks
from qpkin.errors import InvalidInput
from qpkin.limits import WorkspaceHalfSpaceLimit as HalfSpace
from qpkin.obstacles import UnknownObstacle
from qpkin.robot import builtin_model_path

#: The issue's bound on the distance after a step, m.
D_TOL = 1e-4
DT = 0.002


class Truth:
    """The tests' own copy of a builtin model plus obstacles (mocap bodies), for distances."""

    def __init__(self, name: str, obstacles: list[qpkin.Obstacle]) -> None:
        spec = mujoco.MjSpec.from_file(str(builtin_model_path(name)))
        types = {
            "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
            "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
            "box": mujoco.mjtGeom.mjGEOM_BOX,
            "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
            "plane": mujoco.mjtGeom.mjGEOM_PLANE,
        }
        for o in obstacles:
            body = spec.worldbody.add_body(name=o.name + "_body", mocap=True)
            size = np.zeros(3)
            size[: len(o.size)] = o.size
            body.add_geom(name=o.name, type=types[o.shape], size=size, contype=0, conaffinity=0)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.names = [o.name for o in obstacles]

    def distances(
        self, q: np.ndarray, poses: dict[str, np.ndarray], pairs: tuple[str, ...]
    ) -> dict[str, float]:
        m, d = self.model, self.data
        d.qpos[: q.shape[0]] = q
        for name in self.names:
            mid = int(m.body_mocapid[m.body(name + "_body").id])
            d.mocap_pos[mid] = poses[name][:3, 3]
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, poses[name][:3, :3].ravel())
            d.mocap_quat[mid] = quat
        mujoco.mj_kinematics(m, d)
        out = {}
        for p in pairs:
            a, b = p.split("|")
            out[p] = mujoco.mj_geomDistance(m, d, m.geom(a).id, m.geom(b).id, 10.0, None)
        return out


def _pose(p: object) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _controller(
    robot: qpkin.Robot, obstacles: list[qpkin.Obstacle], acc: float | None = None, **col: object
) -> tuple[qpkin.Controller, limits.CollisionAvoidanceLimit]:
    col_lim = limits.CollisionAvoidanceLimit(obstacles=tuple(o.name for o in obstacles), **col)  # type: ignore[arg-type]
    lims: list[limits.Limit] = [limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit(), col_lim]
    if acc is not None:
        lims.append(limits.JointAccelerationLimit(acc))
    ts = [tasks.FrameTask("tcp", frame="tcp", gain=10.0), tasks.PostureTask("posture", gain=1.0, priority=1)]
    return qpkin.Controller(robot, ts, lims, dt=DT, obstacles=obstacles), col_lim


# ---------------------------------------------------------------------- distances
def _segment_point(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    t = float(np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0))
    return float(np.linalg.norm(a + t * (b - a) - p))


def test_reported_distances_equal_the_analytic_sphere_capsule_distance() -> None:
    """Command.distances of a ball near link5 (a capsule) = segment–centre distance − radii,
    from the tests' own model (capsule end points from its geom pose and size)."""
    robot = qpkin.Robot.builtin("panda")
    truth = Truth("panda", [])
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(20):
        q = robot.q_home + rng.uniform(-0.3, 0.3, robot.n)
        truth.data.qpos[:7] = q
        mujoco.mj_kinematics(truth.model, truth.data)
        g = truth.model.geom("link5").id
        c, R = truth.data.geom_xpos[g], truth.data.geom_xmat[g].reshape(3, 3)
        r_cap, half = truth.model.geom_size[g][:2]
        a, b = c + half * R[:, 2], c - half * R[:, 2]
        centre = c + R @ rng.normal(size=3) * 0.05 + R[:, 0] * (r_cap + 0.05 + rng.uniform(0.0, 0.08))
        ball = qpkin.Obstacle("ball", "sphere", [0.05], _pose(centre))
        ctrl, _ = _controller(robot, [ball])
        cmd = ctrl.step(q)
        expected = _segment_point(a, b, centre) - r_cap - 0.05
        if expected < 0.1:
            assert cmd.distances["link5|ball"] == pytest.approx(expected, abs=1e-9)
            checked += 1
        else:
            assert "link5|ball" not in cmd.distances
    assert checked >= 10


def test_reported_distances_equal_an_independent_geom_distance_and_only_near_pairs() -> None:
    robot = qpkin.Robot.builtin("iiwa14")
    box = qpkin.Obstacle("box", "box", [0.1, 0.05, 0.2], _pose([0.35, 0.1, 0.7]))
    truth = Truth("iiwa14", [box])
    ctrl, lim = _controller(robot, [box])
    rng = np.random.default_rng(2)
    for _ in range(10):
        q = robot.q_home + rng.uniform(-0.5, 0.5, robot.n)
        cmd = ctrl.step(q)
        ref = truth.distances(q, {"box": box.pose}, lim.pair_names)
        near = {p: d for p, d in ref.items() if d < lim.d_influence}
        assert set(cmd.distances) == set(near)
        for p, d in near.items():
            assert cmd.distances[p] == pytest.approx(d, abs=1e-9)


# ---------------------------------------------------------------------- the guarantee
#: The end of the fallback message: the collision fallback evades, stops (keeping every pair), or
#: finds that no command within the joint limits keeps the pairs and stops (still obstacles) or
#: escapes (a moving one) (qpkin.controller).
EVADING = "): evading"
PINNED = "no command within the velocity and position limits keeps them"


def _best_first_order_command(
    robot: qpkin.Robot, truth: Truth, q: np.ndarray, poses: dict[str, np.ndarray],
    twists: dict[str, np.ndarray], pairs: tuple[str, ...],
) -> np.ndarray:  # fmt: skip
    """The θ̇ with |θ̇| ≤ θ̇_max and θ_min ≤ q + θ̇Δt ≤ θ_max that maximises the smallest
    distance of ``pairs`` after one step from q, to first order, from the tests' own model (an
    LP, scipy's HiGHS): the witness points p_a, p_b and n = (p_b − p_a)/d of
    ``mj_geomDistance``, the point Jacobians of ``mj_jac``, and

        d' ≈ d + Δt (nᵀ v_b − c θ̇),   c = nᵀ(J_a(p_a) − J_b(p_b))   (J_b = 0 for an obstacle).

    ``twists``: obstacle → (v, ω) in world axes, at its origin."""
    from scipy.optimize import linprog

    m, d = truth.model, truth.data
    truth.distances(q, poses, ())  # the poses into the model and its kinematics
    mujoco.mj_comPos(m, d)
    n = q.shape[0]

    def point_jacobian(point: np.ndarray, geom: int) -> np.ndarray:
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jacp, None, point, int(m.geom_bodyid[geom]))
        return jacp[:, :n]

    # variables (θ̇, t): maximise t subject to t ≤ d + Δt(nᵀv_b − c θ̇) for each pair
    A, b = [], []
    for pair in pairs:
        ga, gb = (m.geom(g).id for g in pair.split("|"))
        fromto = np.zeros(6)
        dist = mujoco.mj_geomDistance(m, d, ga, gb, 10.0, fromto)
        pa, pb = fromto[:3], fromto[3:]
        normal = (pb - pa) / dist
        c = normal @ point_jacobian(pa, ga)
        v_b = 0.0
        name_b = pair.split("|")[1]
        if name_b in truth.names:
            v, w = twists[name_b][:3], twists[name_b][3:]
            v_b = float(normal @ (v + np.cross(w, pb - poses[name_b][:3, 3])))
        else:
            c = c - normal @ point_jacobian(pb, gb)
        A.append(np.concatenate((DT * c, [1.0])))
        b.append(dist + DT * v_b)
    lo = np.maximum(-robot.v_max, (robot.q_min - q) / DT)
    hi = np.minimum(robot.v_max, (robot.q_max - q) / DT)
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    res = linprog(cost, A_ub=np.array(A), b_ub=np.array(b), bounds=[*zip(lo, hi, strict=True), (None, None)],
                  method="highs")  # fmt: skip
    assert res.status == 0, res.message
    return np.asarray(res.x[:n])


def _check_step(
    robot: qpkin.Robot,
    cmd: qpkin.Command,
    truth: Truth,
    poses: dict[str, np.ndarray],
    lim: limits.CollisionAvoidanceLimit,
    stats: dict[str, float],
    before: tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]],
) -> None:
    """The command is finite and in the joint limits, and after it every monitored pair is at
    d ≥ d_safe − 1e-4, on every tick, fallback or not, the obstacle moving or not.

    The one exception is a pinned tick (the controller found no command in the joint limits
    that keeps the pairs) that ends with a pair below: then the tests' own best command
    (:func:`_best_first_order_command`, over the pairs that ended below) must not keep them
    either, measured after the step by the tests' own distances. ``before``: q, the obstacles'
    poses and twists at the start of the tick."""
    assert np.all(np.isfinite(cmd.qdot)) and np.all(np.isfinite(cmd.q_next))
    assert np.all(cmd.q_next >= robot.q_min - 1e-12) and np.all(cmd.q_next <= robot.q_max + 1e-12)
    assert np.all(np.abs(cmd.qdot) <= robot.v_max + 1e-9)
    after = truth.distances(cmd.q_next, poses, lim.pair_names)
    d_min = min(after.values())
    stats["ticks"] += 1
    bad = {p: d for p, d in after.items() if d < lim.d_safe - D_TOL}
    if cmd.status is qpkin.Status.FALLBACK:
        stats["fallback"] += 1
        assert "collision rows cannot hold" in cmd.message, cmd.message
        if cmd.message.endswith(EVADING):
            stats["evading"] += 1
        elif cmd.message.endswith(PINNED):
            stats["pinned"] += 1
            if bad:
                q, poses_before, twists = before
                best = _best_first_order_command(robot, truth, q, poses_before, twists, tuple(bad))
                kept = truth.distances(q + best * DT, poses, tuple(bad))
                assert min(kept.values()) < lim.d_safe - D_TOL, (
                    f"pinned, yet the tests' command keeps {kept} (the controller's: {bad})"
                )
                stats["pinned_below"] += 1
                stats["pinned_d_min"] = min(stats["pinned_d_min"], d_min)
                return
        else:
            stats["stopping"] += 1
    stats["d_min"] = min(stats["d_min"], d_min)
    assert not bad, f"pairs below d_safe after the step: {bad} ({cmd.status.value}: {cmd.message})"


STATS: dict[str, float] = {
    "ticks": 0, "fallback": 0, "evading": 0, "stopping": 0, "pinned": 0, "pinned_below": 0,
    "d_min": np.inf, "pinned_d_min": np.inf,
}  # fmt: skip
STILL: dict[str, np.ndarray] = {}  # no obstacle twists
TICKS = 200


@settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(seed=st.integers(0, 2**31 - 1), through=st.floats(0.0, 1.0), acc=st.sampled_from([None, 20.0]))
def test_targets_behind_inside_and_through_obstacles_keep_d_safe(
    seed: int, through: float, acc: float | None
) -> None:
    """A ball and a box between the tcp and a target behind, inside or through them."""
    rng = np.random.default_rng(seed)
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp")
    goal = T0[:3, 3] + rng.uniform([-0.3, -0.3, -0.4], [0.2, 0.3, 0.1])
    mid = T0[:3, 3] + through * (goal - T0[:3, 3])
    ball = qpkin.Obstacle("ball", "sphere", [rng.uniform(0.03, 0.08)], _pose(mid + rng.normal(size=3) * 0.02))
    box = qpkin.Obstacle("box", "box", rng.uniform(0.02, 0.08, 3), _pose(goal))
    # the obstacles start outside d_safe of the arm (else the start itself breaks the bound)
    truth = Truth("panda", [ball, box])
    ctrl, lim = _controller(robot, [ball, box], acc=acc)
    poses = {"ball": ball.pose, "box": box.pose}
    if min(truth.distances(q, poses, lim.pair_names).values()) < lim.d_safe:
        return
    Td = T0.copy()
    Td[:3, 3] = goal
    ctrl.set_target("tcp", pose=Td)
    still = {"ball": np.zeros(6), "box": np.zeros(6)}
    for _ in range(TICKS):
        cmd = ctrl.step(q)
        _check_step(robot, cmd, truth, poses, lim, STATS, (q, poses, still))
        q = cmd.q_next


@settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(seed=st.integers(0, 2**31 - 1), speed=st.floats(0.05, 0.5), acc=st.sampled_from([None, 20.0]))
def test_obstacles_moving_toward_the_arm_keep_d_safe(seed: int, speed: float, acc: float | None) -> None:
    """A ball moves at up to 0.5 m/s toward a body origin of the forearm or wrist (from above or
    the side) and stops 12 cm short of it, while the tcp holds its pose."""
    rng = np.random.default_rng(seed)
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home + rng.uniform(-0.2, 0.2, robot.n)
    q = np.clip(q, robot.q_min + 0.1, robot.q_max - 0.1)
    body = str(rng.choice(["link4", "link5", "link6", "link7"]))
    aim = robot.fk(q, body)[:3, 3]
    direction = rng.normal(size=3)
    direction[2] = abs(direction[2]) + 0.3  # from above or the side, not through the base
    direction /= np.linalg.norm(direction)
    start = aim + 0.3 * direction
    ball = qpkin.Obstacle("ball", "sphere", [0.04], _pose(start))
    truth = Truth("panda", [ball])
    ctrl, lim = _controller(robot, [ball], acc=acc)
    v = -speed * direction
    p = start.copy()
    for k in range(TICKS):
        moving = k * DT * speed < 0.18  # it stops 12 cm short of the aimed body origin
        twist = np.concatenate((v if moving else np.zeros(3), np.zeros(3)))
        ctrl.set_obstacle("ball", pose=_pose(p), twist=twist)
        cmd = ctrl.step(q)
        p_next = p + twist[:3] * DT
        before = (q, {"ball": _pose(p)}, {"ball": twist})
        _check_step(robot, cmd, truth, {"ball": _pose(p_next)}, lim, STATS, before)
        q, p = cmd.q_next, p_next


@settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    robot_name=st.sampled_from(["panda", "iiwa14", "ur5e"]),
    acc=st.sampled_from([None, 20.0]),
)
def test_postures_that_fold_the_arm_onto_itself_keep_d_safe(
    seed: int, robot_name: str, acc: float | None
) -> None:
    """A posture task at level 0 pulls toward random postures across the joint ranges."""
    rng = np.random.default_rng(seed)
    robot = qpkin.Robot.builtin(robot_name)
    col = limits.CollisionAvoidanceLimit()
    lims: list[limits.Limit] = [limits.JointPositionLimit(margin=0.02), limits.JointVelocityLimit(), col]
    if acc is not None:
        lims.append(limits.JointAccelerationLimit(acc))
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("posture", gain=8.0)], lims, dt=DT)
    truth = Truth(robot_name, [])
    ctrl.set_target("posture", q=rng.uniform(robot.q_min, robot.q_max))
    q = robot.q_home.copy()
    for _ in range(TICKS):
        cmd = ctrl.step(q)
        _check_step(robot, cmd, truth, {}, col, STATS, (q, {}, STILL))
        q = cmd.q_next


def test_the_property_tests_ran_ten_thousand_ticks() -> None:
    """Runs after the three property tests (file order): they stepped ≥ 10⁴ ticks in all."""
    if STATS["ticks"] == 0:
        pytest.skip("run with the property tests above (this test counts their ticks)")
    print(
        f"\nproperty ticks {STATS['ticks']:.0f}, fallbacks {STATS['fallback']:.0f} (evading "
        f"{STATS['evading']:.0f}, stopping {STATS['stopping']:.0f}, pinned {STATS['pinned']:.0f}, "
        f"of which ended below d_safe {STATS['pinned_below']:.0f}), min distance after a step "
        f"{STATS['d_min']:.5f} m (pinned ticks: {STATS['pinned_d_min']:.5f} m)"
    )
    assert STATS["ticks"] >= 10_000
    assert STATS["d_min"] >= 0.01 - D_TOL
    assert STATS["fallback"] == STATS["evading"] + STATS["stopping"] + STATS["pinned"]
    assert STATS["fallback"] <= 0.005 * STATS["ticks"]


# ---------------------------------------------------------------------- null space at work
#: Where each arm starts the pass: elbow up in its vertical plane, the tool pointing straight
#: down. The panda's is its home posture. The iiwa14's home (joint 2 at 0.5 rad, 29° from the
#: shoulder singularity where the axes of joints 1 and 3 line up) is not used: there the
#: self-motion needs joint 3 at 1.84× and joint 1 at 1.14× the swivel rate, so the elbow moves
#: along it at 0.22 m/s at most, slower than the ball. Joint 2 at 0.9 rad and the elbow at
#: −1.6 rad give 0.40 m/s (the panda's home: 0.47 m/s).
PASS_START: dict[str, tuple[float, ...] | None] = {
    "panda": None,
    "iiwa14": (0.0, 0.9, 0.0, -1.6, 0.0, np.pi - 2.5, 0.0),
}
#: m/s, the ball's speed; m, its radius; m, its line's distance from the elbow site.
BALL_SPEED, BALL_RADIUS, BALL_OFFSET = 0.3, 0.05, 0.08
#: The damper gain γ of the pass (per tick; the limit's default is 0.5). With γ = 0.01 a gap
#: may close at γ(d − d_safe)/Δt = 5/s·(d − d_safe): the elbow starts giving way some 6 cm
#: before d_safe, at the ball's speed, instead of 1.2 mm before it at 0.5; and a pair entering
#: d_influence may still close at 0.45 m/s, faster than the ball, so a link that cannot get
#: away is not made infeasible on entry.
PASS_GAIN = 0.01


class Pass(NamedTuple):
    """What one elbow pass did (m, except ``peak``)."""

    d_min: float  # smallest distance after a step, monitored pairs and every robot geom|ball
    e_max: float  # largest tcp position error
    moved: float  # largest elbow site displacement from its start
    peak: float  # largest |θ̇_i|/θ̇_max,i over the joints and the ticks


def _pass_start(name: str) -> tuple[qpkin.Robot, np.ndarray]:
    robot = qpkin.Robot.builtin(name)
    start = PASS_START[name]
    return robot, robot.q_home.copy() if start is None else np.array(start)


def _self_motion(robot: qpkin.Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, v_e): the unit null vector of the 6×7 tcp Jacobian (rad/s) and the elbow site's
    velocity along it (m/s per unit of n)."""
    n = np.linalg.svd(robot.jacobian(q, "tcp"))[2][-1]
    return n, robot.jacobian(q, "elbow")[:3] @ n


def _elbow_capacity(robot: qpkin.Robot, q: np.ndarray) -> float:
    """The fastest the elbow moves along the self-motion with every |θ̇_i| ≤ θ̇_max,i, m/s:
    ‖v_e‖ / max_i |n_i|/θ̇_max,i."""
    n, v_e = _self_motion(robot, q)
    return float(np.linalg.norm(v_e) / np.max(np.abs(n) / robot.v_max))


def _ball_line(robot: qpkin.Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(start, direction, side) of the ball's line, the same rule for every arm: parallel to
    the shoulder (link2) → wrist (link6) line, BALL_OFFSET from the elbow site along ``side``,
    the elbow's self-motion direction (the circle's tangent, axis × out), from 0.4 m before the
    elbow to 0.4 m past it. Seen along ``side``, the line is tangent to the shoulder–elbow–wrist
    triangle at the elbow: the ball passes the elbow, not the other links."""
    elbow = robot.fk(q, "elbow")[:3, 3]
    shoulder, wrist = robot.fk(q, "link2")[:3, 3], robot.fk(q, "link6")[:3, 3]
    axis = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
    out = elbow - shoulder - np.dot(elbow - shoulder, axis) * axis
    out /= np.linalg.norm(out)
    side = np.cross(axis, out)
    return elbow + BALL_OFFSET * side - 0.4 * axis, axis, side


def _elbow_pass(name: str, avoid: bool = True) -> Pass:
    """A ball passes the elbow at 0.3 m/s, the tcp holds its pose (priority 0), a posture
    task (priority 1, 2/s) holds the start posture; ``avoid=False``: without the collision
    limit."""
    robot, q = _pass_start(name)
    q0, elbow0 = q.copy(), robot.fk(q, "elbow")[:3, 3]
    start, direction, _ = _ball_line(robot, q)
    ball = qpkin.Obstacle("ball", "sphere", [BALL_RADIUS], _pose(start))
    lim = limits.CollisionAvoidanceLimit(obstacles=("ball",), gain=PASS_GAIN)
    ts = [tasks.FrameTask("tcp", frame="tcp", gain=20.0), tasks.PostureTask("posture", gain=2.0, priority=1)]
    joint_limits: list[limits.Limit] = [
        limits.JointPositionLimit(margin=0.05),
        limits.JointVelocityLimit(),
        limits.JointAccelerationLimit(20.0),
    ]
    used = [*joint_limits, lim] if avoid else joint_limits
    ctrl = qpkin.Controller(robot, ts, used, dt=DT, obstacles=[ball])
    ctrl.set_target("tcp", pose=robot.fk(q0, "tcp"))
    ctrl.set_target("posture", q=q0)
    truth = Truth(name, [ball])
    geoms = [robot.model.geom(g).name for ids in robot.collision_geoms.values() for g in ids]
    pairs = tuple(dict.fromkeys((*(lim.pair_names if avoid else ()), *(f"{g}|ball" for g in geoms))))
    v = BALL_SPEED * direction
    d_min, e_max, moved, peak = np.inf, 0.0, 0.0, 0.0
    p = start.copy()
    for _ in range(int(0.8 / BALL_SPEED / DT)):
        ctrl.set_obstacle("ball", pose=_pose(p), twist=np.concatenate((v, np.zeros(3))))
        cmd = ctrl.step(q)
        assert cmd.status is not qpkin.Status.FALLBACK, cmd.message
        q, p = cmd.q_next, p + v * DT
        d_min = min(d_min, min(truth.distances(q, {"ball": _pose(p)}, pairs).values()))
        e_max = max(e_max, float(np.linalg.norm(cmd.errors["tcp"][:3])))
        moved = max(moved, float(np.linalg.norm(robot.fk(q, "elbow")[:3, 3] - elbow0)))
        peak = max(peak, float(np.max(np.abs(cmd.qdot) / robot.v_max)))
    return Pass(d_min, e_max, moved, peak)


@pytest.mark.parametrize("name", ["panda", "iiwa14"])
def test_the_elbow_dodges_a_passing_ball_in_the_null_space(name: str) -> None:
    """The ball's line passes 8 cm beside the elbow along the elbow's self-motion direction,
    and runs at right angles to it: the elbow can get out of the way sideways in the null space
    (not by outrunning the ball along its path). Without the limit the ball comes closer than
    d_safe (the tests' own distances); with it the elbow moves aside, the distance holds and
    the tcp stays within 1 mm."""
    robot, q = _pass_start(name)
    _, direction, side = _ball_line(robot, q)
    _, v_e = _self_motion(robot, q)
    # the self-motion moves the elbow along `side`, at right angles to the ball's path ...
    assert abs(float(np.dot(v_e, side))) / np.linalg.norm(v_e) > 0.99
    assert abs(float(np.dot(side, direction))) < 1e-12
    # ... and faster than the ball with every joint within its velocity limit
    capacity = _elbow_capacity(robot, q)
    assert capacity > BALL_SPEED
    free = _elbow_pass(name, avoid=False)
    dodge = _elbow_pass(name)
    print(
        f"\n{name}: self-motion capacity {capacity:.3f} m/s; without the limit the ball comes "
        f"to {free.d_min * 1e3:.1f} mm; with it min distance {dodge.d_min * 1e3:.2f} mm, max tcp "
        f"error {dodge.e_max * 1e3:.4f} mm, elbow moved {dodge.moved * 1e3:.1f} mm, peak "
        f"|qdot|/v_max {dodge.peak:.3f}"
    )
    assert free.d_min < 0.01
    assert dodge.d_min >= 0.01 - D_TOL
    assert dodge.moved > 0.02
    assert dodge.e_max < 1e-3


def test_the_iiwa14_home_self_motion_is_slower_than_the_ball() -> None:
    """Why the iiwa14 does not start the pass at its home: there the self-motion moves the
    elbow at 0.22 m/s at most (joint 3 at its limit), below the ball's 0.3 m/s; at the pass
    starts both arms are faster. The capacity is checked by central differences of fk: along
    the fastest θ̇ on the null vector (one joint at its limit) the elbow moves at the capacity
    (rel. 1e-6) and the tcp does not move (< 1e-6 of it)."""
    iiwa = qpkin.Robot.builtin("iiwa14")
    starts = {"iiwa14 home": (iiwa, iiwa.q_home), **{n: _pass_start(n) for n in PASS_START}}
    h = 1e-6
    capacity = {}
    for key, (robot, q) in starts.items():
        n, _ = _self_motion(robot, q)
        qdot = n / np.max(np.abs(n) / robot.v_max)
        assert np.max(np.abs(qdot) / robot.v_max) == pytest.approx(1.0)
        fd = {
            f: (robot.fk(q + h * qdot, f)[:3, 3] - robot.fk(q - h * qdot, f)[:3, 3]) / (2 * h)
            for f in ("elbow", "tcp")
        }
        capacity[key] = _elbow_capacity(robot, q)
        assert np.linalg.norm(fd["elbow"]) == pytest.approx(capacity[key], rel=1e-6)
        assert np.linalg.norm(fd["tcp"]) < 1e-6 * capacity[key]
    print(f"\nelbow self-motion capacity (m/s): {capacity}")
    assert capacity["iiwa14 home"] < BALL_SPEED < min(capacity["iiwa14"], capacity["panda"])
    n, _ = _self_motion(iiwa, iiwa.q_home)
    assert int(np.argmax(np.abs(n) / iiwa.v_max)) == 2  # joint 3 is the one at its limit


# ---------------------------------------------------------------------- infeasible, bad input
def test_a_ball_coming_at_a_free_arm_under_a_tight_acceleration_limit_is_evaded() -> None:
    """A ball at 0.5 m/s comes at link4 from the side (+y, the direction joint 1 turns the elbow);
    at θ̈_max = 2 rad/s² the arm cannot brake or start in time, so the tick's QP is infeasible and
    the command is the evasion: it breaks the acceleration bound (``relaxed_limits``), names the
    pairs, and keeps every pair at d ≥ d_safe − 1e-4 after every step (the tests' own distances),
    on ticks where a stop would have let the ball within d_safe."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    toward = np.array([0.0, -1.0, 0.0])
    p = robot.fk(q, "link4")[:3, 3] - 0.3 * toward
    ball = qpkin.Obstacle("ball", "sphere", [0.04], _pose(p))
    truth = Truth("panda", [ball])
    ctrl, lim = _controller(robot, [ball], acc=2.0)
    evasions = stop_would_lose = 0
    for k in range(300):
        moving = k * DT * 0.5 < 0.24  # 24 cm, then the ball stays
        twist = np.concatenate((0.5 * toward if moving else np.zeros(3), np.zeros(3)))
        ctrl.set_obstacle("ball", pose=_pose(p), twist=twist)
        cmd = ctrl.step(q)
        p_next = p + twist[:3] * DT
        assert np.all(np.isfinite(cmd.qdot)) and np.all(np.abs(cmd.qdot) <= robot.v_max + 1e-9)
        assert np.all(cmd.q_next >= robot.q_min) and np.all(cmd.q_next <= robot.q_max)
        after = truth.distances(cmd.q_next, {"ball": _pose(p_next)}, lim.pair_names)
        assert min(after.values()) >= lim.d_safe - D_TOL, (k, after, cmd.message)
        if cmd.message.endswith(EVADING):
            evasions += 1
            assert cmd.status is qpkin.Status.FALLBACK
            assert "joint_acceleration" in cmd.relaxed_limits, cmd.relaxed_limits
            named = cmd.message.rsplit("(", 1)[1].split(")")[0].split(", ")
            assert named and all(n.endswith("|ball") and n in cmd.distances for n in named), named
            stopped = truth.distances(q, {"ball": _pose(p_next)}, lim.pair_names)
            stop_would_lose += min(stopped.values()) < lim.d_safe - D_TOL
        q, p = cmd.q_next, p_next
    assert evasions >= 10
    assert stop_would_lose >= 5  # the evasion, not luck, kept the distance


def test_an_obstacle_the_arm_cannot_escape_gives_a_stop_then_the_escape_naming_the_pair() -> None:
    """A ball rushing at 3 m/s at the base column (link1 only turns about its own axis): the
    ticks are feasible while the ball is far; then the collision stop, while a stop still keeps
    the pair for the tick; then, when no command can, the escape (the command that breaks the
    rows least), naming the pair, never losing more distance than a stop would (the tests' own
    distances)."""
    robot = qpkin.Robot.builtin("panda")
    col_p = robot.fk(robot.q_home, "link1")[:3, 3] + np.array([0.0, 0.0, -0.15])
    p = col_p + np.array([0.3, 0.0, 0.0])
    v = np.array([-3.0, 0.0, 0.0])
    ball = qpkin.Obstacle("ball", "sphere", [0.05], _pose(p), twist=[*v, 0, 0, 0])
    truth = Truth("panda", [ball])
    ctrl, lim = _controller(robot, [ball])
    q = robot.q_home.copy()
    fallbacks: list[qpkin.Command] = []
    for _ in range(40):
        ctrl.set_obstacle("ball", pose=_pose(p))
        cmd = ctrl.step(q)
        p_next = p + v * DT
        if cmd.status is qpkin.Status.FALLBACK:
            fallbacks.append(cmd)
            assert "link1|ball" in cmd.message, cmd.message
            assert "link1|ball" in cmd.distances
            after = truth.distances(cmd.q_next, {"ball": _pose(p_next)}, lim.pair_names)
            stopped = truth.distances(q, {"ball": _pose(p_next)}, lim.pair_names)
            assert after["link1|ball"] >= stopped["link1|ball"] - 1e-9
        q, p = cmd.q_next, p_next
    first = fallbacks[0]
    assert first.message.endswith("): stopping"), first.message
    np.testing.assert_array_equal(first.qdot, np.zeros(robot.n))
    assert first.distances["link1|ball"] > 0.0  # it stopped before the ball arrived
    escaping = [c for c in fallbacks if c.message.endswith("): escaping: " + PINNED)]
    assert len(escaping) >= 5, [c.message[-60:] for c in fallbacks]


def test_a_still_obstacle_no_command_can_leave_gives_the_stop_naming_the_pair() -> None:
    """A still ball 10.3 mm from the base column (d_safe 10 mm, inside the margin δ of a step at
    full speed, 0.8 mm): no command moves link1's capsule off the ball, so no evasion exists;
    the stop keeps the pair where it is, and the message says so and names the pair."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    p = robot.fk(q, "link1")[:3, 3] + np.array([0.3, 0.0, -0.15])
    truth = Truth("panda", [qpkin.Obstacle("ball", "sphere", [0.05], _pose(p))])
    for _ in range(3):  # move the ball along x until the link1 pair is 10.3 mm apart
        d = truth.distances(q, {"ball": _pose(p)}, ("link1|ball",))["link1|ball"]
        p = p + np.array([0.0103 - d, 0.0, 0.0])
    ball = qpkin.Obstacle("ball", "sphere", [0.05], _pose(p))
    ctrl, lim = _controller(robot, [ball])
    cmd = ctrl.step(q)
    assert cmd.status is qpkin.Status.FALLBACK
    assert cmd.message.endswith("(link1|ball): stopping: " + PINNED), cmd.message
    np.testing.assert_array_equal(cmd.qdot, np.zeros(robot.n))
    after = truth.distances(cmd.q_next, {"ball": ball.pose}, lim.pair_names)
    assert after["link1|ball"] == pytest.approx(0.0103, abs=1e-9)


def test_a_pair_inside_d_safe_of_a_still_ball_escapes_instead_of_freezing() -> None:
    """A still ball 8 mm from link4 (d_safe 10 mm) at θ̈_max = 20 rad/s²: no command restores
    d_safe in one tick, and a stop would keep the pair inside for good (every tick would fail
    the same way); the escape moves away at once, and from then on the distance (the tests' own)
    grows every tick until it is back above d_safe, with the plain QP in charge again."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    p = robot.fk(q, "link4")[:3, 3] + np.array([0.0, 0.2, 0.0])
    truth = Truth("panda", [qpkin.Obstacle("ball", "sphere", [0.04], _pose(p))])
    for _ in range(4):  # move the ball along y until the link4 pair is 8 mm apart
        d = truth.distances(q, {"ball": _pose(p)}, ("link4|ball",))["link4|ball"]
        p = p + np.array([0.0, 0.008 - d, 0.0])
    ball = qpkin.Obstacle("ball", "sphere", [0.04], _pose(p))
    ctrl, lim = _controller(robot, [ball], acc=20.0)
    cmd = ctrl.step(q)
    assert cmd.status is qpkin.Status.FALLBACK
    assert cmd.message.endswith("(link4|ball): escaping: " + PINNED), cmd.message
    assert "joint_acceleration" in cmd.relaxed_limits
    d_prev = truth.distances(q, {"ball": ball.pose}, lim.pair_names)["link4|ball"]
    assert d_prev == pytest.approx(0.008, abs=1e-9)
    q = cmd.q_next
    for k in range(20):
        d = truth.distances(q, {"ball": ball.pose}, lim.pair_names)["link4|ball"]
        if d_prev < lim.d_safe:
            assert d > d_prev, (k, d, d_prev)
        else:
            assert d >= lim.d_safe - D_TOL
        d_prev = d
        cmd = ctrl.step(q)
        assert cmd.status is not qpkin.Status.FALLBACK, (k, cmd.message)
        q = cmd.q_next
    assert d_prev >= lim.d_safe


def test_a_binding_pair_is_named_in_active_limits() -> None:
    robot = qpkin.Robot.builtin("panda")
    T0 = robot.fk(robot.q_home, "tcp")
    ball = qpkin.Obstacle("ball", "sphere", [0.05], _pose(T0[:3, 3] + [0.0, 0.0, -0.2]))
    ctrl, _ = _controller(robot, [ball])
    Td = T0.copy()
    Td[:3, 3] += (0.0, 0.0, -0.4)
    ctrl.set_target("tcp", pose=Td)
    q = robot.q_home.copy()
    seen: set[str] = set()
    for _ in range(500):
        cmd = ctrl.step(q)
        seen |= {a for a in cmd.active_limits if a.startswith("collision:")}
        q = cmd.q_next
    assert any(a.endswith("|ball") for a in seen), seen


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"shape": "cone"}, "obstacle[b].shape"),
        ({"size": [-0.1]}, "obstacle[b].size"),
        ({"size": [0.1, 0.2]}, "obstacle[b].size"),
        ({"size": [float("nan")]}, "obstacle[b].size"),
        ({"pose": np.full((4, 4), np.nan)}, "obstacle[b].pose"),
        ({"pose": np.eye(3)}, "obstacle[b].pose"),
        ({"twist": [0.0] * 5}, "obstacle[b].twist"),
        ({"twist": [np.inf] + [0.0] * 5}, "obstacle[b].twist"),
        ({"name": ""}, "obstacle.name"),
        ({"name": "a|b"}, "obstacle.name"),
    ],
)
def test_bad_obstacles_are_rejected_naming_the_field(kwargs: dict[str, object], field: str) -> None:
    args: dict[str, object] = {"name": "b", "shape": "sphere", "size": [0.1], "pose": np.eye(4)}
    args.update(kwargs)
    with pytest.raises(InvalidInput) as exc:
        qpkin.Obstacle(**args)  # type: ignore[arg-type]
    assert exc.value.field == field


def test_set_obstacle_checks_its_inputs_and_changes_nothing_on_error() -> None:
    robot = qpkin.Robot.builtin("panda")
    ball = qpkin.Obstacle("ball", "sphere", [0.05], _pose([1.0, 0.0, 0.5]))
    ctrl, _ = _controller(robot, [ball])
    with pytest.raises(UnknownObstacle, match="ball"):
        ctrl.set_obstacle("nope", pose=np.eye(4))
    with pytest.raises(InvalidInput) as exc:
        ctrl.set_obstacle("ball", pose=np.eye(4), twist=[np.nan] * 6)
    assert exc.value.field == "obstacle[ball].twist"
    with pytest.raises(InvalidInput) as exc:
        ctrl.set_obstacle("ball", twist=np.zeros(6), twist_frame="body")  # type: ignore[arg-type]
    assert exc.value.field == "obstacle[ball].twist_frame"
    np.testing.assert_array_equal(ball.pose[:3, 3], [1.0, 0.0, 0.5])
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = R
    ctrl.set_obstacle("ball", pose=T, twist=[1.0, 0, 0, 0, 0, 0.5], twist_frame="local")
    assert ctrl.scene is not None
    np.testing.assert_allclose(
        ctrl.scene.twists[ctrl.scene.index["ball"]], [0, 1.0, 0, 0, 0, 0.5], atol=1e-15
    )


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"d_safe": -0.01}, "collision.d_safe"),
        ({"d_influence": 0.005}, "collision.d_influence"),
        ({"gain": 0.0}, "collision.gain"),
        ({"gain": 1.5}, "collision.gain"),
        ({"pairs": ["link1"]}, "collision.pairs"),
        ({"obstacles": "ball"}, "collision.obstacles"),
        ({"self_collision": "yes"}, "collision.self_collision"),
    ],
)
def test_bad_collision_parameters_are_rejected_naming_the_field(
    kwargs: dict[str, object], field: str
) -> None:
    with pytest.raises(InvalidInput) as exc:
        limits.CollisionAvoidanceLimit(**kwargs)  # type: ignore[arg-type]
    assert exc.value.field == field


def test_unknown_obstacle_or_geom_names_fail_at_bind_naming_the_field() -> None:
    robot = qpkin.Robot.builtin("panda")
    for lim, field in (
        (limits.CollisionAvoidanceLimit(obstacles=("ghost",)), "collision.obstacles"),
        (limits.CollisionAvoidanceLimit(pairs=("link1|ghost",)), "collision.pairs"),
    ):
        with pytest.raises(InvalidInput) as exc:
            qpkin.Controller(robot, [tasks.PostureTask("p")], [lim])
        assert exc.value.field == field and "ghost" in str(exc.value)


# ---------------------------------------------------------------------- default pairs
MODEL = """
<mujoco>
  <default><geom type="capsule" size="0.02" contype="1" conaffinity="1"/></default>
  <worldbody>
    <body name="b0"><geom name="g0" fromto="0 0 0 0 0 0.1"/>
      <body name="b1" pos="0 0 0.1"><joint name="j1" type="hinge" axis="0 1 0" range="-2 2"/>
        <geom name="g1" fromto="0 0 0 0 0 0.3"/>
        <body name="b2" pos="0 0 0.3"><joint name="j2" type="hinge" axis="0 1 0" range="-2 2"/>
          <geom name="g2" fromto="0 0 0 0 0 0.3"/>
          <body name="b3" pos="0 0 0.3"><joint name="j3" type="hinge" axis="0 1 0" range="-2 2"/>
            <geom name="g3" fromto="0 0 0 0 0 0.3"/>
            <geom name="g3touch" fromto="0.03 0 -0.29 0.03 0 -0.2"/>
            <body name="b4" pos="0 0 0.3"><joint name="j4" type="hinge" axis="0 1 0" range="-2 2"/>
              <geom name="g4" fromto="0 0 0 0 0 0.2"/>
              <geom name="visual" contype="0" conaffinity="0" fromto="0 0 0 0 0 0.2"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact><exclude body1="b1" body2="b4"/></contact>
</mujoco>
"""


def test_default_self_pairs_skip_adjacent_excluded_rigid_and_touching_pairs() -> None:
    """g0 (world-fixed) pairs with the moving bodies that are not its child; b1|b4 is excluded;
    g3touch is closer than d_safe to g1 at home; the visual geom is no collision geom; g3 and
    g3touch share a body."""
    robot = qpkin.Robot(mujoco.MjModel.from_xml_string(MODEL))
    lim = limits.CollisionAvoidanceLimit()
    qpkin.Controller(robot, [tasks.PostureTask("p")], [lim])
    assert set(lim.pair_names) == {
        "g0|g2",
        "g0|g3",
        "g0|g3touch",
        "g0|g4",
        "g1|g3",
        "g2|g4",
    }


# ---------------------------------------------------------------------- workspace, half-space
def test_workspace_box_keeps_the_tcp_inside_and_reaches_the_wall() -> None:
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    p0 = robot.fk(q, "tcp")[:3, 3]
    upper = p0 + np.array([0.05, 0.5, 0.5])
    ws = limits.WorkspaceLimit("tcp", lower=p0 - 0.5, upper=upper)
    ctrl = qpkin.Controller(
        robot,
        [tasks.PositionTask("p", frame="tcp", gain=20.0)],
        [limits.JointVelocityLimit(), limits.JointAccelerationLimit(20.0), ws],
        dt=DT,
    )
    ctrl.set_target("p", position=p0 + np.array([0.3, 0.0, 0.0]))
    x_max = -np.inf
    for _ in range(1500):
        cmd = ctrl.step(q)
        q = cmd.q_next
        x_max = max(x_max, float(robot.fk(q, "tcp")[0, 3]))
    assert x_max <= upper[0] + 1e-9
    assert x_max >= upper[0] - 1e-3
    assert "workspace[tcp]:+x" in cmd.active_limits


def test_halfspace_keeps_the_tcp_below_a_tilted_plane() -> None:
    robot = qpkin.Robot.builtin("ur5e")
    q = robot.q_home.copy()
    p0 = robot.fk(q, "tcp")[:3, 3]
    n = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    normal = np.array([0.0, 2.0, 2.0])  # not unit: normal · p ≤ offset as given, 3 cm above p0
    hs = limits.WorkspaceHalfSpaceLimit(
        "tcp", normal=normal.tolist(), offset=float(normal @ p0) + 0.03 * float(np.linalg.norm(normal))
    )
    ctrl = qpkin.Controller(
        robot, [tasks.PositionTask("p", frame="tcp", gain=20.0)], [limits.JointVelocityLimit(), hs], dt=DT
    )
    ctrl.set_target("p", position=p0 + np.array([0.0, 0.2, 0.2]))
    worst = -np.inf
    for _ in range(1000):
        q = ctrl.step(q).q_next
        worst = max(worst, float(n @ robot.fk(q, "tcp")[:3, 3]) - (float(n @ p0) + 0.03))
    # it stops short by the margin δ = ½ρs² (ρ = 1.74 m, s = Σ v_max Δt = 0.038 rad: 1.2 mm)
    assert -2e-3 <= worst <= 1e-9


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: limits.WorkspaceLimit("tcp", lower=[0, 0, 1], upper=[1, 1, 0]), "workspace[tcp].lower"),
        (lambda: limits.WorkspaceLimit("tcp", lower=[0, 0], upper=None), "workspace[tcp].lower"),
        (lambda: limits.WorkspaceLimit("tcp"), "workspace[tcp].upper"),
        (lambda: HalfSpace("tcp", normal=[0, 0, 0], offset=1.0), "halfspace[tcp].normal"),
        (lambda: HalfSpace("tcp", normal=[0, 0, 1], offset=np.nan), "halfspace[tcp].offset"),
        (lambda: HalfSpace("tcp", normal=[0, 0, 1], offset=0.0, gain=2.0), "halfspace.gain"),
    ],
)
def test_bad_workspace_parameters_are_rejected_naming_the_field(make: object, field: str) -> None:
    with pytest.raises(InvalidInput) as exc:
        make()  # type: ignore[operator]
    assert exc.value.field == field


# ---------------------------------------------------------------------- YAML
YAML = """
name: collision_kinds
robot: {builtin: panda}
controller: {dt: 0.002}
tasks:
  - {name: tcp, kind: frame, frame: tcp, gain: 10.0}
limits:
  - {kind: joint_velocity}
  - {kind: collision, d_safe: 0.02, d_influence: 0.08, gain: 0.4, pairs: ["link2|link6", "link3|link7"]}
  - {kind: workspace, frame: tcp, lower: [-1.0, -1.0, 0.05], upper: [1.0, 1.0, 1.2]}
  - {kind: halfspace, frame: elbow, normal: [0.0, 0.0, 1.0], offset: 1.0}
"""


def test_yaml_collision_workspace_and_halfspace_kinds_build_the_limits() -> None:
    from qpkin import config

    ctrl = config.loads(YAML).build_controller()
    col = next(lim for lim in ctrl.limits if isinstance(lim, limits.CollisionAvoidanceLimit))
    assert (col.d_safe, col.d_influence, col.gain) == (0.02, 0.08, 0.4)
    assert col.pair_names == ("link2|link6", "link3|link7")
    ws = next(lim for lim in ctrl.limits if isinstance(lim, limits.WorkspaceLimit))
    np.testing.assert_array_equal(ws.lower, [-1.0, -1.0, 0.05])
    hs = next(lim for lim in ctrl.limits if isinstance(lim, limits.WorkspaceHalfSpaceLimit))
    assert hs.offset == 1.0
    cmd = ctrl.step(ctrl.robot.q_home)
    assert np.all(np.isfinite(cmd.qdot))


def test_yaml_rejects_a_misspelt_collision_key() -> None:
    from qpkin import config

    with pytest.raises(qpkin.ConfigError, match="d_saef"):
        config.loads(YAML.replace("d_safe", "d_saef"))
