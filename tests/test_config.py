"""YAML task stacks: packaged configs, broken configs, the JSON Schema, round trip, mutations."""

from __future__ import annotations

import copy
import filecmp
import re
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import qpkin
import qpkin.config as qc
from qpkin import limits, tasks
from qpkin.config.yamlio import parse
from qpkin.trajectory import Circle

ROOT = Path(__file__).resolve().parents[1]
BROKEN = Path(__file__).parent / "broken_configs"
MESSAGE = re.compile(r"^\S+( \(line \d+\))?: \S")
EXPECTED_PACKAGED = ("iiwa_nullspace", "panda_circle", "panda_dodge", "panda_pose", "planar3r", "ur5e_square")

# Each deliberately broken file and the fragments its messages must contain (field path and
# line first). One fault per file except several_problems.yaml (three messages).
BROKEN_CASES: dict[str, list[str]] = {
    "misspelt_key.yaml": ["tasks[0].gian (line 8): unknown key 'gian'; did you mean 'gain'?"],
    "wrong_type.yaml": ["tasks[0].gain (line 8): must be a finite number ≥ 0", "got 'fast'"],
    "out_of_range.yaml": ["controller.dt (line 5): input should be greater than 0 (got -0.002)"],
    "unknown_frame.yaml": [
        "tasks[0].frame (line 7): unknown frame 'gripper'",
        "frames: elbow, flange, tcp, link0",
    ],
    "duplicate_task_name.yaml": ["tasks[1].name (line 8): task name 'tcp' is already used by tasks[0]"],
    "unknown_solver.yaml": ["controller.solver (line 5): solver 'gurobi' is not available; installed: "],
    "unknown_task_kind.yaml": ["tasks[0].kind (line 6): unknown kind 'pose'; kinds: frame, position"],
    "unknown_joint.yaml": ["tasks[1].joints[1] (line 10): unknown joint 'joint8'", "joints: joint1, joint2"],
    "missing_tasks.yaml": ["tasks (line 2): required key is missing"],
    "unknown_builtin.yaml": [
        "robot.builtin (line 3): input should be 'panda', 'iiwa14', 'ur5e' or 'planar3r'"
    ],
    "mask_length.yaml": ["tasks[0].mask (line 8): expected 6 booleans (x, y, z, rx, ry, rz), got 3"],
    "mask_axis_name.yaml": ["tasks[0].mask[1] (line 8): unknown axis 'yaw'", "axes: x, y, z"],
    "trajectory_unknown_task.yaml": ["trajectory.task (line 9): unknown task 'tool'; tasks: tcp"],
    "duplicate_key.yaml": ["controller.dt (line 6): duplicate key (first given on line 5)"],
    "yaml_syntax.yaml": ["config (line 6): invalid YAML"],
    "builtin_and_model.yaml": ["robot (line 2): give exactly one of builtin"],
    "missing_model_file.yaml": ["robot.model (line 3): no such model file", "no_such_arm.xml"],
    "per_joint_length.yaml": ["limits[1].a_max (line 11): one a_max per joint: expected 1 or 7 values"],
    "trajectory_kind_mismatch.yaml": ["trajectory.kind (line 10): joint_sine drives a posture task"],
    "plant_timestep.yaml": ["plant.timestep (line 12): 0.01 s is coarser than controller.dt"],
    "q0_out_of_range.yaml": ["robot.q0.joint4 (line 4): 0.5 rad is outside the range of joint4"],
    "velocity_limit_unknown_joint.yaml": ["robot.velocity_limits.joint9 (line 5): unknown joint 'joint9'"],
    "unknown_limit_kind.yaml": ["limits[0].kind (line 9): unknown kind 'joint_jerk'; kinds: joint_position"],
    "nan_gain.yaml": ["tasks[0].gain (line 8): must be a finite number"],
    "empty.yaml": ["config (line 1): the document is empty"],
    "not_a_mapping.yaml": ["config (line 2): expected a mapping with robot and tasks, got a list"],
    "two_rotations.yaml": ["tasks[0].target (line 8): give at most one of quaternion and rpy"],
    "several_problems.yaml": [
        "controller.dt (line 5): input should be greater than 0",
        "controller.integrate_from (line 6): input should be 'measured' or 'reference' (got 'predicted')",
        "tasks[0].priority (line 11): input should be greater than or equal to 0",
    ],
}


# ----------------------------------------------------------------------------- packaged configs


def test_packaged_configs_are_the_expected_ones() -> None:
    assert qc.PACKAGED == EXPECTED_PACKAGED
    assert qc.packaged("panda_circle") == qc.packaged("panda_circle.yaml")
    assert qc.packaged("panda_circle").is_file()
    with pytest.raises(qpkin.ConfigError, match="no packaged configuration 'nope'"):
        qc.packaged("nope")


