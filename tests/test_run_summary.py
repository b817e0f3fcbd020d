"""``qpkin run``'s summary: RMS after the start transient, the null-space note, the docs pointer.

The truth is ``trajectory.csv`` of the same run (errors to 6 significant digits): the transient
is recomputed from it with the documented rule (2× the p95 over the second half), and the RMS
after it from the rows with t ≥ transient.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("run")
    cmd = [sys.executable, "-m", "qpkin.cli", "run", "--duration", "3", "--out", str(out), "-q"]
    env = {**os.environ, "COLUMNS": "200"}
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stdout + done.stderr
    return out, done.stdout


def test_the_transient_and_the_rms_after_it_follow_trajectory_csv(default_run: tuple[Path, str]) -> None:
    out, _ = default_run
    metrics = json.loads((out / "metrics.json").read_text())
    rows = list(csv.DictReader((out / "trajectory.csv").open()))
    t = np.array([float(r["t_s"]) for r in rows])
    e = np.array([float(r["err_tcp_position_mm"]) for r in rows])
    half = len(e) // 2
    band = 2.0 * np.percentile(e[half:], 95)
    above = np.flatnonzero(e[:half] > band)
    t_tr = (above[-1] + 1) * 0.002 if above.size else 0.0
    assert metrics["run"]["transient_s"] == pytest.approx(t_tr, abs=0.0021)  # orientation may add a tick
    after = e[t >= metrics["run"]["transient_s"] - 1e-9]
    tcp = metrics["tasks"]["tcp"]
    assert tcp["position_rms_after_transient_mm"] == pytest.approx(np.sqrt(np.mean(after**2)), rel=1e-5)
    assert tcp["position_max_after_transient_mm"] == pytest.approx(after.max(), rel=1e-5)
    assert 0.0 < metrics["run"]["transient_s"] < 0.5  # the circle starts at full speed from rest
    assert tcp["position_rms_after_transient_mm"] < 0.5 * tcp["position_rms_mm"]


def test_the_console_says_the_posture_is_a_null_space_preference_and_points_to_the_docs(
    default_run: tuple[Path, str],
) -> None:
    _, stdout = default_run
    assert "RMS after" in stdout
    assert "start transient: the first" in stdout
    assert "posture: a preference in the null space of tcp" in stdout
    assert "docs/cli.md" in stdout


def test_no_null_space_note_without_a_posture_below_a_cartesian_task() -> None:
    from qpkin import config
    from qpkin.run.runner import null_space_preferences

    cfg = config.load(config.packaged("panda_circle"))
    assert null_space_preferences(cfg) == [("posture", "tcp")]
    for name in config.PACKAGED:
        c = config.load(config.packaged(name))
        for posture, above in null_space_preferences(c):
            prio = {x.name: x.priority for x in c.tasks}
            assert all(prio[a] < prio[posture] for a in above.split(", "))
