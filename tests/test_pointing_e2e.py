"""AxisAlignTask and LookAtTask end to end: YAML (``qpkin validate``, ``qpkin run`` in a real
process) and the service (a real ``qpkin serve`` process, the Python client setting targets).

References: the in-process controller built by hand from the same classes (YAML and the service
must equal it: 1e-12 in-process, 1e-9 through the wire), the analytic decay θ₀ e^{−K t} (explicit
Euler: θ_k = θ₀ (1 − KΔt)^k to the curvature slack of tests/test_pointing_tasks.py), and the
feedforward bound of a moving point (2 mrad after the transient).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import qpkin
import qpkin.config as qc
from qpkin import limits, tasks

ROOT = Path(__file__).resolve().parents[1]
QPKIN = [sys.executable, "-m", "qpkin.cli"]
DT = 0.002
K = 10.0
#: The tilted direction of the axis-align config: 0.3 rad from −z about y (unit to 1e-5).
DIRECTION = (0.29552, 0.0, -0.95534)
THETA0 = 0.3
#: The circle the look-at point runs on (m, s).
CENTER, RADIUS, PERIOD = (0.307, 0.0, 0.05), 0.15, 2.0
#: Max pointing error after the transient with feedforward (rad), as in test_pointing_tasks.
FF_BOUND = 2e-3

LOOK_YAML = textwrap.dedent(
    f"""\
    name: panda_look_at
    robot: {{builtin: panda}}
    controller: {{dt: {DT}}}
    tasks:
      - {{name: camera, kind: look_at, frame: tcp, axis: [0.0, 0.0, 1.0], gain: {K}}}
      - {{name: posture, kind: posture, gain: 1.0, priority: 1}}
    limits:
      - {{kind: joint_position, margin: 0.05}}
      - {{kind: joint_velocity}}
    trajectory: {{task: camera, kind: circle, radius: {RADIUS}, period: {PERIOD}, center: {list(CENTER)}}}
    """
)
ALIGN_YAML = textwrap.dedent(
    f"""\
    name: panda_axis_align
    robot: {{builtin: panda}}
    controller: {{dt: {DT}}}
    tasks:
      - name: tool
        kind: axis_align
        frame: tcp
        axis: [0.0, 0.0, 1.0]
        gain: {K}
        target: {{direction: {list(DIRECTION)}}}
      - {{name: posture, kind: posture, gain: 1.0, priority: 1}}
    limits:
      - {{kind: joint_position, margin: 0.05}}
      - {{kind: joint_velocity}}
    """
)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _by_hand(kind: str) -> qpkin.Controller:
    robot = qpkin.Robot.builtin("panda")
    task: tasks.Task
    if kind == "look_at":
        task = tasks.LookAtTask("camera", frame="tcp", axis=[0, 0, 1], gain=K)
    else:
        task = tasks.AxisAlignTask("tool", frame="tcp", axis=[0, 0, 1], gain=K)
    ctrl = qpkin.Controller(
        robot, [task, tasks.PostureTask("posture", gain=1.0, priority=1)],
        [limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit()], dt=DT,
    )  # fmt: skip
    if kind == "axis_align":
        ctrl.set_target("tool", direction=DIRECTION)
    return ctrl


def _circle(t: float) -> tuple[np.ndarray, np.ndarray]:
    w = 2 * np.pi / PERIOD
    c, s = np.cos(w * t), np.sin(w * t)
    return np.array(CENTER) + RADIUS * np.array([c, s, 0.0]), RADIUS * w * np.array([-s, c, 0.0])


# ----------------------------------------------------------------------------- YAML
def test_yaml_builds_the_controllers_python_builds() -> None:
    """The registry's schema and builder: 300 ticks of each config equal the hand-built stack."""
    look = qc.loads(LOOK_YAML)
    assert [t.kind for t in look.tasks] == ["look_at", "posture"]
    for text, kind in ((LOOK_YAML, "look_at"), (ALIGN_YAML, "axis_align")):
        cfg = qc.loads(text)
        from_yaml, by_hand = cfg.build_controller(), _by_hand(kind)
        robot = from_yaml.robot
        ref = cfg.build_reference(robot, cfg.initial_q(robot)) if kind == "look_at" else None
        q = from_yaml.robot.q_home.copy()
        for k in range(300):
            if ref is not None:
                ref.apply(from_yaml, k * DT)
                x, v = _circle(k * DT)
                by_hand.set_target("camera", position=x, velocity=v)
            a, b = from_yaml.step(q), by_hand.step(q)
            np.testing.assert_allclose(a.qdot, b.qdot, rtol=0, atol=1e-12)
            q = a.q_next


