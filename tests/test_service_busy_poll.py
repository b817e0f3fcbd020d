"""The latency options of the datagram tick path: busy polling (``serve --busy-poll-us``) and
the GIL switch interval of ``qpkin serve``, and the fast value checks of :mod:`qpkin.wire`.

A server that busy-polls answers exactly as one that blocks: every seq echoed, the commands
equal to the in-process controller's to 1e-9 (an independent run of the same controller), on
UDP and on a Unix socket, with pauses longer than the poll window in between (so both the
polling and the blocking receive serve ticks), and SIGTERM still gives the stream a final
hold. A client that busy-polls for its replies (``Client(busy_poll_us=...)``) gets the same
answers; its bad windows are refused naming the field (and the loss test of
tests/test_service_datagram.py runs with a polling client too).
"""

from __future__ import annotations

import math
import socket
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st
from test_service_e2e import circle_target

from qpkin import Status, wire
from qpkin import client as client_module
from qpkin.client import Client
from qpkin.errors import InvalidInput
from qpkin.service import commands, datagram
from qpkin.service.configs import load_session_config
from qpkin.service.convert import matrix_to_quat, quat_to_matrix
from qpkin.service.process import ServerProcess
from qpkin.transport import DatagramTransport, poll_receive

CONFIG = "panda_circle"
BUSY_POLL_US = 3000
TICKS = 600


@pytest.mark.parametrize(("transport", "client_poll_us"), [("udp", 0), ("uds", 0), ("udp", BUSY_POLL_US)])
def test_a_busy_polling_server_answers_like_the_in_process_controller(
    transport: str, client_poll_us: int
) -> None:
    ref = load_session_config(name=CONFIG).build()
    robot, dt = ref.robot, ref.dt
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp").copy()
    T0[:3, :3] = quat_to_matrix(matrix_to_quat(T0[:3, :3]))  # as the wire carries it
    sent, replies = [], []
    with tempfile.TemporaryDirectory() as tmp:
        srv = ServerProcess(udp=0, uds=Path(tmp) / "tick.sock", args=["--busy-poll-us", str(BUSY_POLL_US)])
        with srv:
            serving = srv.events("serving")[0]
            assert serving["busy_poll_us"] == BUSY_POLL_US
            assert serving["gil_switch_interval_s"] == pytest.approx(commands.GIL_SWITCH_INTERVAL_S)
            with Client(srv.address, config_name=CONFIG, name="busy", transport=transport,
                        tick_timeout=2.0, busy_poll_us=client_poll_us) as c:
                assert c.datagram is not None and c.datagram.busy_poll_s == client_poll_us * 1e-6
                for k in range(TICKS):
                    T_d, V_d = circle_target(T0, k * dt)
                    cmd = c.tick(q, targets={"tcp": {"pose": T_d, "twist": V_d, "twist_frame": "world"}})
                    assert cmd.seq == k + 1
                    sent.append((q.copy(), T_d, V_d))
                    replies.append(cmd)
                    q = cmd.q_next
                    # mostly within the poll window; every 50th tick after a pause beyond it
                    # (and below state_timeout_s), so the blocking receive serves ticks too
                    time.sleep(4 * BUSY_POLL_US * 1e-6 if k % 50 == 49 else dt)
                assert srv.terminate(timeout=20) == 0
            assert [e["streams"] for e in srv.events("final_holds")] == [1]  # this stream's
    assert replies[0].status is Status.OK and "first tick" in replies[0].message
    compared = 0
    for k, ((qk, T_d, V_d), cmd) in enumerate(zip(sent, replies, strict=True)):
        ref.set_target("tcp", pose=T_d, twist=V_d, twist_frame="world")
        if k == 0:
            continue
        if cmd.status is Status.STALE_STATE:  # a stall of the shared machine > state_timeout_s
            ref.qdot_prev = np.zeros(robot.n)
            ref.q_ref = np.clip(qk, robot.q_min, robot.q_max)
            continue
        mine = ref.step(qk)
        assert cmd.status is mine.status, k
        np.testing.assert_allclose(cmd.q_next, mine.q_next, rtol=0, atol=1e-9)
        np.testing.assert_allclose(cmd.qdot, mine.qdot, rtol=0, atol=1e-9)
        compared += 1
    assert compared >= 0.99 * (TICKS - 1)


def test_poll_returns_a_waiting_datagram_and_none_after_the_window() -> None:
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    with a, b:
        buf = bytearray(64)
        t0 = time.perf_counter()
        assert poll_receive(a.recvfrom_into, 0.002, buf, 0) is None
        assert time.perf_counter() - t0 >= 0.002  # it polled through the window
        b.send(b"tick")
        got = poll_receive(a.recvfrom_into, 0.5, buf, 0)
        assert got is not None and got[0] == 4 and bytes(buf[:4]) == b"tick"
        assert a.getblocking()  # polling leaves the socket blocking


