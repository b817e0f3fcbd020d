"""qpkin.Robot: MJCF and URDF load the same chain, names are checked, velocity limits are read in
their documented order of precedence, and the three Jacobian references agree with finite
differences of the forward kinematics.

Finite-difference references (rows (v, ω)):

- world-aligned: ṗ by central differences, ω = vee(log(R(q+h) R(q−h)ᵀ)) / 2h (scipy's log);
- body:  (Rᵀ ṗ, Rᵀ ω);
- space: (ṗ − ω × p, ω).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import ROBOTS, fd_world_aligned_jacobian

import qpkin
from qpkin.robot import DEFAULT_V_MAX, builtin_model_path

#: |fk_mjcf − fk_urdf| and |J_mjcf − J_urdf| (m, rad, dimensionless): the two files describe
#: the same chain, so only round-off separates them (observed ≤ 3e-15).
MODEL_TWIN_TOL = 1e-12
#: Step of the central differences (rad): truncation ~h²·|∂³fk| ≈ 1e-12, round-off ~eps/h ≈ 1e-10.
FD_STEP = 1e-6
#: |J − J_fd| (m/rad, rad/rad): the two error terms above, with margin (observed ≤ 4e-10).
FD_TOL = 5e-9
#: Random configurations per robot for the kinematic comparisons.
N_CONFIGS = 4


def _configs(robot: qpkin.Robot, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    lo = np.maximum(robot.q_min, -np.pi)
    hi = np.minimum(robot.q_max, np.pi)
    return [rng.uniform(lo, hi) for _ in range(N_CONFIGS)]


@pytest.mark.parametrize("name", ROBOTS)
def test_mjcf_and_urdf_give_the_same_kinematics(name: str) -> None:
    mjcf = qpkin.Robot.load(builtin_model_path(name, "xml"))
    urdf = qpkin.Robot.load(builtin_model_path(name, "urdf"))
    assert mjcf.joint_names == urdf.joint_names
    np.testing.assert_allclose(mjcf.q_min, urdf.q_min, atol=1e-12)
    np.testing.assert_allclose(mjcf.q_max, urdf.q_max, atol=1e-12)
    np.testing.assert_allclose(mjcf.v_max, urdf.v_max, atol=1e-12)
    shared = sorted(set(mjcf.frames) & set(urdf.frames))
    assert {"tcp", "elbow"} <= set(shared), shared
    for q in _configs(mjcf, seed=1):
        for frame in shared:
            T1, T2 = mjcf.fk(q, frame), urdf.fk(q, frame)
            assert np.abs(T1 - T2).max() <= MODEL_TWIN_TOL, (name, frame)
            for ref in ("world_aligned", "body", "space"):
                J1, J2 = mjcf.jacobian(q, frame, ref), urdf.jacobian(q, frame, ref)
                assert np.abs(J1 - J2).max() <= MODEL_TWIN_TOL, (name, frame, ref)


@pytest.mark.parametrize("name", ROBOTS)
def test_builtin_has_tcp_and_the_documented_api(name: str) -> None:
    robot = qpkin.Robot.builtin(name)
    assert "tcp" in robot.frames
    assert robot.n == len(robot.joint_names) == robot.q_min.shape[0] == robot.v_max.shape[0]
    assert np.all(robot.q_min <= robot.q_home) and np.all(robot.q_home <= robot.q_max)
    T = robot.fk(robot.q_home, "tcp")
    assert T.shape == (4, 4)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    assert robot.jacobian(robot.q_home, "tcp").shape == (6, robot.n)


def test_unknown_frame_names_the_frames_that_exist() -> None:
    robot = qpkin.Robot.builtin("panda")
    with pytest.raises(qpkin.UnknownFrame) as info:
        robot.fk(robot.q_home, "gripper")
    msg = str(info.value)
    assert "gripper" in msg
    for frame in robot.frames:
        assert frame in msg
    assert isinstance(info.value, qpkin.QpkinError)
    with pytest.raises(qpkin.UnknownFrame):
        robot.jacobian(robot.q_home, "gripper", "body")


def test_unknown_joint_names_the_joints_that_exist() -> None:
    with pytest.raises(qpkin.UnknownFrame) as info:
        qpkin.Robot.builtin("panda", joints=["joint1", "joint9"])
    msg = str(info.value)
    assert "joint9" in msg
    for j in (f"joint{i}" for i in range(1, 8)):
        assert j in msg
    with pytest.raises(qpkin.UnknownFrame) as info2:
        qpkin.Robot.builtin("ur5e", velocity_limits={"not_a_joint": 1.0})
    assert "not_a_joint" in str(info2.value) and "elbow_joint" in str(info2.value)


def test_unknown_builtin_robot_is_a_qpkin_error() -> None:
    with pytest.raises(qpkin.QpkinError, match="panda"):
        qpkin.Robot.builtin("r2d2")


def test_missing_model_file_is_invalid_input(tmp_path: Path) -> None:
    with pytest.raises(qpkin.InvalidInput) as info:
        qpkin.Robot.load(tmp_path / "nope.urdf")
    assert info.value.field == "path"


# --------------------------------------------------------------------------------- velocity limits

_URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <link name="l2">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="0.7"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1"/>
  </joint>
</robot>
"""


@pytest.fixture
def two_link_urdf(tmp_path: Path) -> Path:
    path = tmp_path / "two.urdf"
    path.write_text(_URDF)
    return path


