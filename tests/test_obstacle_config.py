"""The ``obstacles:`` section of a YAML config: poses, sizes, motions and their errors.

Independent truths: a pose is rebuilt here with scipy from the YAML numbers; an obstacle's
motion is checked against its own finite differences (the twist is the pose's derivative) and
against the closed form p0 + v τ; the seeded property test checks every generated entry
against the size rules of MuJoCo's geom types written out here.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import qpkin
import qpkin.config as qc
from qpkin.config.obstacles import build_motions
from qpkin.trajectory import ConstantTwist

BASE: dict[str, Any] = {
    "robot": {"builtin": "panda"},
    "tasks": [{"kind": "frame", "name": "tcp", "frame": "tcp"}],
}


def config(obstacles: list[dict[str, Any]], limits: list[dict[str, Any]] | None = None) -> str:
    data = dict(BASE, obstacles=obstacles)
    if limits is not None:
        data["limits"] = limits
    return yaml.safe_dump(data, sort_keys=False)


def problems(text: str) -> list[str]:
    with pytest.raises(qpkin.ConfigError) as info:
        qc.loads(text)
    return list(info.value.problems)


# ---------------------------------------------------------------------- poses and sizes
@pytest.mark.parametrize(
    ("rotation", "expected"),
    [
        ({}, np.eye(3)),
        (
            {"quaternion": [0.9238795325, 0.0, 0.3826834324, 0.0]},
            Rotation.from_quat([0.0, 0.3826834324, 0.0, 0.9238795325]).as_matrix(),
        ),
        ({"rpy": [0.1, -0.2, 0.3]}, Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()),
    ],
)
def test_the_pose_is_position_plus_quaternion_or_rpy(rotation: dict[str, Any], expected: Any) -> None:
    entry = {"name": "box", "shape": "box", "size": [0.1, 0.2, 0.3], "position": [0.5, -0.4, 0.2], **rotation}
    cfg = qc.loads(config([entry], [{"kind": "collision", "obstacles": ["box"]}]))
    ctrl = cfg.build_controller()
    assert ctrl.scene is not None
    o = ctrl.scene.obstacles["box"]
    np.testing.assert_allclose(o.pose[:3, :3], expected, atol=1e-9)
    np.testing.assert_array_equal(o.pose[:3, 3], [0.5, -0.4, 0.2])
    np.testing.assert_array_equal(o.size, [0.1, 0.2, 0.3])
    assert o.shape == "box"


@pytest.mark.parametrize(
    ("entry", "where", "words"),
    [
        ({"shape": "sphere", "size": [0.05, 0.1]}, "obstacles[0].size", "sphere takes 1"),
        ({"shape": "box", "size": [0.1, 0.1]}, "obstacles[0].size", "box takes 3"),
        ({"shape": "capsule", "size": [0.05, -0.1]}, "obstacles[0].size", "> 0"),
        ({"shape": "cone", "size": [0.05]}, "obstacles[0].shape", "'sphere'"),
        ({"shape": "sphere", "size": "big"}, "obstacles[0].size", "list of 1 to 3"),
        ({"shape": "sphere", "size": [0.05], "position": [0, 0]}, "obstacles[0].position", "3 numbers"),
        ({"shape": "sphere", "size": [0.05], "quaternion": [1, 0, 0, 1]}, "obstacles[0]", "norm"),
        (
            {"shape": "sphere", "size": [0.05], "rpy": [0, 0, 0], "quaternion": [1, 0, 0, 0]},
            "obstacles[0]",
            "at most one",
        ),
        ({"shape": "sphere", "size": [0.05], "colour": "red"}, "obstacles[0].colour", "unknown key"),
        ({"shape": "sphere", "size": [0.05], "max_age_s": 0}, "obstacles[0].max_age_s", "greater than 0"),
        (
            {"shape": "sphere", "size": [0.05], "motion": {"kind": "spin"}},
            "obstacles[0].motion.kind",
            "twist, waypoints",
        ),
        (
            {"shape": "sphere", "size": [0.05], "motion": {"kind": "twist", "twist": [0, 0, 1]}},
            "obstacles[0].motion.twist",
            "6 numbers",
        ),
        (
            {
                "shape": "sphere",
                "size": [0.05],
                "motion": {"kind": "waypoints", "points": [{"t": 0.0, "position": [0, 0, 1]}]},
            },
            "obstacles[0].motion.points[0].t",
            "after the start",
        ),
    ],
)
def test_a_bad_entry_is_an_error_naming_its_field(entry: dict[str, Any], where: str, words: str) -> None:
    full = {"name": "ball", "position": [0.5, 0.0, 0.5], **entry}
    found = problems(config([full]))
    assert any(p.startswith(where + " (line") and words in p for p in found), found


def test_duplicate_names_and_an_unknown_obstacle_of_a_limit_are_named() -> None:
    ball = {"name": "ball", "shape": "sphere", "size": [0.05], "position": [0.5, 0, 0.5]}
    found = problems(config([ball, ball]))
    assert any(p.startswith("obstacles[1].name") and "already used" in p for p in found), found
    found = problems(config([ball], [{"kind": "collision", "obstacles": ["bal"]}]))
    assert any(p.startswith("limits[0].obstacles") and "'bal'" in p and "ball" in p for p in found), found


def test_an_obstacle_named_after_a_robot_geom_is_refused() -> None:
    clash = {"name": "link4", "shape": "sphere", "size": [0.05], "position": [0.5, 0, 0.5]}
    found = problems(config([clash], [{"kind": "collision", "obstacles": ["link4"]}]))
    assert any(p.startswith("obstacles") and "link4" in p for p in found), found


# ---------------------------------------------------------------------- motions
def test_a_twist_motion_is_the_closed_form_and_its_twist_the_derivative() -> None:
    V = np.array([0.1, -0.3, 0.05, 0.2, -0.1, 0.4])
    motion = ConstantTwist(
        qpkin.se3.make_pose(
            Rotation.from_euler("xyz", [0.3, 0.1, -0.2]).as_matrix(), np.array([0.5, 0.2, 0.4])
        ),
        V,
        t0=0.5,
        duration=2.0,
    )
    R0, p0 = motion.start[:3, :3], motion.start[:3, 3]
    for t in (0.0, 0.4, 0.5, 1.3, 2.49, 2.5, 4.0):
        tau = min(max(t - 0.5, 0.0), 2.0)
        s = motion.sample(t)
        np.testing.assert_allclose(s.pose[:3, 3], p0 + V[:3] * tau, atol=1e-12)
        np.testing.assert_allclose(
            s.pose[:3, :3], Rotation.from_rotvec(V[3:] * tau).as_matrix() @ R0, atol=1e-12
        )
        np.testing.assert_array_equal(s.twist, V if 0.5 <= t < 2.5 else np.zeros(6))
    h = 1e-6
    for t in (0.8, 1.7):  # inside the window: the twist is the world-aligned derivative
        a, b = motion.sample(t - h).pose, motion.sample(t + h).pose
        v = (b[:3, 3] - a[:3, 3]) / (2 * h)
        W = (b[:3, :3] - a[:3, :3]) / (2 * h) @ motion.sample(t).pose[:3, :3].T
        np.testing.assert_allclose(v, V[:3], atol=1e-8)
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], V[3:], atol=1e-7)


def test_a_waypoints_motion_starts_at_the_pose_and_passes_its_points() -> None:
    entry = {
        "name": "ball",
        "shape": "sphere",
        "size": [0.05],
        "position": [0.5, 0.0, 0.5],
        "motion": {
            "kind": "waypoints",
            "points": [{"t": 1.0, "position": [0.5, 0.2, 0.5]}, {"t": 2.0, "position": [0.4, 0.2, 0.6]}],
        },
    }
    (motion,) = build_motions(qc.loads(config([entry])))
    np.testing.assert_allclose(motion.sample(0.0).pose[:3, 3], [0.5, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(motion.sample(1.0).pose[:3, 3], [0.5, 0.2, 0.5], atol=1e-12)
    np.testing.assert_allclose(motion.sample(2.0).pose[:3, 3], [0.4, 0.2, 0.6], atol=1e-12)
    np.testing.assert_allclose(motion.sample(3.0).pose[:3, 3], [0.4, 0.2, 0.6], atol=1e-12)
    np.testing.assert_array_equal(motion.sample(3.0).twist, np.zeros(6))
    h = 1e-6
    v = (motion.sample(1.5 + h).pose[:3, 3] - motion.sample(1.5 - h).pose[:3, 3]) / (2 * h)
    np.testing.assert_allclose(motion.sample(1.5).twist[:3], v, atol=1e-6)


def test_the_runner_moves_the_obstacle_the_controller_sees() -> None:
    from qpkin.run.runner import run

    entry = {
        "name": "ball",
        "shape": "sphere",
        "size": [0.05],
        "position": [0.6, 0.6, 0.5],
        "motion": {"kind": "twist", "twist": [0.0, -0.2, 0.0, 0.0, 0.0, 0.0]},
    }
    cfg = qc.loads(config([entry], [{"kind": "collision", "obstacles": ["ball"]}]))
    result = run(cfg, duration=0.1)
    poses = result.log.obstacles["ball"]
    expected = np.array([0.6, 0.6, 0.5]) + np.outer(result.log.t, [0.0, -0.2, 0.0])
    np.testing.assert_allclose(poses[:, :3, 3], expected, atol=1e-12)


# ---------------------------------------------------------------------- property test
#: How many size values each shape takes and which may be 0 (MuJoCo's geom sizes).
SIZE_RULES = {
    "sphere": ((1,), ()),
    "capsule": ((2,), ()),
    "cylinder": ((2,), ()),
    "box": ((3,), ()),
    "plane": ((2, 3), (0, 1)),
}
NUMBER = st.one_of(
    st.floats(min_value=-0.5, max_value=2.0, allow_nan=False, allow_infinity=False),
    st.sampled_from([0.0, math.nan, math.inf]),
)
ENTRY = st.fixed_dictionaries(
    {
        "name": st.sampled_from(["ball", "box1", "table"]),
        "shape": st.sampled_from([*SIZE_RULES, "cone"]),
        "size": st.lists(NUMBER, min_size=0, max_size=4),
        "position": st.lists(st.floats(-2.0, 2.0), min_size=2, max_size=4),
    },
    optional={
        "rpy": st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3),
        "quaternion": st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
    },
)
MESSAGE = re.compile(r"^obstacles\[0\](\.[a-z_]+(\[\d+\])?)* \(line \d+\): .+")


def valid(e: dict[str, Any]) -> bool:
    """The rules of an obstacle entry, written out independently of qpkin."""
    if e["shape"] not in SIZE_RULES or len(e["position"]) != 3:
        return False
    counts, may_be_zero = SIZE_RULES[e["shape"]]
    size = e["size"]
    if len(size) not in counts or not all(math.isfinite(x) for x in size):
        return False
    if any(x < 0 or (x == 0 and i not in may_be_zero) for i, x in enumerate(size)):
        return False
    if "rpy" in e and "quaternion" in e:
        return False
    return "quaternion" not in e or abs(math.sqrt(sum(x * x for x in e["quaternion"])) - 1.0) <= 1e-3


@seed(20261216)
@settings(max_examples=200, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ENTRY)
def test_an_obstacle_entry_loads_exactly_when_valid_or_errors_naming_its_field(e: dict[str, Any]) -> None:
    text = config([e], [{"kind": "collision", "obstacles": [e["name"]]}])
    try:
        cfg = qc.loads(text)
    except qpkin.ConfigError as exc:
        assert not valid(e), exc.problems
        assert exc.problems
        for p in exc.problems:
            assert MESSAGE.match(p), p
        return
    assert valid(e), e
    scene = cfg.build_controller().scene
    assert scene is not None
    o = scene.obstacles[e["name"]]
    if "quaternion" in e:
        w, x, y, z = e["quaternion"]
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
    elif "rpy" in e:
        R = Rotation.from_euler("xyz", e["rpy"]).as_matrix()
    else:
        R = np.eye(3)
    np.testing.assert_allclose(o.pose[:3, :3], R, atol=1e-9)
    np.testing.assert_array_equal(o.pose[:3, 3], e["position"])
    np.testing.assert_array_equal(o.size, e["size"])
