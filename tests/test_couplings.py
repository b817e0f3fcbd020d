"""Couplings: URDF <mimic> and MJCF <equality><joint> followers move with their leader.

Truths: Pinocchio's kinematics of the same URDF with the follower set by the file's own mimic
numbers (and its Jacobian columns folded by the chain rule), central finite differences of
qpkin's own FK, and the polynomial written in the test.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import qpkin
from qpkin import limits, tasks
from qpkin.couplings import read_couplings

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import robot_models as rm  # noqa: E402

PANDA = "panda_description/urdf/panda.urdf"
COUPLING_TOL = 1e-12


@pytest.fixture(scope="module")
def panda() -> qpkin.Robot:
    return rm.load(PANDA)


def _pin_panda(q7: np.ndarray, finger: float) -> tuple[Any, Any]:
    """Pinocchio's model and data of the file at (q7, finger, finger): finger_joint2 mimics
    finger_joint1 with multiplier 1, offset 0 in the file."""
    pm, pd = rm._pinocchio(PANDA)
    pin.framesForwardKinematics(pm, pd, np.concatenate([q7, [finger, finger]]))
    return pm, pd


def test_panda_finger2_is_a_follower_not_a_controlled_joint(panda: qpkin.Robot) -> None:
    assert "panda_finger_joint1" in panda.joint_names
    assert "panda_finger_joint2" not in panda.joint_names
    (c,) = panda.couplings
    assert (c.follower, c.leader, c.polycoef[:2]) == (
        "panda_finger_joint2",
        "panda_finger_joint1",
        (0.0, 1.0),
    )


def test_right_finger_follows_the_left_in_fk(panda: qpkin.Robot) -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rm.random_q(panda, rng)
        pos = panda.joint_positions(q)
        assert pos["panda_finger_joint2"] == pos["panda_finger_joint1"] == q[-1]
        pm, pd = _pin_panda(q[:7], q[-1])
        for link in ("panda_leftfinger", "panda_rightfinger"):
            M = pd.oMf[pm.getFrameId(link)]
            T = panda.fk(q, link)
            np.testing.assert_allclose(T[:3, 3], M.translation, atol=1e-12)
            np.testing.assert_allclose(T[:3, :3], M.rotation, atol=1e-12)


def test_leader_column_is_the_chain_rule_fold(panda: qpkin.Robot) -> None:
    """J_L of the right finger = Pinocchio's column of finger_joint2 (finger_joint1 does not move it)."""
    rng = np.random.default_rng(8)
    for _ in range(10):
        q = rm.random_q(panda, rng)
        pm, pd = _pin_panda(q[:7], q[-1])
        qp = np.concatenate([q[:7], [q[-1], q[-1]]])
        for link in ("panda_leftfinger", "panda_rightfinger"):
            J = pin.computeFrameJacobian(pm, pd, qp, pm.getFrameId(link), pin.LOCAL)
            ref = np.column_stack([J[:, :7], J[:, 7] + 1.0 * J[:, 8]])
            np.testing.assert_allclose(panda.jacobian(q, link, "body"), ref, atol=1e-12)


def _step_coupled(ctrl: qpkin.Controller, q: np.ndarray) -> np.ndarray:
    """One tick (not FALLBACK); the right finger equals the left one to COUPLING_TOL after it."""
    cmd = ctrl.step(q)
    assert cmd.status is not qpkin.Status.FALLBACK
    pos = ctrl.robot.joint_positions(cmd.q_next)
    assert abs(pos["panda_finger_joint2"] - pos["panda_finger_joint1"]) <= COUPLING_TOL
    return cmd.q_next