def test_the_schema_describes_the_new_kinds() -> None:
    defs = qc.json_schema()["$defs"]
    look, align = defs["LookAtTaskSpec"]["properties"], defs["AxisAlignTaskSpec"]["properties"]
    assert {"frame", "axis", "target_point", "target"} <= set(look)
    assert {"frame", "axis", "direction", "target"} <= set(align)
    assert "non-zero" in align["direction"]["description"]


@pytest.mark.parametrize(
    ("text", "old", "new", "problem"),
    [
        (LOOK_YAML, "axis: [0.0, 0.0, 1.0]", "axis: [0.0, 0.0, 0.0]",
         "tasks[0].axis (line 5): must be a non-zero 3-vector"),
        (ALIGN_YAML, f"direction: {list(DIRECTION)}", "direction: [0.0, 0.0, 0.0]",
         "tasks[0].direction (line 5): must be a non-zero 3-vector"),
        (ALIGN_YAML, f"gain: {K}", "gain: [10.0, 5.0]",
         "tasks[0].gain (line 9): must be the same on both rows"),
        (LOOK_YAML, "frame: tcp", "frame: camera_link",
         "tasks[0].frame (line 5): unknown frame 'camera_link'"),
    ],
)
def test_qpkin_validate_names_the_field(text: str, old: str, new: str, problem: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    assert old in text
    path.write_text(text.replace(old, new, 1))
    proc = subprocess.run([*QPKIN, "validate", str(path)], capture_output=True, text=True, env=_env(),
                          timeout=120)  # fmt: skip
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert problem in proc.stdout + proc.stderr


def _column(csv_path: Path, name: str) -> np.ndarray:
    with csv_path.open() as f:
        return np.array([float(row[name]) for row in csv.DictReader(f)])


def test_qpkin_run_on_each_config(tmp_path: Path) -> None:
    """`qpkin run` in a real process: exit 0, the pointing error in the summary and metrics;
    the look-at point on its circle tracked within 2 mrad after the transient; the axis-align
    error decaying as θ₀ (1 − KΔt)^k (the tick map of θ₀ e^{−Kt})."""
    for name, text in (("look", LOOK_YAML), ("align", ALIGN_YAML)):
        cfg, out = tmp_path / f"{name}.yaml", tmp_path / name
        cfg.write_text(text)
        proc = subprocess.run(
            [*QPKIN, "run", str(cfg), "--duration", "2.5", "--out", str(out), "--quiet"],
            capture_output=True, text=True, env=_env(), timeout=300,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "pointing" in proc.stdout
        for f in ("report.png", "metrics.json", "trajectory.csv"):
            assert (out / f).is_file(), f
        metrics = json.loads((out / "metrics.json").read_text())
        if name == "look":
            m = metrics["tasks"]["camera"]
            assert m["kind"] == "look_at"
            print(f"qpkin run look_at: max after transient {m['pointing_max_after_transient_mrad']:.3f} mrad")
            assert m["pointing_max_after_transient_mrad"] <= FF_BOUND * 1e3
            assert m["pointing_max_mrad"] > 100.0  # it started off the point: the transient is real
        else:
            m = metrics["tasks"]["tool"]
            assert m["kind"] == "axis_align"
            err = _column(out / "trajectory.csv", "err_tool_pointing_mrad") * 1e-3
            k = np.arange(len(err))
            model = THETA0 * (1 - K * DT) ** k
            dev = np.abs(err - model)
            print(f"qpkin run axis_align: max |θ − θ₀(1−KΔt)^k| = {dev.max() * 1e3:.3f} mrad "
                  f"over {len(k)} ticks")
            assert err[0] == pytest.approx(THETA0, abs=1e-5)
            assert dev.max() <= 0.005 * THETA0  # the curvature slack of test_pointing_tasks
            assert err[-1] < 1e-7


# ----------------------------------------------------------------------------- the service
def test_both_kinds_through_qpkin_serve_and_the_client() -> None:
    """One real server, one session per config: the announced kinds and wire kinds, moving
    targets with feedforward set by the client every tick (look_at: the ``position`` wire kind;
    axis_align: ``values``), the replies equal to an in-process controller to 1e-9, the pointing
    error within 2 mrad after 1 s, and bad targets rejected with the field named."""
    from qpkin.client import Client
    from qpkin.service.process import ServerProcess

    service = "service: {state_timeout_s: 5.0, target_timeout_s: 5.0}\n"
    with ServerProcess(env={"PYTHONPATH": str(ROOT)}, args=["--allow-config-upload"]) as server:
        for kind, text in (("look_at", LOOK_YAML.split("trajectory:")[0]), ("axis_align", ALIGN_YAML)):
            name = "camera" if kind == "look_at" else "tool"
            with Client(server.address, config_yaml=text + service, name=f"pointing-{kind}") as client:
                info = client.info
                assert info.task_kinds[name] == kind
                assert info.target_kinds[name] == ("position" if kind == "look_at" else "values")
                local = _by_hand(kind)
                robot = local.robot
                q = robot.q_home.copy()
                client.tick(q)  # the first tick of a stream holds; the server initialised at q
                local.step(q)
                local.reset()
                worst, errors = 0.0, []
                w = np.array([0.0, 0.0, np.pi])
                for k in range(750):
                    t = k * DT
                    if kind == "look_at":
                        x, v = _circle(t)
                        target = {"position": x, "velocity": v}
                    else:  # the direction turning on a cone about z at π rad/s
                        d = np.array([np.sin(THETA0) * np.cos(np.pi * t), np.sin(THETA0) * np.sin(np.pi * t),
                                      -np.cos(THETA0)])  # fmt: skip
                        target = {"direction": d, "angular_velocity": w}
                    remote = client.tick(q, targets={name: target})
                    local.set_target(name, **target)
                    mine = local.step(q)
                    assert remote.status in (qpkin.Status.OK, qpkin.Status.CONSTRAINED), remote.message
                    worst = max(worst, float(np.max(np.abs(remote.qdot - mine.qdot))))
                    errors.append(float(np.linalg.norm(remote.errors[name])))
                    q = remote.q_next
                after = max(errors[500:])
                print(f"service {kind}: |remote − local| ≤ {worst:.1e} rad/s, max error after 1 s "
                      f"{after * 1e3:.3f} mrad")
                assert worst <= 1e-9
                assert after <= FF_BOUND
                bad_key = "position" if kind == "look_at" else "direction"
                with pytest.raises(qpkin.InvalidInput) as exc:
                    client.set_targets({name: {bad_key: [0.0, float("nan"), 0.0]}})
                # the wire checks numbers first and names the proto field (qpkin.wire)
                assert exc.value.field == (
                    "targets[0].position.position.y" if kind == "look_at"
                    else "targets[0].values.entries[0].values[1]"
                ), exc.value.field
                if kind == "axis_align":
                    with pytest.raises(qpkin.InvalidInput) as exc:
                        client.set_targets({name: {"direction": [0.0, 0.0, 0.0]}})
                    assert exc.value.field == "tool.direction"
                    assert "non-zero" in str(exc.value)
                    with pytest.raises(qpkin.InvalidInput) as exc:
                        client.set_targets({name: {"direction": [0.0, 1.0]}})
                    assert exc.value.field == "tool.direction"


def test_the_run_report_draws_the_line_of_sight_against_the_point() -> None:
    """`qpkin run`'s path panels: for a look-at task the drawn "actual" is the point of the line
    of sight nearest the target (LookAtTask.actual_point), so after the transient it lies on the
    point's circle within ρ·θ (ρ ≤ 0.5 m, θ ≤ 2 mrad: 1 mm)."""
    from qpkin.run import runner

    result = runner.run(qc.loads(LOOK_YAML), duration=2.0)
    assert result.ok
    actual, desired = result.log.path["camera"], result.log.target_path["camera"]
    after = slice(round(1.0 / DT), None)
    gap = np.linalg.norm(actual[after] - desired[after], axis=1)
    radius = np.linalg.norm(desired[after, :2] - np.array(CENTER[:2]), axis=1)
    print(f"report path: line of sight within {gap.max() * 1e3:.3f} mm of the point after 1 s")
    assert gap.max() <= 1e-3
    np.testing.assert_allclose(radius, RADIUS, atol=1e-9)  # the desired path is the point's circle


def test_a_multi_task_csv_drives_the_look_at_point(tmp_path: Path) -> None:
    """`trajectory: {kind: multi_task}` with a `camera.x, .y, .z` group (the look-at task's
    ``position`` wire kind gives it the columns): the target passes through the waypoints and the
    axis follows it within 2 mrad after the transient (the spline's velocity as feedforward)."""
    from qpkin.run import runner

    waypoints = np.array([[0.0, 0.45, 0.0, 0.05], [1.0, 0.45, 0.15, 0.05], [2.0, 0.30, 0.15, 0.10],
                          [3.0, 0.30, -0.10, 0.05]])  # fmt: skip
    csv_path = tmp_path / "point.csv"
    lines = ["t,camera.x,camera.y,camera.z"] + [",".join(f"{v:g}" for v in row) for row in waypoints]
    csv_path.write_text("\n".join(lines) + "\n")
    text = LOOK_YAML.split("trajectory:")[0] + f"trajectory: {{kind: multi_task, path: {csv_path}}}\n"
    result = runner.run(qc.loads(text), duration=3.0)
    assert result.ok
    target = result.log.target_path["camera"]
    for t, *p in waypoints[:-1]:
        np.testing.assert_allclose(target[round(t / DT)], p, atol=1e-9)
    m = result.metrics["tasks"]["camera"]
    print(f"multi-task csv look_at: max after transient {m['pointing_max_after_transient_mrad']:.3f} mrad")
    assert m["pointing_max_after_transient_mrad"] <= FF_BOUND * 1e3
