"""The session logic of the service, without gRPC: lease, clock, watchdog, holds (fake clock)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from qpkin import Status
from qpkin.proto.qpkin.v1 import controller_pb2 as pb
from qpkin.service import convert
from qpkin.service.configs import load_session_config
from qpkin.service.logs import EventLog, RateLimiter
from qpkin.service.session import (
    LeaseHeld,
    LeaseLost,
    NotFound,
    PermissionDenied,
    Registry,
    Role,
    Session,
    TickResult,
)

DT = 0.002


class Rig:
    """A session with one writer and a fake clock advancing one dt per tick."""

    def __init__(self) -> None:
        self.cfg = load_session_config(name="panda_circle")
        self.ctrl = self.cfg.build()
        self.registry = Registry()
        self.now = 100.0
        self.session: Session = self.registry.create(self.cfg, self.ctrl, self.now)
        self.writer = self.session.attach("driver", Role.WRITER, self.now)
        self.stream = self.session.open_stream(self.writer.client_id, self.now)
        self.seq = 0
        self.robot = self.ctrl.robot
        self.q = self.robot.q_home.copy()

    def request(self, q: object = None, targets: list[pb.TaskTarget] | None = None,
                seq: int | None = None) -> pb.ControlRequest:
        self.seq = self.seq + 1 if seq is None else seq
        qv = self.q if q is None else q
        return pb.ControlRequest(seq=self.seq, q=list(np.asarray(qv, dtype=float)), targets=targets or [])

    def tick(self, req: pb.ControlRequest | None = None, advance: float = DT) -> TickResult:
        self.now += advance
        req = req if req is not None else self.request()
        r = self.session.tick(self.stream, convert.parse_control(req, self.ctrl), self.now)
        if r.q_next.size and r.status is not Status.INVALID_INPUT:
            self.q = r.q_next
        return r

    def tcp_target(self, dy: float, vy: float) -> pb.TaskTarget:
        T = self.robot.fk(self.robot.q_home, "tcp").copy()
        T[1, 3] += dy
        return convert.target_to_proto("tcp", "frame", {"pose": T, "twist": [0, vy, 0, 0, 0, 0],
                                                        "twist_frame": "world"})


@pytest.fixture
def rig() -> Rig:
    return Rig()


# ---------------------------------------------------------------------- clock and holds
def test_first_tick_holds_the_measured_state(rig: Rig) -> None:
    r = rig.tick(rig.request(targets=[rig.tcp_target(0.05, 0.0)]))
    assert r.status is Status.OK and "first tick" in r.message
    np.testing.assert_array_equal(r.qdot, np.zeros(7))
    np.testing.assert_array_equal(r.q_next, rig.robot.q_home)
    r2 = rig.tick()
    assert r2.status in (Status.OK, Status.CONSTRAINED)
    assert np.abs(r2.qdot).max() > 0  # now it moves towards the target ...
    a_max = rig.session.a_max
    assert a_max is not None
    assert np.all(np.abs(r2.qdot) <= a_max * DT + 1e-12)  # ... from rest, within the bound


@pytest.mark.parametrize(("seq", "word"), [(5, "gap"), (2, "repeat"), (1, "reversal")])
def test_seq_discontinuity_holds_with_stale_state(rig: Rig, seq: int, word: str) -> None:
    rig.tick()
    rig.tick(rig.request(targets=[rig.tcp_target(0.05, 0.0)]))
    r = rig.tick(rig.request(seq=seq))
    assert r.status is Status.STALE_STATE and word in r.message
    assert r.watchdog == "stale_state" and r.trip
    np.testing.assert_array_equal(r.qdot, np.zeros(7))
    # the next consecutive seq is accepted again, and starts from rest
    r = rig.tick(rig.request(seq=seq + 1, targets=[rig.tcp_target(0.05, 0.0)]))
    assert r.status in (Status.OK, Status.CONSTRAINED)


def test_a_state_gap_longer_than_the_timeout_holds(rig: Rig) -> None:
    rig.tick()
    rig.tick()
    r = rig.tick(advance=rig.cfg.service.state_timeout_s + 0.01)
    assert r.status is Status.STALE_STATE and "no state for" in r.message


def test_client_timestamps_going_backwards_hold(rig: Rig) -> None:
    req = rig.request()
    req.timestamp_s = 10.0
    rig.tick(req)
    req = rig.request()
    req.timestamp_s = 9.0
    r = rig.tick(req)
    assert r.status is Status.STALE_STATE and "backwards" in r.message


# ---------------------------------------------------------------------- malformed input
@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda r: r.q.__setitem__(2, float("nan")), "q[2]"),
        (lambda r: r.q.__setitem__(0, float("inf")), "q[0]"),
        (lambda r: r.q.append(0.0), "q"),
        (lambda r: r.q.__setitem__(4, 1e9), "q[4]"),
        (lambda r: r.qdot.extend([0.0] * 3), "qdot"),
        (lambda r: setattr(r, "timestamp_s", float("nan")), "timestamp_s"),
        (lambda r: r.targets.add(task="nope").posture.q.extend([0.0] * 7), "targets[0].task"),
        (lambda r: r.targets.add(task="posture").posture.q.extend([0.0] * 6), "targets[0].posture.q"),
        (lambda r: r.targets.add(task="tcp").posture.q.extend([0.0] * 7), "targets[0].posture"),
        (lambda r: r.targets.add(task="tcp").frame.pose.position.SetInParent(),
         "targets[0].frame.pose.orientation"),
    ],
)
def test_malformed_input_holds_and_names_the_field(rig: Rig, mutate: object, field: str) -> None:
    rig.tick()
    rig.tick(rig.request(targets=[rig.tcp_target(0.05, 0.0)]))
    rig.tick()
    req = rig.request()
    mutate(req)  # type: ignore[operator]
    version = rig.session.targets_version
    r = rig.tick(req)
    assert r.status is Status.INVALID_INPUT
    assert r.field == field, r.message
    assert r.message.startswith(field)
    np.testing.assert_array_equal(r.qdot, np.zeros(7))
    assert np.all(np.isfinite(r.q_next)) and r.q_next.shape == (7,)
    assert rig.session.targets_version == version  # nothing of the message was applied
    # the stream goes on
    assert rig.tick().status in (Status.OK, Status.CONSTRAINED)


def test_non_unit_quaternion_is_rejected(rig: Rig) -> None:
    rig.tick()
    t = rig.tcp_target(0.0, 0.0)
    o = t.frame.pose.orientation
    o.w, o.x, o.y, o.z = (1.001 * c for c in (o.w, o.x, o.y, o.z))
    r = rig.tick(rig.request(targets=[t]))
    assert r.status is Status.INVALID_INPUT
    assert r.field == "targets[0].frame.pose.orientation" and "unit quaternion" in r.message


def test_invalid_q_before_any_valid_state_gives_an_empty_hold(rig: Rig) -> None:
    r = rig.tick(rig.request(q=[np.nan] * 7))
    assert r.status is Status.INVALID_INPUT and r.q_next.size == 0
    np.testing.assert_array_equal(r.qdot, np.zeros(7))
    assert rig.tick().message.startswith("first tick")  # the first *valid* one holds


# ---------------------------------------------------------------------- stale targets
def test_stale_targets_decelerate_within_the_acceleration_bound(rig: Rig) -> None:
    a_max = rig.session.a_max
    assert a_max is not None
    rig.tick()
    qdots = []
    for k in range(300):  # follow a moving target ...
        t = k * DT
        rig.tick(rig.request(targets=[rig.tcp_target(0.05 * np.sin(3 * t), 0.15 * np.cos(3 * t))]))
    prev = rig.ctrl.qdot_prev.copy()
    assert np.abs(prev).max() > 0.05
    statuses = []
    for _ in range(200):  # ... then no more targets
        q_sent = rig.q.copy()
        r = rig.tick()
        statuses.append(r.status)
        qdots.append(r.qdot)
        assert np.all(np.abs(r.qdot - prev) <= a_max * DT + 1e-12)
        q_expected = np.clip(q_sent + r.qdot * DT, rig.robot.q_min, rig.robot.q_max)
        np.testing.assert_allclose(r.q_next, q_expected, rtol=0, atol=1e-15)  # q_next consistent
        prev = r.qdot
    first = statuses.index(Status.STALE_TARGET)
    assert first == pytest.approx(rig.cfg.service.target_timeout_s / DT, abs=2)
    assert all(s is Status.STALE_TARGET for s in statuses[first:])
    assert np.abs(qdots[-1]).max() < 1e-4
    # the deceleration keeps the direction of motion (one scale factor for every joint)
    before = qdots[first - 1]
    moving = np.abs(before) > 1e-9
    ratio = qdots[first][moving] / before[moving]
    assert np.ptp(ratio) < 1e-12 and 0.0 <= ratio[0] < 1.0
    assert rig.session.watchdog_trips == 1  # one episode, one trip


def test_targets_resume_from_the_decelerated_velocity(rig: Rig) -> None:
    a_max = rig.session.a_max
    assert a_max is not None
    rig.tick()
    for k in range(100):
        rig.tick(rig.request(targets=[rig.tcp_target(0.01 * k, 0.5)]))
    for _ in range(60):
        r = rig.tick()
    assert r.status is Status.STALE_TARGET
    prev = r.qdot
    r = rig.tick(rig.request(targets=[rig.tcp_target(1.0, 0.5)]))
    assert r.status in (Status.OK, Status.CONSTRAINED)
    assert np.all(np.abs(r.qdot - prev) <= a_max * DT + 1e-9)


def test_no_target_ever_is_not_stale(rig: Rig) -> None:
    for _ in range(100):
        r = rig.tick()
    assert r.status is Status.OK


# ---------------------------------------------------------------------- clients and lease
def test_second_writer_is_rejected_while_the_lease_is_live(rig: Rig) -> None:
    rig.tick()
    with pytest.raises(LeaseHeld) as exc:
        rig.session.attach("other", Role.WRITER, rig.now + 0.01)
    assert exc.value.code == "FAILED_PRECONDITION"
    rig.session.attach("watcher", Role.OBSERVER, rig.now)  # observers are always welcome
    rig.session.attach("commander", Role.COMMANDER, rig.now)


def test_a_silent_writer_loses_the_lease_after_the_timeout(rig: Rig) -> None:
    rig.tick()
    timeout = rig.cfg.service.state_timeout_s
    late = rig.now + timeout + 1e-3
    other = rig.session.attach("other", Role.WRITER, late)
    assert rig.session.writer == other.client_id
    with pytest.raises(LeaseLost):  # the old stream's next message
        rig.session.tick(rig.stream, convert.parse_control(rig.request(), rig.ctrl), late + 0.001)


def test_closing_the_stream_frees_the_lease_at_once(rig: Rig) -> None:
    rig.tick()
    rig.session.close_stream(rig.stream)
    other = rig.session.attach("other", Role.WRITER, rig.now + 1e-3)
    assert rig.session.writer == other.client_id


def test_a_writer_that_went_silent_retakes_a_free_lease(rig: Rig) -> None:
    rig.tick()
    r = rig.tick(advance=1.0)  # nobody took the lease: the writer keeps it (but STALE_STATE)
    assert r.status is Status.STALE_STATE


def test_roles(rig: Rig) -> None:
    obs = rig.session.attach("watcher", Role.OBSERVER, rig.now)
    cmdr = rig.session.attach("cmdr", Role.COMMANDER, rig.now)
    with pytest.raises(PermissionDenied):
        rig.session.open_stream(obs.client_id, rig.now)
    with pytest.raises(PermissionDenied):
        rig.session.open_stream(cmdr.client_id, rig.now)
    with pytest.raises(PermissionDenied):
        rig.session.set_targets(obs.client_id, (), rig.now)
    assert rig.session.set_targets(cmdr.client_id, (), rig.now) == 1
    with pytest.raises(NotFound):
        rig.session.client("nobody")


def test_registry_sweep_detaches_idle_clients_and_ends_sessions(rig: Rig) -> None:
    rig.session.close_stream(rig.stream)
    detached, _expired = rig.registry.sweep(rig.now + 1000.0)
    assert detached == [(rig.session.session_id, rig.writer.client_id)]
    assert rig.session.session_id not in rig.registry.sessions


def test_telemetry_decimation(rig: Rig) -> None:
    got: list[int] = []
    rig.session.subscribe(lambda r, s: got.append(r.tick), decimation=5)
    for _ in range(21):
        rig.tick()
    assert got == [0, 5, 10, 15, 20]


def test_final_hold(rig: Rig) -> None:
    rig.tick()
    rig.tick()
    r = rig.session.final_hold(rig.stream, "bye")
    assert r.final and r.status is Status.STALE_STATE and r.seq == rig.seq
    np.testing.assert_array_equal(r.qdot, np.zeros(7))


# ---------------------------------------------------------------------- logs
def test_rate_limiter_allows_one_per_second_per_cause() -> None:
    t = [0.0]
    lim = RateLimiter(1.0, clock=lambda: t[0])
    assert lim.allow("a") == (True, 0)
    assert lim.allow("a") == (False, 0)
    assert lim.allow("b") == (True, 0)
    t[0] = 0.5
    assert lim.allow("a") == (False, 0)
    t[0] = 1.0
    assert lim.allow("a") == (True, 2)


def test_event_log_writes_json_and_suppresses_repeats(caplog: pytest.LogCaptureFixture) -> None:
    t = [0.0]
    log = EventLog(logging.getLogger("qpkin.test"), clock=lambda: t[0])
    with caplog.at_level(logging.WARNING, logger="qpkin.test"):
        for _ in range(100):
            log.warning("invalid:s1", "invalid_input", field="q[0]", name="clash")
        t[0] = 1.5
        log.warning("invalid:s1", "invalid_input", field="q[0]")
    assert len(caplog.records) == 2
    assert caplog.records[1].suppressed == 99  # type: ignore[attr-defined]
    assert caplog.records[0].f_name == "clash"  # type: ignore[attr-defined]
