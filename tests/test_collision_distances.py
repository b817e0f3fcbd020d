"""Command.distances read late: a command keeps the distances of its own tick.

``Controller.step`` copies the tick's near pairs and makes the ``distances`` dict when it is first
read, so a command read after later ticks, or after a pickle round trip, must still report its
own tick. Truth: the tests' own MuJoCo model (tests/obstacle_truth.py, ``mj_geomDistance`` on
a copy of the builtin MJCF with the ball added), at the tick's measured joints and ball pose;
tolerance 1e-9 m (same library, same poses).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from obstacle_truth import DistanceTruth

import qpkin
from qpkin import limits, tasks
from qpkin.robot import builtin_model_path

DT = 0.002
RADIUS = 0.05


def _pose(p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def test_commands_read_after_later_ticks_report_their_own_tick() -> None:
    """A ball moves at 0.3 m/s toward the forearm and back out; every command is kept and read
    only after the last tick (every other one after a pickle round trip)."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    aim = robot.fk(q, "link5")[:3, 3]
    start = aim + np.array([0.0, 0.0, 0.3])
    v = np.array([0.0, 0.0, -0.3])
    ball = qpkin.Obstacle("ball", "sphere", [RADIUS], _pose(start))
    lim = limits.CollisionAvoidanceLimit(self_collision=False, obstacles=("ball",))
    ctrl = qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=10.0), tasks.PostureTask("posture", gain=1.0, priority=1)],
        [limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit(), lim],
        dt=DT,
        obstacles=[ball],
    )
    truth = DistanceTruth(builtin_model_path("panda"), robot.joint_names, {"ball": ("sphere", [RADIUS])})
    kept: list[tuple[qpkin.Command, np.ndarray, np.ndarray]] = []
    p = start.copy()
    for k in range(400):
        twist = np.concatenate((v if k < 200 else -v, np.zeros(3)))
        ctrl.set_obstacle("ball", pose=_pose(p), twist=twist)
        cmd = ctrl.step(q)
        kept.append((cmd, q.copy(), _pose(p)))
        q, p = cmd.q_next, p + twist[:3] * DT
    near_ticks = 0
    for k, (cmd, q_k, ball_k) in enumerate(kept):
        if k % 2:
            cmd = pickle.loads(pickle.dumps(cmd))
        ref = truth.distances(q_k, {"ball": ball_k})
        expected = {
            f"{truth.model.geom(a).name}|ball": d for (a, _), d in ref.items() if d < lim.d_influence
        }
        assert set(cmd.distances) == set(expected), k
        for pair, d in expected.items():
            assert cmd.distances[pair] == pytest.approx(d, abs=1e-9)
        near_ticks += bool(expected)
    assert near_ticks >= 100  # the ball came within d_influence for a good part of the run


def test_the_rows_named_in_last_bounds_are_pairs_of_this_tick() -> None:
    """``last_bounds.ineq_names`` (named when read) names one row per row of G, each a pair
    within d_influence at that tick."""
    robot = qpkin.Robot.builtin("panda")
    T0 = robot.fk(robot.q_home, "tcp")
    ball = qpkin.Obstacle("ball", "sphere", [RADIUS], _pose(T0[:3, 3] + [0.0, 0.0, -0.2]))
    lim = limits.CollisionAvoidanceLimit(obstacles=("ball",))
    ctrl = qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=10.0)],
        [limits.JointVelocityLimit(), lim],
        dt=DT,
        obstacles=[ball],
    )
    Td = T0.copy()
    Td[:3, 3] += (0.0, 0.0, -0.4)
    ctrl.set_target("tcp", pose=Td)
    q = robot.q_home.copy()
    rows_seen = 0
    for _ in range(300):
        cmd = ctrl.step(q)
        bounds = ctrl.last_bounds
        assert bounds is not None
        assert len(bounds.ineq_names) == bounds.G.shape[0] == bounds.h.shape[0]
        for name in bounds.ineq_names:
            assert name.startswith("collision:")
            assert name.removeprefix("collision:") in cmd.distances
        rows_seen += len(bounds.ineq_names)
        q = cmd.q_next
    assert rows_seen > 0
