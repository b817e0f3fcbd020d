"""End to end from YAML: ``qpkin run`` on the packaged panda_dodge config (a ball passes the elbow at
0.3 m/s) in a subprocess, then its trajectory.csv checked against distances computed here.

The independent truth is :class:`obstacle_truth.DistanceTruth` (``mj_geomDistance`` on the
tests' own copy of the Panda's MJCF plus the ball, at the logged θ and ball pose). The
ball's logged position must follow its configured motion in closed form.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from obstacle_truth import DistanceTruth

import qpkin.config as qc
from qpkin.robot import builtin_model_path

#: The slack the issue allows on d ≥ d_safe after a step (m).
SLACK = 1e-4
DURATION = 3.6  # s: the ball's closest approach to the arm is near t = 3.1 s


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dodge")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "qpkin.cli",
            "run",
            "panda_dodge",
            "--duration",
            str(DURATION),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "closest distance" in proc.stdout
    return out


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_the_distance_stays_above_d_safe_by_an_independent_measure(run_dir: Path) -> None:
    cfg = qc.load(qc.packaged("panda_dodge"))
    (lim,) = [x for x in cfg.limits if x.kind == "collision"]
    (ball,) = cfg.obstacles
    robot = cfg.build_robot()
    truth = DistanceTruth(builtin_model_path("panda"), robot.joint_names, {"ball": (ball.shape, ball.size)})
    rows = read_rows(run_dir / "trajectory.csv")
    assert len(rows) == round(DURATION / cfg.controller.dt)
    closest = np.inf
    for row in rows:
        q = np.array([float(row[f"q_{j}_rad"]) for j in robot.joint_names])
        T = np.eye(4)
        T[:3, 3] = [float(row[f"obstacle_ball_{a}_m"]) for a in "xyz"]
        d = truth.min_distance(q, {"ball": T})
        closest = min(closest, d)
        assert d >= lim.d_safe - SLACK, f"t = {row['t_s']} s: {d} m < d_safe {lim.d_safe} m"
    # the ball really came close: the limit had to act (this would fail without an obstacle nearby)
    assert closest < lim.d_safe + 0.005, closest
    metrics = json.loads((run_dir / "metrics.json").read_text())["collision"]
    assert metrics["d_safe_m"] == lim.d_safe
    assert metrics["min_distance_m"] >= lim.d_safe - SLACK
    assert metrics["closest_pair"].endswith("|ball")
    # the run's own smallest ball distance is the truth's, to MuJoCo's round-off
    assert abs(metrics["pairs_min_m"][metrics["closest_pair"]] - closest) < 1e-9


def test_the_ball_follows_its_configured_motion(run_dir: Path) -> None:
    spec = yaml.safe_load(qc.packaged("panda_dodge").read_text())["obstacles"][0]
    mo = spec["motion"]
    rows = read_rows(run_dir / "trajectory.csv")
    t = np.array([float(r["t_s"]) for r in rows])
    p = np.array([[float(r[f"obstacle_ball_{a}_m"]) for a in "xyz"] for r in rows])
    tau = np.clip(t - mo["t0"], 0.0, mo["duration"])
    expected = np.array(spec["position"]) + np.outer(tau, mo["twist"][:3])
    np.testing.assert_allclose(p, expected, atol=1e-8)


def test_the_tool_holds_its_pose_while_the_elbow_dodges(run_dir: Path) -> None:
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["tasks"]["tcp"]["position_max_mm"] < 1.0
    assert metrics["collision"]["binding_ticks"] > 0
    rows = read_rows(run_dir / "trajectory.csv")
    q1 = np.array([float(r["q_joint1_rad"]) for r in rows])
    assert np.ptp(q1) > 0.1  # the arm moved in the null space to let the ball pass
    assert (run_dir / "report.png").stat().st_size > 10_000