def test_a_finger_task_moves_both_fingers_and_the_coupling_holds(panda: qpkin.Robot) -> None:
    """Only the leader is controlled; a task on the *right* finger (moved only by the follower)
    reaches its target, so the leader's column carries the follower's motion."""
    robot = panda.subset(["panda_finger_joint1"])
    pm, pd = _pin_panda(np.zeros(7), 0.03)
    target = pd.oMf[pm.getFrameId("panda_rightfinger")].translation.copy()
    left_target = pd.oMf[pm.getFrameId("panda_leftfinger")].translation.copy()
    task = tasks.PositionTask("right", frame="panda_rightfinger", gain=20.0)
    ctrl = qpkin.Controller(
        robot, [task], [limits.JointPositionLimit(), limits.JointVelocityLimit()], dt=0.01
    )
    task.set_target(position=target)
    q = robot.q_home.copy()
    left0 = robot.fk(q, "panda_leftfinger")[:3, 3].copy()
    for _ in range(200):
        q = _step_coupled(ctrl, q)
    assert q[0] == pytest.approx(0.03, abs=1e-6)
    np.testing.assert_allclose(robot.fk(q, "panda_rightfinger")[:3, 3], target, atol=1e-6)
    np.testing.assert_allclose(robot.fk(q, "panda_leftfinger")[:3, 3], left_target, atol=1e-6)
    assert np.linalg.norm(robot.fk(q, "panda_leftfinger")[:3, 3] - left0) > 0.02  # the left one moved too


def test_arm_and_hand_closed_loop_keeps_the_coupling(panda: qpkin.Robot) -> None:
    """All eight joints: a hand pose task plus a finger-opening posture; the coupling holds."""
    hand = tasks.FrameTask("hand", frame="panda_hand_tcp", gain=10.0)
    grip = tasks.PostureTask("grip", joints=["panda_finger_joint1"], gain=5.0, priority=1)
    ctrl = qpkin.Controller(
        panda, [hand, grip], [limits.JointPositionLimit(), limits.JointVelocityLimit()], dt=0.01
    )
    q = panda.q_home.copy()
    T = panda.fk(q, "panda_hand_tcp")
    T[:3, 3] += [0.05, 0.0, -0.05]
    hand.set_target(pose=T)
    grip.set_target(q=[0.035])
    gaps = []
    for _ in range(200):
        q = _step_coupled(ctrl, q)
        gaps.append(
            np.linalg.norm(panda.fk(q, "panda_leftfinger")[:3, 3] - panda.fk(q, "panda_rightfinger")[:3, 3])
        )
    assert gaps[-1] == pytest.approx(2 * 0.035, abs=1e-5)  # both fingers opened: gap = 2 q_f


def test_follower_in_joints_is_an_error(panda: qpkin.Robot) -> None:
    with pytest.raises(qpkin.InvalidInput, match="'panda_finger_joint2' is a follower") as info:
        panda.subset(["panda_joint1", "panda_finger_joint2"])
    assert info.value.field == "joints"
    assert "panda_finger_joint1" in str(info.value)


# ------------------------------------------------------------------------------------ MJCF

#: j2 − j2⁰ = 0.1 + 0.5 (j1 − j1⁰) − 0.2 (j1 − j1⁰)²; j3 = j2 (a follower of a follower);
#: j2 has ref = 0.3 (its qpos0).
_MJCF = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="b1" pos="0 0 0.1"><joint name="j1" axis="0 0 1" range="-2 2"/><geom size="0.02"/>
      <body name="b2" pos="0.3 0 0"><joint name="j2" axis="0 0 1" ref="0.3"/><geom size="0.02"/>
        <body name="b3" pos="0.25 0 0"><joint name="j3" axis="0 1 0"/><geom size="0.02"/>
          <body name="b4" pos="0.2 0 0"><joint name="j4" axis="0 0 1" range="-1 1"/><geom size="0.02"/>
            <site name="tip" pos="0.1 0 0"/></body></body></body></body>
  </worldbody>
  <equality>
    <joint joint1="j2" joint2="j1" polycoef="0.1 0.5 -0.2 0 0"/>
    <joint joint1="j3" joint2="j2" polycoef="0 1 0 0 0"/>
  </equality>
