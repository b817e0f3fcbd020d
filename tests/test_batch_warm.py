"""Warm parts: a worker reuses its built controller and plant across files, bit for bit.

The reference for every trajectory is :func:`qpkin.run.runner.run` on a fresh build of a
configuration written here by hand (independently of :mod:`qpkin.batch.jobs`), the function
behind ``qpkin run``. Equality is exact (``np.array_equal`` on float64, list equality on the
status strings). Ray runs locally with one CPU, so every job of a test goes to one actor in
submission order (actor calls run in order).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("ray")
pytest.importorskip("pyarrow")

import pyarrow.parquet as pq

from qpkin import config as cfgmod
from qpkin.batch import warm as warmmod
from qpkin.batch.engine import RayPool
from qpkin.batch.execute import JobOutcome, run_job
from qpkin.batch.jobs import Job, grid, make_jobs, parse_override
from qpkin.run.runner import run as runner_run

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "panda_circle.yaml"


def _files(tmp: Path, n: int, seed: int, multi: bool = False) -> list[Path]:
    import sys

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from benchmarks.batch_dataset import generate

    return generate(
        tmp, n, seed, CONFIG, length=0.3, points=3, radius=0.03,
        multi_task="posture" if multi else None, prefix="multi" if multi else "traj",
    )  # fmt: skip


def _hand_config(tmp: Path, path: Path, changes: dict[str, Any], name: str) -> Path:
    """panda_circle with ``changes`` (top-level sections) driven by ``path`` for its length."""
    doc = yaml.safe_load(CONFIG.read_text())
    doc.update(changes)
    if path.stem.startswith("multi"):
        doc["trajectory"] = {"kind": "multi_task", "path": str(path)}
    else:
        doc["trajectory"] = {"task": "tcp", "kind": "waypoints", "path": str(path), "feedforward": True}
    with path.open() as fh:
        doc["run"] = {"duration": float(list(csv.reader(fh))[-1][0])}
    out = tmp / f"{name}-{path.stem}.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def _assert_same(parquet: Path, cfg_path: Path) -> None:
    ref = runner_run(cfgmod.load(cfg_path))
    assert ref.ok
    t = pq.read_table(parquet)
    assert np.array_equal(t["t_s"].to_numpy(), ref.log.t)
    for i, j in enumerate(ref.log.joint_names):
        assert np.array_equal(t[f"q_{j}_rad"].to_numpy(), ref.log.q[:, i])
        assert np.array_equal(t[f"qdot_cmd_{j}_rad_s"].to_numpy(), ref.log.qdot_cmd[:, i])
        assert np.array_equal(t[f"qdot_meas_{j}_rad_s"].to_numpy(), ref.log.qdot_meas[:, i])
    assert [str(s) for s in t["status"].to_pylist()] == ref.log.status


def _jobs(tmp: Path, files: list[Path], sets: list[str]) -> list[Job]:
    text = cfgmod.read_text(CONFIG)
    points = grid([parse_override(s) for s in sets])
    return make_jobs(text, str(CONFIG), CONFIG.parent, files, points, tmp / "out")


def _on_one_actor(jobs: list[Job], order: list[int], tmp: Path) -> list[tuple[JobOutcome, Path]]:
    """Run ``jobs[i]`` for i in ``order`` on one warm actor; a copy of each Parquet file."""
    import ray

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        with RayPool(1, warm_job=jobs[order[0]]) as pool:
            actor = pool.actors[0]
            got = []
            for n, i in enumerate(order):
                o = ray.get(actor.run.remote(jobs[i]))
                assert o.ok, o.error
                keep = tmp / f"call{n}.parquet"
                keep.write_bytes((Path(jobs[i].out_dir) / "trajectory.parquet").read_bytes())
                got.append((o, keep))
            info = ray.get(actor.info.remote())
    finally:
        ray.shutdown()
    assert info["refused"] == []
    return got


def test_the_same_file_twice_on_one_warm_actor_is_bit_for_bit_qpkin_run(tmp_path: Path) -> None:
    files = _files(tmp_path / "wp", 1, seed=11)
    jobs = _jobs(tmp_path, files, [])
    got = _on_one_actor(jobs, [0, 0], tmp_path)
    ref = _hand_config(tmp_path, files[0], {}, "base")
    for o, parquet in got:
        assert o.metrics is not None and o.metrics["batch"]["warm"] is True  # the warm-up kept them
        _assert_same(parquet, ref)
    first, second = (pq.read_table(p).drop_columns(["solve_time_us"]) for _, p in got)
    assert first.equals(second)  # every column but the measured solve time


def test_two_configurations_interleaved_on_one_actor_are_bit_for_bit_qpkin_run(tmp_path: Path) -> None:
    """Two grid points (ideal plant, and a MuJoCo plant with another gain) and two file forms,
    alternated on one actor: every run equals a fresh run of its own configuration."""
    files = _files(tmp_path / "wp", 2, seed=12) + _files(tmp_path / "mt", 1, seed=13, multi=True)
    jobs = _jobs(tmp_path, files, ["plant.kind=ideal,mujoco", "tasks.tcp.gain=25,40"])
    labels = [j.point.label for j in jobs]
    ideal_25 = (("plant.kind", "ideal"), ("tasks.tcp.gain", 25))
    mujoco_40 = (("plant.kind", "mujoco"), ("tasks.tcp.gain", 40))
    ideal = [i for i, j in enumerate(jobs) if j.point.settings == ideal_25]
    mj = [i for i, j in enumerate(jobs) if j.point.settings == mujoco_40]
    order = [ideal[0], mj[0], ideal[2], mj[2], ideal[1], mj[0], ideal[0]]
    got = _on_one_actor(jobs, order, tmp_path)
    doc = yaml.safe_load(CONFIG.read_text())
    tasks_40 = [dict(t, gain=40) if t["name"] == "tcp" else t for t in doc["tasks"]]
    for i, (_, parquet) in zip(order, got, strict=True):
        mujoco = i in mj
        changes = {"plant": {"kind": "mujoco"}, "tasks": tasks_40} if mujoco else {}
        name = labels[i][:5] + str(mujoco)
        _assert_same(parquet, _hand_config(tmp_path, Path(jobs[i].input), changes, name))
    warm = [o.metrics["batch"]["warm"] for o, _ in got if o.metrics]
    assert warm == [True, False, True, True, True, True, True]  # the MuJoCo point is built on its first file


def test_parts_that_do_not_come_back_identical_are_refused_and_built_fresh(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The guard of qpkin.batch.warm can fail: with a restore that forgets the tasks' and the
    controller's state, the check sees a different second run and every file is built fresh
    (and is still equal to qpkin run)."""
    files = _files(tmp_path / "mt", 2, seed=14, multi=True)
    jobs = _jobs(tmp_path, files, [])

    def plant_only(self: warmmod.Pristine, parts: Any) -> None:
        parts.plant.reset(self.q0)

    monkeypatch.setattr(warmmod.Pristine, "restore", plant_only)
    parts = warmmod.WarmParts()
    outs = [run_job(jobs[i], parts) for i in (0, 1, 0)]
    assert len(parts.refused) == 1 and parts.hits == 0 and parts.builds == 3
    for i, o in zip((0, 1, 0), outs, strict=True):
        assert o.ok and o.metrics is not None and o.metrics["batch"]["warm"] is False
        _assert_same(Path(jobs[i].out_dir) / "trajectory.parquet", _hand_config(tmp_path, files[i], {}, "b"))


def test_a_worker_keeps_at_most_max_configs_and_forgets_the_least_recent(tmp_path: Path) -> None:
    files = _files(tmp_path / "wp", 1, seed=15)
    jobs = _jobs(tmp_path, files, ["tasks.tcp.gain=10,20,30"])
    parts = warmmod.WarmParts(max_configs=2)
    warm = []
    for i in (0, 1, 0, 2, 1, 0):
        o = run_job(jobs[i], parts)
        assert o.ok and o.metrics is not None
        warm.append(o.metrics["batch"]["warm"])
    # kept after each: {0}, {0,1}, {1,0}, {0,2} (1 dropped), {2,1} (0 dropped), {1,0}
    assert warm == [False, False, True, False, False, False]
    assert len(parts) == 2
