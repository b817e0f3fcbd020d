"""Smoke tests: every example runs headless in seconds and prints its key line."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

# example -> a line (regex) its output must contain
KEY_LINES = {
    "redundant_nullspace.py": r"^tcp drift: [0-9.e+-]+ µm$",
    "moving_target_feedforward.py": r"^feedforward reduces the error \d+x$",
    "rrmc_drift.py": r"^open-loop drift after 5 revolutions: [0-9.]+ mm; closed loop: [0-9.]+ mm$",
    "position_only_robot.py": r"^integrate_from=reference: tcp RMS +[0-9.]+ mm",
    "strict_vs_weighted.py": r"^strict \(tcp level 0, posture level 1\): tcp +[0-9.]+ mm",
    "unreachable_target.py": r"^after \(defaults\): max \|qdot\| over the last 2 s [0-9.e+-]+ rad/s",
    "collision_elbow.py": r"^iiwa14: smallest ball-arm distance [0-9.]+ mm \(d_safe 10 mm\), largest tcp",
    "camera_look_at.py": r"^with feedforward: +max [0-9.]+ mrad",
}


def _run(name: str, *args: str) -> str:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    env.pop("DISPLAY", None)
    with tempfile.TemporaryDirectory() as cwd:  # examples that write files write them there
        proc = subprocess.run(
            [sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True, env=env,
            timeout=120, cwd=cwd,
        )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_the_five_examples_of_the_issue_exist() -> None:
    assert set(KEY_LINES) <= {p.name for p in EXAMPLES.glob("*.py")}


@pytest.mark.parametrize("name", sorted(KEY_LINES))
def test_example_runs_and_prints_its_key_line(name: str) -> None:
    out = _run(name)
    assert re.search(KEY_LINES[name], out, re.MULTILINE), out


def _number(out: str, pattern: str) -> float:
    m = re.search(pattern, out, re.MULTILINE)
    assert m, out
    return float(m.group(1))


def test_the_examples_show_what_they_claim() -> None:
    out = _run("moving_target_feedforward.py")
    with_ff = _number(out, r"^with feedforward: +RMS +([0-9.]+) mm")
    without = _number(out, r"^without feedforward: +RMS +([0-9.]+) mm")
    assert with_ff < 0.1 < 10.0 < without  # about v/K = 12 mm without

    out = _run("rrmc_drift.py")
    assert (
        _number(out, r"closed loop: ([0-9.]+) mm")
        < 1.0
        < _number(out, r"drift after 5 revolutions: ([0-9.]+)")
    )

    out = _run("strict_vs_weighted.py")
    assert _number(out, r"^strict .*: tcp +([0-9.]+) mm") < 1e-3
    assert _number(out, r"^weighted, one level, posture weight 1 +: tcp +([0-9.]+) mm") > 10.0

    out = _run("position_only_robot.py")
    ref = _number(out, r"^integrate_from=reference: tcp RMS +([0-9.]+) mm")
    meas = _number(out, r"^integrate_from=measured: +tcp RMS +([0-9.]+) mm")
    assert ref < 1.0 and meas > 10 * ref


def test_unreachable_target_example_shows_the_arm_at_rest(tmp_path: Path) -> None:
    png = tmp_path / "plot.png"
    out = _run("unreachable_target.py", "--out", str(png))
    before = _number(out, r"^before \(round-1 options\): max \|qdot\| over the last 2 s ([0-9.e+-]+) rad/s")
    after = _number(out, r"^after \(defaults\): max \|qdot\| over the last 2 s ([0-9.e+-]+) rad/s")
    assert before > 1.0 and after < 1e-2, out
    assert "stalled {'tcp': 'unreachable'}" in out
    assert png.stat().st_size > 10_000


def test_collision_elbow_example_dodges_with_the_tool_held(tmp_path: Path) -> None:
    """Both arms: the distance holds d_safe, the tcp stays within 1 mm, the elbow moves."""
    png = tmp_path / "plot.png"
    out = _run("collision_elbow.py", "--out", str(png))
    for name in ("panda", "iiwa14"):
        assert _number(out, rf"^{name}: smallest ball-arm distance ([0-9.]+) mm") >= 10.0 - 0.1
        assert _number(out, rf"^{name}: .*largest tcp error ([0-9.]+) mm") < 1.0
        assert _number(out, rf"^{name}: .*elbow moved up to ([0-9.]+) mm") > 20.0
    assert png.stat().st_size > 10_000


def test_camera_look_at_example_keeps_the_point_in_view(tmp_path: Path) -> None:
    """The pointing error after 1 s stays below 2 mrad with feedforward and is ≥ 50× larger
    without; the null space moves the camera (≥ 0.1 m) and rolls it (≥ 1 rad)."""
    png = tmp_path / "plot.png"
    out = _run("camera_look_at.py", "--out", str(png))
    with_ff = _number(out, r"^with feedforward: +max ([0-9.]+) mrad")
    without = _number(out, r"^without feedforward: +max ([0-9.]+) mrad")
    assert with_ff < 2.0 and without > 50 * with_ff, out
    m = re.search(r"^null space: camera origin moved over ([0-9.]+) x ([0-9.]+) x ([0-9.]+) m, "
                  r"roll range ([0-9.]+) rad", out, re.MULTILINE)
    assert m, out
    assert max(float(m.group(i)) for i in (1, 2, 3)) >= 0.1 and float(m.group(4)) >= 1.0, out
    assert png.stat().st_size > 10_000
