"""The multi-task trajectory CSV (qpkin.config.multitask): splines through the rows, analytic
derivatives checked by finite differences, errors that name the column."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from qpkin import config as cfgmod
from qpkin.config.multitask import read_multi_task
from qpkin.errors import InvalidInput

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "panda_circle.yaml"


def write(path: Path, header: list[str], rows: list[list[float]]) -> Path:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


@pytest.fixture
def case(tmp_path: Path) -> tuple[Path, np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
    cfg = cfgmod.load(CONFIG)
    robot = cfg.build_robot()
    q0 = cfg.initial_q(robot)
    T0 = robot.fk(q0, "tcp")
    quat = Rotation.from_matrix(T0[:3, :3]).as_quat(scalar_first=True)
    times = np.array([0.0, 0.4, 0.7, 1.2])
    pos = T0[:3, 3] + np.outer(np.sin(times), [0.05, -0.02, 0.03])
    qs = q0 + np.outer(times**2, np.linspace(0.1, 0.3, robot.n))
    header = ["t"] + [f"tcp.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
    header += [f"posture.{j}" for j in robot.joint_names]
    rows = [[t, *p, *quat, *q] for t, p, q in zip(times, pos, qs, strict=True)]
    return write(tmp_path / "m.csv", header, rows), times, pos, qs, robot.joint_names


def test_each_group_drives_its_task_through_the_rows_with_analytic_rates(case: tuple) -> None:  # type: ignore[type-arg]
    path, times, pos, qs, _ = case
    cfg = cfgmod.load(CONFIG)
    refs = read_multi_task(path, cfg, cfg.build_robot(), feedforward=True)
    by_task = {r.task: r for r in refs.references}
    assert set(by_task) == {"tcp", "posture"}
    assert refs.duration == pytest.approx(1.2)
    for k, t in enumerate(times[1:-1], start=1):
        assert np.allclose(by_task["tcp"].targets(t)["pose"][:3, 3], pos[k], atol=1e-12)
        assert np.allclose(by_task["posture"].targets(t)["q"], qs[k], atol=1e-12)
    h = 1e-6
    for t in (0.2, 0.55, 0.9):
        p1, p0 = (by_task["tcp"].targets(t + s)["pose"][:3, 3] for s in (h, -h))
        assert np.allclose(by_task["tcp"].targets(t)["twist"][:3], (p1 - p0) / (2 * h), atol=1e-6)
        q1, q_0 = (by_task["posture"].targets(t + s)["q"] for s in (h, -h))
        assert np.allclose(by_task["posture"].targets(t)["qdot"], (q1 - q_0) / (2 * h), atol=1e-6)
    # outside the rows: the end values held, zero rate
    assert (
        np.allclose(by_task["posture"].targets(5.0)["q"], qs[-1])
        and not by_task["posture"].targets(5.0)["qdot"].any()
    )
    # feedforward off: targets only
    off = read_multi_task(path, cfg, cfg.build_robot(), feedforward=False)
    assert not any(
        r.targets(0.5).get("qdot", np.zeros(1)).any() for r in off.references if r.task == "posture"
    )


def test_header_problems_name_the_column(case: tuple, tmp_path: Path) -> None:  # type: ignore[type-arg]
    path, *_, names = case
    cfg = cfgmod.load(CONFIG)
    robot = cfg.build_robot()
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    drop = [c for c in header if c != "tcp.qz"]
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "\n".join([",".join(drop)] + [",".join(r.split(",")[:7] + r.split(",")[8:]) for r in lines[1:]])
    )
    with pytest.raises(InvalidInput, match=re.escape("task 'tcp' misses tcp.qz")):
        read_multi_task(bad, cfg, robot, True)
    bad.write_text(lines[0].replace("posture." + names[0], "posture.elbow") + "\n" + "\n".join(lines[1:]))
    with pytest.raises(
        InvalidInput, match=re.escape("'posture.elbow': task 'posture' (posture) has the columns")
    ):
        read_multi_task(bad, cfg, robot, True)
    bad.write_text("t,tool.x\n0,1\n1,2\n")
    with pytest.raises(
        InvalidInput, match=re.escape("'tool.x' is not <task>.<key> of a drivable task; tasks: tcp, posture")
    ):
        read_multi_task(bad, cfg, robot, True)
