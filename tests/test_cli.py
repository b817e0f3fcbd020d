"""The qpkin command line: run, validate, schema, solvers, robots, serve, health; exit codes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
from typer.testing import CliRunner

import qpkin.config as qc
from qpkin import cli
from qpkin.errors import QpkinError
from qpkin.run import runner

ROOT = Path(__file__).resolve().parents[1]
BROKEN = Path(__file__).parent / "broken_configs"
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
QPKIN = [sys.executable, "-m", "qpkin.cli"]
CLI = CliRunner()


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


# ----------------------------------------------------------------------------- validate


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_validate_passes_for_every_config(path: Path) -> None:
    res = CLI.invoke(cli.app, ["validate", str(path)])
    assert res.exit_code == 0, res.output
    assert f"ok {path}" in res.output


@pytest.mark.parametrize("path", sorted(BROKEN.glob("*.yaml")), ids=lambda p: p.name)
def test_validate_rejects_every_broken_config_with_exit_2(path: Path) -> None:
    res = CLI.invoke(cli.app, ["validate", str(path)])
    assert res.exit_code == cli.EXIT_INVALID, res.output
    assert isinstance(res.exception, SystemExit)
    assert "invalid configuration" in res.stderr
    assert "Traceback" not in res.output


def test_validate_the_broken_folder_in_a_real_process() -> None:
    """One real process over all broken files: exit 2, one block per file, no traceback."""
    files = sorted(BROKEN.glob("*.yaml"))
    proc = subprocess.run(
        [*QPKIN, "validate", *map(str, files)], capture_output=True, text=True, env=_env(), timeout=120
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr + proc.stdout
    assert proc.stderr.count("invalid configuration") == len(files)
    assert "tasks[0].gian (line 8): unknown key 'gian'; did you mean 'gain'?" in proc.stderr


def test_validate_accepts_a_packaged_name() -> None:
    res = CLI.invoke(cli.app, ["validate", "panda_circle"])
    assert res.exit_code == 0 and "panda_circle.yaml" in res.output


# ----------------------------------------------------------------------------- run


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_run_every_config_for_two_seconds(path: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = CLI.invoke(cli.app, ["run", str(path), "--duration", "2", "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    for name in ("report.png", "metrics.json", "trajectory.csv"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["ticks"] == 1000 and metrics["run"]["failure"] is None
    assert "Task error" in res.output and "QP solve p50 / p99" in res.output


def test_run_without_arguments_uses_the_default_and_is_fast(tmp_path: Path) -> None:
    """`qpkin run` on a fresh directory: the default config, < 60 s, < 1 mm RMS, three files."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*QPKIN, "run"], cwd=tmp_path, capture_output=True, text=True, env=_env(), timeout=120
    )
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    assert wall < 60.0
    out = tmp_path / "qpkin-run"
    for name in ("report.png", "metrics.json", "trajectory.csv"):
        assert (out / name).is_file(), name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["config"]["name"] == "panda_circle"
    assert metrics["run"]["duration_s"] == 10.0
    assert metrics["tasks"]["tcp"]["position_rms_mm"] < 1.0
    row = next(ln for ln in proc.stdout.splitlines() if "tcp" in ln and "position" in ln)
    assert float(row.split("│")[4]) < 1.0  # the table shows the same number


