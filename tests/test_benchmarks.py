"""Smoke tests of the peer benchmark harness (benchmarks/), fast (well under 30 s).

- fk_check passes for every installed library on every builtin robot and on the generated
  chains, and refuses (ok=False, run exits 2) when a URDF differs from its MJCF;
- on one tick of a problem that every library states identically, the adapters return the
  same θ̇ (tolerances below, with the reason for each);
- ``run.py --quick`` with a tiny tick count writes strict JSON for every scenario and renders
  the README block.

Peers come in through ``pytest.importorskip``: a missing peer skips its cases.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import chain, fk_check, run, scenarios  # noqa: E402
from benchmarks.common import (  # noqa: E402
    FrameTarget,
    PostureSpec,
    Scenario,
    Variant,
    builtin_files,
)

ROBOTS = ("panda", "iiwa14", "ur5e", "planar3r")
PEERS = ("mink", "pink", "placo")
PEER_MODULE = {"mink": "mink", "pink": "pink", "placo": "placo"}

#: One-tick agreement of θ̇ (rad/s), max abs difference, and why the tolerance is what it is.
#: zero frame error: every library states the same QP (weights, α = K·Δt, λ, the same
#: inactive limits); the difference is round-off (measured ≤ 2e-14 rad/s).
TOL_SAME_QP = 1e-10
#: small frame error (1 mm, 1 mrad), relative to max|θ̇|: mink/pink multiply the body
#: Jacobian by Jlog(T_tb) = I + O(|e|) where qpkin uses J_b (measured 1.5e-7 on panda,
#: 3.6e-7 on ur5e).
TOL_JLOG = 1e-5
#: placo against qpkin's PositionTask + OrientationTask (world errors, placo's formulation):
#: the same QP at any error (measured ≤ 7e-14 rad/s at 10 mm, 20 mrad).
TOL_PLACO_SPLIT = 1e-10


# ---------------------------------------------------------------------------- fk_check
@pytest.mark.parametrize("lib", PEERS)
@pytest.mark.parametrize("robot", ROBOTS)
def test_fk_check_builtin(robot: str, lib: str) -> None:
    pytest.importorskip(PEER_MODULE[lib])
    report = fk_check.check_robot(builtin_files(robot), ["qpkin", lib], n_configs=10)
    assert report["ok"], fk_check.format_report(report)
    assert report["libraries"][lib]["pos_err"] <= fk_check.TOL


@pytest.mark.parametrize("n_joints", [7, 14])
def test_fk_check_chain(n_joints: int, tmp_path: Path) -> None:
    present = {lib for lib in PEERS if fk_check.installed(lib)}
    if not present:
        pytest.skip("no peer installed")
    report = fk_check.check_robot(chain.write(n_joints, tmp_path), n_configs=5)
    assert report["ok"], fk_check.format_report(report)
    assert set(report["libraries"]) == present


def test_chain7_is_the_panda(tmp_path: Path) -> None:
    import qpkin

    c = qpkin.Robot.load(chain.write(7, tmp_path).mjcf)
    p = qpkin.Robot.builtin("panda")
    rng = np.random.default_rng(1)
    for q in rng.uniform(p.q_min, p.q_max, size=(5, 7)):
        np.testing.assert_allclose(c.fk(q, "tcp"), p.fk(q, "tcp"), atol=1e-12)
    np.testing.assert_allclose(c.v_max, p.v_max)
    np.testing.assert_allclose(c.q_home, p.q_home)


def _perturbed_panda(tmp_path: Path) -> Scenario:
    """The panda scenario with a URDF whose joint 3 offset is 1 mm longer than the MJCF's."""
    files = builtin_files("panda")
    text = files.urdf.read_text().replace('xyz="0 -0.316 0"', 'xyz="0 -0.317 0"', 1)
    assert text != files.urdf.read_text()
    bad = tmp_path / "panda_bad.urdf"
    bad.write_text(text)
    from dataclasses import replace

    return replace(scenarios.panda(4), robot=replace(files, urdf=bad))


def test_fk_check_refuses_a_different_chain(tmp_path: Path) -> None:
    pytest.importorskip("pinocchio")
    if not any(fk_check.installed(lib) for lib in ("pink", "placo")):
        pytest.skip("no URDF-reading peer installed")
    scenario = _perturbed_panda(tmp_path)
    report = fk_check.check_robot(scenario.robot, n_configs=3)
    assert not report["ok"]
    with pytest.raises(run.FkDisagreement):
        run.run_scenario(scenario, run.variants_for("panda")[:2], warmup=0, block=2)