def test_kinematic_urdf_without_inertials_loads(tmp_path: Path) -> None:
    """A URDF without <inertial> is valid URDF (inertials are optional) and fully describes the
    kinematics; a kinematic controller must load it (MuJoCo rejects massless moving bodies unless
    told to bound the mass/inertia)."""
    text = re.sub(r"\s*<inertial>.*?</inertial>\s*", "", _URDF, flags=re.S)
    assert "<inertial>" not in text
    path = tmp_path / "kinematic.urdf"
    path.write_text(text)
    robot = qpkin.Robot.load(path)
    assert robot.joint_names == ("j1", "j2")
    np.testing.assert_allclose(robot.fk(np.zeros(2), "l2")[:3, 3], [0.3, 0.0, 0.0], atol=1e-12)


def test_velocity_limits_from_urdf_and_default(two_link_urdf: Path) -> None:
    robot = qpkin.Robot.load(two_link_urdf)
    assert robot.joint_names == ("j1", "j2")
    # j1 from <limit velocity="0.7">, j2 has none: the default.
    np.testing.assert_array_equal(robot.v_max, [0.7, DEFAULT_V_MAX])
    other = qpkin.Robot.load(two_link_urdf, default_v_max=3.5)
    np.testing.assert_array_equal(other.v_max, [0.7, 3.5])


def test_velocity_limit_dict_overrides_urdf(two_link_urdf: Path) -> None:
    robot = qpkin.Robot.load(two_link_urdf, velocity_limits={"j1": 0.25})
    np.testing.assert_array_equal(robot.v_max, [0.25, DEFAULT_V_MAX])
    robot = qpkin.Robot.load(two_link_urdf, velocity_limits={"j2": 1.5})
    np.testing.assert_array_equal(robot.v_max, [0.7, 1.5])


def test_builtin_urdf_velocity_limits_are_read() -> None:
    """The panda URDF says velocity="2.61" on joints 5-7, 2.175 on 1-4 (not the 2.0 default)."""
    robot = qpkin.Robot.load(builtin_model_path("panda", "urdf"))
    np.testing.assert_allclose(robot.v_max, [2.175] * 4 + [2.61] * 3, atol=1e-12)
    over = qpkin.Robot.builtin("panda", velocity_limits={"joint3": 0.5})
    assert over.v_max[2] == 0.5 and over.v_max[0] == pytest.approx(2.175)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_invalid_velocity_limit_is_rejected(two_link_urdf: Path, bad: float) -> None:
    with pytest.raises(qpkin.InvalidInput) as info:
        qpkin.Robot.load(two_link_urdf, velocity_limits={"j1": bad})
    assert info.value.field == "velocity_limits"


# --------------------------------------------------------------------------------- Jacobians


def _fd_references(robot: qpkin.Robot, q: np.ndarray, frame: str) -> dict[str, np.ndarray]:
    Jwa = fd_world_aligned_jacobian(robot, q, frame, FD_STEP)
    T = robot.fk(q, frame)
    R, p = T[:3, :3], T[:3, 3]
    pdot, w = Jwa[:3], Jwa[3:]
    return {
        "world_aligned": Jwa,
        "body": np.vstack((R.T @ pdot, R.T @ w)),
        "space": np.vstack((pdot - np.cross(w.T, p).T, w)),
    }


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobian_references_match_finite_differences(name: str) -> None:
    robot = qpkin.Robot.builtin(name)
    for q in _configs(robot, seed=2):
        for frame in robot.frames:
            refs = _fd_references(robot, q, frame)
            for ref, J_fd in refs.items():
                J = robot.jacobian(q, frame, ref)
                err = np.abs(J - J_fd).max()
                assert err <= FD_TOL, f"{name} {frame} {ref}: |J − J_fd| = {err:.2e}"


def test_jacobian_of_a_joint_subset_matches_finite_differences() -> None:
    """Controlled joints that are not dofs 0..n-1: the columns are gathered, not sliced."""
    robot = qpkin.Robot.builtin("panda", joints=["joint2", "joint4", "joint6"])
    assert robot.n == 3
    q = np.array([-0.4, -1.9, 1.2])
    for frame in ("tcp", "elbow", "link5"):
        for ref, J_fd in _fd_references(robot, q, frame).items():
            assert np.abs(robot.jacobian(q, frame, ref) - J_fd).max() <= FD_TOL, (frame, ref)


def test_unknown_jacobian_reference_is_invalid_input() -> None:
    robot = qpkin.Robot.builtin("ur5e")
    with pytest.raises(qpkin.InvalidInput) as info:
        robot.jacobian(robot.q_home, "tcp", "hybrid")  # type: ignore[arg-type]
    assert info.value.field == "ref"


@pytest.mark.parametrize("bad", [np.zeros(6), np.full(7, np.nan), np.zeros((7, 1))])
def test_fk_rejects_bad_q(bad: np.ndarray) -> None:
    robot = qpkin.Robot.builtin("panda")
    with pytest.raises(qpkin.InvalidInput):
        robot.fk(bad, "tcp")


def test_results_do_not_alias_robot_state() -> None:
    """fk/jacobian return fresh arrays: a later call at another q must not change them."""
    robot = qpkin.Robot.builtin("iiwa14")
    q1, q2 = robot.q_home, robot.q_home + 0.3
    T1 = robot.fk(q1, "tcp")
    J1 = robot.jacobian(q1, "tcp", "space")
    T1c, J1c = T1.copy(), J1.copy()
    robot.fk(q2, "tcp")
    robot.jacobian(q2, "tcp", "space")
    robot.jacobian(q2, "tcp", "world_aligned")
    np.testing.assert_array_equal(T1, T1c)
    np.testing.assert_array_equal(J1, J1c)