def test_top_level_configs_is_a_relative_link_to_the_packaged_ones() -> None:
    link = ROOT / "configs"
    assert link.is_symlink()
    assert not Path(link.readlink()).is_absolute()
    assert link.resolve() == (ROOT / "qpkin" / "configs").resolve()
    names = sorted(p.name for p in link.glob("*.yaml"))
    assert names == [f"{n}.yaml" for n in EXPECTED_PACKAGED]
    for n in names:
        assert filecmp.cmp(link / n, qc.packaged(n), shallow=False)


@pytest.mark.parametrize("name", EXPECTED_PACKAGED)
def test_packaged_config_loads_and_builds(name: str) -> None:
    cfg = qc.load(qc.packaged(name))
    assert cfg.source == str(qc.packaged(name))
    assert cfg.hash == qc.config_hash(qc.packaged(name).read_text())
    ctrl = cfg.build_controller()
    assert isinstance(ctrl, qpkin.Controller)
    robot = cfg.build_robot()
    q0 = cfg.initial_q(robot)
    cmd = ctrl.step(q0)
    assert np.all(np.isfinite(cmd.qdot))
    assert cfg.trajectory is not None
    ref = cfg.build_reference(robot, q0)
    assert ref is not None and ref.task == cfg.trajectory.task
    ref.apply(ctrl, 0.5)  # a valid target for the task


@pytest.mark.parametrize("name", EXPECTED_PACKAGED)
def test_packaged_config_is_commented_as_a_tutorial(name: str) -> None:
    text = qc.packaged(name).read_text()
    comments = [ln for ln in text.splitlines() if ln.lstrip().startswith("#") or " # " in ln]
    assert len(comments) >= 10, "each packaged config explains itself"
    assert "qpkin run" in text


def test_load_then_build_is_the_one_way_from_yaml_to_a_controller() -> None:
    ctrl = qc.load(qc.packaged("panda_circle")).build_controller()
    assert set(ctrl.tasks) == {"tcp", "posture"}
    assert ctrl.dt == 0.002
    assert not hasattr(qpkin.Controller, "from_yaml")


def test_default_config_is_the_one_the_issue_describes() -> None:
    cfg = qc.load(qc.packaged("panda_circle"))
    tcp, posture = cfg.tasks
    assert (tcp.kind, tcp.priority, tcp.gain) == ("frame", 0, 25.0)
    assert (posture.kind, posture.priority) == ("posture", 1)
    assert {lim.kind for lim in cfg.limits} >= {"joint_position", "joint_velocity", "joint_acceleration"}
    traj = cfg.trajectory
    assert traj is not None and traj.kind == "circle" and traj.feedforward
    assert traj.radius == 0.1 and 2 * np.pi * traj.radius / traj.period == pytest.approx(0.3, abs=0.01)
    assert cfg.controller.dt == 0.002 and cfg.run.duration == 10.0


# ----------------------------------------------------------------------------- the JSON Schema


def test_json_schema_is_valid_and_every_config_validates_against_it() -> None:
    schema = qc.json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for path in sorted((ROOT / "configs").glob("*.yaml")):
        data = parse(path.read_text()).data
        errors = [e.message for e in validator.iter_errors(data)]
        assert errors == [], f"{path.name}: {errors}"


def test_json_schema_rejects_what_the_loader_rejects() -> None:
    validator = jsonschema.Draft202012Validator(qc.json_schema())
    data = parse(qc.packaged("panda_circle").read_text()).data
    bad = copy.deepcopy(data)
    bad["tasks"][0]["gian"] = 1.0
    assert list(validator.iter_errors(bad))
    bad = copy.deepcopy(data)
    bad["controller"]["dt"] = -1
    assert list(validator.iter_errors(bad))


def test_every_field_has_a_description() -> None:
    schema = qc.json_schema()
    missing = []
    for name, d in schema["$defs"].items():
        for field, prop in d.get("properties", {}).items():
            if "description" not in prop:
                missing.append(f"{name}.{field}")
    assert missing == []


# ----------------------------------------------------------------------------- broken configs


def test_there_are_at_least_twelve_distinct_faults() -> None:
    files = sorted(p.name for p in BROKEN.glob("*.yaml"))
    assert files == sorted(BROKEN_CASES)
    assert len(files) >= 12


@pytest.mark.parametrize("name", sorted(BROKEN_CASES))
def test_broken_config_is_rejected_with_its_message(name: str) -> None:
    with pytest.raises(qpkin.ConfigError) as info:
        qc.load(BROKEN / name)
    problems = info.value.problems
    assert info.value.source == str(BROKEN / name)
    for p in problems:
        assert MESSAGE.match(p), p
        assert "Traceback" not in p
    for fragment in BROKEN_CASES[name]:
        assert any(fragment in p for p in problems), f"{fragment!r} not in {problems}"
    if name == "several_problems.yaml":
        assert len(problems) == 3
    else:
        assert len(problems) == 1, problems