</mujoco>
"""


@pytest.fixture
def coupled(tmp_path: Path) -> qpkin.Robot:
    path = tmp_path / "coupled.xml"
    path.write_text(_MJCF)
    return qpkin.Robot.load(path)


def _followers(q1: float) -> tuple[float, float]:
    j2 = 0.3 + 0.1 + 0.5 * q1 - 0.2 * q1**2  # j1⁰ = 0, j2⁰ = 0.3
    j3 = 0.0 + (j2 - 0.3)  # j3⁰ = 0: j3 − 0 = 1·(j2 − 0.3)
    return j2, j3


def test_mjcf_equality_followers(coupled: qpkin.Robot) -> None:
    assert coupled.joint_names == ("j1", "j4")
    assert [c.follower for c in coupled.couplings] == ["j2", "j3"]  # leader first
    for q1 in (-0.7, 0.0, 0.4, 1.3):
        pos = coupled.joint_positions([q1, 0.2])
        j2, j3 = _followers(q1)
        assert pos["j2"] == pytest.approx(j2, abs=1e-15)
        assert pos["j3"] == pytest.approx(j3, abs=1e-15)


def test_mjcf_equality_jacobian_equals_finite_differences(coupled: qpkin.Robot) -> None:
    h = 1e-6
    rng = np.random.default_rng(11)
    for _ in range(10):
        q = rng.uniform(-0.9, 0.9, 2)
        J = coupled.jacobian(q, "tip")
        fd = np.zeros((3, 2))
        for k in range(2):
            dq = np.zeros(2)
            dq[k] = h
            fd[:, k] = (coupled.fk(q + dq, "tip")[:3, 3] - coupled.fk(q - dq, "tip")[:3, 3]) / (2 * h)
        np.testing.assert_allclose(J[:3], fd, atol=1e-8)


def test_mjcf_coupled_pair_gets_one_command(tmp_path: Path) -> None:
    """Was: a coupled pair j1 = j2 got joint velocities 1.25 and −2.0."""
    path = tmp_path / "pair.xml"
    path.write_text(_MJCF)
    robot = qpkin.Robot.load(path, joints=["j1"])
    task = tasks.PositionTask("tip", frame="tip", gain=10.0)
    ctrl = qpkin.Controller(robot, [task], [limits.JointVelocityLimit()], dt=0.01)
    q = np.array([0.2])
    p = robot.fk([0.5], "tip")[:3, 3]
    task.set_target(position=p)
    for _ in range(300):
        cmd = ctrl.step(q)
        assert cmd.qdot.shape == (1,)
        q = cmd.q_next
        pos = robot.joint_positions(q)
        j2, j3 = _followers(float(q[0]))
        assert abs(pos["j2"] - j2) <= COUPLING_TOL and abs(pos["j3"] - j3) <= COUPLING_TOL
    assert q[0] == pytest.approx(0.5, abs=1e-5)


def test_joint_velocities_follow_the_slope(coupled: qpkin.Robot) -> None:
    q = np.array([0.4, 0.1])
    qdot = np.array([0.3, -0.2])
    v = coupled.joint_velocities(q, qdot)
    h = 1e-6
    plus, minus = coupled.joint_positions(q + h * qdot), coupled.joint_positions(q - h * qdot)
    for j in ("j1", "j2", "j3", "j4"):
        assert v[j] == pytest.approx((plus[j] - minus[j]) / (2 * h), abs=1e-8)


def test_leader_range_is_narrowed_by_a_linear_follower(tmp_path: Path) -> None:
    path = tmp_path / "narrow.xml"
    path.write_text(
        '<mujoco><compiler angle="radian"/><worldbody><body><joint name="a" axis="0 0 1" range="-1 1"/>'
        '<geom size="0.1"/>'
        '<body pos="0.2 0 0"><joint name="b" axis="0 0 1" range="-0.5 0.5"/><geom size="0.1"/>'
        '</body></body></worldbody><equality><joint joint1="b" joint2="a" polycoef="0.1 2 0 0 0"/>'
        "</equality></mujoco>"
    )
    robot = qpkin.Robot.load(path)
    # b = 0.1 + 2a ∈ [-0.5, 0.5]  ⇔  a ∈ [-0.3, 0.2]
    np.testing.assert_allclose([robot.q_min[0], robot.q_max[0]], [-0.3, 0.2], atol=1e-15)
    assert "narrowed by follower b" in robot.summary().joints[0].range_source


def test_coupling_cycle_is_an_error(tmp_path: Path) -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="a"/><geom size="0.1"/><body><joint name="b"/>'
        '<geom size="0.1"/></body></body></worldbody><equality><joint joint1="a" joint2="b"/>'
        '<joint joint1="b" joint2="a"/></equality></mujoco>'
    )
    with pytest.raises(qpkin.InvalidInput, match="coupling cycle"):
        read_couplings(model)


def test_mimic_naming_a_missing_leader_warns_and_leaves_the_joint_independent(tmp_path: Path) -> None:
    from qpkin.errors import ModelWarning

    path = tmp_path / "m.urdf"
    path.write_text(
        '<robot name="m"><link name="a"/><link name="b"/><link name="c"/>'
        '<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint>'
        '<joint name="j2" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0.1 0 0"/>'
        '<limit lower="-1" upper="1" velocity="1" effort="1"/><mimic joint="nope"/></joint></robot>'
    )
    with pytest.warns(ModelWarning, match="j2: its leader 'nope' is not a joint of the file"):
        robot = qpkin.Robot.load(path)
    assert robot.joint_names == ("j1", "j2") and robot.couplings == ()


def test_inactive_equality_is_not_a_coupling_and_one_without_leader_holds(tmp_path: Path) -> None:
    path = tmp_path / "eq.xml"
    path.write_text(
        '<mujoco><compiler angle="radian"/><worldbody><body><joint name="a" axis="0 0 1"/><geom size="0.1"/>'
        '<body pos="0.2 0 0"><joint name="b" axis="0 0 1"/><geom size="0.1"/>'
        '<body pos="0.2 0 0"><joint name="c" axis="0 0 1"/><geom size="0.1"/></body></body></body>'
        '</worldbody><equality><joint joint1="b" joint2="a" active="false"/>'
        '<joint joint1="c" polycoef="0.25 0 0 0 0"/></equality></mujoco>'
    )
    robot = qpkin.Robot.load(path)
    assert robot.joint_names == ("a", "b")  # b is free (inactive equality), c is held
    assert robot.joint_positions([0.1, 0.2])["c"] == 0.25
    assert robot.couplings[0].describe() == "c held at 0.25"


def test_manipulability_gradient_differentiates_the_followers(
    coupled: qpkin.Robot, panda: qpkin.Robot
) -> None:
    """∇m of ManipulabilityTask equals central finite differences of m on coupled robots
    (the MJCF polynomial chain, and the panda fingers with the arm)."""
    h = 1e-6
    for robot, frame, rng_seed in ((coupled, "tip", 1), (panda, "panda_rightfinger", 2)):
        task = tasks.ManipulabilityTask("m", frame=frame)
        task.bind(robot)
        rng = np.random.default_rng(rng_seed)
        for _ in range(3):
            q = rm.random_q(robot, rng) * 0.8
            robot.update(q)
            grad = task.gradient(robot)
            fd = np.zeros(robot.n)
            for k in range(robot.n):
                dq = np.zeros(robot.n)
                dq[k] = h
                robot.update(q + dq)
                mp = task.manipulability(robot)
                robot.update(q - dq)
                fd[k] = (mp - task.manipulability(robot)) / (2 * h)
            np.testing.assert_allclose(grad, fd, atol=1e-7)
