"""The datagram tick path (``serve --udp`` / ``--uds``) against a real server process.

Hostile input (garbage, truncated and oversized datagrams, missing and wrong tokens, replayed
seqs, and the field faults of tests/test_service_fuzz.py) never crashes the server, a datagram
without a valid token is never answered, and the session answers correctly afterwards. Faults:
a SIGKILLed driver frees the lease within state_timeout_s + 1 s, injected loss (a proxy that
drops or delays datagrams) gives the documented recovery, SIGTERM sends a final hold, and eight
driver processes tick one server at 500 Hz with every seq answered.
"""

from __future__ import annotations

import json
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import grpc
import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st
from test_service_fuzz import Mutation, mutations

import qpkin
from qpkin import Status
from qpkin.client import Client, TickTimeout
from qpkin.proto.qpkin.v1 import controller_pb2 as pb
from qpkin.service import convert, framing
from qpkin.service.process import ServerProcess

CONFIG = "panda_circle"
STATE_TIMEOUT_S = 0.1  # the packaged config's
N = 7
DATAGRAM = ("udp", "uds")
Q = qpkin.Robot.builtin("panda").q_home
#: The per-tick timeout of the clients below (s): generous, the machine is shared.
TICK_TIMEOUT_S = 2.0


@pytest.fixture(scope="module")
def server() -> Iterator[ServerProcess]:
    with tempfile.TemporaryDirectory() as tmp, \
            ServerProcess(udp=0, uds=Path(tmp) / "tick.sock") as srv:  # serving means warm
        yield srv
        assert srv.alive()
    assert not [e for e in srv.logs if e.get("level") == "error"], srv.raw_stderr[-20:]
    assert not any("Traceback" in line for line in srv.raw_stderr)


def endpoint(srv: ServerProcess, transport: str) -> Any:
    return ("127.0.0.1", srv.udp_port) if transport == "udp" else srv.uds_path


def raw_socket(srv: ServerProcess, transport: str) -> socket.socket:
    """A socket of its own (another sender address than any client's)."""
    if transport == "udp":
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    else:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        s.bind("")
    s.connect(endpoint(srv, transport))
    return s


def no_reply(s: socket.socket, wait: float = 0.2) -> bool:
    """True when nothing arrives on ``s`` within ``wait`` s."""
    s.settimeout(wait)
    try:
        s.recv(65536)
    except TimeoutError:
        return True
    return False


def recv_reply(s: socket.socket, wait: float = 2.0) -> pb.ControlReply:
    s.settimeout(wait)
    body = framing.reply_payload(s.recv(65536))
    assert body is not None
    return pb.ControlReply.FromString(body)


def request(seq: int, q: np.ndarray = Q) -> bytes:
    return pb.ControlRequest(seq=seq, timestamp_s=time.monotonic(), q=q.tolist()).SerializeToString()


def metric(srv: ServerProcess, pattern: str) -> float:
    text = urllib.request.urlopen(srv.metrics_url, timeout=10).read().decode()
    m = re.search("^" + re.escape(pattern) + r" (\S+)$", text, re.MULTILINE)
    assert m, pattern
    return float(m.group(1))


def check_command(c: Client, reply: pb.ControlReply) -> None:
    """Finite, inside the velocity and position limits."""
    qdot, q_next = np.array(reply.qdot), np.array(reply.q_next)
    assert qdot.shape == (N,) and np.all(np.isfinite(qdot))
    assert np.all(np.abs(qdot) <= c.info.v_max * (1 + 1e-12))
    assert q_next.shape == (N,) and np.all(np.isfinite(q_next))
    assert np.all(q_next >= c.info.q_min) and np.all(q_next <= c.info.q_max)


def assert_serves_normally(c: Client) -> None:
    """After a disturbance: at most one STALE_STATE hold (a seq gap), then solved commands."""
    r = c.tick(Q)
    if r.status is Status.STALE_STATE:
        r = c.tick(Q)
    assert r.status in (Status.OK, Status.CONSTRAINED), r.message
    assert c.tick(Q).status in (Status.OK, Status.CONSTRAINED)


