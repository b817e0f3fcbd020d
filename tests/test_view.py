"""The view's pieces: recordings replay the run, the drawn robot is the model, telemetry feeds it.

Independent truths: ``trajectory.csv`` of the same run (9 significant digits, so 1e-8 rad),
qpkin's own forward kinematics (``Robot.fk``, numba kernels, vs the view's ``mj_kinematics``;
1e-12 m), the MJCF text of a hand-written model (a capsule's ``fromto`` end points), and the
target a client set on a served session (1e-9). What rerun stores is float32 (1e-6 m).
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

import qpkin
from qpkin.view.frame import position_pose, task_targets
from qpkin.view.scene import Kinematics, limit_closeness, robot_geoms

rr = pytest.importorskip("rerun")

from qpkin.view import rerun_scene  # noqa: E402  (needs rerun)
from qpkin.view.publisher import DEFAULT_RATE_HZ  # noqa: E402
from qpkin.view.recording import joint_states  # noqa: E402

SEED = settings(derandomize=True, max_examples=40, deadline=None)


def _run(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "qpkin.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "COLUMNS": "200"}, stdin=subprocess.DEVNULL)


def test_a_recording_replays_the_frames_and_final_state_of_trajectory_csv(tmp_path: Path) -> None:
    rrd = tmp_path / "run.rrd"
    done = _run("run", "--duration", "1.5", "--out", str(tmp_path), "--record", str(rrd), "-q")
    assert done.returncode == 0, done.stdout + done.stderr
    rows = list(csv.DictReader((tmp_path / "trajectory.csv").open()))
    joints = [k for k in rows[0] if k.startswith("q_")]
    q_csv = np.array([[float(r[j]) for j in joints] for r in rows])
    dt = 0.002
    every = max(1, round(1.0 / (DEFAULT_RATE_HZ * dt)))
    expected_ticks = sorted(set(range(0, len(rows), every)) | {len(rows) - 1})
    rec = joint_states(rrd)
    assert rec.tick.tolist() == expected_ticks  # frame count and which ticks
    np.testing.assert_allclose(rec.q, q_csv[expected_ticks], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(rec.q[-1], q_csv[-1], rtol=1e-8, atol=1e-8)  # the final joint state
    np.testing.assert_allclose(rec.t, [float(rows[k]["t_s"]) for k in expected_ticks], atol=1e-9)
    assert f"recorded {len(expected_ticks)} frames" in done.stdout


def test_the_view_needs_an_existing_recording(tmp_path: Path) -> None:
    from qpkin.errors import InvalidInput

    with pytest.raises(InvalidInput, match="no such file"):
        joint_states(tmp_path / "missing.rrd")
    done = _run("view", str(tmp_path / "missing.rrd"), timeout=60)
    assert done.returncode == 2 and "no such file" in done.stderr


@pytest.mark.parametrize("name", ["panda", "ur5e", "iiwa14", "planar3r"])
@given(u=st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
@SEED
def test_the_drawn_frames_are_qpkins_forward_kinematics(name: str, u: list[float]) -> None:
    robot = qpkin.Robot.builtin(name)
    lo = np.where(np.isfinite(robot.q_min), robot.q_min, -np.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max, np.pi)
    q = lo + np.array(u[: robot.n]) * (hi - lo)
    kin = Kinematics(robot.model, robot.joint_names)
    kin.update(q)
    for frame in robot.frames:
        np.testing.assert_allclose(kin.frame_pose(frame), robot.fk(q, frame), atol=1e-12)


def test_every_visual_geom_of_a_builtin_is_drawn() -> None:
    robot = qpkin.Robot.builtin("panda")
    m = robot.model
    # the visual geoms are contype 0 (the bounding collision capsules, contype 2 in group 3, are
    # qpkin's collision model, not the robot's look)
    drawable = [g for g in range(m.ngeom) if int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_PLANE)
                and int(m.geom_contype[g]) == 0]
    collision = [g for g in range(m.ngeom) if int(m.geom_contype[g]) != 0]
    geoms = robot_geoms(m)
    assert len(geoms) == len(drawable) > 10
    assert collision and not {g.name for g in geoms} & {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, c)
                                                       for c in collision}
    assert {g.kind for g in geoms} <= {"capsule", "cylinder", "box", "sphere", "ellipsoid", "mesh"}


MJCF = """
<mujoco>
  <asset>
    <mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/>
  </asset>
  <worldbody>
    <body name="link">
      <joint name="j" type="hinge" axis="0 0 1" range="-1 1"/>
      <geom name="cap" type="capsule" fromto="0 0 0 0.1 0 0" size="0.02"/>
      <geom name="tet" type="mesh" mesh="tet" pos="0.3 0 0"/>
      <geom name="hidden" type="box" size="0.1 0.1 0.1" group="3"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_capsules_span_their_fromto_and_meshes_keep_their_vertices() -> None:
    model = mujoco.MjModel.from_xml_string(MJCF)
    geoms = {g.name: g for g in robot_geoms(model)}
    assert set(geoms) == {"cap", "tet"}  # group 3 is collision-only: not drawn
    cap = rerun_scene.geom_archetype(geoms["cap"], np.array([200.0, 200.0, 200.0]))
    start = np.array(cap.translations.as_arrow_array().to_pylist()[0])
    length = float(cap.lengths.as_arrow_array().to_pylist()[0])
    xyzw = np.array(cap.quaternions.as_arrow_array().to_pylist()[0])
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.array([xyzw[3], *xyzw[:3]]))
    end = start + R.reshape(3, 3) @ np.array([0.0, 0.0, length])
    # rerun's capsule runs from its origin to +z·length: the two end points are the fromto's
    # (rerun stores float32: 1e-6 m)
    ends = sorted([tuple(np.round(start, 6)), tuple(np.round(end, 6))])
    np.testing.assert_allclose(np.array(ends), [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], atol=1e-6)
    tet = geoms["tet"]
    assert tet.kind == "mesh" and tet.vertices is not None and tet.faces is not None
    mesh = rerun_scene.geom_archetype(tet, np.array([200.0, 200.0, 200.0]))
    verts = np.array(mesh.vertex_positions.as_arrow_array().to_pylist())
    # MuJoCo re-centres a mesh on its geom frame; placed back in the body frame it is the
    # tetrahedron of the XML, moved to the geom's pos (the geom frame's rotation is folded in).
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "tet")
    world = tet.vertices @ d.geom_xmat[gid].reshape(3, 3).T + d.geom_xpos[gid]
    np.testing.assert_allclose(np.sort(verts, axis=0), np.sort(world, axis=0), atol=1e-6)
    xml_vertices = np.array([[0.3, 0, 0], [0.4, 0, 0], [0.3, 0.1, 0], [0.3, 0, 0.1]])
    np.testing.assert_allclose(np.sort(world, axis=0), np.sort(xml_vertices, axis=0), atol=1e-6)