# ---------------------------------------------------------------------------- one tick
def _one_tick_scenario(robot: str, dp: float, dr: float) -> Scenario:
    """A static frame target offset by dp (m) along x and dr (rad) about z, posture pulled."""
    files = builtin_files(robot)
    base = scenarios.BUILDERS[robot](2, 0)
    T0 = base.frames[0].poses[0].copy()
    c, s = np.cos(dr), np.sin(dr)
    Td = T0.copy()
    Td[:3, :3] = T0[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    Td[0, 3] += dp
    posture = PostureSpec(files.q_home + 0.05, gain=1.0, weight=1e-2)
    poses = np.repeat(Td[None], 3, axis=0)
    frame = FrameTarget("tcp", poses, np.zeros((3, 6)), moving=False)
    return Scenario(name=f"{robot}-one-tick", title="one tick", robot=files, dt=0.002,
                    n_ticks=2, q0=files.q_home.copy(), frames=(frame,), gain=25.0,
                    posture=posture)


def _qdot(variant: Variant, scenario: Scenario) -> np.ndarray:
    adapter = variant.make()
    adapter.setup(scenario.robot, scenario)
    return adapter.tick(0)


QPKIN = Variant("qpkin", "qpkin", {"feedforward": False})
QPKIN_SPLIT = Variant("qpkin split", "qpkin", {"feedforward": False, "split_frame": True})
PEER_VARIANTS = {
    "mink": Variant("mink", "mink"),
    "pink": Variant("pink", "pink"),
    "placo": Variant("placo", "placo"),
}


@pytest.mark.parametrize("lib", PEERS)
@pytest.mark.parametrize("robot", ["panda", "iiwa14"])  # redundant: the posture moves the arm
def test_same_qdot_at_zero_frame_error(robot: str, lib: str) -> None:
    pytest.importorskip(PEER_MODULE[lib])
    scenario = _one_tick_scenario(robot, 0.0, 0.0)
    ref = _qdot(QPKIN, scenario)
    assert np.max(np.abs(ref)) > 1e-3  # the posture pull makes it a non-trivial problem
    got = _qdot(PEER_VARIANTS[lib], scenario)
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL_SAME_QP)


@pytest.mark.parametrize("lib", ["mink", "pink"])
@pytest.mark.parametrize("robot", ["panda", "ur5e"])
def test_same_qdot_small_error_up_to_jlog(robot: str, lib: str) -> None:
    pytest.importorskip(PEER_MODULE[lib])
    scenario = _one_tick_scenario(robot, 1e-3, 1e-3)
    ref = _qdot(QPKIN, scenario)
    got = _qdot(PEER_VARIANTS[lib], scenario)
    assert np.max(np.abs(ref)) > 1e-2
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL_JLOG * np.max(np.abs(ref)))


@pytest.mark.parametrize("robot", ["panda", "ur5e"])
def test_placo_equals_qpkin_world_error_formulation(robot: str) -> None:
    pytest.importorskip("placo")
    scenario = _one_tick_scenario(robot, 1e-2, 2e-2)
    ref = _qdot(QPKIN_SPLIT, scenario)
    got = _qdot(PEER_VARIANTS["placo"], scenario)
    np.testing.assert_allclose(got, ref, rtol=0, atol=TOL_PLACO_SPLIT)


def test_mink_pink_agree_with_each_other() -> None:
    pytest.importorskip("mink")
    pytest.importorskip("pink")
    scenario = _one_tick_scenario("panda", 1e-2, 2e-2)
    np.testing.assert_allclose(_qdot(PEER_VARIANTS["pink"], scenario),
                               _qdot(PEER_VARIANTS["mink"], scenario), rtol=0, atol=1e-7)


# ---------------------------------------------------------------------------- run.py --quick
def test_run_quick_writes_json_and_readme(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# bench\n\nintro\n\n<!-- results:begin -->\nold\n<!-- results:end -->\n\n"
                      "tail\n")
    out = tmp_path / "results"
    rc = run.main(["--quick", "--ticks", "12", "--warmup", "2", "--block", "3",
                   "--scaling-joints", "7", "14", "--scaling-tasks", "1", "3",
                   "--out", str(out), "--readme", str(readme)])
    assert rc == 0
    for name in scenarios.NAMES:
        data = json.loads((out / f"{name}.json").read_text())  # strict JSON: no NaN
        assert data["machine"]["cpu"]
        assert data["machine"]["versions"]["qpkin"]
        results = data["cases"] if name == "scaling" else [data]
        for case in results:
            assert case["fk_check"]["ok"]
            labels = [v["label"] for v in case["variants"]]
            assert labels[0] == "qpkin"
            q = case["variants"][0]
            assert q["timing"]["n"] == 10
            assert q["timing"]["median_us"] > 0
            assert set(q["split_us"]) >= {"tasks", "limits", "solve", "post", "other"}
            assert q["failure"] is None
    text = readme.read_text()
    assert text.startswith("# bench\n\nintro\n")
    assert text.rstrip().endswith("tail")
    assert "old" not in text
    assert "| qpkin | daqp | yes |" in text