# ---------------------------------------------------------------------- tokens and framing
@pytest.mark.parametrize("transport", DATAGRAM)
def test_datagrams_without_a_valid_token_are_dropped_unanswered(
    server: ServerProcess, transport: str
) -> None:
    bad_token = f'qpkin_datagrams_dropped_total{{reason="bad_token",transport="{transport}"}}'
    drops_before = metric(server, bad_token)
    with Client(server.address, config_name=CONFIG, transport=transport,
                tick_timeout=TICK_TIMEOUT_S) as c, \
            Client(server.address, config_name=CONFIG, name="other") as other:
        assert len(c.session_token) == framing.TOKEN_BYTES
        for _ in range(3):
            c.tick(Q)
        token = c.session_token
        wrong = bytes(b ^ 0x01 for b in token)
        closed_sessions_token = other.session_token
        other.close()
        s = raw_socket(server, transport)
        with s:
            cases = {
                "empty": b"",
                "one byte": b"Q",
                "magic only": framing.MAGIC,
                "truncated token": framing.MAGIC + token[:15],
                "no magic": token + request(4),
                "wrong magic": b"QPK2" + token + request(4),
                "wrong token": framing.pack_request(wrong, request(4)),
                "no token, payload only": request(4),
                "token of a closed client": framing.pack_request(closed_sessions_token, request(1)),
            }
            for name, data in cases.items():
                s.send(data)
                assert no_reply(s, 0.1), name
        assert c.datagram is not None and c.datagram.discarded == 0
        assert_serves_normally(c)
    drops = metric(server, bad_token)
    assert drops - drops_before >= 2  # the wrong token and the closed client's token
    assert metric(server, f'qpkin_datagrams_dropped_total{{reason="malformed",transport="{transport}"}}') >= 6


@pytest.mark.parametrize("transport", DATAGRAM)
def test_oversized_truncated_garbage_and_replayed_datagrams(server: ServerProcess, transport: str) -> None:
    with Client(server.address, config_name=CONFIG, transport=transport,
                tick_timeout=TICK_TIMEOUT_S) as c:
        for _ in range(3):
            c.tick(Q)
        assert c.datagram is not None
        sock, token = c.datagram.sock, c.session_token
        # oversized, with a valid token: dropped unread
        big = pb.ControlRequest(seq=4, q=Q.tolist(), qdot=[0.0] * 3000).SerializeToString()
        assert len(big) > framing.MAX_REQUEST_BYTES
        sock.send(framing.pack_request(token, big))
        assert no_reply(sock)
        # a payload that is not a ControlRequest: a hold naming the datagram
        sock.send(framing.pack_request(token, b"\xff\xff\xff\xff garbage"))
        r = recv_reply(sock)
        assert r.status == pb.STATUS_INVALID_INPUT and r.field == "datagram" and r.seq == 0
        assert_serves_normally(c)
        # truncated at every byte: each answered with a finite command inside the limits, or
        # a hold without a command when no valid q was left
        full = request(0)
        for cut in range(0, len(full), 7):
            sock.send(framing.pack_request(token, full[:cut]))
            r = recv_reply(sock)
            assert r.status in (pb.STATUS_INVALID_INPUT, pb.STATUS_STALE_STATE, pb.STATUS_OK), r.message
            if len(r.q_next):
                check_command(c, r)
        assert_serves_normally(c)
        # a replayed request: the repeat is a STALE_STATE hold, the next seq is normal
        seq = c.tick(Q).seq
        sock.send(framing.pack_request(token, request(seq)))
        r = recv_reply(sock)
        assert r.status == pb.STATUS_STALE_STATE and r.seq == seq and "repeat" in r.message
        assert c.tick(Q).status in (Status.OK, Status.CONSTRAINED)
    assert metric(server, f'qpkin_datagrams_dropped_total{{reason="oversized",transport="{transport}"}}') >= 1
    assert server.alive()


@seed(20261216)
@settings(max_examples=300, derandomize=True, deadline=None, database=None)
@given(junk=st.binary(max_size=600), prefix=st.sampled_from(["none", "magic", "magic+token"]))
def test_random_bytes_never_crash_the_tick_thread(server: ServerProcess, junk: bytes, prefix: str) -> None:
    c = kept_client(server, "garbage")
    assert c.datagram is not None
    data = {"none": junk, "magic": framing.MAGIC + junk,
            "magic+token": framing.pack_request(c.session_token, junk)}[prefix]
    c.datagram.sock.send(data)
    if prefix == "magic+token":  # answered: a hold or a command, never anything unbounded
        r = recv_reply(c.datagram.sock)
        if len(r.q_next):
            check_command(c, r)
    else:
        assert no_reply(c.datagram.sock, 0.02)


