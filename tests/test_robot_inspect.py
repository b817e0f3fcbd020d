"""``qpkin robots --inspect PATH [--joints …] [--package-dir …]``: what qpkin understood of a file."""

from __future__ import annotations

import sys
from pathlib import Path

from typer.testing import CliRunner

from qpkin import cli

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import robot_models as rm  # noqa: E402
from tests.test_robot_loading import two_link, write_stl  # noqa: E402

CLI = CliRunner()
WIDE = {"COLUMNS": "250"}


def _panda() -> Path:
    d = rm.robots_dir()
    assert d is not None, "example-robot-data (test extra) is not installed"
    return d / "panda_description/urdf/panda.urdf"


def test_inspect_shows_joints_sources_couplings_frames_and_collision_geoms() -> None:
    res = CLI.invoke(cli.app, ["robots", "--inspect", str(_panda())], env=WIDE)
    assert res.exit_code == 0, res.output
    out = res.output
    assert "8 controlled joints, 1 couplings" in out
    assert "URDF <limit velocity>" in out
    assert "panda_finger_joint2 = 1·panda_finger_joint1 + 0" in out
    assert "│ follower " in out
    assert "panda_hand_tcp" in out  # a fixed-link frame
    assert "panda_leftfinger  │ box, box, box, box" in out  # collision geoms of that link


def test_inspect_with_joints_marks_the_others_held() -> None:
    res = CLI.invoke(
        cli.app, ["robots", "--inspect", str(_panda()), "--joints", "panda_joint1,panda_joint2"], env=WIDE
    )
    assert res.exit_code == 0, res.output
    assert "2 controlled joints" in res.output
    assert "panda_joint3        │ hinge │ held" in res.output


def test_inspect_lists_meshes_left_out_and_finds_package_dirs(tmp_path: Path) -> None:
    path = tmp_path / "two.urdf"
    path.write_text(two_link("package://mypkg/l1.stl"))
    res = CLI.invoke(cli.app, ["robots", "--inspect", str(path)], env=WIDE)
    assert res.exit_code == 0, res.output
    assert "Meshes left out (1)" in res.output and "package://mypkg/l1.stl" in res.output
    assert "not found" in res.output
    write_stl(tmp_path / "pkgs" / "mypkg" / "l1.stl")
    res = CLI.invoke(
        cli.app, ["robots", "--inspect", str(path), "--package-dir", str(tmp_path / "pkgs")], env=WIDE
    )
    assert res.exit_code == 0, res.output
    assert "Meshes left out" not in res.output
    assert "mesh l1" in res.output


def test_inspect_refusals_exit_2_with_the_reason(tmp_path: Path) -> None:
    empty = tmp_path / "empty.urdf"
    empty.write_text('<robot name="e"/>')
    res = CLI.invoke(cli.app, ["robots", "--inspect", str(empty)], env=WIDE)
    assert res.exit_code == 2
    assert "the model is empty" in res.output
    res = CLI.invoke(
        cli.app, ["robots", "--inspect", str(_panda()), "--joints", "panda_finger_joint2"], env=WIDE
    )
    assert res.exit_code == 2
    assert "'panda_finger_joint2' is a follower" in res.output
    res = CLI.invoke(cli.app, ["robots", "--joints", "a"], env=WIDE)
    assert res.exit_code == 2