def test_service_hook_without_service_file(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(run, "SERVICE", tmp_path / "missing_service.py")
    assert run.run_service_hook(quick=True) == 0


# ---------------------------------------------------------------------------- tick_paths.py
def test_tick_paths_writes_json_and_renders(tmp_path: Path) -> None:
    from benchmarks import render, tick_paths

    out = tmp_path / "tick_paths.json"
    assert tick_paths.main(["--ticks", "40", "--warmup", "5", "--block", "5", "--no-startup",
                            "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    cases = data["cases"]
    assert {"one_level", "one_level_frame_speed", "one_level_velocity_active",
            "panda_circle_served", "iiwa14_nullspace"} <= set(cases)
    for c in cases.values():
        assert c["timing"]["n"] == 35 and c["timing"]["median_us"] > 0
    # the case meant to keep a velocity bound active does so (after the first ticks), the free
    # one never does
    assert cases["one_level_velocity_active"]["timing"]["active_fraction"] == 1.0
    assert cases["one_level"]["timing"]["active_fraction"] == 0.0
    assert {"served/one_level", "frame_speed/one_level", "velocity_active/one_level"} <= set(data["ratios"])
    doc = tmp_path / "doc.md"
    doc.write_text(f"intro\n\n{render.PATHS_BEGIN}\nold\n{render.PATHS_END}\n\ntail\n")
    render.render_tick_paths(tmp_path, (doc,))
    text = doc.read_text()
    assert "old" not in text and text.startswith("intro") and text.rstrip().endswith("tail")
    assert "| served/one_level |" in text and "`panda_circle` as served" in text


def test_unreachable_benchmark_runs_qpkin_and_mink(tmp_path: Path) -> None:
    from benchmarks import unreachable

    out = tmp_path / "unreachable.json"
    assert unreachable.main(["--robots", "planar3r", "--seconds", "3", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    runs = {(r["target"], r["stack"]): r for r in data["runs"]}
    assert {s for _, s in runs} == set(unreachable.STACKS)
    assert runs[("out", "qpkin")]["residual_speed_rad_s"] < 1e-2
    assert runs[("out", "qpkin")]["sign_changes"] == 0
    assert runs[("out", "mink-lm0")]["residual_speed_rad_s"] > 1.0  # swings at v_max (2 rad/s)


def test_service_benchmark_pacer_keeps_its_rate_sleeping_or_spinning() -> None:
    """benchmarks/service.py's pacer: n waits at 1 kHz take about n ms either way; the spinning
    one keeps the CPU busy through them (process CPU time ≈ wall time)."""
    import time

    from benchmarks import service

    for spin in (False, True):
        wait = service.pacer(1000.0, spin=spin)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(50):
            wait()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        assert 0.049 <= wall < 0.5, (spin, wall)
        if spin:
            assert cpu >= 0.5 * wall, (cpu, wall)


def test_service_benchmark_reports_the_polling_mode_targets_apart() -> None:
    """The verdicts and the rendered table keep the default mode's and the polling mode's
    targets apart, each from its own rows."""
    from benchmarks import service

    def rt(p99: float) -> dict[str, float]:
        return {"n": 100, "p50_us": p99 / 2, "p99_us": p99, "p99.9_us": 2 * p99, "max_us": 3 * p99}

    def stacks(p99: float) -> dict[str, object]:
        client = {t: {"round_trip": rt(p99), "unanswered": 0} for t in ("udp", "uds")}
        return {name: {"rate_hz": service.STACK_RATE_HZ[name], "python": client, "cpp": client,
                       "in_process": rt(p99 / 3)} for name in service.STACK_RATE_HZ}

    def sessions(p99: float) -> list[dict[str, object]]:
        return [{"sessions": 8, "stack": "one_level", "client": "cpp", "phases": "random",
                 "round_trip": rt(p99), "unanswered": 0, "answered": 40000}]

    res: dict[str, object] = {
        "ticks": 100, "warmup": 10, "floor": {"udp": rt(150.0)}, "stacks": stacks(600.0),
        "sessions": sessions(2500.0),
        "flood": {"within_2x": True, "quiet": {"round_trip": rt(600.0), "unanswered": 0},
                  "flooded": {"round_trip": rt(700.0), "unanswered": 0}, "flood_rate_per_s": 20000.0},
        "polling": {"busy_poll_us": 2000, "stacks": stacks(250.0), "sessions": sessions(900.0)},
        "machine": {"cpus": 2, "load_avg": (1.0, 1.0, 1.0)}, "date": "today",
    }
    res["verdicts"] = v = service.verdicts(res)
    assert v["cpp_uds: one_level p99 <= 300 us"] is False           # 600 µs, default mode
    assert v["polling: cpp_uds: one_level p99 <= 300 us"] is True   # 250 µs, polling mode
    assert v["polling: cpp_uds: one_level p99.9 <= 1 ms"] is True   # 500 µs
    assert v["8 sessions at 500 Hz (cpp drivers, random phases): p99 <= 1 ms"] is False
    assert v["polling: 8 sessions at 500 Hz (cpp drivers, random phases): p99 <= 1 ms"] is True
    table = service.markdown(res)
    default_line = next(ln for ln in table.splitlines() if ln.startswith("Targets, default mode"))
    polling_line = next(ln for ln in table.splitlines() if ln.startswith("Targets, polling mode"))
    assert "polling:" not in default_line and "garbage flood" in default_line
    assert "met: cpp_uds: one_level p99 <= 300 us" in polling_line
    assert "| **polling:** one_level, cpp uds polling and spin-paced, server `--busy-poll-us 2000` |" in table