#: UDP writers that live across the examples of one property test (name → client).
_KEPT: dict[str, Client] = {}


def kept_client(srv: ServerProcess, name: str) -> Client:
    """The UDP writer ``name``, opened (and ticked once) by the first example that asks."""
    if name not in _KEPT:
        _KEPT[name] = Client(srv.address, config_name=CONFIG, transport="udp", name=name,
                             tick_timeout=TICK_TIMEOUT_S)
        _KEPT[name].tick(Q)
    return _KEPT[name]


def test_after_the_random_bytes_the_session_serves_normally(server: ServerProcess) -> None:
    c = _KEPT.pop("garbage")
    with c:
        assert_serves_normally(c)
    assert server.alive()


@seed(20261217)
@settings(max_examples=300, derandomize=True, deadline=None, database=None)
@given(mutation=mutations())
def test_field_faults_over_udp_get_invalid_input_naming_the_field(
    server: ServerProcess, mutation: tuple[str, str, Mutation]
) -> None:
    _kind, fld, mutate = mutation
    c = kept_client(server, "fuzz")
    _SEQ["seq"] += 1
    bad = pb.ControlRequest(seq=_SEQ["seq"], timestamp_s=time.monotonic(), q=Q.tolist())
    bad.targets.append(convert.target_to_proto("tcp", "frame", {"pose": _POSE}))
    mutate(bad)
    reply = c.send(bad)
    assert reply.seq == bad.seq
    check_command(c, reply)
    assert reply.status == pb.STATUS_INVALID_INPUT and reply.field == fld, reply.message
    _SEQ["seq"] += 1
    r = c.tick(Q, seq=_SEQ["seq"])
    assert r.seq == _SEQ["seq"]
    assert r.status in (Status.OK, Status.CONSTRAINED, Status.STALE_STATE), r.message


_SEQ = {"seq": 1}
_POSE = qpkin.Robot.builtin("panda").fk(Q, "tcp").copy()


def test_after_the_field_faults_the_session_serves_normally(server: ServerProcess) -> None:
    c = _KEPT.pop("fuzz")
    with c:
        assert_serves_normally(c)
        assert c.status().streaming


def test_only_a_writer_gets_a_token(server: ServerProcess) -> None:
    with Client(server.address, config_name=CONFIG) as w, \
            Client(server.address, session_id=w.session_id, role="observer") as obs:
        assert len(w.session_token) == 16 and obs.session_token == b""
        with pytest.raises(qpkin.InvalidInput):
            Client(server.address, session_id=w.session_id, role="commander", transport="udp")


# ---------------------------------------------------------------------- faults
VICTIM = """
import sys, time
import qpkin
from qpkin.client import Client
from qpkin.client import TickTimeout
c = Client(sys.argv[1], config_name="panda_circle", name="victim", transport=sys.argv[2], tick_timeout=1.0)
print(c.session_id, flush=True)
q = qpkin.Robot.builtin("panda").q_home
while True:
    try:
        c.tick(q)
    except TickTimeout:
        pass
    time.sleep(0.002)
"""


