"""End to end: a real server process on loopback, a real client, 5,000 ticks at 500 Hz, on
each transport (the gRPC Control stream, the UDP and the Unix datagram tick sockets).

Every reply must echo its seq, and the tracking errors (and commands) must equal those of an
in-process controller built from the same packaged config and fed the same inputs, to 1e-9.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from qpkin import Status
from qpkin.client import Client, RemoteCommand
from qpkin.service.configs import load_session_config
from qpkin.service.convert import matrix_to_quat, quat_to_matrix
from qpkin.service.process import ServerProcess

TICKS = 5000
CONFIG = "panda_circle"
RADIUS, PERIOD = 0.1, 2.1  # m, s: the packaged config's circle (0.30 m/s)
CONTROLLER_STATUSES = (Status.OK, Status.CONSTRAINED, Status.NEAR_SINGULAR, Status.FALLBACK)


@pytest.fixture(scope="module")
def server() -> Iterator[ServerProcess]:
    with tempfile.TemporaryDirectory() as tmp, ServerProcess(udp=0, uds=Path(tmp) / "tick.sock") as srv:
        yield srv


def circle_target(T0: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose and world-aligned twist of a horizontal circle through T0's origin at t = 0."""
    w = 2 * np.pi / PERIOD
    T = T0.copy()
    T[:3, 3] += RADIUS * np.array([np.cos(w * t) - 1.0, np.sin(w * t), 0.0])
    V = np.zeros(6)
    V[:3] = RADIUS * w * np.array([-np.sin(w * t), np.cos(w * t), 0.0])
    return T, V


@pytest.mark.parametrize("transport", ["grpc", "udp", "uds"])
def test_5000_ticks_at_500_hz_match_the_in_process_controller(server: ServerProcess, transport: str) -> None:
    ref = load_session_config(name=CONFIG).build()
    robot = ref.robot
    dt = ref.dt
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp").copy()
    # the rotation the server reconstructs from the quaternion on the wire
    T0[:3, :3] = quat_to_matrix(matrix_to_quat(T0[:3, :3]))

    sent: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    replies: list[RemoteCommand] = []
    with Client(server.address, config_name=CONFIG, name="e2e", transport=transport,
                tick_timeout=1.0) as client:
        assert client.info.dt == dt
        assert client.info.joint_names == robot.joint_names
        assert client.info.task_names == tuple(ref.tasks)
        start = time.perf_counter()
        deadline = start
        for k in range(TICKS):
            T_d, V_d = circle_target(T0, k * dt)
            cmd = client.tick(q, targets={"tcp": {"pose": T_d, "twist": V_d, "twist_frame": "world"}})
            assert cmd.seq == k + 1, f"reply {k} echoes seq {cmd.seq}"
            sent.append((q.copy(), T_d, V_d))
            replies.append(cmd)
            q = cmd.q_next
            deadline += dt
            pause = deadline - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
        elapsed = time.perf_counter() - start
    assert elapsed >= TICKS * dt * 0.99  # really paced at 500 Hz

    first = replies[0]
    assert first.status is Status.OK and "first tick" in first.message
    np.testing.assert_array_equal(first.qdot, np.zeros(robot.n))
    np.testing.assert_array_equal(first.q_next, sent[0][0])

    holds = 0
    worst_err = worst_qdot = 0.0
    tracking = []
    for k, ((qk, T_d, V_d), cmd) in enumerate(zip(sent, replies, strict=True)):
        ref.set_target("tcp", pose=T_d, twist=V_d, twist_frame="world")
        if k == 0:
            continue
        assert cmd.status is not Status.STALE_TARGET and cmd.status is not Status.INVALID_INPUT
        if cmd.status is Status.STALE_STATE:  # a scheduling hiccup > state_timeout: the server held
            holds += 1
            print("hold", k, cmd.message)
            ref.qdot_prev = np.zeros(robot.n)
            ref.q_ref = np.clip(qk, robot.q_min, robot.q_max)
            continue
        mine = ref.step(qk)
        assert cmd.status is mine.status, k
        for name, e in mine.errors.items():
            worst_err = max(worst_err, float(np.max(np.abs(cmd.errors[name] - e))))
        worst_qdot = max(worst_qdot, float(np.max(np.abs(cmd.qdot - mine.qdot))))
        np.testing.assert_allclose(cmd.q_next, mine.q_next, rtol=0, atol=1e-9)
        tracking.append(np.linalg.norm(cmd.errors["tcp"][:3]))
    assert worst_err <= 1e-9, worst_err
    assert worst_qdot <= 1e-9, worst_qdot
    # a stall > state_timeout of the (shared) machine gives a hold by design; more than 1 % is not load
    assert holds <= TICKS // 100, f"{holds} STALE_STATE holds: the machine stalled for > state_timeout"
    rms = float(np.sqrt(np.mean(np.square(tracking[500:]))))
    assert rms < 1e-3  # feedforward tracking of the 0.3 m/s circle: well below a millimetre
    print(f"\n{transport}: 5000 ticks in {elapsed:.2f} s; |Δerror| ≤ {worst_err:.1e}, "
          f"|Δqdot| ≤ {worst_qdot:.1e}, "
          f"tcp RMS {rms * 1e3:.4f} mm, {holds} holds")
    assert server.alive()
