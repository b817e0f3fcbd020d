"""Fault injection against a real server process: dead and hung clients, stale targets, seq
gaps, a second writer, observers, bad configs, SIGTERM; plus health, reflection and metrics."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator

import grpc
import numpy as np
import pytest
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import (
    ProtoReflectionDescriptorDatabase,
)

import qpkin
import qpkin.config
from qpkin import Status
from qpkin.client import Client, ServiceClosed
from qpkin.service.process import ServerProcess

CONFIG = "panda_circle"
VICTIM = """
import sys, time
import qpkin
import qpkin.config
from qpkin.client import Client
c = Client(sys.argv[1], config_name="panda_circle", name="victim")
print(c.session_id, flush=True)
q = qpkin.Robot.builtin("panda").q_home
while True:
    c.tick(q)
    time.sleep(0.002)
"""


@pytest.fixture(scope="module")
def server() -> Iterator[ServerProcess]:
    with ServerProcess(args=["--allow-config-upload"]) as srv:  # the config_yaml tests upload
        yield srv
    assert not [e for e in srv.logs if e.get("level") == "error"], srv.raw_stderr[-20:]


def code_of(exc: pytest.ExceptionInfo[grpc.RpcError]) -> grpc.StatusCode:
    return exc.value.code()  # type: ignore[no-any-return, attr-defined]


def wait_ticking(address: str, session_id: str, ticks: int = 20, timeout: float = 30.0) -> None:
    with Client(address, session_id=session_id, role="observer", name="probe") as obs:
        deadline = time.monotonic() + timeout
        while obs.status().tick < ticks:
            assert time.monotonic() < deadline, "the victim never ticked"
            time.sleep(0.01)


def take_lease(address: str, session_id: str, timeout: float) -> tuple[Client, float]:
    """Open a WRITER on the session, retrying FAILED_PRECONDITION; returns it and the time."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return Client(address, session_id=session_id, name="successor"), time.monotonic()
        except grpc.RpcError as exc:
            assert exc.code() is grpc.StatusCode.FAILED_PRECONDITION, exc  # type: ignore[attr-defined]
            if time.monotonic() > deadline:
                raise
            time.sleep(0.005)


