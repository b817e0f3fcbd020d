"""What ``qpkin run`` loads and skips before its first tick (qpkin.run.startup, docs/cli.md).

The run path's import graph is checked on the real command in a fresh interpreter: the
modules it holds at exit are read back, and none of the adapters a run does not use may be
among them (the report process is forked and draws in its own interpreter state).
"""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from qpkin import solvers
from qpkin.run.startup import collector_paused

#: Never imported by the main process of a default `qpkin run` (ideal plant, daqp, a circle).
NOT_ON_THE_RUN_PATH = (
    "matplotlib",  # the report is drawn in the forked process
    "rerun",
    "grpc",
    "ray",
    "google.protobuf",
    "qpkin.service.",  # but the package (a docstring) and its settings: the config's `service:` defaults
    "qpkin.proto",
    "qpkin.view",
    "qpkin.batch",
    "scipy.spatial",  # waypoints only
    "scipy.interpolate",
    "scipy.optimize",
    "osqp",  # only the configured solver's library
    "proxsuite",
    "qpsolvers",
    "quadprog",
    "glfw",  # MuJoCo's OpenGL context
)

_PROBE = """
import atexit, json, sys
modules_file, out = sys.argv[1:3]
atexit.register(lambda: json.dump(sorted(sys.modules), open(modules_file, "w")))
from qpkin.cli import main
sys.argv = ["qpkin", "run", "--duration", "0.05", "--quiet", "--out", out]
main()
"""


def test_the_default_run_imports_only_what_it_uses(tmp_path: Path) -> None:
    mods_file = tmp_path / "modules.json"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, str(mods_file), str(tmp_path / "out")],
        env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    modules = set(json.loads(mods_file.read_text()))
    loaded = sorted(m for m in modules for prefix in NOT_ON_THE_RUN_PATH
                    if m == prefix or m.startswith(prefix if prefix.endswith(".") else prefix + "."))
    assert [m for m in loaded if m != "qpkin.service.settings"] == []
    assert {"mujoco", "numba", "daqp", "pydantic"} <= modules  # it did run the controller
    assert (tmp_path / "out" / "report.png").stat().st_size > 50_000


def test_mujoco_is_imported_without_gl_and_the_environment_restored() -> None:
    code = (
        "import os, sys; from qpkin.run.startup import import_mujoco_headless; "
        "import_mujoco_headless(); "
        "print(int('mujoco' in sys.modules), int('glfw' in sys.modules), os.environ.get('MUJOCO_GL'))"
    )
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    assert out == ["1", "0", "None"]
    # a user's MUJOCO_GL is theirs: nothing done (MuJoCo is imported later, as it says)
    out = subprocess.run([sys.executable, "-c", code], env={**env, "MUJOCO_GL": "disable"},
                         capture_output=True, text=True, timeout=300, check=True).stdout.split()
    assert out == ["0", "0", "disable"]


@pytest.mark.parametrize("enabled_before", [True, False])
def test_collector_paused_freezes_the_start_up_heap(enabled_before: bool) -> None:
    was = gc.isenabled()
    (gc.enable if enabled_before else gc.disable)()
    try:
        frozen_before = gc.get_freeze_count()
        with collector_paused():
            assert not gc.isenabled()
            made = [[i] for i in range(1000)]  # tracked objects made during the start-up
        assert gc.get_freeze_count() >= frozen_before + len(made)
        assert gc.isenabled() is enabled_before
    finally:
        gc.unfreeze()
        (gc.enable if was else gc.disable)()


def test_is_available_agrees_with_available() -> None:
    names = solvers.available()
    assert all(solvers.is_available(n) for n in names)
    for name in ("no_such_solver", "qpsolvers:no_such_solver", "", "qpsolvers:"):
        assert not solvers.is_available(name)
        assert name not in names


BROKEN = Path(__file__).parent / "broken_configs"


def test_on_schema_valid_comes_before_the_checks_against_the_robot() -> None:
    """Called once for a schema-valid file (also one the robot checks then reject), never for
    a file that does not match the schema."""
    from qpkin import ConfigError
    from qpkin import config as qc

    seen: list[object] = []
    cfg = qc.load(qc.packaged("panda_circle"), on_schema_valid=seen.append)
    assert len(seen) == 1 and isinstance(seen[0], qc.QpkinConfig)
    assert seen[0].model_dump() == cfg.model_dump()
    seen.clear()
    with pytest.raises(ConfigError, match="frame"):
        qc.load(BROKEN / "unknown_frame.yaml", on_schema_valid=seen.append)
    assert len(seen) == 1  # schema-valid; the robot has no such frame
    seen.clear()
    with pytest.raises(ConfigError, match="gian"):
        qc.load(BROKEN / "misspelt_key.yaml", on_schema_valid=seen.append)
    assert seen == []


@pytest.mark.parametrize(("duration", "plant"), [(None, None), (0.3, "mujoco")])
def test_run_start_ahead_is_what_the_run_reports(duration: float | None, plant: str | None) -> None:
    from qpkin import config as qc
    from qpkin.run import runner

    cfg = qc.load(qc.packaged("panda_circle"))
    ahead = runner.run_start(cfg, duration, plant)
    seen: list[runner.RunStart] = []
    runner.run(cfg, duration=0.3 if duration is None else duration, plant=plant, on_start=seen.append)
    assert ahead.plant == (plant or "ideal")
    assert ahead.n_ticks == (5000 if duration is None else 150)
    if duration is not None:
        assert seen[0].same_as(ahead)
    else:
        assert not seen[0].same_as(ahead)  # the run was shorter than the file's duration
        assert seen[0].joint_names == ahead.joint_names and seen[0].dt == ahead.dt
