"""Robot.load on files written the way users' robots are: mesh URIs, subsets, defaults, homes.

Each test writes a small URDF/MJCF that has one trait of the files of example-robot-data and
checks the documented behaviour against an independent truth (the same kinematics written
without the trait, a hand-computed pose, or the file's own numbers).
"""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

import qpkin
from qpkin.errors import ModelWarning
from qpkin.robot import HOME_MARGIN, HOME_RANGE_FRACTION, builtin_model_path
from qpkin.urdf import resolve_uri


def write_stl(path: Path) -> Path:
    """A binary STL tetrahedron (4 faces) with unit edges along the axes."""
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], dtype=np.float32)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for a, b, c in faces:
            f.write(struct.pack("<3f", 0, 0, 0) + v[a].tobytes() + v[b].tobytes() + v[c].tobytes() + b"\0\0")
    return path


def two_link(mesh_uri: str = "", extra: str = "", limit2: str = 'lower="-2" upper="2" velocity="1"') -> str:
    """Base → j1 (z, at 0.1 up) → l1 → j2 (z, 0.3 along x) → l2 → fixed tool (0.2 along x)."""
    coll = f'<collision><geometry><mesh filename="{mesh_uri}"/></geometry></collision>' if mesh_uri else ""
    return f"""<?xml version="1.0"?>
<robot name="two">
  {extra}
  <link name="base"/>
  <link name="l1">{coll}<visual><geometry><mesh filename="package://nowhere/v.dae"/></geometry></visual></link>
  <link name="l2"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="0.7" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/>
    <axis xyz="0 0 1"/><limit {limit2} effort="1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l2"/><child link="tool"/><origin xyz="0.2 0 0"/>
    <limit velocity="3.0" effort="1"/></joint>
</robot>
"""


def tool_position(q1: float, q2: float) -> np.ndarray:
    """Hand-computed tool origin of :func:`two_link` (m)."""
    return np.array([0.3 * np.cos(q1) + 0.2 * np.cos(q1 + q2), 0.3 * np.sin(q1) + 0.2 * np.sin(q1 + q2), 0.1])


def load_quiet(path: Path, **kw: object) -> qpkin.Robot:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning expected
        return qpkin.Robot.load(path, **kw)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------ meshes


@pytest.mark.parametrize("how", ["ancestor", "package_dirs", "ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH"])
def test_package_uri_is_resolved(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, how: str) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    kw: dict[str, object] = {}
    if how == "ancestor":
        write_stl(tmp_path / "src" / "mypkg" / "meshes" / "l1.stl")
        urdf = tmp_path / "src" / "mypkg" / "urdf" / "two.urdf"
    elif how == "AMENT_PREFIX_PATH":
        write_stl(tmp_path / "install" / "share" / "mypkg" / "meshes" / "l1.stl")
        monkeypatch.setenv("AMENT_PREFIX_PATH", f"/nonexistent:{tmp_path / 'install'}")
        urdf = tmp_path / "elsewhere" / "two.urdf"
    else:
        write_stl(tmp_path / "src" / "mypkg" / "meshes" / "l1.stl")
        urdf = tmp_path / "elsewhere" / "two.urdf"
        if how == "package_dirs":
            kw["package_dirs"] = [tmp_path / "src"]
        else:
            monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "src"))
    urdf.parent.mkdir(parents=True, exist_ok=True)
    urdf.write_text(two_link("package://mypkg/meshes/l1.stl"))
    robot = load_quiet(urdf, **kw)
    assert robot.dropped_meshes == ()
    geoms = robot.collision_geoms["l1"]
    assert len(geoms) == 1
    assert int(robot.model.geom_type[geoms[0]]) == int(mujoco.mjtGeom.mjGEOM_MESH)
    assert robot.model.mesh_vertnum[0] == 4  # the tetrahedron, read from that file


def test_package_dirs_come_before_the_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    a = write_stl(tmp_path / "a" / "mypkg" / "m.stl")
    b = write_stl(tmp_path / "b" / "mypkg" / "m.stl")
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "b"))
    assert resolve_uri("package://mypkg/m.stl", tmp_path, [tmp_path / "a"]) == a.resolve()
    assert resolve_uri("package://mypkg/m.stl", tmp_path, []) == b.resolve()
    # three slashes (as some exporters write), file:// and a relative path
    assert resolve_uri("package:///mypkg/m.stl", tmp_path, [tmp_path / "a"]) == a.resolve()
    assert resolve_uri(f"file://{a}", tmp_path) == a.resolve()
    assert resolve_uri("a/mypkg/m.stl", tmp_path) == a.resolve()
    assert resolve_uri("package://other/m.stl", tmp_path, [tmp_path / "a"]) is None