# ---------------------------------------------------------------------- dead and hung clients
@pytest.mark.parametrize("how", ["SIGKILL", "SIGSTOP"])
def test_a_vanished_writer_frees_its_lease_within_the_timeout(server: ServerProcess, how: str) -> None:
    victim = subprocess.Popen([sys.executable, "-c", VICTIM, server.address],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert victim.stdout is not None
        session_id = victim.stdout.readline().strip()
        wait_ticking(server.address, session_id)
        with pytest.raises(grpc.RpcError) as exc:  # while it ticks, the lease is taken
            Client(server.address, session_id=session_id, name="intruder")
        assert code_of(exc) is grpc.StatusCode.FAILED_PRECONDITION
        assert "has a writer (victim)" in exc.value.details()  # type: ignore[attr-defined]
        timeout = 0.1  # the packaged config's state_timeout_s
        t0 = time.monotonic()
        victim.send_signal(getattr(signal, how))
        successor, t1 = take_lease(server.address, session_id, timeout + 1.0)
        with successor:
            assert t1 - t0 <= timeout + 1.0
            q = qpkin.Robot.builtin("panda").q_home
            first = successor.tick(q)
            assert first.status is Status.OK and "first tick" in first.message
            assert successor.tick(q).status is Status.OK
            assert successor.status().writer == "successor"
        print(f"\n{how}: lease taken over after {(t1 - t0) * 1e3:.0f} ms")
    finally:
        if victim.poll() is None:
            victim.send_signal(signal.SIGKILL)
            victim.send_signal(signal.SIGCONT)
            victim.wait(10)
    assert server.alive()


# ---------------------------------------------------------------------- stale targets
def test_targets_that_stop_make_the_arm_decelerate_within_the_bound(server: ServerProcess) -> None:
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp").copy()
    with Client(server.address, config_name=CONFIG, name="driver") as drv, \
            Client(server.address, session_id=drv.session_id, role="commander", name="cmdr") as cmdr:
        a_max, dt = drv.info.a_max, drv.info.dt
        assert a_max.shape == (7,) and drv.info.target_timeout_s == pytest.approx(0.1)
        replies = [drv.tick(q)]
        q = replies[0].q_next
        t_start = time.monotonic()
        next_cmd = t_start
        stop_at = t_start + 1.0
        end = stop_at + 0.6
        while (now := time.monotonic()) < end:
            if now < stop_at and now >= next_cmd:  # the commander at 20 Hz, along +y at 0.2 m/s
                t = now - t_start
                T = T0.copy()
                T[1, 3] += 0.2 * t
                cmdr.set_targets(tcp={"pose": T, "twist": [0, 0.2, 0, 0, 0, 0], "twist_frame": "world"})
                next_cmd += 0.05
            r = drv.tick(q)
            replies.append(r)
            q = r.q_next
            time.sleep(max(0.0, dt - (time.monotonic() - now)))
    statuses = [r.status for r in replies]
    assert Status.STALE_TARGET in statuses
    first = statuses.index(Status.STALE_TARGET)
    assert np.abs(replies[first - 1].qdot).max() > 0.05  # it was moving when the targets stopped
    assert all(s is Status.STALE_TARGET for s in statuses[first:])
    for prev, cur in zip(replies[first - 1:], replies[first:], strict=False):
        assert np.all(np.abs(cur.qdot - prev.qdot) <= a_max * dt + 1e-12)
        assert np.all(np.abs(cur.qdot) <= np.abs(prev.qdot) + 1e-15)
    assert np.abs(replies[-1].qdot).max() < 1e-4
    assert "no targets for" in replies[first].message


# ---------------------------------------------------------------------- seq, second writer, roles
def test_a_seq_gap_gives_stale_state(server: ServerProcess) -> None:
    q = qpkin.Robot.builtin("panda").q_home
    with Client(server.address, config_name=CONFIG, name="gappy") as c:
        for _ in range(5):
            c.tick(q)
        r = c.tick(q, seq=7)
        assert r.status is Status.STALE_STATE and r.seq == 7 and "gap" in r.message
        np.testing.assert_array_equal(r.qdot, np.zeros(7))
        assert c.tick(q).status is Status.OK  # seq 8 continues
        r = c.tick(q, seq=3)
        assert r.status is Status.STALE_STATE and "reversal" in r.message


def test_a_second_writer_is_rejected_while_the_first_ticks(server: ServerProcess) -> None:
    q = qpkin.Robot.builtin("panda").q_home
    stop = threading.Event()
    ready = threading.Event()
    box: dict[str, str] = {}

    def drive() -> None:
        with Client(server.address, config_name=CONFIG, name="first") as c:
            box["sid"] = c.session_id
            c.tick(q)
            ready.set()
            while not stop.is_set():
                c.tick(q)
                time.sleep(0.002)

    th = threading.Thread(target=drive)
    th.start()
    try:
        assert ready.wait(30)
        for _ in range(5):
            with pytest.raises(grpc.RpcError) as exc:
                Client(server.address, session_id=box["sid"], name="second", role="writer")
            assert code_of(exc) is grpc.StatusCode.FAILED_PRECONDITION
            time.sleep(0.05)
    finally:
        stop.set()
        th.join(10)


def test_observers_are_read_only_and_see_decimated_telemetry(server: ServerProcess) -> None:
    q = qpkin.Robot.builtin("panda").q_home
    with Client(server.address, config_name=CONFIG, name="driver") as drv, \
            Client(server.address, session_id=drv.session_id, role="observer", name="eye") as obs:
        for _ in range(3):
            drv.tick(q)
        with pytest.raises(grpc.RpcError) as exc:
            obs.tick(q)
        assert code_of(exc) is grpc.StatusCode.PERMISSION_DENIED
        with pytest.raises(grpc.RpcError) as exc:
            obs.set_targets(posture={"q": q})
        assert code_of(exc) is grpc.StatusCode.PERMISSION_DENIED
        frames = []

        def watch() -> None:
            with Client(server.address, session_id=drv.session_id, role="observer", name="tv") as tv:
                frames.extend(tv.telemetry(max_frames=5))

        th = threading.Thread(target=watch)
        th.start()
        time.sleep(0.5)
        for _ in range(200):
            drv.tick(q)
            if not th.is_alive():
                break
            time.sleep(0.002)
        th.join(10)
        assert len(frames) == 5
        ticks = [f.tick for f in frames]
        assert all(t % drv.info.telemetry_decimation == 0 for t in ticks)
        assert np.diff(ticks).min() >= drv.info.telemetry_decimation
        st = obs.status()
        assert st.writer == "driver" and st.lease_held and st.streaming
        assert {c.name for c in st.clients} >= {"driver", "eye"}


def test_set_targets_rejects_malformed_targets_without_applying_them(server: ServerProcess) -> None:
    with Client(server.address, config_name=CONFIG, name="cmdr2") as c:
        v = c.set_targets(posture={"q": np.zeros(7)})
        with pytest.raises(qpkin.InvalidInput) as exc:
            c.set_targets(posture={"q": [0.0, np.nan, 0, 0, 0, 0, 0]})
        assert exc.value.field == "targets[0].posture.q[1]"
        assert c.status().targets_version == v


def test_bad_configs_give_invalid_argument_with_the_config_messages(server: ServerProcess) -> None:
    with pytest.raises(grpc.RpcError) as exc:
        Client(server.address, config_yaml="robot: {builtin: nope}\ntasks: []\n", name="bad")
    assert code_of(exc) is grpc.StatusCode.INVALID_ARGUMENT
    details = exc.value.details()  # type: ignore[attr-defined]
    assert "robot.builtin (line 1)" in details and "tasks (line 2)" in details
    with pytest.raises(grpc.RpcError) as exc:
        Client(server.address, config_name="nope", name="bad")
    assert code_of(exc) is grpc.StatusCode.INVALID_ARGUMENT
    assert "panda_circle" in exc.value.details()  # type: ignore[attr-defined]
    with pytest.raises(grpc.RpcError) as exc:  # this server has no --config default
        Client(server.address, name="bad")
    assert code_of(exc) is grpc.StatusCode.INVALID_ARGUMENT
    with pytest.raises(grpc.RpcError) as exc:
        Client(server.address, session_id="0000", name="lost")
    assert code_of(exc) is grpc.StatusCode.NOT_FOUND
    assert server.alive()


def test_config_yaml_text_opens_a_session(server: ServerProcess) -> None:
    text = qpkin.config.packaged(CONFIG).read_text()
    with Client(server.address, config_yaml=text, name="yaml") as c:
        assert c.info.config_hash == qpkin.config.config_hash(text)
        assert c.tick(qpkin.Robot.builtin("panda").q_home).status is Status.OK


# ---------------------------------------------------------------------- health, reflection, metrics
def test_health_command_and_reflection(server: ServerProcess) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "qpkin.service.commands", "health", "--port", str(server.port)],
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert out.returncode == 0 and "SERVING" in out.stdout
    with grpc.insecure_channel(server.address) as ch:
        db = ProtoReflectionDescriptorDatabase(ch)
        services = set(db.get_services())
        assert {"qpkin.v1.ControllerService", "grpc.health.v1.Health"} <= services
        fd = db.FindFileContainingSymbol("qpkin.v1.ControlRequest")
        assert fd.name == "qpkin/v1/controller.proto"