@pytest.mark.parametrize("transport", DATAGRAM)
def test_a_killed_datagram_driver_frees_its_lease_within_the_timeout(
    server: ServerProcess, transport: str
) -> None:
    victim = subprocess.Popen([sys.executable, "-c", VICTIM, server.address, transport],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert victim.stdout is not None
        sid = victim.stdout.readline().strip()
        with Client(server.address, session_id=sid, role="observer") as obs:
            deadline = time.monotonic() + 30
            while obs.status().tick < 20:
                assert time.monotonic() < deadline, "the victim never ticked"
                time.sleep(0.01)
        with pytest.raises(grpc.RpcError) as exc:
            Client(server.address, session_id=sid, name="intruder")
        assert exc.value.code() is grpc.StatusCode.FAILED_PRECONDITION  # type: ignore[attr-defined]
        t0 = time.monotonic()
        victim.send_signal(signal.SIGKILL)
        while True:
            try:
                successor = Client(server.address, session_id=sid, name="successor", transport=transport,
                                   tick_timeout=TICK_TIMEOUT_S)
                t1 = time.monotonic()
                break
            except grpc.RpcError as e:
                assert e.code() is grpc.StatusCode.FAILED_PRECONDITION  # type: ignore[attr-defined]
                assert time.monotonic() - t0 < STATE_TIMEOUT_S + 1.0, "the lease was not freed in time"
                time.sleep(0.005)
        with successor:
            assert t1 - t0 <= STATE_TIMEOUT_S + 1.0
            first = successor.tick(Q)
            assert first.status is Status.OK and "first tick" in first.message
            assert successor.tick(Q).status is Status.OK
        print(f"\n{transport}: lease taken over {(t1 - t0) * 1e3:.0f} ms after SIGKILL")
    finally:
        if victim.poll() is None:
            victim.kill()
        victim.wait(10)


class LossyProxy:
    """A UDP relay between a client and the server that drops or delays chosen datagrams."""

    def __init__(self, server_addr: tuple[str, int]) -> None:
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(server_addr)
        self.drop_request: set[int] = set()
        self.drop_reply: set[int] = set()
        self.delay_reply: dict[int, float] = {}
        self.client: Any = None
        self.stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    @property
    def address(self) -> tuple[str, int]:
        return self.front.getsockname()  # type: ignore[no-any-return]

    def _run(self) -> None:
        while not self.stop:
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for s in ready:
                if s is self.front:
                    data, self.client = self.front.recvfrom(65536)
                    seq = pb.ControlRequest.FromString(data[framing.HEADER_BYTES:]).seq
                    if seq not in self.drop_request:
                        self.back.send(data)
                else:
                    data = self.back.recv(65536)
                    body = framing.reply_payload(data)
                    seq = pb.ControlReply.FromString(body).seq if body is not None else -1
                    if seq in self.drop_reply:
                        continue
                    if seq in self.delay_reply:
                        threading.Timer(self.delay_reply[seq], self.front.sendto, (data, self.client)).start()
                        continue
                    self.front.sendto(data, self.client)

    def close(self) -> None:
        self.stop = True
        self.thread.join(2)
        self.front.close()
        self.back.close()


@pytest.mark.parametrize("busy_poll_us", [0, 20_000, 100_000])  # off, within and beyond the timeout
def test_injected_datagram_loss_gives_the_documented_recovery(
    server: ServerProcess, busy_poll_us: int
) -> None:
    assert server.udp_port is not None
    proxy = LossyProxy(("127.0.0.1", server.udp_port))
    proxy.drop_request.add(11)
    proxy.drop_reply.add(21)
    proxy.delay_reply[31] = 0.08
    try:
        with Client(server.address, config_name=CONFIG, transport="udp", tick_timeout=0.05,
                    busy_poll_us=busy_poll_us, datagram_address=proxy.address) as c:
            replies: dict[int, Any] = {}
            cpu0 = time.process_time()
            for k in range(1, 81):
                t0 = time.perf_counter()
                try:
                    replies[k] = c.tick(Q)
                    assert replies[k].seq == k
                except TickTimeout:
                    replies[k] = None
                    waited = time.perf_counter() - t0
                    assert 0.05 <= waited < 0.05 + 0.5, waited  # the tick timeout, polling or not
                time.sleep(0.002)
            cpu_s = time.process_time() - cpu0
            assert c.datagram is not None
            timeouts, discarded = c.datagram.timeouts, c.datagram.discarded
    finally:
        proxy.close()
    # a polling client spins through its window on each of the three timeouts (50 ms each)
    assert cpu_s >= 0.6 * 3 * min(busy_poll_us * 1e-6, 0.05)
    # a lost request: no reply; the server sees a gap at the next seq and holds, then resumes
    assert replies[11] is None
    assert replies[12].status is Status.STALE_STATE and "gap: got 12 after 10" in replies[12].message
    np.testing.assert_array_equal(replies[12].qdot, np.zeros(N))
    assert replies[13].status is Status.OK
    # a lost reply: the server did tick 21, so 22 is consecutive and solved normally
    assert replies[21] is None and replies[22].status is Status.OK
    # a late reply (80 ms > the 50 ms timeout): a timeout, and the late one is discarded by seq
    assert replies[31] is None and replies[32].status is Status.OK and replies[32].seq == 32
    assert timeouts == 3 and discarded >= 1
    others = [k for k in replies if k not in (1, 11, 12, 21, 31)]
    assert all(replies[k].status is Status.OK for k in others)


SIGTERM_DRIVER = """
import sys, json
import qpkin
from qpkin.client import Client, ServiceClosed
c = Client(sys.argv[1], config_name="panda_circle", name="driver", transport=sys.argv[2], tick_timeout=1.0)
q = qpkin.Robot.builtin("panda").q_home
print("ready", flush=True)
last = None
try:
    while True:
        last = c.tick(q)
        if last.final:
            break
except ServiceClosed:
    pass
print(json.dumps({"final": last.final, "status": last.status.value, "message": last.message,
                  "qdot": last.qdot.tolist(), "q_next": last.q_next.tolist()}), flush=True)
"""


@pytest.mark.parametrize("transport", DATAGRAM)
def test_sigterm_sends_a_final_hold_on_the_datagram_path(transport: str, tmp_path: Path) -> None:
    srv = ServerProcess(udp=0, uds=tmp_path / "t.sock").start()
    drv = subprocess.Popen([sys.executable, "-c", SIGTERM_DRIVER, srv.address, transport],
                           stdout=subprocess.PIPE, text=True)
    try:
        assert drv.stdout is not None
        assert drv.stdout.readline().strip() == "ready"
        time.sleep(0.3)
        assert srv.terminate(timeout=20) == 0
        out, _ = drv.communicate(timeout=20)
    finally:
        if drv.poll() is None:
            drv.kill()
        srv.kill()
    last = json.loads(out.strip().splitlines()[-1])
    assert last["final"] and last["status"] == "stale_state" and "shutting down" in last["message"]
    np.testing.assert_array_equal(last["qdot"], np.zeros(N))
    np.testing.assert_array_equal(last["q_next"], Q)
    assert srv.events("final_holds")


# ---------------------------------------------------------------------- several robots
EIGHT_DRIVER = """
import sys, json, time
import qpkin
from qpkin.client import Client, TickTimeout
c = Client(sys.argv[1], config_name="panda_circle", name="robot", transport=sys.argv[2], tick_timeout=1.0)
q = qpkin.Robot.builtin("panda").q_home
echoed = timeouts = 0
deadline = time.perf_counter()
for k in range(1, int(sys.argv[3]) + 1):
    try:
        r = c.tick(q)
        echoed += r.seq == k
        q = r.q_next
    except TickTimeout:
        timeouts += 1
    deadline += 0.002
    time.sleep(max(0.0, deadline - time.perf_counter()))
c.close()
print(json.dumps({"echoed": echoed, "timeouts": timeouts}), flush=True)
"""


@pytest.mark.parametrize("transport", DATAGRAM)
def test_eight_driver_processes_at_500_hz_are_all_answered(server: ServerProcess, transport: str) -> None:
    ticks = 1000
    procs = [subprocess.Popen([sys.executable, "-c", EIGHT_DRIVER, server.address, transport, str(ticks)],
                              stdout=subprocess.PIPE, text=True) for _ in range(8)]
    outs = [json.loads(p.communicate(timeout=300)[0].strip().splitlines()[-1]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outs == [{"echoed": ticks, "timeouts": 0}] * 8, outs


def test_telemetry_of_datagram_ticks_reaches_an_observer(server: ServerProcess) -> None:
    with Client(server.address, config_name=CONFIG, transport="udp", tick_timeout=TICK_TIMEOUT_S) as w, \
            Client(server.address, session_id=w.session_id, role="observer") as obs:
        frames: list[Any] = []
        reader = threading.Thread(target=lambda: frames.extend(obs.telemetry(decimation=5, max_frames=4)))
        reader.start()
        time.sleep(0.5)  # the subscription is in place
        ticks = [w.tick(Q) for _ in range(40)]
        reader.join(10)
        assert not reader.is_alive()
        assert len(frames) == 4
        assert all(f.tick % 5 == 0 for f in frames)
        by_tick = {r.tick: r for r in ticks}
        for f in frames:  # the frame is the tick the writer got
            np.testing.assert_array_equal(np.array(f.qdot), by_tick[f.tick].qdot)
