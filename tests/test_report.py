"""report.png drawn in two steps (qpkin.run.report.ReportFigure) against one complete drawing.

The independent truth is matplotlib's own full drawing (``savefig``) of the same figure, built
without a background: the two-step drawing (static part before the run, curves and data-driven
panels over the kept pixels after it) must give the same pixels. Tolerance: at most 0.01 % of
the pixels may differ (antialiasing at a curve crossing a redrawn frame); measured: none.

Also here: the background process (BackgroundReport) and its fallbacks, and trajectory.csv
against the ``csv`` module's writer.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from PIL import Image

from qpkin import config as qc
from qpkin.run import report, runner
from qpkin.run.runner import JointBounds, RunResult, RunStart

#: Largest share of pixels allowed to differ between two drawings of one report.
PIXEL_TOLERANCE = 1e-4


@pytest.fixture(scope="module")
def circle() -> RunResult:
    return runner.run(qc.load(qc.packaged("panda_circle")), duration=1.0)


@pytest.fixture(scope="module")
def mujoco_circle() -> RunResult:
    return runner.run(qc.load(qc.packaged("panda_circle")), duration=0.4, plant="mujoco")


@pytest.fixture(scope="module")
def dodge() -> RunResult:
    """A run with a collision limit (the report's closest-distance panel)."""
    return runner.run(qc.load(qc.packaged("panda_dodge")), duration=0.6)


def _pixels(path: Path) -> np.ndarray[Any, Any]:
    return np.asarray(Image.open(path).convert("RGBA"), dtype=np.int16)


def _differing_share(a: Path, b: Path) -> float:
    pa, pb = _pixels(a), _pixels(b)
    assert pa.shape == pb.shape
    return float(np.mean(np.any(pa != pb, axis=2)))


def _reference(result: RunResult, path: Path) -> Path:
    """The report drawn the plain way: one savefig of a figure never drawn before."""
    report.ReportFigure(RunStart.of(result), background=False).save_full(result, path)
    return path


def _unbounded(result: RunResult) -> RunResult:
    """The same run as if its joints had no finite range and no velocity bound: every joint
    panel's limits then come from the data (drawn whole after the run)."""
    n = len(result.log.joint_names)
    free = JointBounds(np.full(n, -math.inf), np.full(n, math.inf), None, None, None)
    return dataclasses.replace(result, bounds=free)


def _interrupted(result: RunResult) -> RunResult:
    """The first half of the run, flagged interrupted (its planned duration unchanged)."""
    log = result.log
    half = dataclasses.replace(log, ticks=log.ticks // 2)
    return dataclasses.replace(result, log=half.trimmed(), interrupted=True)


@pytest.mark.parametrize("variant", ["ideal", "mujoco", "unbounded joints", "interrupted", "collision"])
def test_two_step_drawing_equals_one_full_drawing(
    variant: str, circle: RunResult, mujoco_circle: RunResult, dodge: RunResult, tmp_path: Path
) -> None:
    result = {
        "ideal": circle,
        "mujoco": mujoco_circle,
        "unbounded joints": _unbounded(circle),
        "interrupted": _interrupted(circle),
        "collision": dodge,
    }[variant]
    figure = report.ReportFigure(RunStart.of(result))
    if variant == "unbounded joints":
        assert figure.static == []  # nothing is drawn before the data here
    else:
        assert len(figure.static) == 2 * len(result.log.joint_names)
    assert (figure.ax_dist is not None) == (variant == "collision")
    figure.finish(result, tmp_path / "two_step.png")
    reference = _reference(result, tmp_path / "full.png")
    assert _differing_share(tmp_path / "two_step.png", reference) <= PIXEL_TOLERANCE


def test_the_time_axes_span_the_planned_run(circle: RunResult) -> None:
    """An interrupted run keeps the planned time axis, so it shows where the run stopped."""
    cut = _interrupted(circle)
    start = RunStart.of(cut)
    assert start.same_as(RunStart.of(circle))
    assert start.n_ticks == circle.log.ticks and cut.log.ticks == circle.log.ticks // 2
    lo, hi = report.time_limits(start)
    t_end = (circle.log.ticks - 1) * circle.log.dt
    assert lo == pytest.approx(-0.05 * t_end) and hi == pytest.approx(1.05 * t_end)
    figure = report.ReportFigure(start, background=False)
    assert all(ax.get_xlim() == pytest.approx((lo, hi)) for ax in (*figure.ax_q, *figure.ax_v))
    figure.close()


def test_a_result_of_another_run_is_refused(
    circle: RunResult, mujoco_circle: RunResult, tmp_path: Path
) -> None:
    figure = report.ReportFigure(RunStart.of(circle), background=False)
    with pytest.raises(ValueError, match="not of the run"):
        figure.finish(mujoco_circle, tmp_path / "x.png")
    figure.close()


def test_run_start_is_what_the_result_reports(circle: RunResult) -> None:
    seen: list[RunStart] = []
    result = runner.run(qc.load(qc.packaged("panda_circle")), duration=0.1, on_start=seen.append)
    assert len(seen) == 1
    assert seen[0].same_as(RunStart.of(result))
    assert seen[0].n_ticks == result.log.ticks == 50
    assert not seen[0].same_as(RunStart.of(circle))  # another duration


@pytest.mark.parametrize("prepared", ["this run", "another run", "none"])
def test_background_report_draws_the_submitted_run(
    prepared: str, circle: RunResult, mujoco_circle: RunResult, tmp_path: Path
) -> None:
    """Laid out for this run, for another one (it lays out again) or not at all, the
    background process draws the same report as one full drawing."""
    drawer = report.BackgroundReport().start()
    try:
        if prepared != "none":
            drawer.prepare(RunStart.of(circle if prepared == "this run" else mujoco_circle))
        drawer.submit(circle, tmp_path / "report.png")
        drawer.wait(timeout=120)
    finally:
        drawer.close()
    reference = _reference(circle, tmp_path / "full.png")
    assert _differing_share(tmp_path / "report.png", reference) <= PIXEL_TOLERANCE


def test_a_drawing_error_reaches_the_caller(circle: RunResult, tmp_path: Path) -> None:
    drawer = report.BackgroundReport().start()
    try:
        drawer.submit(circle, tmp_path / "no such dir" / "report.png")
        with pytest.raises(RuntimeError, match=r"drawing report\.png failed"):
            drawer.wait(timeout=120)
    finally:
        drawer.close()


def test_trajectory_csv_matches_the_csv_module(circle: RunResult, tmp_path: Path) -> None:
    """Byte for byte what ``csv.writer`` writes for the documented columns and formats."""
    log = circle.log
    errs = [runner.channel_values(log, c) for c in circle.channels]
    expected = tmp_path / "expected.csv"
    with expected.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["t_s"]
            + [f"q_{j}_rad" for j in log.joint_names]
            + [f"qdot_cmd_{j}_rad_s" for j in log.joint_names]
            + [f"qdot_meas_{j}_rad_s" for j in log.joint_names]
            + ["status", "solve_time_us"]
            + [f"err_{c.task}_{c.quantity}_{c.unit}" for c in circle.channels]
        )
        for k in range(log.ticks):
            w.writerow(
                [f"{log.t[k]:.6f}"]
                + [f"{x:.9g}" for x in (*log.q[k], *log.qdot_cmd[k], *log.qdot_meas[k])]
                + [log.status[k], f"{log.solve_time_s[k] * 1e6:.2f}"]
                + [f"{e[k]:.6g}" for e in errs]
            )
    runner.write_csv(circle, tmp_path / "trajectory.csv")
    assert (tmp_path / "trajectory.csv").read_bytes() == expected.read_bytes()
