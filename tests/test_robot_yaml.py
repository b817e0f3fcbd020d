"""The robot section of YAML: package_dirs, home and joint subsets reach Robot.load; errors name the field."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import qpkin
import qpkin.config as qc

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import robot_models as rm  # noqa: E402
from tests.test_robot_loading import tool_position, two_link, write_stl  # noqa: E402


def _config(robot: str) -> str:
    return f"""
robot:
{robot}
tasks:
  - {{name: tcp, kind: position, frame: tool, mask: [x, y]}}
limits:
  - {{kind: joint_position, margin: 0.1}}
"""


@pytest.fixture
def urdf(tmp_path: Path) -> Path:
    write_stl(tmp_path / "pkgs" / "mypkg" / "l1.stl")
    path = tmp_path / "robot" / "two.urdf"
    path.parent.mkdir()
    path.write_text(two_link("package://mypkg/l1.stl", limit2='lower="0.5" upper="2" velocity="1"'))
    return path


def test_package_dirs_and_home_from_yaml(tmp_path: Path, urdf: Path) -> None:
    cfg = qc.loads(
        _config("  model: robot/two.urdf\n  package_dirs: [pkgs]\n  home: {j1: 0.3}"), base_dir=tmp_path
    )
    robot = cfg.build_robot()
    assert robot.dropped_meshes == () and len(robot.collision_geoms["l1"]) == 1
    # j1 as given; j2 by default: 0 clipped into [0.5, 2], moved off the limit by the
    # joint_position margin (0.1 > the 0.05 default)
    np.testing.assert_allclose(robot.q_home, [0.3, 0.6], atol=1e-15)
    np.testing.assert_allclose(cfg.initial_q(robot), robot.q_home)  # robot.q0 defaults to home
    cmd = cfg.build_controller(robot).step(cfg.initial_q(robot))
    assert cmd.status is not qpkin.Status.FALLBACK
    np.testing.assert_allclose(robot.fk(robot.q_home, "tool")[:3, 3], tool_position(0.3, 0.6), atol=1e-12)


def test_home_as_list_and_joint_subset(tmp_path: Path, urdf: Path) -> None:
    cfg = qc.loads(
        _config("  model: robot/two.urdf\n  package_dirs: [pkgs]\n  joints: [j2]\n  home: [1.0]"),
        base_dir=tmp_path,
    )
    robot = cfg.build_robot()
    assert robot.joint_names == ("j2",)
    np.testing.assert_array_equal(robot.q_home, [1.0])


@pytest.mark.parametrize(
    ("robot", "field", "needle"),
    [
        ("  model: robot/two.urdf\n  home: {j1: 1.5}", "robot.home", "j1 = 1.5 not in [-1, 1]"),
        ("  model: robot/two.urdf\n  home: {j7: 0.0}", "robot.home.j7", "unknown joint"),
        ("  model: robot/two.urdf\n  home: [0.0]", "robot.home", "expected 2 values"),
        ("  model: robot/two.urdf\n  package_dirs: [1]", "robot.package_dirs[0]", ""),
        ("  model: robot/two.urdf\n  homes: [0.0]", "robot.homes", ""),
    ],
)
def test_robot_section_errors_name_the_field(
    tmp_path: Path, urdf: Path, robot: str, field: str, needle: str
) -> None:
    with pytest.raises(qpkin.ConfigError) as info:
        qc.loads(_config(robot), base_dir=tmp_path)
    text = "\n".join(info.value.problems)
    assert field in text and needle in text, text


def test_follower_in_yaml_joints_is_an_error_naming_the_field(tmp_path: Path) -> None:
    d = rm.robots_dir()
    assert d is not None
    text = f"""
robot:
  model: {d / "panda_description/urdf/panda.urdf"}
  joints: [panda_joint1, panda_finger_joint2]
tasks:
  - {{name: p, kind: posture}}
"""
    with pytest.raises(qpkin.ConfigError) as info:
        qc.loads(text, base_dir=tmp_path)
    problems = "\n".join(info.value.problems)
    assert "robot.joints[1]" in problems and "follows 'panda_finger_joint1'" in problems, problems
