"""qpkin batch on Ray: identity with ``qpkin run``, faults, resume, sweeps, progress.

The reference for every trajectory is ``qpkin run`` (the CLI, in a subprocess) or
:func:`qpkin.run.runner.run` (the function behind it) on a configuration written here by hand,
independently of :mod:`qpkin.batch.jobs`. Equality is exact (``np.array_equal``) where both
sides are float64, and string-exact at trajectory.csv's 9 significant digits for the CLI.

Ray runs locally with ``num_cpus=2`` (one module-scoped session for the API tests, shut down
at the end); the trajectories are 0.3–1.2 s long so the module takes about a minute.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

pytest.importorskip("ray")
pytest.importorskip("pyarrow")

import pyarrow.parquet as pq

import qpkin.batch
from qpkin import config as cfgmod
from qpkin.batch import jobs as jobmod
from qpkin.errors import ConfigError, InvalidInput
from qpkin.run.runner import run as runner_run

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from benchmarks.batch_dataset import generate  # noqa: E402

CONFIG = ROOT / "configs" / "panda_circle.yaml"


@pytest.fixture(scope="module")
def ray_session() -> Any:
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def dataset(tmp: Path, n: int, seed: int, length: float = 0.3, multi: bool = False) -> list[Path]:
    return generate(
        tmp,
        n,
        seed,
        CONFIG,
        length=length,
        points=3,
        radius=0.03,
        multi_task="posture" if multi else None,
        prefix="multi" if multi else "traj",
    )


def hand_config(tmp: Path, path: Path, multi: bool = False) -> Path:
    """The panda_circle config driven by ``path`` for its length, written without qpkin.batch."""
    doc = yaml.safe_load(CONFIG.read_text())
    if multi:
        doc["trajectory"] = {"kind": "multi_task", "path": str(path)}
    else:
        doc["trajectory"] = {"task": "tcp", "kind": "waypoints", "path": str(path), "feedforward": True}
    with path.open() as fh:
        last = list(csv.reader(fh))[-1]
    doc["run"] = {"duration": float(last[0])}
    out = tmp / f"{path.stem}.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def joint_arrays(parquet: Path) -> dict[str, np.ndarray[Any, Any]]:
    t = pq.read_table(parquet)
    return {
        c: t[c].to_numpy() for c in t.column_names if c.startswith(("t_s", "q_", "qdot_cmd_", "qdot_meas_"))
    }


def status_of(parquet: Path) -> list[str]:
    return [str(s) for s in pq.read_table(parquet)["status"].to_pylist()]


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def test_three_files_through_qpkin_batch_equal_qpkin_run(tmp_path: Path) -> None:
    files = dataset(tmp_path / "wp", 2, seed=1) + dataset(tmp_path / "mt", 1, seed=2, multi=True)
    out = tmp_path / "batch"
    cmd = [sys.executable, "-m", "qpkin.cli", "batch", str(CONFIG), *map(str, files), "--out", str(out)]
    proc = subprocess.run([*cmd, "--workers", "2"], capture_output=True, text=True, env=env(), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "━" not in proc.stderr and "ETA" not in proc.stderr  # not a TTY: no progress bar
    for f in files:
        multi = f.parent.name == "mt"
        cfg_path = hand_config(tmp_path, f, multi)
        batch_pq = out / "runs" / "base" / f.stem / "trajectory.parquet"
        got = joint_arrays(batch_pq)
        # bit for bit against the function behind `qpkin run`
        ref = runner_run(cfgmod.load(cfg_path))
        assert ref.ok
        assert np.array_equal(got["t_s"], ref.log.t)
        names = ref.log.joint_names
        for i, j in enumerate(names):
            assert np.array_equal(got[f"q_{j}_rad"], ref.log.q[:, i])
            assert np.array_equal(got[f"qdot_cmd_{j}_rad_s"], ref.log.qdot_cmd[:, i])
        assert status_of(batch_pq) == ref.log.status
        # and against the `qpkin run` command, at the precision of its trajectory.csv
        run_out = tmp_path / f"run-{f.stem}"
        p = subprocess.run(
            [sys.executable, "-m", "qpkin.cli", "run", str(cfg_path), "--out", str(run_out), "--quiet"],
            capture_output=True,
            text=True,
            env=env(),
            timeout=300,
        )
        assert p.returncode == 0, p.stdout + p.stderr
        with (run_out / "trajectory.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == got["t_s"].shape[0]
        for j in names:
            assert [r[f"q_{j}_rad"] for r in rows] == [f"{x:.9g}" for x in got[f"q_{j}_rad"]]
            assert [r[f"qdot_cmd_{j}_rad_s"] for r in rows] == [
                f"{x:.9g}" for x in got[f"qdot_cmd_{j}_rad_s"]
            ]
        # the config.yaml the batch wrote reproduces the run too
        again = runner_run(cfgmod.load(out / "runs" / "base" / f.stem / "config.yaml"))
        assert np.array_equal(again.log.q, ref.log.q)


def _poison(tmp: Path) -> dict[str, Path]:
    bad = {
        "text": "t,x,y,z,qw,qx,qy,qz\n0,0.3,0,0.5,0,1,0,0\n0.2,0.3,oops,0.5,0,1,0,0\n",
        "nan": "t,x,y,z,qw,qx,qy,qz\n0,0.3,0,0.5,0,1,0,0\n0.2,0.3,nan,0.5,0,1,0,0\n",
        "column": "t,x,y,qw,qx,qy,qz\n0,0.3,0,0,1,0,0\n0.2,0.3,0,0,1,0,0\n",
        "task": "t,elbow.x,elbow.y,elbow.z\n0,0.3,0,0.5\n0.2,0.3,0,0.5\n",
    }
    out = {}
    for name, text in bad.items():
        p = tmp / f"bad_{name}.csv"
        p.write_text(text)
        out[name] = p
    return out


def test_poisoned_inputs_are_reported_and_the_others_complete(tmp_path: Path, ray_session: Any) -> None:
    good = dataset(tmp_path / "ok", 2, seed=3)
    bad = _poison(tmp_path)
    # a poisoned file first: the batch must neither stop nor refuse to start
    res = qpkin.batch.run(CONFIG, [str(tmp_path / "bad_*.csv"), *map(str, good)], tmp_path / "out", workers=2)
    by_input = {Path(o.input).name: o for o in res.outcomes}
    assert all(by_input[g.name].ok for g in good)
    for g in good:
        assert (tmp_path / "out" / "runs" / "base" / g.stem / "trajectory.parquet").is_file()
    expect = {
        "text": "line 3: column y: not a number: 'oops'",
        "nan": "line 3: column y: 'nan' is not finite",
        "column": "missing column(s) z",
        "task": "'elbow.x' is not <task>.<key> of a drivable task",
    }
    for name, fragment in expect.items():
        o = by_input[bad[name].name]
        assert not o.ok and o.error is not None and fragment in o.error, (name, o.error)
        err = json.loads((tmp_path / "out" / "runs" / "base" / bad[name].stem / "error.json").read_text())
        assert fragment in err["error"]
    summary = pq.read_table(res.summary_path).to_pylist()
    assert sorted(r["name"] for r in summary if not r["ok"]) == sorted(f"base/{p.stem}" for p in bad.values())
    assert len(res.info["failed"]) == 4


def test_a_worker_killed_mid_batch_is_retried_and_the_results_are_unchanged(
    tmp_path: Path, ray_session: Any
) -> None:
    files = dataset(tmp_path / "ds", 8, seed=4, length=0.6)
    killed: list[int] = []

    def kill_a_busy_worker(o: Any) -> None:
        # the worker that finished this file already holds the next one (2 in flight per worker)
        if not killed:
            killed.append(int(o.worker["pid"]))
            os.kill(killed[0], signal.SIGKILL)

    res = qpkin.batch.run(CONFIG, files, tmp_path / "out", workers=2, on_progress=kill_a_busy_worker)
    assert killed
    assert res.failed == []
    pids = {int(o.worker["pid"]) for o in res.outcomes}
    assert pids - set(res.info["ray"]["pids"]), "no job ran on a restarted worker"
    for f in files:
        ref = runner_run(cfgmod.load(hand_config(tmp_path, f)))
        got = joint_arrays(tmp_path / "out" / "runs" / "base" / f.stem / "trajectory.parquet")
        for i, j in enumerate(ref.log.joint_names):
            assert np.array_equal(got[f"q_{j}_rad"], ref.log.q[:, i])
            assert np.array_equal(got[f"qdot_cmd_{j}_rad_s"], ref.log.qdot_cmd[:, i])


def test_resume_after_an_interrupted_batch_runs_only_the_missing_files(
    tmp_path: Path, ray_session: Any
) -> None:
    files = dataset(tmp_path / "ds", 6, seed=5, length=0.3)
    out = tmp_path / "out"
    seen: list[str] = []

    def interrupt_after_two(o: Any) -> None:
        seen.append(o.name)
        if len(seen) == 2:
            raise KeyboardInterrupt  # what Ctrl-C raises in the driver

    with pytest.raises(KeyboardInterrupt):
        qpkin.batch.run(CONFIG, files, out, workers=2, on_progress=interrupt_after_two)
    done = {f.stem for f in files if (out / "runs" / "base" / f.stem / "metrics.json").is_file()}
    assert 2 <= len(done) < len(files)
    res = qpkin.batch.run(CONFIG, files, out, workers=2)
    assert {Path(o.input).stem for o in res.ran} == {f.stem for f in files} - done
    assert {Path(o.input).stem for o in res.outcomes if o.skipped} == done
    assert res.failed == []
    again = qpkin.batch.run(CONFIG, files, out, workers=2)
    assert again.ran == []
    forced = qpkin.batch.run(CONFIG, files[:2], out, workers=2, force=True)
    assert len(forced.ran) == 2


def test_sweep_grid_points_are_columns_and_set_the_configuration(tmp_path: Path, ray_session: Any) -> None:
    files = dataset(tmp_path / "ds", 2, seed=6, length=0.3)
    sets = ["tasks.tcp.gain=5,50", "controller.solver=daqp,proxqp"]
    res = qpkin.batch.run(CONFIG, files, tmp_path / "out", workers=2, sets=sets)
    assert res.failed == []
    assert res.points == [
        "tasks.tcp.gain=5 controller.solver=daqp",
        "tasks.tcp.gain=5 controller.solver=proxqp",
        "tasks.tcp.gain=50 controller.solver=daqp",
        "tasks.tcp.gain=50 controller.solver=proxqp",
    ]
    header = (tmp_path / "out" / "summary.md").read_text().splitlines()[0]
    assert all(p in header for p in res.points)
    for o in res.outcomes:
        m = o.metrics
        assert m is not None
        gain, solver = (s.split("=")[1] for s in o.point.split(" "))
        assert m["run"]["solver"] == solver
        text = (
            tmp_path / "out" / "runs" / Path(o.name).parent.name / Path(o.input).stem / "config.yaml"
        ).read_text()
        doc = yaml.safe_load(text)
        assert doc["tasks"][0]["gain"] == int(gain) and doc["controller"]["solver"] == solver
    # the same gain with either solver gives the same trajectory to solver tolerance
    for f in files:
        a = joint_arrays(
            tmp_path / "out" / "runs" / jobmod.Point(res.points[2], ()).slug / f.stem / "trajectory.parquet"
        )
        b = joint_arrays(
            tmp_path / "out" / "runs" / jobmod.Point(res.points[3], ()).slug / f.stem / "trajectory.parquet"
        )
        assert max(float(np.max(np.abs(a[k] - b[k]))) for k in a if k.startswith("q_")) < 1e-6
    # and the gain reaches the controller: gains 5 and 50 give different trajectories
    a = joint_arrays(
        tmp_path
        / "out"
        / "runs"
        / jobmod.Point(res.points[0], ()).slug
        / files[0].stem
        / "trajectory.parquet"
    )
    b = joint_arrays(
        tmp_path
        / "out"
        / "runs"
        / jobmod.Point(res.points[2], ()).slug
        / files[0].stem
        / "trajectory.parquet"
    )
    assert max(float(np.max(np.abs(a[k] - b[k]))) for k in a if k.startswith("q_")) > 1e-4


def test_invalid_sweeps_and_patterns_are_errors_before_ray_starts(tmp_path: Path) -> None:
    files = dataset(tmp_path / "ds", 1, seed=7)
    with pytest.raises(ConfigError) as exc:
        qpkin.batch.run(CONFIG, files, tmp_path / "o", sets=["tasks.tcp.gian=1,2"])
    assert any("gian" in p for p in exc.value.problems)
    with pytest.raises(InvalidInput, match="items: posture, tcp"):
        qpkin.batch.run(CONFIG, files, tmp_path / "o", sets=["tasks.wrist.gain=1"])
    with pytest.raises(InvalidInput, match="matched nothing"):
        qpkin.batch.run(CONFIG, [str(tmp_path / "nothing*.csv")], tmp_path / "o")
    with pytest.raises(InvalidInput, match="PATH=V1"):
        qpkin.batch.run(CONFIG, files, tmp_path / "o", sets=["controller.solver"])


def test_progress_bar_shows_files_failures_throughput_and_eta_only_on_a_terminal() -> None:
    import io

    from rich.console import Console

    from qpkin.batch.progress import BatchProgress

    buf = io.StringIO()
    con = Console(file=buf, force_terminal=True, width=160)
    with BatchProgress(3, console=con) as bar:
        bar.advance(True, 2.0)
        bar.advance(False)
    text = buf.getvalue()
    assert "2/3" in text and "1 failed" in text and "traj-s/s" in text and "ETA" in text
    for quiet, terminal in ((True, True), (False, False)):
        buf = io.StringIO()
        con = Console(file=buf, force_terminal=terminal, width=160)
        with BatchProgress(3, quiet=quiet, console=con) as bar:
            bar.advance(True, 2.0)
        assert buf.getvalue() == ""


@given(
    st.lists(
        st.integers(-(10**6), 10**6) | st.floats(allow_nan=False, allow_infinity=False, width=32),
        min_size=1,
        max_size=6,
    )
)
def test_parse_override_reads_back_the_values(values: list[Any]) -> None:
    text = "tasks.tcp.gain=" + ",".join(repr(float(v)) if isinstance(v, float) else str(v) for v in values)
    o = jobmod.parse_override(text)
    assert o.path == ("tasks", "tcp", "gain")
    assert list(o.values) == [float(v) if isinstance(v, float) else v for v in values]


@given(st.text(alphabet="tx.qwyz,01abc\n# ", max_size=80))
def test_multi_task_csv_reader_raises_only_invalid_input(text: str) -> None:
    import tempfile

    from qpkin.config.multitask import read_multi_task

    cfg = cfgmod.load(CONFIG)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "f.csv"
        p.write_text(text)
        try:
            refs = read_multi_task(p, cfg, cfg.build_robot(), True)
        except InvalidInput as exc:
            assert exc.field == "trajectory.csv"
        else:
            assert refs.references


def test_cli_rejects_bad_sweeps_grids_and_patterns_with_exit_2(tmp_path: Path) -> None:
    files = dataset(tmp_path / "ds", 1, seed=8)
    q = [sys.executable, "-m", "qpkin.cli"]
    cases = [
        (
            [
                *q,
                "batch",
                str(CONFIG),
                str(files[0]),
                "--out",
                str(tmp_path / "o"),
                "--set",
                "tasks.tcp.gian=1",
            ],
            "gian",
        ),
        (
            [*q, "batch", str(CONFIG), str(tmp_path / "none*.csv"), "--out", str(tmp_path / "o")],
            "matched nothing",
        ),
        ([*q, "reach", str(CONFIG), "--grid", "w=1", "--out", str(tmp_path / "r")], "AXIS=START:STOP:N"),
    ]
    for cmd, fragment in cases:
        p = subprocess.run(cmd, capture_output=True, text=True, env=env(), timeout=120)
        assert p.returncode == 2, p.stdout + p.stderr
        assert fragment in p.stderr, p.stderr
        assert "Traceback" not in p.stderr