def test_metrics_endpoint(server: ServerProcess) -> None:
    q = qpkin.Robot.builtin("panda").q_home
    with Client(server.address, config_name=CONFIG, name="metered") as c:
        for _ in range(20):
            c.tick(q)
        c.tick([np.nan] * 7)
        text = urllib.request.urlopen(server.metrics_url, timeout=10).read().decode()

    def value(pattern: str) -> float:
        m = re.search("^" + pattern + r" (\S+)$", text, re.MULTILINE)
        assert m, pattern
        return float(m.group(1))

    assert value("qpkin_ticks_total") >= 21
    assert value('qpkin_status_total{status="ok"}') >= 20
    assert value('qpkin_status_total{status="invalid_input"}') >= 1
    assert value('qpkin_rejected_inputs_total{field="q"}') >= 1
    assert value("qpkin_tick_seconds_count") >= 21
    assert value("qpkin_solve_seconds_count") >= 1
    assert value("qpkin_sessions") >= 1
    assert value('qpkin_clients{role="writer"}') >= 1
    for cause in ("stale_target", "stale_state", "lease_expired"):
        value(f'qpkin_watchdog_trips_total{{cause="{cause}"}}')


# ---------------------------------------------------------------------- shutdown
def test_sigterm_sends_a_final_hold_and_exits_0() -> None:
    q = qpkin.Robot.builtin("panda").q_home
    srv = ServerProcess().start()
    replies = []
    errors: list[BaseException] = []
    ready = threading.Event()

    def drive() -> None:
        try:
            with Client(srv.address, config_name=CONFIG, name="driver") as c:
                while True:
                    replies.append(c.tick(q))
                    ready.set()
                    time.sleep(0.002)
        except ServiceClosed:
            pass
        except BaseException as exc:
            errors.append(exc)

    th = threading.Thread(target=drive)
    th.start()
    assert ready.wait(30)
    time.sleep(0.2)
    code = srv.terminate(timeout=20)
    th.join(20)
    assert code == 0
    assert not errors, errors
    last = replies[-1]
    assert last.final and last.status is Status.STALE_STATE and "shutting down" in last.message
    np.testing.assert_array_equal(last.qdot, np.zeros(7))
    np.testing.assert_array_equal(last.q_next, q)
    assert all(not r.final for r in replies[:-1])
    assert srv.events("stopped")