def test_relative_mesh_path_is_read_from_the_urdf_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_stl(tmp_path / "robot" / "meshes" / "l1.stl")
    urdf = tmp_path / "robot" / "urdf" / "two.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(two_link("../meshes/l1.stl"))
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")  # not the URDF's folder
    robot = load_quiet(urdf)
    assert len(robot.collision_geoms["l1"]) == 1


def test_missing_mesh_is_dropped_with_one_warning_naming_files_and_links(tmp_path: Path) -> None:
    text = two_link("package://mypkg/meshes/gone.stl").replace(
        '<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>',
        '<collision><geometry><mesh filename="meshes/also_gone.stl"/></geometry></collision>',
    )
    path = tmp_path / "two.urdf"
    path.write_text(text)
    with pytest.warns(ModelWarning) as record:
        robot = qpkin.Robot.load(path)
    assert len(record) == 1
    msg = str(record[0].message)
    for needle in ("gone.stl", "link l1", "also_gone.stl", "link l2"):
        assert needle in msg
    assert {(d.uri, d.link, d.reason) for d in robot.dropped_meshes} == {
        ("package://mypkg/meshes/gone.stl", "l1", "not found"),
        ("meshes/also_gone.stl", "l2", "not found"),
    }
    # the kinematics are all there
    np.testing.assert_allclose(robot.fk([0.4, -0.3], "tool")[:3, 3], tool_position(0.4, -0.3), atol=1e-12)


def test_collision_geometry_is_kept_and_visuals_are_not_loaded(tmp_path: Path) -> None:
    write_stl(tmp_path / "l1.stl")
    path = tmp_path / "two.urdf"
    path.write_text(two_link("l1.stl"))  # l1: a mesh collision + a visual .dae that does not exist
    robot = load_quiet(path)
    assert set(robot.collision_geoms) == {"l1", "l2"}
    assert robot.model.ngeom == 2  # the two collisions; no visual
    box = robot.collision_geoms["l2"][0]
    assert int(robot.model.geom_type[box]) == int(mujoco.mjtGeom.mjGEOM_BOX)
    np.testing.assert_allclose(robot.model.geom_size[box], [0.05, 0.05, 0.05])


def test_unsupported_mesh_format_is_dropped_with_its_reason(tmp_path: Path) -> None:
    (tmp_path / "l1.dae").write_text("<COLLADA/>")
    path = tmp_path / "two.urdf"
    path.write_text(two_link("l1.dae"))
    with pytest.warns(ModelWarning, match=r"l1\.dae \(link l1\): unsupported format \.dae"):
        robot = qpkin.Robot.load(path)
    assert "l1" not in robot.collision_geoms


def test_mesh_mujoco_cannot_compile_is_dropped(tmp_path: Path) -> None:
    """A degenerate mesh (all vertices on a line: no volume, no hull) does not shut out the file."""
    p = tmp_path / "flat.stl"
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0]], dtype=np.float32)
    with p.open("wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", 1))
        f.write(struct.pack("<3f", 0, 0, 0) + v.tobytes() + b"\0\0")
    path = tmp_path / "two.urdf"
    path.write_text(two_link("flat.stl"))
    with pytest.warns(ModelWarning, match="MuJoCo could not compile it"):
        robot = qpkin.Robot.load(path)
    assert robot.n == 2


# ------------------------------------------------------------------------ joints and limits


def test_joint_subset_ignores_other_joints_limits() -> None:
    """Was: UnknownFrame 'joint7' on qpkin's own panda.urdf (its other joints carry velocity limits)."""
    robot = load_quiet(builtin_model_path("panda", "urdf"), joints=["joint1", "joint2", "joint4"])
    assert robot.joint_names == ("joint1", "joint2", "joint4")
    np.testing.assert_allclose(robot.v_max, [2.175, 2.175, 2.175])


def test_limit_on_a_fixed_joint_is_ignored(tmp_path: Path) -> None:
    path = tmp_path / "two.urdf"
    path.write_text(two_link())  # tool_joint (fixed) carries <limit velocity="3.0">
    robot = load_quiet(path, joints=["j2"])
    assert robot.joint_names == ("j2",)
    np.testing.assert_allclose(robot.v_max, [1.0])


def test_velocity_zero_means_not_given_and_the_warning_names_the_joint(tmp_path: Path) -> None:
    path = tmp_path / "two.urdf"
    path.write_text(two_link(limit2='lower="-2" upper="2" velocity="0"'))
    with pytest.warns(ModelWarning, match=r"j2: URDF <limit velocity=\"0\"> means \"not given\""):
        robot = qpkin.Robot.load(path, default_v_max=1.5)
    np.testing.assert_allclose(robot.v_max, [0.7, 1.5])
    assert 'velocity="0"' in {j.name: j for j in robot.summary().joints}["j2"].v_source
    # given by the caller: no warning
    load_quiet(path, velocity_limits={"j2": 0.9})


