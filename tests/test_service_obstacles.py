"""Obstacles through the service: updates in a ControlRequest and by SetObstacles, the staleness
rule, the constant-velocity prediction between updates, bad updates, and telemetry.

The session tests use a fake clock (no gRPC). The end-to-end tests start a real ``qpkin serve``
process on ephemeral ports and move a ball past the Panda's elbow at 0.3 m/s over the gRPC
Control stream, over UDP, and from a second (commander) client; the distance after every tick is
measured independently (:class:`obstacle_truth.DistanceTruth`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from obstacle_truth import DistanceTruth

import qpkin
import qpkin.config as qc
from qpkin import Status
from qpkin.client import Client
from qpkin.proto.qpkin.v1 import controller_pb2 as pb
from qpkin.robot import builtin_model_path
from qpkin.service import convert
from qpkin.service.configs import load_session_config
from qpkin.service.process import ServerProcess
from qpkin.service.session import PermissionDenied, Registry, Role, Session, TickResult
from qpkin.trajectory import ConstantTwist

DT = 0.002
SLACK = 1e-4  # m: d ≥ d_safe − SLACK after every step
MAX_AGE = 0.05  # s


def dodge_yaml(max_age: float | None = MAX_AGE, state_timeout: float | None = None) -> str:
    """The packaged panda_dodge config, with the ball watched by the staleness rule (and a
    longer state timeout for the end-to-end runs, which a loaded machine may stall)."""
    text = qc.packaged("panda_dodge").read_text()
    if max_age is not None:
        text = text.replace("    # max_age_s: 0.1 ", f"    max_age_s: {max_age} ")
        assert f"max_age_s: {max_age}" in text
    if state_timeout is not None:
        text += f"\nservice:\n  state_timeout_s: {state_timeout}\n"
    return text


#: The end-to-end sessions: a ball watched by the staleness rule, timeouts a stall cannot trip.
E2E_YAML = dodge_yaml(max_age=10.0, state_timeout=10.0)


def ball_motion() -> ConstantTwist:
    """The ball of panda_dodge: its configured pose and motion (in closed form)."""
    (ball,) = qc.loads(dodge_yaml()).obstacles
    assert ball.motion is not None and ball.motion.kind == "twist"
    T = np.eye(4)
    T[:3, 3] = ball.position
    return ConstantTwist(T, ball.motion.twist, ball.motion.t0, ball.motion.duration)


class Rig:
    """A panda_dodge session with one writer and a fake clock."""

    def __init__(self, max_age: float | None = MAX_AGE) -> None:
        self.cfg = load_session_config(yaml_text=dodge_yaml(max_age))
        self.ctrl = self.cfg.build()
        self.now = 100.0
        self.session: Session = Registry().create(self.cfg, self.ctrl, self.now)
        self.writer = self.session.attach("driver", Role.WRITER, self.now)
        self.stream = self.session.open_stream(self.writer.client_id, self.now)
        self.seq = 0
        self.q = self.ctrl.robot.q_home.copy()

    def tick(self, obstacles: list[pb.ObstacleUpdate] | None = None, advance: float = DT) -> TickResult:
        self.now += advance
        self.seq += 1
        req = pb.ControlRequest(seq=self.seq, q=self.q.tolist(), obstacles=obstacles or [])
        r = self.session.tick(self.stream, convert.parse_control(req, self.ctrl), self.now)
        if r.q_next.size and r.status is not Status.INVALID_INPUT:
            self.q = r.q_next
        return r

    def ball(self) -> np.ndarray:
        return np.array(self.session.obstacles["ball"].pose)


def update(T: np.ndarray, V: Any = None) -> pb.ObstacleUpdate:
    return qpkin.wire.obstacle_to_proto("ball", T, V)


def pose_at(p: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


# ---------------------------------------------------------------------- the session
def test_an_update_moves_the_obstacle_and_the_reply_carries_its_distances() -> None:
    rig = Rig()
    rig.tick([update(pose_at([-0.2, 0.6, 0.78]))])
    T = pose_at([-0.2, 0.12, 0.78])  # close to the elbow
    r = rig.tick([update(T)])
    np.testing.assert_array_equal(rig.ball(), T)
    assert r.status in (Status.OK, Status.CONSTRAINED)
    truth = DistanceTruth(
        builtin_model_path("panda"), rig.ctrl.robot.joint_names, {"ball": ("sphere", [0.05])}
    )
    ball_pairs = {k: v for k, v in r.distances.items() if k.endswith("|ball")}
    assert ball_pairs, r.distances
    # the reply's distance of the closest ball pair is the independent one at the measured q
    d_truth = truth.min_distance(np.asarray(rig.session.last_q), {"ball": T})
    assert abs(min(ball_pairs.values()) - d_truth) < 1e-9


def test_a_stale_obstacle_stops_the_robot_and_a_fresh_update_resumes() -> None:
    rig = Rig()
    T = pose_at([-0.2, 0.6, 0.78])
    rig.tick([update(T)])
    for _ in range(5):
        r = rig.tick([update(T)])
        assert r.status in (Status.OK, Status.CONSTRAINED), r.message
    a_max = rig.session.a_max
    assert a_max is not None
    rig.session.ctrl.qdot_prev = np.full(7, 0.5)  # moving: the stop must ramp down
    prev = np.full(7, 0.5)
    stopped = False
    for _ in range(200):  # no update for 0.4 s
        r = rig.tick()
        age = rig.now - rig.session.obstacle_time["ball"]
        if age <= MAX_AGE:
            assert r.status is not Status.STALE_TARGET
            prev = rig.ctrl.qdot_prev.copy()
            continue
        assert r.status is Status.STALE_TARGET, (age, r.message)
        assert r.watchdog == "stale_obstacle" and "'ball'" in r.message and "max_age_s" in r.message
        assert np.all(np.abs(r.qdot - prev) <= a_max * DT + 1e-12)  # within the acceleration bound
        prev = r.qdot
        stopped = stopped or not r.qdot.any()
    assert stopped, "the command never reached zero"
    assert rig.session.watchdog_trips == 1
    r = rig.tick([update(T)])
    assert r.status in (Status.OK, Status.CONSTRAINED), r.message


def test_an_obstacle_never_updated_is_stale_from_the_session_start() -> None:
    rig = Rig()
    rig.tick()  # the first tick holds
    r = rig.tick(advance=MAX_AGE + 0.01)
    assert r.status is Status.STALE_TARGET and r.watchdog == "stale_obstacle"
    fixture = Rig(max_age=None)  # without max_age_s the obstacle is a fixture: never stale
    fixture.tick()
    r = fixture.tick(advance=0.09)
    assert r.status in (Status.OK, Status.CONSTRAINED), r.message


def test_between_updates_the_obstacle_moves_with_its_last_twist() -> None:
    rig = Rig(max_age=1.0)
    T0 = pose_at([-0.2, 0.6, 0.78])
    V = np.array([0.0, -0.3, 0.0, 0.0, 0.0, 0.5])
    rig.tick([update(T0, V)])  # applied before this tick: τ = 0 at it
    for k in range(1, 16):
        rig.tick(advance=DT * (1 + k % 3))  # the server clock's jitter does not matter
        tau = k * DT  # the ticks since the update, times Δt
        expected = ConstantTwist(T0, V).sample(tau).pose  # p0 + v τ, exp([ω] τ) R0
        np.testing.assert_allclose(rig.ball()[:3, 3], T0[:3, 3] + V[:3] * tau, atol=1e-12)
        np.testing.assert_allclose(rig.ball(), expected, atol=1e-12)


@pytest.mark.parametrize(
    ("msg", "field", "words"),
    [
        (
            pb.ObstacleUpdate(
                name="bal", pose=pb.Pose(position=pb.Vector3(x=0.1), orientation=pb.Quaternion(w=1))
            ),
            "obstacles[0].name",
            "unknown obstacle 'bal'",
        ),
        (
            pb.ObstacleUpdate(
                name="ball", pose=pb.Pose(position=pb.Vector3(x=float("nan")), orientation=pb.Quaternion(w=1))
            ),
            "obstacles[0].pose.position.x",
            "NaN",
        ),
        (
            pb.ObstacleUpdate(
                name="ball", pose=pb.Pose(position=pb.Vector3(x=0.1), orientation=pb.Quaternion(w=0.9))
            ),
            "obstacles[0].pose.orientation",
            "unit quaternion",
        ),
        (
            pb.ObstacleUpdate(name="ball", pose=pb.Pose(position=pb.Vector3(x=0.1))),
            "obstacles[0].pose.orientation",
            "missing",
        ),
        (
            pb.ObstacleUpdate(name="ball", twist=pb.Twist(linear=pb.Vector3(y=float("inf")))),
            "obstacles[0].twist.linear.y",
            "NaN or Inf",
        ),
        (pb.ObstacleUpdate(name="ball", twist=pb.Twist(frame=7)), "obstacles[0].twist.frame", "unknown"),
        (
            pb.ObstacleUpdate(
                name="ball", pose=pb.Pose(position=pb.Vector3(x=5e3), orientation=pb.Quaternion(w=1))
            ),
            "obstacles[0].pose.position.x",
            "exceeds",
        ),
    ],
)
def test_a_bad_update_is_invalid_input_naming_the_field_and_changes_nothing(
    msg: pb.ObstacleUpdate, field: str, words: str
) -> None:
    rig = Rig()
    T = pose_at([-0.2, 0.6, 0.78])
    rig.tick([update(T)])
    version, stamp = rig.session.obstacles_version, rig.session.obstacle_time["ball"]
    r = rig.tick([update(pose_at([0.5, 0.5, 0.5])), msg])  # all or nothing: the good one neither
    in_tick = field.replace("obstacles[0]", "obstacles[1]")
    assert r.status is Status.INVALID_INPUT and r.field == in_tick and words in r.message, (
        r.field,
        r.message,
    )
    np.testing.assert_array_equal(r.qdot, np.zeros(7))
    np.testing.assert_array_equal(rig.ball(), T)
    assert rig.session.obstacles_version == version and rig.session.obstacle_time["ball"] == stamp
    with pytest.raises(qpkin.InvalidInput) as info:
        convert.parse_obstacles([msg], rig.ctrl)
    assert info.value.field == field


def test_an_observer_may_not_move_obstacles() -> None:
    rig = Rig()
    observer = rig.session.attach("viewer", Role.OBSERVER, rig.now)
    with pytest.raises(PermissionDenied):
        rig.session.set_obstacles(observer.client_id, (), rig.now)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"pose": np.eye(3)}, "obstacles.ball.pose"),
        ({"pose": np.full((4, 4), np.nan)}, "obstacles.ball.pose"),
        ({"twist": [0.0] * 5}, "obstacles.ball.twist"),
        ({"twist": [0.0] * 6, "twist_frame": "body"}, "obstacles.ball.twist_frame"),
        ({"twist_frame": "local"}, "obstacles.ball.twist_frame"),
    ],
)
def test_the_client_refuses_a_wrong_shape_naming_the_field(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(qpkin.InvalidInput) as info:
        qpkin.wire.obstacle_to_proto(
            "ball", kwargs.get("pose"), kwargs.get("twist"), kwargs.get("twist_frame")
        )
    assert info.value.field == field


# ---------------------------------------------------------------------- a real server
@pytest.fixture(scope="module")
def server() -> Iterator[ServerProcess]:
    with ServerProcess(udp=0, args=("--allow-config-upload",)) as srv:
        yield srv


TICKS = 1750  # 3.5 s: the ball passes the elbow (closest near t = 3.1 s)


#: A commander's updates come every this many ticks (31 Hz at 500 Hz), the session predicts between.
COMMANDER_EVERY = 16


def drive(writer: Client, commander: Client | None, note: str) -> float:
    """Tick the writer in lockstep (an ideal plant: θ ← q_next) while the ball moves; the ball's
    pose and twist at t go in every tick, or from the commander every
    :data:`COMMANDER_EVERY` ticks just before one. Returns the smallest independent distance
    after any step."""
    motion = ball_motion()
    ctrl = qc.loads(dodge_yaml()).build_controller()
    truth = DistanceTruth(builtin_model_path("panda"), ctrl.robot.joint_names, {"ball": ("sphere", [0.05])})
    (lim,) = [x for x in ctrl.limits if isinstance(x, qpkin.limits.CollisionAvoidanceLimit)]
    q = ctrl.robot.q_home.copy()
    closest = np.inf
    reported = np.inf
    for k in range(TICKS):
        s = motion.sample(k * DT)
        d = truth.min_distance(q, {"ball": s.pose})  # the state this tick measures: after step k−1
        closest = min(closest, d)
        assert d >= lim.d_safe - SLACK, f"{note}, tick {k}: {d} m < d_safe {lim.d_safe} m"
        update_ = {"ball": {"pose": s.pose, "twist": s.twist, "twist_frame": "world"}}
        if commander is not None:
            if k % COMMANDER_EVERY == 0:
                commander.set_obstacles(update_)
            cmd = writer.tick(q)
        else:
            cmd = writer.tick(q, obstacles=update_)
        assert cmd.status in (Status.OK, Status.CONSTRAINED), (k, cmd.status, cmd.message)
        ball = [v for p, v in cmd.distances.items() if p.endswith("|ball")]
        if ball:
            reported = min(reported, min(ball))
        q = cmd.q_next
    assert closest < lim.d_safe + 0.005, closest  # the limit had to act
    assert reported >= lim.d_safe - SLACK  # the server's own distances agree
    return closest


@pytest.mark.parametrize("transport", ["grpc", "udp"])
def test_a_moving_ball_over_the_service_stays_beyond_d_safe(server: ServerProcess, transport: str) -> None:
    with Client(
        server.address,
        config_yaml=E2E_YAML,
        transport=transport,
        tick_timeout=2.0,
        name=f"driver-{transport}",
    ) as writer:
        assert writer.info.obstacles == {"ball": ("sphere", (0.05,), 10.0)}
        drive(writer, None, transport)


def test_a_commander_moves_the_ball_with_set_obstacles(server: ServerProcess) -> None:
    with (
        Client(server.address, config_yaml=E2E_YAML, name="driver") as writer,
        Client(server.address, session_id=writer.session_id, role="commander", name="perception") as cmdr,
    ):
        drive(writer, cmdr, "commander")
        version = cmdr.set_obstacle("ball", pose=pose_at([-0.2, 0.6, 0.78]))
        assert version == -(-TICKS // COMMANDER_EVERY) + 1
        status = writer.status()
        assert status.obstacles_version == version
        (ball,) = status.obstacles
        assert ball.name == "ball" and ball.pose.position.y == pytest.approx(0.6) and 0 <= ball.age_s < 10.0
        # bad updates are refused naming the field, and change nothing
        bad = pb.SetObstaclesRequest(
            session_id=cmdr.session_id,
            client_id=cmdr.client_id,
            obstacles=[
                pb.ObstacleUpdate(
                    name="ball", pose=pb.Pose(position=pb.Vector3(x=0.3), orientation=pb.Quaternion(w=2))
                )
            ],
        )
        r = cmdr._unary("SetObstacles", bad)
        assert r.status == pb.STATUS_INVALID_INPUT and r.field == "obstacles[0].pose.orientation", r
        bad.obstacles[0].name = "bal"
        r = cmdr._unary("SetObstacles", bad)
        assert r.status == pb.STATUS_INVALID_INPUT and r.field == "obstacles[0].name" and "'bal'" in r.message
        with pytest.raises(qpkin.InvalidInput) as info:
            cmdr.set_obstacle("bal", pose=np.eye(4))
        assert info.value.field == "obstacles.bal"
        again = writer.status()
        assert again.obstacles_version == version
        assert again.obstacles[0].pose.position.y == pytest.approx(0.6)


def test_telemetry_carries_distances_witness_points_and_obstacle_poses(server: ServerProcess) -> None:
    with (
        Client(server.address, config_yaml=E2E_YAML, name="driver") as writer,
        Client(server.address, session_id=writer.session_id, role="observer", name="viewer") as obs,
    ):
        T = pose_at([-0.2, 0.12, 0.78])
        q = qc.loads(E2E_YAML).build_robot().q_home
        frames: list[Any] = []
        reader = threading.Thread(target=lambda: frames.extend(obs.telemetry(decimation=1, max_frames=3)))
        reader.start()
        time.sleep(0.5)  # the subscription is in place
        cmds = [writer.tick(q, obstacles={"ball": {"pose": T}}) for _ in range(3)]
        reader.join(10)
        assert not reader.is_alive() and len(frames) == 3
        cmd = cmds[-1]
        frame = next(f for f in frames if f.tick == cmd.tick)
        (ball,) = frame.obstacles
        assert ball.name == "ball" and ball.pose.position.y == pytest.approx(0.12)
        got = {pd.pair: pd for pd in frame.distances}
        assert set(got) == set(cmd.distances)
        near = [p for p in got if p.endswith("|ball")]
        assert near
        for p in near:
            pd = got[p]
            assert pd.distance == cmd.distances[p]
            a = np.array([pd.point_a.x, pd.point_a.y, pd.point_a.z])
            b = np.array([pd.point_b.x, pd.point_b.y, pd.point_b.z])
            assert abs(np.linalg.norm(b - a) - pd.distance) < 1e-9  # the witness points are d apart
            # the ball's witness point is on its surface (radius 0.05 m about its centre)
            assert abs(np.linalg.norm(b - T[:3, 3]) - 0.05) < 1e-9