@given(
    lo=st.floats(-3.0, 0.0), span=st.floats(0.1, 6.0), u=st.floats(0.0, 1.0), margin=st.floats(0.0, 0.2)
)
@SEED
def test_limit_closeness_is_zero_inside_one_at_the_ends_and_follows_its_formula(
    lo: float, span: float, u: float, margin: float
) -> None:
    q_min, q_max = np.array([lo]), np.array([lo + span])
    q = np.array([lo + u * span])
    c = float(limit_closeness(q, q_min, q_max, margin)[0])
    d = min(u * span, (1 - u) * span)
    w = max(3 * margin, 0.1 * span)
    assert c == pytest.approx(min(max(1 - d / w, 0.0), 1.0), abs=1e-12)
    assert float(limit_closeness(q_min, q_min, q_max, margin)[0]) == 1.0
    assert float(limit_closeness(q_max, q_min, q_max, margin)[0]) == 1.0
    assert float(limit_closeness(np.array([lo + span / 2]), q_min, q_max, min(margin, span / 7))[0]) == 0.0
    assert float(limit_closeness(q, np.array([-np.inf]), np.array([np.inf]), margin)[0]) == 0.0


def test_a_served_sessions_telemetry_carries_targets_active_limits_and_task_frames() -> None:
    from qpkin.client import Client
    from qpkin.service.process import ServerProcess
    from qpkin.view.session import frame_from_telemetry, session_spec

    with ServerProcess() as srv, Client(srv.address, config_name="panda_circle", name="driver") as w:
        robot = qpkin.Robot.builtin("panda")
        q = robot.q_home.copy()
        T = robot.fk(q, "tcp")
        T[:3, 3] += [0.0, 0.05, 0.0]
        got: list[Any] = []
        subscribed = threading.Event()

        def observe() -> None:  # its own client, on its own thread (a Client is per thread)
            with Client(srv.address, session_id=w.session_id, role="observer", name="viewer") as obs:
                info.append(obs.info)
                frames = obs.telemetry(decimation=1, max_frames=20)
                subscribed.set()
                got.extend(frame_from_telemetry(m, obs.info.dt) for m in frames)

        info: list[Any] = []
        th = threading.Thread(target=observe, daemon=True)
        th.start()
        assert subscribed.wait(30)
        time.sleep(0.5)  # the WatchTelemetry stream opens on the first read
        for _ in range(200):
            cmd = w.tick(q, targets={"tcp": {"pose": T}})
            q = cmd.q_next
            if not th.is_alive():
                break
        th.join(30)
        spec = session_spec(info[0], None, (0, 0), "127.0.0.1")
        assert [(f.task, f.frame, f.root) for f in spec.frames] == [("tcp", "tcp", None)]
    assert len(got) == 20
    fr = [f for f in got if f is not None][-1]
    np.testing.assert_allclose(fr.targets["tcp"], T, atol=1e-9)
    assert fr.status in ("ok", "constrained")
    assert any(f is not None and f.active_limits for f in got)  # the step starts on the accel bound
    assert set(fr.errors) == {"tcp", "posture"}