def test_no_inertia_check_for_a_kinematic_model(tmp_path: Path) -> None:
    bad = '<inertial><mass value="0"/><inertia ixx="1" iyy="1" izz="10" ixy="0" ixz="0" iyz="0"/></inertial>'
    text = two_link().replace('<link name="l2">', f'<link name="l2">{bad}')
    path = tmp_path / "two.urdf"
    path.write_text(text)
    raw = text.replace(
        '<robot name="two">', '<robot name="two"><mujoco><compiler fusestatic="false"/></mujoco>'
    )
    with pytest.raises(ValueError, match="inertia"):
        mujoco.MjModel.from_xml_string(raw)  # MuJoCo alone refuses it
    robot = load_quiet(path)
    np.testing.assert_allclose(robot.fk([0.2, 0.5], "tool")[:3, 3], tool_position(0.2, 0.5), atol=1e-12)


@pytest.mark.parametrize(
    "block",
    [
        "<!-- settings for <mujoco> live elsewhere -->",
        '<mujoco><compiler fusestatic="true" meshdir="nowhere/"/><option timestep="0.01"/></mujoco>',
    ],
)
def test_compiler_settings_are_merged_into_the_files_own_block(tmp_path: Path, block: str) -> None:
    """Was: any '<mujoco' text (a comment too) made qpkin skip its settings: 'tool' vanished."""
    path = tmp_path / "two.urdf"
    path.write_text(two_link(extra=block))
    robot = load_quiet(path)
    assert "tool" in robot.frames
    np.testing.assert_allclose(robot.fk([0.1, 0.2], "tool")[:3, 3], tool_position(0.1, 0.2), atol=1e-12)
    if "option" in block:
        assert robot.model.opt.timestep == pytest.approx(0.01)  # the file's own settings are kept


def test_continuous_joint_has_no_runtime_warning(tmp_path: Path) -> None:
    """Was: RuntimeWarning 'invalid value encountered in add' (the home of an unlimited joint)."""
    text = two_link().replace('type="revolute"><parent link="l1"/>', 'type="continuous"><parent link="l1"/>')
    path = tmp_path / "two.urdf"
    path.write_text(text)
    robot = load_quiet(path)  # warnings are errors here
    assert robot.q_min[1] == -np.inf and robot.q_max[1] == np.inf
    assert robot.q_home[1] == 0.0


# ------------------------------------------------------------------------- refusals, homes


@pytest.mark.parametrize(
    ("text", "suffix", "needle"),
    [
        ('<robot name="empty"/>', ".urdf", "the model is empty"),
        ("<mujoco/>", ".xml", "the model is empty"),
        (
            '<robot name="f"><link name="a"/><link name="b"/><joint name="j" type="fixed">'
            '<parent link="a"/><child link="b"/></joint></robot>',
            ".urdf",
            "no independent hinge or slide joint",
        ),
        (
            '<mujoco><worldbody><body><freejoint/><geom size="0.1"/></body></worldbody></mujoco>',
            ".xml",
            "no independent hinge or slide joint",
        ),
    ],
)
def test_model_without_a_controllable_joint_is_refused(
    tmp_path: Path, text: str, suffix: str, needle: str
) -> None:
    path = tmp_path / f"m{suffix}"
    path.write_text(text)
    with pytest.raises(qpkin.InvalidInput, match=needle) as info:
        qpkin.Robot.load(path)
    assert info.value.field == "path"


def test_empty_joint_list_is_refused() -> None:
    with pytest.raises(qpkin.InvalidInput) as info:
        qpkin.Robot.builtin("panda", joints=[])
    assert info.value.field == "joints"


def test_default_home_is_zero_clipped_off_the_limits(tmp_path: Path) -> None:
    # j1 in [-1, 1] (0 inside), j2 in [0.5, 2] (0 outside), j3 in [0, 0.04] (0 on a limit)
    text = two_link(limit2='lower="0.5" upper="2" velocity="1"').replace(
        '<joint name="tool_joint" type="fixed"><parent link="l2"/><child link="tool"/>',
        '<link name="l3"/><joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>'
        '<axis xyz="1 0 0"/><limit lower="0" upper="0.04" velocity="0.1" effort="1"/></joint>'
        '<joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/>',
    )
    path = tmp_path / "three.urdf"
    path.write_text(text)
    robot = load_quiet(path)
    expected = [0.0, 0.5 + HOME_MARGIN, min(HOME_MARGIN, HOME_RANGE_FRACTION * 0.04)]
    np.testing.assert_allclose(robot.q_home, expected, atol=1e-15)
    wide = load_quiet(path, home_margin=0.2)
    np.testing.assert_allclose(
        wide.q_home, [0.0, 0.5 + 0.1 * 1.5, 0.004], atol=1e-15
    )  # capped by 10 % of the range


