"""The closed-loop run: references, the loop, metrics, output files, interruption and failure."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpkin
import qpkin.config as qc
from qpkin.config.references import JointSine, MinJerkSequence, Reference
from qpkin.errors import QpkinError
from qpkin.run import report, runner


@pytest.fixture(scope="module")
def circle_result() -> runner.RunResult:
    return runner.run(qc.load(qc.packaged("panda_circle")), duration=2.0)


# ----------------------------------------------------------------------------- references


def _fd(f: Any, t: float, h: float = 1e-6) -> Any:
    return (f(t + h) - f(t - h)) / (2 * h)


def test_min_jerk_sequence_stops_at_each_corner_and_its_twist_is_the_derivative() -> None:
    start = qpkin.se3.make_pose(np.eye(3), np.array([0.3, 0.0, 0.5]))
    corners = [start[:3, 3] + np.array(o) for o in ([0, 0, 0.1], [0, 0.1, 0.1], [0, 0, 0])]
    seq = MinJerkSequence(start, corners, segment_duration=1.0, dwell=0.5, repeat=True)
    assert math.isinf(seq.duration)
    for k, c in enumerate(corners):
        s = seq.sample(1.0 + 1.5 * k)  # end of segment k
        np.testing.assert_allclose(s.pose[:3, 3], c, atol=1e-12)
        np.testing.assert_allclose(s.twist, 0.0, atol=1e-12)
        np.testing.assert_allclose(seq.sample(1.25 + 1.5 * k).pose[:3, 3], c, atol=1e-12)  # dwell
    # after the last corner it goes back to the first
    np.testing.assert_allclose(seq.sample(4.5 + 1.0).pose[:3, 3], corners[0], atol=1e-12)
    for t in (0.3, 1.7, 3.4, 5.1, 7.77):
        v = _fd(lambda x: seq.sample(x).pose[:3, 3], t)
        np.testing.assert_allclose(seq.sample(t).twist[:3], v, atol=1e-6)
    once = MinJerkSequence(start, corners, 1.0)
    assert once.duration == 3.0
    np.testing.assert_allclose(once.sample(10.0).pose[:3, 3], corners[-1], atol=1e-12)


def test_joint_sine_velocity_is_the_derivative() -> None:
    js = JointSine(np.array([0.1, 0.2]), np.array([0.0, 0.5]), period=4.0)
    for t in (0.0, 0.7, 2.2):
        s = js.sample(t)
        np.testing.assert_allclose(s.qdot, _fd(lambda x: js.sample(x).q, t), atol=1e-7)
        assert s.q[0] == 0.1


@pytest.mark.parametrize(
    ("kind", "keys"),
    [
        ("frame", {"pose", "twist", "twist_frame"}),
        ("position", {"position", "velocity"}),
        ("orientation", {"rotation", "angular_velocity"}),
        ("relative_frame", {"pose", "twist"}),
    ],
)
def test_reference_sends_the_keys_of_its_task_kind(kind: str, keys: set[str]) -> None:
    from qpkin.trajectory import Circle

    c = Circle(qpkin.se3.make_pose(np.eye(3), np.zeros(3)), 0.1, 2.0)
    with_ff = Reference("t", kind, c, feedforward=True).targets(0.3)
    without = Reference("t", kind, c, feedforward=False).targets(0.3)
    assert set(with_ff) == keys
    vel_key = next(k for k in keys if k in ("twist", "velocity", "angular_velocity"))
    assert np.all(without[vel_key] == 0.0)
    if kind in ("frame", "position"):
        assert np.linalg.norm(with_ff[vel_key][:3]) == pytest.approx(2 * np.pi * 0.1 / 2.0)


# ----------------------------------------------------------------------------- the loop


def test_run_records_every_tick(circle_result: runner.RunResult) -> None:
    r = circle_result
    assert r.ok and r.log.ticks == 1000
    assert r.log.q.shape == (1000, 7) and len(r.log.status) == 1000
    np.testing.assert_allclose(np.diff(r.log.t), 0.002)
    assert [c.label for c in r.channels] == ["tcp position", "tcp orientation", "posture joint"]


def test_default_config_tracks_below_a_millimetre(circle_result: runner.RunResult) -> None:
    tcp = circle_result.metrics["tasks"]["tcp"]
    assert tcp["position_rms_mm"] < 1.0
    assert tcp["orientation_rms_mrad"] < 1.0


def test_metrics_respect_the_bounds(circle_result: runner.RunResult) -> None:
    m = circle_result.metrics
    for name, j in m["joints"].items():
        assert j["peak_abs_qdot_rad_s"] <= j["qdot_bound_rad_s"] + 1e-9, name
        assert j["peak_abs_qddot_rad_s2"] <= j["qddot_bound_rad_s2"] * (1 + 1e-9) + 1e-9, name
        assert j["closest_to_limit_rad"] > 0.0
    assert sum(m["status"].values()) == m["run"]["ticks"]
    assert m["solve_time_us"]["p50"] <= m["solve_time_us"]["p99"]


def test_metrics_match_the_log(circle_result: runner.RunResult) -> None:
    r = circle_result
    e = np.linalg.norm(r.log.errors["tcp"][:, :3], axis=1) * 1e3
    assert r.metrics["tasks"]["tcp"]["position_rms_mm"] == pytest.approx(float(np.sqrt(np.mean(e**2))))
    assert r.metrics["tasks"]["tcp"]["position_max_mm"] == pytest.approx(float(e.max()))
    acc = runner.qddot(r.log)
    np.testing.assert_allclose(acc[0], r.log.qdot_cmd[0] / 0.002)
    np.testing.assert_allclose(acc[5], (r.log.qdot_cmd[5] - r.log.qdot_cmd[4]) / 0.002)
    q = r.log.q[:, 1]
    expected = min(float(np.min(q - r.bounds.q_min[1])), float(np.min(r.bounds.q_max[1] - q)))
    assert r.metrics["joints"]["joint2"]["closest_to_limit_rad"] == pytest.approx(expected)


def test_masked_axes_are_left_out_of_the_error() -> None:
    r = runner.run(qc.load(qc.packaged("planar3r")), duration=0.5)
    (tcp,) = [c for c in r.channels if c.task == "tcp"]
    assert tcp.rows == (0, 1)
    assert r.metrics["tasks"]["tcp"]["position_rms_mm"] < 1.0


def test_interrupt_keeps_what_was_computed() -> None:
    calls = []

    def progress(k: int, n: int) -> None:
        calls.append(k)
        if k == 100 and calls.count(100) == 1:
            raise KeyboardInterrupt  # what Ctrl-C does, at a known tick

    r = runner.run(qc.load(qc.packaged("panda_circle")), duration=2.0, progress=progress, progress_every=50)
    assert r.interrupted and not r.ok and r.failure is None
    assert r.log.ticks == 100 and r.metrics["run"]["ticks"] == 100
    assert r.metrics["run"]["interrupted"] is True


class _BrokenPlant:
    def __init__(self, q0: Any) -> None:
        self._q = np.array(q0, dtype=float)
        self.steps = 0

    @property
    def q(self) -> Any:
        return self._q.copy()

    @property
    def qdot(self) -> Any:
        return np.zeros_like(self._q)

    def apply(self, qdot_cmd: Any, q_cmd: Any, dt: float) -> None:
        self.steps += 1
        if self.steps == 30:
            raise QpkinError("the simulation went unstable")
        self._q = q_cmd


def test_a_plant_failure_ends_the_run_with_a_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner, "build_plant", lambda cfg, spec, q0: _BrokenPlant(q0))
    r = runner.run(qc.load(qc.packaged("panda_circle")), duration=1.0)
    assert r.failure is not None and "unstable" in r.failure
    assert r.log.ticks == 30


def test_plant_override_and_auto_servo() -> None:
    cfg = qc.load(qc.packaged("panda_circle"))
    assert runner.plant_spec(cfg, None).kind == "ideal"
    spec = runner.plant_spec(cfg, "mujoco")
    assert spec.kind == "mujoco" and runner.resolved_servo(cfg, spec) == "velocity"
    ref = cfg.model_copy(deep=True)
    ref.controller.integrate_from = "reference"
    assert runner.resolved_servo(ref, spec) == "position"


def test_mujoco_plant_run_tracks_with_kinematic_feedback() -> None:
    r = runner.run(qc.load(qc.packaged("panda_circle")), duration=1.0, plant="mujoco")
    assert r.ok and r.plant == "mujoco" and r.servo == "velocity"
    assert r.metrics["tasks"]["tcp"]["position_rms_mm"] < 2.0
    assert np.any(r.log.qdot_meas != r.log.qdot_cmd)  # a real plant, not the integrator


def test_invalid_duration_is_rejected() -> None:
    with pytest.raises(ValueError, match="duration"):
        runner.run(qc.load(qc.packaged("panda_circle")), duration=float("nan"))


# ----------------------------------------------------------------------------- files


def test_write_outputs(circle_result: runner.RunResult, tmp_path: Path) -> None:
    paths = report.write_outputs(circle_result, tmp_path / "out")
    assert set(paths) == {"metrics", "trajectory", "report"}
    assert json.loads(paths["metrics"].read_text()) == json.loads(json.dumps(circle_result.metrics))
    with paths["trajectory"].open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[0] == "t_s" and "q_joint1_rad" in header and "err_tcp_position_mm" in header
    assert len(rows) == 1 + circle_result.log.ticks
    k = header.index("err_tcp_position_mm")
    assert float(rows[500][k]) == pytest.approx(
        float(np.linalg.norm(circle_result.log.errors["tcp"][499, :3]) * 1e3), rel=1e-5
    )
    png = paths["report"].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
