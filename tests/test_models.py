"""The builtin kinematic models shipped in ``qpkin/models`` (MJCF + URDF).

Checks that every MJCF loads in MuJoCo with the expected joints, limits, sites, home keyframe
and velocity-limit numerics; that the URDF twin describes the same chain (forward kinematics
computed independently with pinocchio agree to 1e-9); that the chains reproduce the published
DH tables; and one hand-derived published value per robot.
"""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

MODELS = Path(__file__).resolve().parents[1] / "qpkin" / "models"
ROBOTS = ("panda", "iiwa14", "ur5e", "planar3r")
FK_TOL = 1e-9


def _deg(*values: float) -> list[float]:
    return [v * math.pi / 180.0 for v in values]


# Published limits, written here independently of the model files.
SPEC: dict[str, dict[str, list]] = {
    "panda": {
        "joints": [f"joint{i}" for i in range(1, 8)],
        "q_min": [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
        "q_max": [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
        "v_max": [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
        "home": [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
        "bodies": [f"link{i}" for i in range(8)],
        "sites": ["tcp", "flange", "elbow"],
    },
    "iiwa14": {
        "joints": [f"joint{i}" for i in range(1, 8)],
        "q_min": [-v for v in _deg(170, 120, 170, 120, 170, 120, 175)],
        "q_max": _deg(170, 120, 170, 120, 170, 120, 175),
        "v_max": _deg(85, 85, 100, 75, 130, 135, 135),
        "home": [0.0, 0.5, 0.0, -1.2, 0.0, 1.0, 0.0],
        "bodies": [f"link{i}" for i in range(8)],
        "sites": ["tcp", "flange", "elbow"],
    },
    "ur5e": {
        "joints": [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
        "q_min": [-2 * math.pi] * 6,
        "q_max": [2 * math.pi] * 6,
        "v_max": [math.pi] * 6,
        "home": [0.0, -1.571, 1.571, -1.571, -1.571, 0.0],
        "bodies": [
            "base_link",
            "shoulder_link",
            "upper_arm_link",
            "forearm_link",
            "wrist_1_link",
            "wrist_2_link",
            "wrist_3_link",
        ],
        "sites": ["tcp", "flange", "elbow"],
    },
    "planar3r": {
        "joints": ["joint1", "joint2", "joint3"],
        "q_min": [-2.8] * 3,
        "q_max": [2.8] * 3,
        "v_max": [2.0] * 3,
        "home": [0.3, 0.6, 0.6],
        "bodies": ["link1", "link2", "link3"],
        "sites": ["tcp", "elbow"],
    },
}


# ---------------------------------------------------------------------------- helpers
def _mjcf(name: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MODELS / f"{name}.xml"))


def _urdf_path(name: str) -> Path:
    return MODELS / f"{name}.urdf"


class _MjFK:
    """Forward kinematics of a MuJoCo model by joint name (site or body frames)."""

    def __init__(self, model: mujoco.MjModel, joints: list[str]) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.adr = [model.jnt_qposadr[model.joint(j).id] for j in joints]

    def __call__(self, q: np.ndarray, frame: str, kind: str = "site") -> np.ndarray:
        self.data.qpos[self.adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        T = np.eye(4)
        if kind == "site":
            i = self.model.site(frame).id
            T[:3, :3] = self.data.site_xmat[i].reshape(3, 3)
            T[:3, 3] = self.data.site_xpos[i]
        else:
            i = self.model.body(frame).id
            T[:3, :3] = self.data.xmat[i].reshape(3, 3)
            T[:3, 3] = self.data.xpos[i]
        return T


def _random_configs(name: str, count: int = 50) -> np.ndarray:
    rng = np.random.default_rng(0)
    spec = SPEC[name]
    return rng.uniform(spec["q_min"], spec["q_max"], size=(count, len(spec["joints"])))


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _panda_flange_dh(q: np.ndarray) -> np.ndarray:
    """Franka modified (Craig) DH: T_i = RotX(alpha) TransX(a) RotZ(q_i) TransZ(d)."""
    h = math.pi / 2
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
    d = [0.333, 0, 0.316, 0, 0.384, 0, 0]
    alpha = [0, -h, h, h, -h, h, h]
    T = np.eye(4)
    for i in range(7):
        T = T @ _rot_x(alpha[i]) @ _trans(a[i], 0, 0) @ _rot_z(q[i]) @ _trans(0, 0, d[i])
    return T @ _trans(0, 0, 0.107)


def _standard_dh(q: np.ndarray, d: list[float], a: list[float], alpha: list[float]) -> np.ndarray:
    """Standard DH: T_i = RotZ(q_i) TransZ(d) TransX(a) RotX(alpha)."""
    T = np.eye(4)
    for i in range(len(q)):
        T = T @ _rot_z(q[i]) @ _trans(0, 0, d[i]) @ _trans(a[i], 0, 0) @ _rot_x(alpha[i])
    return T


def _ur5e_tool0_dh(q: np.ndarray) -> np.ndarray:
    h = math.pi / 2
    d = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996]
    a = [0, -0.425, -0.3922, 0, 0, 0]
    return _standard_dh(q, d, a, [h, 0, 0, h, -h, 0])


def _iiwa14_flange_dh(q: np.ndarray) -> np.ndarray:
    """The usual LBR iiwa 14 R820 standard DH table (d = 0.36, 0.42, 0.40, 0.126)."""
    h = math.pi / 2
    d = [0.36, 0, 0.42, 0, 0.40, 0, 0.126]
    return _standard_dh(q, d, [0.0] * 7, [-h, h, h, -h, -h, h, 0])


# ---------------------------------------------------------------------------- MJCF
@pytest.mark.parametrize("name", ROBOTS)
def test_mjcf_loads_with_joints_limits_sites(name: str) -> None:
    model = _mjcf(name)
    spec = SPEC[name]
    joints = [model.joint(j).name for j in range(model.njnt)]
    assert joints == spec["joints"]
    assert model.nq == model.nv == len(joints)
    assert all(t == mujoco.mjtJoint.mjJNT_HINGE for t in model.jnt_type)
    assert model.jnt_limited.all()
    np.testing.assert_allclose(model.jnt_range[:, 0], spec["q_min"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.jnt_range[:, 1], spec["q_max"], rtol=0, atol=1e-12)
    # a single serial chain: every joint's body is the parent of the next joint's body
    bodies = [model.jnt_bodyid[j] for j in range(model.njnt)]
    for parent, child in itertools.pairwise(bodies):
        assert model.body_parentid[child] == parent
    names = {model.body(b).name for b in range(model.nbody)}
    assert set(spec["bodies"]) <= names
    sites = {model.site(s).name for s in range(model.nsite)}
    assert set(spec["sites"]) <= sites
    assert model.nu == 0, "no actuators in the model files"
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -9.81])


@pytest.mark.parametrize("name", ROBOTS)
def test_mjcf_home_key_inside_limits(name: str) -> None:
    model = _mjcf(name)
    kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    assert kid >= 0
    home = model.key_qpos[kid]
    np.testing.assert_allclose(home, SPEC[name]["home"], rtol=0, atol=1e-12)
    assert np.all(home > model.jnt_range[:, 0]) and np.all(home < model.jnt_range[:, 1])


@pytest.mark.parametrize("name", ROBOTS)
def test_mjcf_velocity_numerics(name: str) -> None:
    model = _mjcf(name)
    for joint, v in zip(SPEC[name]["joints"], SPEC[name]["v_max"], strict=True):
        nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, f"qpkin/v_max/{joint}")
        assert nid >= 0, f"missing qpkin/v_max/{joint}"
        assert model.numeric_size[nid] == 1
        assert model.numeric_data[model.numeric_adr[nid]] == pytest.approx(v, abs=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_mjcf_physics_is_simulable(name: str) -> None:
    model = _mjcf(name)
    moving = [model.jnt_bodyid[j] for j in range(model.njnt)]
    assert np.all(model.body_mass[moving] > 0)
    assert np.all(model.body_inertia[moving] > 0)
    # collision capsules (contype 2, conaffinity 0) never make a contact with any geom here
    assert np.all((model.geom_contype[:, None] & model.geom_conaffinity[None, :]) == 0)
    assert np.all(model.dof_damping > 0) and np.all(model.dof_armature > 0)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert data.ncon == 0


# ---------------------------------------------------------------------------- URDF
@pytest.mark.parametrize("name", ROBOTS)
def test_urdf_fk_matches_mjcf_pinocchio(name: str) -> None:
    pin = pytest.importorskip("pinocchio")
    pmodel = pin.buildModelFromUrdf(str(_urdf_path(name)))
    pdata = pmodel.createData()
    joints = SPEC[name]["joints"]
    assert list(pmodel.names)[1:] == joints
    assert pmodel.nq == len(joints)
    idx_q = [pmodel.joints[pmodel.getJointId(j)].idx_q for j in joints]
    np.testing.assert_allclose(pmodel.lowerPositionLimit[idx_q], SPEC[name]["q_min"], atol=1e-12)
    np.testing.assert_allclose(pmodel.upperPositionLimit[idx_q], SPEC[name]["q_max"], atol=1e-12)
    fk = _MjFK(_mjcf(name), joints)
    frames = [f for f in ("tcp", "flange", "elbow") if f in SPEC[name]["sites"]]
    for q in _random_configs(name):
        qp = np.zeros(pmodel.nq)
        qp[idx_q] = q
        pin.forwardKinematics(pmodel, pdata, qp)
        pin.updateFramePlacements(pmodel, pdata)
        for frame in frames:
            placement = pdata.oMf[pmodel.getFrameId(frame)]
            T = fk(q, frame)
            np.testing.assert_allclose(placement.translation, T[:3, 3], rtol=0, atol=FK_TOL)
            np.testing.assert_allclose(placement.rotation, T[:3, :3], rtol=0, atol=FK_TOL)


@pytest.mark.parametrize("name", ROBOTS)
def test_urdf_loads_in_mujoco_and_matches_mjcf(name: str) -> None:
    urdf_model = mujoco.MjModel.from_xml_path(str(_urdf_path(name)))
    mjcf_model = _mjcf(name)
    joints = SPEC[name]["joints"]
    assert [urdf_model.joint(j).name for j in range(urdf_model.njnt)] == joints
    np.testing.assert_array_equal(urdf_model.jnt_range, mjcf_model.jnt_range)
    for body in SPEC[name]["bodies"]:
        b_u, b_m = urdf_model.body(body).id, mjcf_model.body(body).id
        assert urdf_model.body_mass[b_u] == pytest.approx(mjcf_model.body_mass[b_m])
    # fusestatic="false" keeps the tool frames as bodies
    fk_u, fk_m = _MjFK(urdf_model, joints), _MjFK(mjcf_model, joints)
    for q in _random_configs(name, 10):
        np.testing.assert_allclose(fk_u(q, "tcp", kind="body"), fk_m(q, "tcp"), rtol=0, atol=FK_TOL)


@pytest.mark.parametrize("name", ROBOTS)
def test_urdf_velocity_limits_equal_mjcf_numerics(name: str) -> None:
    model = _mjcf(name)
    root = ET.parse(_urdf_path(name)).getroot()
    revolute = [j for j in root.iter("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in revolute] == SPEC[name]["joints"]
    assert all(j.get("type") in ("revolute", "fixed") for j in root.iter("joint"))
    for joint in revolute:
        limit = joint.find("limit")
        assert limit is not None
        nid = mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_NUMERIC, f"qpkin/v_max/{joint.get('name')}"
        )
        assert float(limit.get("velocity", "nan")) == model.numeric_data[model.numeric_adr[nid]]
        assert float(limit.get("effort", "0")) > 0
    links = {link.get("name") for link in root.iter("link")}
    assert "tcp" in links
    assert ("flange" in links) == (name != "planar3r")
    assert not list(root.iter("mesh")), "no mesh files"


# ---------------------------------------------------------------------------- published values
def test_panda_matches_franka_dh_table() -> None:
    fk = _MjFK(_mjcf("panda"), SPEC["panda"]["joints"])
    for q in _random_configs("panda"):
        np.testing.assert_allclose(fk(q, "flange"), _panda_flange_dh(q), rtol=0, atol=FK_TOL)


def test_panda_zero_pose_published_value() -> None:
    # q = 0: x = a4 + a5 + a7 = 0.0825 - 0.0825 + 0.088 = 0.088,
    #        z = d1 + d3 + d5 - d_flange = 0.333 + 0.316 + 0.384 - 0.107 = 0.926,
    # the flange z axis points down (the alphas sum to pi about x).
    fk = _MjFK(_mjcf("panda"), SPEC["panda"]["joints"])
    flange = fk(np.zeros(7), "flange")
    np.testing.assert_allclose(flange[:3, 3], [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(flange[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    # tcp = flange * TransZ(0.1034) * RotZ(-pi/4): 0.1034 further down, at z = 0.8226
    tcp = fk(np.zeros(7), "tcp")
    np.testing.assert_allclose(
        tcp, flange @ _trans(0, 0, 0.1034) @ _rot_z(-math.pi / 4), atol=1e-12
    )
    np.testing.assert_allclose(tcp[:3, 3], [0.088, 0.0, 0.8226], atol=1e-12)


def test_panda_ready_pose_tcp() -> None:
    # The widely quoted Franka "ready" pose puts the hand TCP at about (0.307, 0, 0.487),
    # pointing straight down.
    fk = _MjFK(_mjcf("panda"), SPEC["panda"]["joints"])
    tcp = fk(np.array(SPEC["panda"]["home"]), "tcp")
    np.testing.assert_allclose(tcp[:3, 3], [0.307, 0.0, 0.487], atol=1e-3)
    np.testing.assert_allclose(tcp[:3, 2], [0.0, 0.0, -1.0], atol=1e-3)


def test_iiwa14_matches_dh_table_and_zero_pose() -> None:
    fk = _MjFK(_mjcf("iiwa14"), SPEC["iiwa14"]["joints"])
    for q in _random_configs("iiwa14"):
        np.testing.assert_allclose(fk(q, "flange"), _iiwa14_flange_dh(q), rtol=0, atol=FK_TOL)
    # q = 0 is the straight-up "candle": flange at 0.36 + 0.42 + 0.40 + 0.126 = 1.306 m,
    # aligned with the base; the elbow (A4) at 0.36 + 0.42 = 0.78 m.
    np.testing.assert_allclose(fk(np.zeros(7), "flange"), _trans(0, 0, 1.306), atol=1e-12)
    np.testing.assert_allclose(fk(np.zeros(7), "elbow")[:3, 3], [0, 0, 0.78], atol=1e-12)


def test_ur5e_matches_dh_table_and_zero_pose() -> None:
    fk = _MjFK(_mjcf("ur5e"), SPEC["ur5e"]["joints"])
    for q in _random_configs("ur5e"):
        np.testing.assert_allclose(fk(q, "tcp"), _ur5e_tool0_dh(q), rtol=0, atol=FK_TOL)
    # Convention: base_link is the UR controller's DH base frame (z up, through joint 1;
    # ROS ur_description's base_link is this frame rotated by pi about z) and tcp = tool0.
    # At q = 0, by hand from the standard DH table:
    #   frame 1: (0, 0, d1), RotX(pi/2) -> its z axis is -y of the base;
    #   x = a2 + a3             = -0.425 - 0.3922   = -0.8172
    #   y = -(d4 + d6)          = -(0.1333 + 0.0996) = -0.2329   (d4, d6 along -y)
    #   z = d1 - d5             = 0.1625 - 0.0997    = 0.0628    (frame 4 z axis points down)
    #   R = RotX(pi/2): tool x = base x, tool y = base z, tool z = -base y.
    tool0 = fk(np.zeros(6), "tcp")
    np.testing.assert_allclose(tool0[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12)
    np.testing.assert_allclose(tool0[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    # the elbow frame sits on the elbow axis, a2 along x from the shoulder
    np.testing.assert_allclose(fk(np.zeros(6), "elbow")[:3, 3], [-0.425, 0, 0.1625], atol=1e-12)


def test_planar3r_zero_pose_and_closed_form() -> None:
    fk = _MjFK(_mjcf("planar3r"), SPEC["planar3r"]["joints"])
    np.testing.assert_allclose(fk(np.zeros(3), "tcp")[:3, 3], [0.9, 0.0, 0.0], atol=1e-12)
    lengths = (0.4, 0.3, 0.2)
    for q in _random_configs("planar3r"):
        phi = np.cumsum(q)
        x = sum(l * math.cos(p) for l, p in zip(lengths, phi, strict=True))
        y = sum(l * math.sin(p) for l, p in zip(lengths, phi, strict=True))
        T = fk(q, "tcp")
        np.testing.assert_allclose(T[:3, 3], [x, y, 0.0], rtol=0, atol=FK_TOL)
        np.testing.assert_allclose(T[:3, :3], _rot_z(phi[-1])[:3, :3], rtol=0, atol=FK_TOL)