def test_home_as_mapping_or_vector(tmp_path: Path) -> None:
    path = tmp_path / "two.urdf"
    path.write_text(two_link())
    robot = load_quiet(path, home={"j2": 0.5})
    np.testing.assert_array_equal(robot.q_home, [0.0, 0.5])
    robot = load_quiet(path, home=[0.25, -0.5])
    np.testing.assert_array_equal(robot.q_home, [0.25, -0.5])
    with pytest.raises(qpkin.InvalidInput, match=r"j1 = 1\.5 not in \[-1, 1\]") as info:
        qpkin.Robot.load(path, home={"j1": 1.5})
    assert info.value.field == "home"
    with pytest.raises(qpkin.UnknownFrame, match="unknown joint 'j9'"):
        qpkin.Robot.load(path, home={"j9": 0.0})
    with pytest.raises(qpkin.InvalidInput, match="expected shape"):
        qpkin.Robot.load(path, home=[0.0])


def test_builtin_keyframe_home_is_kept() -> None:
    model = mujoco.MjModel.from_xml_path(str(builtin_model_path("panda")))
    robot = qpkin.Robot.builtin("panda")
    np.testing.assert_array_equal(robot.q_home, model.key_qpos[0][:7])


# -------------------------------------------------------------------------- floating roots

_ARM = """
<body name="link1" pos="0 0 0.1"><joint name="j1" axis="0 0 1"/><geom size="0.02"/>
  <body name="link2" pos="0.3 0 0"><joint name="j2" axis="0 1 0"/><geom size="0.02"/>
    <site name="tip" pos="0.2 0 0"/></body></body>"""


def test_floating_root_stays_at_its_reference_pose(tmp_path: Path) -> None:
    """A free joint at the root is not controlled: the base sits at its qpos0 pose, as if welded."""
    pose = 'pos="0.5 -0.2 0.3" quat="0.9238795 0 0.3826834 0"'
    floating = tmp_path / "floating.xml"
    floating.write_text(
        f'<mujoco><worldbody><body name="base" {pose}><freejoint name="root"/><geom size="0.1"/>{_ARM}'
        "</body></worldbody></mujoco>"
    )
    welded = tmp_path / "welded.xml"
    welded.write_text(
        f'<mujoco><worldbody><body name="base" {pose}><geom size="0.1"/>{_ARM}</body></worldbody></mujoco>'
    )
    a, b = load_quiet(floating), load_quiet(welded)
    assert a.joint_names == b.joint_names == ("j1", "j2")
    assert "root (free)" in a.summary().held_multi_dof
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-1, 1, 2)
        np.testing.assert_allclose(a.fk(q, "tip"), b.fk(q, "tip"), atol=1e-15)
        np.testing.assert_allclose(a.jacobian(q, "tip", "body"), b.jacobian(q, "tip", "body"), atol=1e-15)
        np.testing.assert_array_equal(a.data.qpos[:7], a.model.qpos0[:7])  # the base never moved


def test_urdf_floating_joint_is_held_at_its_reference_pose(tmp_path: Path) -> None:
    text = two_link().replace(
        '<link name="base"/>',
        '<link name="world"/><link name="base"/><joint name="root" type="floating">'
        '<parent link="world"/><child link="base"/></joint>',
    )
    path = tmp_path / "floating.urdf"
    path.write_text(text)
    robot = load_quiet(path)
    assert robot.joint_names == ("j1", "j2")
    assert any("floating joint 'root'" in n for n in robot.summary().notes)
    np.testing.assert_allclose(robot.fk([0.3, 0.4], "tool")[:3, 3], tool_position(0.3, 0.4), atol=1e-12)


# ---------------------------------------------------------------------------------- chains


def test_chain_and_subset(tmp_path: Path) -> None:
    path = tmp_path / "two.urdf"
    path.write_text(two_link())
    robot = load_quiet(path)
    assert robot.chain("tool") == ("j1", "j2")
    assert robot.chain("l1") == ("j1",)
    sub = robot.subset(["j2"])
    assert sub.model is robot.model and sub.data is not robot.data
    np.testing.assert_allclose(sub.v_max, [1.0])
    np.testing.assert_allclose(sub.fk([0.3], "tool")[:3, 3], tool_position(0.0, 0.3), atol=1e-12)