def test_task_targets_are_copies_in_world_poses() -> None:
    ctrl = qpkin.Controller(
        qpkin.Robot.builtin("panda"),
        tasks=[qpkin.tasks.FrameTask("tcp", frame="tcp"), qpkin.tasks.PositionTask("elbow", frame="elbow")],
    )
    T = np.eye(4)
    T[:3, 3] = [0.4, 0.1, 0.5]
    ctrl.set_target("tcp", pose=T)
    ctrl.set_target("elbow", position=[0.1, 0.2, 0.3])
    got = task_targets(ctrl.tasks)
    np.testing.assert_array_equal(got["tcp"], T)
    np.testing.assert_array_equal(got["elbow"], position_pose([0.1, 0.2, 0.3]))
    T[0, 3] = 9.0
    assert got["tcp"][0, 3] == 0.4


def test_the_status_panel_names_status_errors_and_active_limits() -> None:
    from qpkin import config
    from qpkin.view.frame import ViewFrame
    from qpkin.view.publisher import make_scene, spec_for_config

    cfg = config.load(config.packaged("panda_circle"))
    spec = spec_for_config(cfg)
    rec = rr.RecordingStream("qpkin_test")
    scene = make_scene(spec, rec)
    fr = ViewFrame(tick=7, t=0.014, q=np.zeros(7), status="constrained", solve_time_s=42e-6,
                   errors={"tcp": np.array([1e-3, 0, 0, 0, 0, 2e-3]), "posture": np.full(7, 1e-2)},
                   targets={}, active_limits=("joint_velocity:joint3:upper",))
    text = scene.status_markdown(fr)
    assert "tick** 7" in text and "`constrained`" in text and "42 µs" in text
    assert "position 1 mm" in text and "orientation 2 mrad" in text
    assert "joint_velocity:joint3:upper" in text

    assert "| tcp | position 1 mm, orientation 2 mrad | — |" in text  # making progress


def test_the_status_panel_shows_the_tasks_that_make_no_progress() -> None:
    """A run's frames carry Command.stalled; the panel marks the task and says why, and a served
    session's telemetry message (status.stall_message) gives the same mapping back."""
    from qpkin import config, status
    from qpkin.view.frame import ViewFrame
    from qpkin.view.publisher import make_scene, spec_for_config

    scene = make_scene(spec_for_config(config.load(config.packaged("panda_circle"))),
                       rr.RecordingStream("qpkin_test"))
    stalled = {"tcp": "held by joint_position_damper:joint4:upper, joint_velocity:joint2:lower"}
    fr = ViewFrame(tick=9, t=0.018, q=np.zeros(7), status="constrained", solve_time_s=1e-5,
                   errors={"tcp": np.array([0.5, 0, 0, 0, 0, 0]), "posture": np.zeros(7)},
                   targets={}, stalled=stalled)
    text = scene.status_markdown(fr)
    assert f"| tcp | position 500 mm, orientation 0 mrad | **none: {stalled['tcp']}** |" in text, text
    assert "| posture |" in text and text.count("**none:") == 1
    assert status.stalled_from_message(status.stall_message(stalled)) == stalled
    assert status.stalled_from_message("solver daqp failed at level 0: failed") == {}


@seed(16)
@settings(max_examples=60, deadline=None)
@given(st.dictionaries(
    st.text(st.characters(exclude_characters="(;"), min_size=1, max_size=12).filter(
        lambda s: s == s.strip()),
    st.sampled_from(["unreachable", "held by joint_velocity:joint1:upper",
                     "held by joint_position_damper:joint4:upper, joint_velocity:joint2:lower"]),
    max_size=4))
def test_the_stall_message_reads_back_for_any_task_names(stalled: dict[str, str]) -> None:
    """Task names are the user's (YAML): the message the service sends gives the mapping back."""
    from qpkin import status

    message = status.stall_message(stalled)
    assert status.stalled_from_message(message) == (stalled or {})