def test_loads_reports_the_string_source_and_resolves_paths_against_base_dir(tmp_path: Path) -> None:
    text = (BROKEN / "missing_model_file.yaml").read_text()
    with pytest.raises(qpkin.ConfigError) as info:
        qc.loads(text, source="inline", base_dir=tmp_path)
    assert info.value.source == "inline"
    assert str(tmp_path / "no_such_arm.xml") in info.value.problems[0]
    model = qpkin.robot.builtin_model_path("planar3r")
    (tmp_path / "no_such_arm.xml").write_text(model.read_text())
    cfg = qc.loads(text.replace("kind: frame", "kind: position"), source="inline", base_dir=tmp_path)
    assert cfg.build_robot().n == 3


def test_an_unreadable_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(qpkin.ConfigError, match="cannot read"):
        qc.load(tmp_path / "absent.yaml")


def test_exponent_without_dot_is_a_float() -> None:
    text = qc.packaged("panda_circle").read_text().replace("damping: 1.0e-6", "damping: 1e-6")
    assert qc.loads(text).controller.damping == 1e-6


# ----------------------------------------------------------------------------- sections


def test_service_section_defaults_and_values() -> None:
    cfg = qc.load(qc.packaged("panda_circle"))
    assert (cfg.service.target_timeout_s, cfg.service.state_timeout_s) == (0.1, 0.1)
    assert cfg.service.telemetry_decimation == 10
    text = qc.packaged("panda_circle").read_text() + (
        "service:\n  target_timeout_s: 0.25\n  state_timeout_s: 0.05\n  telemetry_decimation: 5\n"
    )
    s = qc.loads(text).service
    assert (s.target_timeout_s, s.state_timeout_s, s.telemetry_decimation) == (0.25, 0.05, 5)
    with pytest.raises(qpkin.ConfigError, match=r"service.telemetry_decimation \(line \d+\)"):
        qc.loads(text.replace("telemetry_decimation: 5", "telemetry_decimation: 0"))


def test_config_hash_is_sha256_of_the_text() -> None:
    import hashlib

    assert qc.config_hash("abc") == hashlib.sha256(b"abc").hexdigest()


MINIMAL = """
robot:
  builtin: panda
  q0: {joint1: 0.2}
tasks:
  - name: tcp
    kind: frame
    frame: tcp
    target:
      position: [0.35, 0.05, 0.45]
  - name: hand
    kind: orientation
    frame: flange
    priority: 1
    target: {rpy: [3.14159, 0.0, 0.3]}
  - name: posture
    kind: posture
    priority: 2
    target: {q: {joint7: 0.5}}
"""


def test_initial_targets_fill_what_is_left_out_from_q0() -> None:
    cfg = qc.loads(MINIMAL)
    robot = cfg.build_robot()
    q0 = cfg.initial_q(robot)
    assert q0[0] == 0.2 and np.array_equal(q0[1:], robot.q_home[1:])
    ctrl = cfg.build_controller()
    tcp = ctrl.task("tcp")
    assert isinstance(tcp, tasks.FrameTask) and tcp.target_pose is not None
    np.testing.assert_allclose(tcp.target_pose[:3, 3], [0.35, 0.05, 0.45])
    np.testing.assert_allclose(tcp.target_pose[:3, :3], robot.fk(q0, "tcp")[:3, :3], atol=1e-12)
    posture = ctrl.task("posture")
    assert isinstance(posture, tasks.PostureTask) and posture.target_q is not None
    assert posture.target_q[6] == 0.5 and np.array_equal(posture.target_q[:6], q0[:6])


# ----------------------------------------------------------------------------- round trip