@pytest.mark.parametrize("bad", [-1e-6, math.nan, math.inf, datagram.MAX_BUSY_POLL_S * 2])
def test_a_busy_poll_window_outside_its_range_is_refused(bad: float) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s, \
            pytest.raises(ValueError, match="busy_poll_s"):
        datagram.DatagramEndpoint(s, "udp", None, bad)  # type: ignore[arg-type]  # refused first


_POLL_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**7, max_value=10**7),
    st.sampled_from([True, False, None, "100", [100], -0.0, datagram.MAX_BUSY_POLL_S * 1e6]),
)


@seed(20261218)
@settings(max_examples=300, derandomize=True, deadline=None, database=None)
@given(value=_POLL_VALUES, transport=st.sampled_from(["grpc", "udp", "uds"]))
def test_a_client_busy_poll_window_is_a_number_of_us_in_range_on_a_datagram_transport(
    value: object, transport: str
) -> None:
    """``busy_poll_us``: a real number in [0, MAX_BUSY_POLL_S · 10⁶] µs, and nonzero only on udp
    and uds; anything else is InvalidInput naming ``busy_poll_us``, raised before any connection
    (the address here has no server)."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = number and 0.0 <= value <= datagram.MAX_BUSY_POLL_S * 1e6  # type: ignore[operator]
    if ok and value and transport == "grpc":
        ok = False
    if not ok:
        with pytest.raises(InvalidInput) as info:
            Client("127.0.0.1:9", transport=transport, busy_poll_us=value, timeout=0.01)  # type: ignore[arg-type]
        assert info.value.field == "busy_poll_us"
    else:
        assert client_module._busy_poll_s(value, transport) == pytest.approx(float(value) * 1e-6)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [-1e-6, math.nan, math.inf, datagram.MAX_BUSY_POLL_S * 2])
def test_a_datagram_transport_refuses_a_poll_window_outside_its_range(bad: float) -> None:
    with pytest.raises(ValueError, match="busy_poll_s"):
        DatagramTransport("udp", ("127.0.0.1", 9), b"\0" * 16, 0.05, bad)


def test_serve_options_check_busy_poll() -> None:
    assert commands.server_options(udp=0, busy_poll_us=500)["busy_poll_us"] == 500
    assert commands.server_options()["busy_poll_us"] == 0
    with pytest.raises(ValueError, match="--busy-poll-us"):
        commands.server_options(udp=0, busy_poll_us=-1)
    with pytest.raises(ValueError, match="--busy-poll-us"):
        commands.server_options(udp=0, busy_poll_us=commands.MAX_BUSY_POLL_US + 1)
    with pytest.raises(ValueError, match="--udp or --uds"):
        commands.server_options(busy_poll_us=100)
    assert pytest.approx(datagram.MAX_BUSY_POLL_S) == commands.MAX_BUSY_POLL_US * 1e-6  # one limit


# ---------------------------------------------------------------------- the wire's fast checks
_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-2e3, max_value=2e3),
    st.sampled_from([1e3, -1e3, math.nextafter(1e3, math.inf), 0.0, -0.0]),
)


@seed(20261216)
@settings(max_examples=500, derandomize=True, deadline=None, database=None)
@given(vals=st.lists(_FLOATS, max_size=12), bound=st.sampled_from([wire.MAX_ABS, 1.0, 1e300]))
def test_the_fast_range_check_is_the_elementwise_definition(vals: list[float], bound: float) -> None:
    truth = all(math.isfinite(v) and abs(v) <= bound for v in vals)
    assert wire._within(vals, bound) is truth


@seed(20261217)
@settings(max_examples=300, derandomize=True, deadline=None, database=None)
@given(vals=st.lists(_FLOATS, min_size=7, max_size=7))
def test_array_accepts_the_finite_bounded_values_and_names_the_first_bad_one(vals: list[float]) -> None:
    bad = [i for i, v in enumerate(vals) if not (math.isfinite(v) and abs(v) <= wire.MAX_ABS)]
    if not bad:
        np.testing.assert_array_equal(wire.array(vals, 7, "q"), np.array(vals))
        return
    with pytest.raises(InvalidInput) as info:
        wire.array(vals, 7, "q")
    first_nonfinite = [i for i in bad if not math.isfinite(vals[i])]
    assert info.value.field == f"q[{(first_nonfinite or bad)[0]}]"