def test_ctrl_c_writes_what_was_computed(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*QPKIN, "run", "--duration", "120", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    assert proc.stdout is not None
    first = proc.stdout.readline()  # printed once the config is loaded, before the first tick
    assert first.startswith("qpkin run")
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    try:
        _stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == cli.EXIT_INTERRUPTED, stderr
    assert "Traceback" not in stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["interrupted"] is True
    assert 0 < metrics["run"]["ticks"] < 60_000
    assert (out / "report.png").is_file() and (out / "trajectory.csv").is_file()


def test_run_with_an_invalid_config_exits_2(tmp_path: Path) -> None:
    res = CLI.invoke(cli.app, ["run", str(BROKEN / "unknown_frame.yaml"), "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "tasks[0].frame (line 7): unknown frame 'gripper'" in res.stderr
    assert not (tmp_path / "metrics.json").exists()


@pytest.mark.parametrize(
    "args", [["--plant", "teleport"], ["--duration", "-1"], ["--duration", "abc"], ["--bogus"]]
)
def test_run_usage_errors_exit_2(args: list[str]) -> None:
    res = CLI.invoke(cli.app, ["run", *args])
    assert res.exit_code == 2


def test_a_failed_run_exits_1_and_still_writes(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    class Failing:
        def __init__(self, q0: object) -> None:
            import numpy as np

            self.q = np.asarray(q0, dtype=float)
            self.qdot = np.zeros_like(self.q)

        def apply(self, qdot_cmd: object, q_cmd: object, dt: float) -> None:
            raise QpkinError("MuJoCo simulation became unstable")

    monkeypatch.setattr(runner, "build_plant", lambda cfg, spec, q0: Failing(q0))
    res = CLI.invoke(cli.app, ["run", "--duration", "0.1", "--out", str(tmp_path), "-q"])
    assert res.exit_code == cli.EXIT_FAILED
    assert "run failed" in res.output and "unstable" in res.output
    assert json.loads((tmp_path / "metrics.json").read_text())["run"]["failure"]


# ----------------------------------------------------------------------------- schema, lists


def test_schema_prints_the_json_schema() -> None:
    res = CLI.invoke(cli.app, ["schema"])
    assert res.exit_code == 0
    assert json.loads(res.stdout) == json.loads(json.dumps(qc.json_schema()))


def test_solvers_lists_the_installed_backends() -> None:
    from qpkin.solvers import DEFAULT, available

    res = CLI.invoke(cli.app, ["solvers"])
    assert res.exit_code == 0
    for name in available():
        assert name in res.output
    assert f"{DEFAULT}  (default)" in res.output


def test_robots_lists_builtins_with_dof_and_frames() -> None:
    from qpkin.robot import BUILTINS, Robot

    res = CLI.invoke(cli.app, ["robots"])
    assert res.exit_code == 0
    for name in BUILTINS:
        assert name in res.output
    assert "tcp" in res.output and "elbow" in res.output
    assert Robot.builtin("planar3r").n == 3 and "│ 3 " in res.output


@pytest.mark.parametrize("command", ["run", "validate", "schema", "solvers", "robots", "serve", "health"])
def test_help_of_every_command_shows_an_example(command: str) -> None:
    res = CLI.invoke(cli.app, [command, "--help"])
    assert res.exit_code == 0
    assert "Example" in res.output
    assert f"qpkin {command}" in res.output


def test_top_level_help_documents_the_exit_codes() -> None:
    res = CLI.invoke(cli.app, ["--help"])
    assert res.exit_code == 0
    assert "2 invalid config" in res.output
    for command in ("run", "validate", "schema", "solvers", "robots", "serve", "health"):
        assert command in res.output


# ----------------------------------------------------------------------------- service commands


def test_serve_and_health_call_the_service_commands(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[object, ...]] = []
    fake = types.ModuleType("qpkin.service.commands")
    from qpkin.service.security import UploadPolicy

    def serve(config: Path | None, host: str, port: int, metrics_port: int, realtime: object,
              **options: object) -> int:
        calls.append(("serve", config, host, port, metrics_port, realtime, options))
        return 0

    def health(host: str, port: int, timeout: float, *tls: object) -> int:
        calls.append(("health", host, port, timeout, tls))
        return 3

    fake.serve = serve  # type: ignore[attr-defined]
    fake.health = health  # type: ignore[attr-defined]
    import qpkin.service
    from qpkin.service.commands import realtime_tuning, server_options

    fake.realtime_tuning = realtime_tuning  # type: ignore[attr-defined]
    fake.server_options = server_options  # type: ignore[attr-defined]

    monkeypatch.setitem(sys.modules, "qpkin.service.commands", fake)
    monkeypatch.setattr(qpkin.service, "commands", fake, raising=False)
    res = CLI.invoke(cli.app, ["serve", "--config", "configs/panda_circle.yaml", "--port", "6000"])
    assert res.exit_code == 0, res.output
    res = CLI.invoke(cli.app, ["serve", "--udp", "7000", "--uds", "/tmp/x.sock", "--allow-config-upload"])
    assert res.exit_code == 0, res.output
    res = CLI.invoke(cli.app, ["serve", "--udp", "7000", "--busy-poll-us", "1000"])
    assert res.exit_code == 0, res.output
    res = CLI.invoke(cli.app, ["serve", "--busy-poll-us", "1000"])  # no datagram socket to poll
    assert res.exit_code == 2 and "give --udp or --uds" in res.output
    res = CLI.invoke(cli.app, ["serve", "--tls-cert", "missing.pem", "--tls-key", "missing.key"])
    assert res.exit_code == 2 and "--tls-cert missing.pem: no such file" in res.output
    res = CLI.invoke(cli.app, ["serve", "--tls-client-ca", "ca.pem"])
    assert res.exit_code == 2 and "needs --tls-cert" in res.output
    res = CLI.invoke(cli.app, ["health", "--host", "10.0.0.1", "--timeout", "0.5"])
    assert res.exit_code == 3
    default_uploads = UploadPolicy(False, None)
    assert calls == [
        ("serve", Path("configs/panda_circle.yaml"), "127.0.0.1", 6000, 9100, None,
         {"udp_port": None, "uds_path": None, "busy_poll_us": 0, "uploads": default_uploads}),
        ("serve", None, "127.0.0.1", 50051, 9100, None,
         {"udp_port": 7000, "uds_path": "/tmp/x.sock", "busy_poll_us": 0,
          "uploads": UploadPolicy(True, None)}),
        ("serve", None, "127.0.0.1", 50051, 9100, None,
         {"udp_port": 7000, "uds_path": None, "busy_poll_us": 1000, "uploads": default_uploads}),
        ("health", "10.0.0.1", 50051, 0.5, (None, None, None)),
    ]