def test_yaml_and_python_controllers_give_the_same_command() -> None:
    """The same controller built from YAML and in Python: equal commands to 1e-12."""
    cfg = qc.load(qc.packaged("panda_circle"))
    from_yaml = cfg.build_controller()
    robot = qpkin.Robot.builtin("panda")
    by_hand = qpkin.Controller(
        robot,
        tasks=[
            tasks.FrameTask("tcp", frame="tcp", gain=25.0, priority=0, error="body"),
            tasks.PostureTask("posture", gain=1.0, priority=1),
        ],
        limits=[
            limits.JointPositionLimit(margin=0.05, gain=0.5),
            limits.JointVelocityLimit(),
            limits.JointAccelerationLimit(20.0),
        ],
        dt=0.002,
        solver="daqp",
        damping=1e-6,
        integrate_from="measured",
    )
    q = robot.q_home.copy()
    circle = Circle.through(robot.fk(q, "tcp"), radius=0.1, period=2.1, axis="z")
    ref = cfg.build_reference(cfg.build_robot(), cfg.initial_q(cfg.build_robot()))
    assert ref is not None
    rng = np.random.default_rng(3)
    for k in range(200):
        t = k * 0.002
        s = circle.sample(t)
        by_hand.set_target("tcp", pose=s.pose, twist=s.twist, twist_frame="world")
        ref.apply(from_yaml, t)
        a, b = from_yaml.step(q), by_hand.step(q)
        np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.q_next, b.q_next, rtol=0, atol=1e-12)
        assert a.status == b.status
        q = a.q_next + rng.normal(0.0, 1e-4, robot.n)  # the same perturbed state for both


def test_round_trip_for_every_packaged_config_at_one_state() -> None:
    """Two independent builds of each config agree exactly (no hidden shared state)."""
    for name in EXPECTED_PACKAGED:
        cfg = qc.load(qc.packaged(name))
        a, b = cfg.build_controller(), cfg.build_controller()
        q = cfg.initial_q(a.robot) + 0.01
        np.testing.assert_allclose(a.step(q).qdot, b.step(q).qdot, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- mutations

_BASE: dict[str, Any] = yaml.safe_load(qc.packaged("panda_pose").read_text())
_BASE["controller"]["damping"] = 1e-6
_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 10),
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from(["", "tcp", "joint3", "elbow", "x", "frame", "posture", "circle", "mujoco", "zz"]),
    st.lists(st.floats(-2, 2, width=32), max_size=8),
    st.lists(st.sampled_from(["x", "y", "z", "rx", True, False]), max_size=7),
    st.dictionaries(st.sampled_from(["joint1", "joint9", "kind", "q"]), st.floats(-3, 3), max_size=2),
)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


_ALL_PATHS = _paths(_BASE)[1:]
_KEYS = [*sorted({p[-1] for p in _ALL_PATHS if isinstance(p[-1], str)}), "kind", "joints", "v_max"]


@st.composite
def mutated(draw: st.DrawFn) -> dict[str, Any]:
    data = copy.deepcopy(_BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(_ALL_PATHS))
        parent: Any = data
        for el in path[:-1]:
            parent = parent[el] if isinstance(parent, (dict, list)) and _has(parent, el) else None
        if not isinstance(parent, (dict, list)) or not _has(parent, path[-1]):
            continue
        action = draw(st.sampled_from(["replace", "delete", "add_key"]))
        if action == "replace":
            parent[path[-1]] = draw(_VALUES)
        elif action == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.sampled_from(_KEYS))] = draw(_VALUES)
    return data


def _has(container: Any, key: Any) -> bool:
    if isinstance(container, dict):
        return key in container
    return isinstance(key, int) and 0 <= key < len(container)


@seed(20261214)
@settings(
    max_examples=150,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(mutated())
def test_mutated_configs_load_or_raise_config_error(data: dict[str, Any]) -> None:
    text = yaml.safe_dump(data, sort_keys=False)
    try:
        cfg = qc.loads(text)
    except qpkin.ConfigError as exc:
        assert exc.problems
        for p in exc.problems:
            assert MESSAGE.match(p), p
        return
    cfg.build_controller().step(cfg.initial_q(cfg.build_robot()))


def test_docs_yaml_mentions_every_key_of_every_model() -> None:
    from pydantic import BaseModel

    from qpkin.config import models

    text = (ROOT / "docs" / "yaml.md").read_text()
    missing = []
    for obj in vars(models).values():
        if isinstance(obj, type) and issubclass(obj, BaseModel) and obj.__module__ == models.__name__:
            missing += [f"{obj.__name__}.{k}" for k in obj.model_fields if f"`{k}`" not in text]
    assert missing == []


def test_docs_yaml_mentions_every_key_of_every_registered_kind() -> None:
    from qpkin.config.kinds import limit_model, task_model

    text = (ROOT / "docs" / "yaml.md").read_text()
    missing = []
    for kind, cls in tasks.KINDS.classes().items():
        if cls.__module__.startswith("qpkin."):
            missing += [f"{kind}.{k}" for k in task_model(cls).model_fields if f"`{k}`" not in text]
            missing += [kind] if f"kind: {kind}`" not in text else []
    for kind, cls in limits.KINDS.classes().items():
        if cls.__module__.startswith("qpkin."):
            missing += [f"{kind}.{k}" for k in limit_model(cls).model_fields if f"`{k}`" not in text]
            missing += [kind] if f"kind: {kind}`" not in text else []
    assert missing == []
