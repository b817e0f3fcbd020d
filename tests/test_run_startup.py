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
