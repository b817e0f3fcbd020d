"""Fuzzing the Control stream of a real server with malformed messages (hypothesis, seeded).

Each example sends one malformed ControlRequest and then one valid one on the *same* stream.
The malformed one must get INVALID_INPUT naming the field and a hold; the valid one must be
served normally. Every reply must echo its seq, be finite and within the limits; the server
must never crash and the stream must never close.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

import qpkin
from qpkin import Status
from qpkin.client import Client
from qpkin.proto.qpkin.v1 import controller_pb2 as pb
from qpkin.service import convert
from qpkin.service.process import ServerProcess

N_EXAMPLES = 2200
N = 7
TASKS = ("tcp", "posture")
COUNT = {"malformed": 0, "valid": 0, "start": 0.0}

Mutation = Callable[[pb.ControlRequest], None]


@dataclass
class Rig:
    server: ServerProcess
    client: Client
    q: np.ndarray
    T0: np.ndarray
    seq: int = 0

    def request(self) -> pb.ControlRequest:
        self.seq += 1
        req = pb.ControlRequest(seq=self.seq, timestamp_s=time.monotonic(), q=self.q.tolist())
        req.targets.append(convert.target_to_proto("tcp", "frame", {"pose": self.T0}))
        return req


@pytest.fixture(scope="module")
def rig() -> Iterator[Rig]:
    with ServerProcess() as srv:
        robot = qpkin.Robot.builtin("panda")
        q = robot.q_home.copy()
        T0 = robot.fk(q, "tcp").copy()
        T0[:3, 3] += [0.02, -0.03, 0.01]
        with Client(srv.address, config_name="panda_circle", name="fuzz") as c:
            r = Rig(srv, c, q, T0)
            first = c.send(r.request())
            assert first.status == pb.STATUS_OK
            COUNT["start"] = time.monotonic()
            yield r
        assert srv.alive()
        assert srv.terminate() == 0


# ---------------------------------------------------------------------- strategies
bad_float = st.sampled_from([math.nan, math.inf, -math.inf])
huge = st.floats(min_value=1e3 * (1 + 1e-9), max_value=1e300) | st.floats(
    min_value=-1e300, max_value=-1e3 * (1 + 1e-9)
)
bad_number = bad_float | huge
index = st.integers(0, N - 1)
wrong_len = st.integers(0, 24).filter(lambda k: k != N)
wrong_len_nonzero = st.integers(1, 24).filter(lambda k: k != N)
finite = st.floats(-10, 10)


def _pose_target(req: pb.ControlRequest) -> pb.TaskTarget:
    return req.targets[0]


KINDS = (
    "q_value", "q_len", "qdot_value", "qdot_len", "timestamp", "unknown_task", "no_target",
    "kind_mismatch", "quat_norm", "quat_value", "pose_missing", "pose_value", "twist_value",
    "twist_frame", "posture_len", "posture_value", "too_many", "second_target",
)
KIND_COUNT: dict[str, int] = dict.fromkeys(KINDS, 0)


@st.composite
def mutations(draw: st.DrawFn) -> tuple[str, str, Mutation]:
    """(kind, expected field, mutation); the field is what the reply must name."""
    kind = draw(st.sampled_from(KINDS))
    field, mutate = draw(mutation_of(kind))
    return kind, field, mutate


@st.composite
def mutation_of(draw: st.DrawFn, kind: str) -> tuple[str, Mutation]:
    if kind == "q_value":
        i, v = draw(index), draw(bad_number)
        return f"q[{i}]", lambda r: r.q.__setitem__(i, v)
    if kind == "q_len":
        k = draw(wrong_len)

        def set_len(r: pb.ControlRequest) -> None:
            del r.q[:]
            r.q.extend([0.1] * k)

        return "q", set_len
    if kind == "qdot_value":
        i, v = draw(index), draw(bad_number)

        def bad_qdot(r: pb.ControlRequest) -> None:
            r.qdot.extend([0.0] * N)
            r.qdot[i] = v

        return f"qdot[{i}]", bad_qdot
    if kind == "qdot_len":
        k = draw(wrong_len_nonzero)
        return "qdot", lambda r: r.qdot.extend([0.0] * k)
    if kind == "timestamp":
        v = draw(bad_float | st.floats(max_value=-1e-9, min_value=-1e9))
        return "timestamp_s", lambda r: setattr(r, "timestamp_s", v)
    if kind == "unknown_task":
        name = draw(st.text(min_size=0, max_size=12).filter(lambda s: s not in TASKS))
        return "targets[0].task", lambda r: setattr(_pose_target(r), "task", name)
    if kind == "no_target":
        return "targets[0]", lambda r: _pose_target(r).ClearField("frame")
    if kind == "kind_mismatch":
        task, other = draw(st.sampled_from([
            ("tcp", "posture"), ("tcp", "position"), ("tcp", "orientation"),
            ("posture", "frame"), ("posture", "position"),
        ]))

        def mismatch(r: pb.ControlRequest) -> None:
            t = _pose_target(r)
            t.task = task
            getattr(t, other).SetInParent()

        return f"targets[0].{other}", mismatch
    if kind == "quat_norm":
        scale = draw(st.floats(1e-6 * 1.5, 10.0).map(lambda d: 1 + d) | st.floats(0.0, 1 - 1.5e-6))

        def unnormalise(r: pb.ControlRequest) -> None:
            o = _pose_target(r).frame.pose.orientation
            o.w, o.x, o.y, o.z = (scale * c for c in (o.w, o.x, o.y, o.z))

        return "targets[0].frame.pose.orientation", unnormalise
    if kind == "quat_value":
        comp, v = draw(st.sampled_from("wxyz")), draw(bad_float)
        return (f"targets[0].frame.pose.orientation.{comp}",
                lambda r: setattr(_pose_target(r).frame.pose.orientation, comp, v))
    if kind == "pose_missing":
        part = draw(st.sampled_from(["position", "orientation"]))
        return f"targets[0].frame.pose.{part}", lambda r: _pose_target(r).frame.pose.ClearField(part)
    if kind == "pose_value":
        axis, v = draw(st.sampled_from("xyz")), draw(bad_number)
        return (f"targets[0].frame.pose.position.{axis}",
                lambda r: setattr(_pose_target(r).frame.pose.position, axis, v))
    if kind == "twist_value":
        part = draw(st.sampled_from(["linear", "angular"]))
        axis, v = draw(st.sampled_from("xyz")), draw(bad_number)
        return (f"targets[0].frame.twist.{part}.{axis}",
                lambda r: setattr(getattr(_pose_target(r).frame.twist, part), axis, v))
    if kind == "twist_frame":
        v = draw(st.integers(3, 1000))
        return "targets[0].frame.twist.frame", lambda r: setattr(_pose_target(r).frame.twist, "frame", v)
    if kind == "posture_len":
        k = draw(wrong_len_nonzero)
        return "targets[1].posture.q", lambda r: r.targets.add(task="posture").posture.q.extend([0.0] * k)
    if kind == "posture_value":
        i, v = draw(index), draw(bad_number)

        def bad_posture(r: pb.ControlRequest) -> None:
            p = r.targets.add(task="posture").posture
            p.qdot.extend([0.0] * N)
            p.qdot[i] = v

        return f"targets[1].posture.qdot[{i}]", bad_posture
    if kind == "too_many":
        k = draw(st.integers(convert.MAX_TARGETS, 3 * convert.MAX_TARGETS))

        def flood(r: pb.ControlRequest) -> None:
            for _ in range(k):
                r.targets.add(task="posture").posture.SetInParent()

        return "targets", flood
    # second_target: a valid first target, then a bad one
    v = draw(bad_number)

    def second(r: pb.ControlRequest) -> None:
        t = r.targets.add(task="tcp")
        t.frame.twist.linear.x = v

    return "targets[1].frame.twist.linear.x", second


# ---------------------------------------------------------------------- the fuzz
def check_reply(rig: Rig, req: pb.ControlRequest, reply: pb.ControlReply) -> None:
    info = rig.client.info
    assert reply.seq == req.seq
    qdot = np.array(reply.qdot)
    q_next = np.array(reply.q_next)
    assert qdot.shape == (N,) and np.all(np.isfinite(qdot))
    assert np.all(np.abs(qdot) <= info.v_max * (1 + 1e-12))
    assert q_next.shape == (N,) and np.all(np.isfinite(q_next))
    assert np.all(q_next >= info.q_min) and np.all(q_next <= info.q_max)
    for e in reply.errors:
        assert np.all(np.isfinite(e.error))


@seed(20261214)
@settings(max_examples=N_EXAMPLES, derandomize=True, deadline=None, database=None)
@given(mutation=mutations())
def test_malformed_messages_get_invalid_input_and_the_stream_stays_open(
    rig: Rig, mutation: tuple[str, str, Mutation]
) -> None:
    kind, field, mutate = mutation
    bad = rig.request()
    mutate(bad)
    reply = rig.client.send(bad)
    check_reply(rig, bad, reply)
    assert reply.status == pb.STATUS_INVALID_INPUT, (field, reply.message)
    assert reply.field == field, reply.message
    assert reply.message.startswith(field + ":")
    np.testing.assert_array_equal(np.array(reply.qdot), np.zeros(N))
    COUNT["malformed"] += 1
    KIND_COUNT[kind] += 1

    good = rig.request()
    reply = rig.client.send(good)
    check_reply(rig, good, reply)
    assert reply.status != pb.STATUS_INVALID_INPUT, reply.message
    assert convert.PB_TO_STATUS[reply.status] in (
        Status.OK, Status.CONSTRAINED, Status.NEAR_SINGULAR, Status.STALE_STATE,
    ), reply.message
    rig.q = np.array(reply.q_next)
    COUNT["valid"] += 1


def test_the_server_survived_and_rate_limited_its_warnings(rig: Rig) -> None:
    assert COUNT["malformed"] >= 2000, COUNT
    # every kind of fault was sent (hypothesis does not repeat an example, so kinds with few
    # distinct values, e.g. "no_target", are sent once each value)
    assert min(KIND_COUNT.values()) >= 1, KIND_COUNT
    elapsed = time.monotonic() - COUNT["start"]
    assert rig.server.alive()
    st_ = rig.client.status()
    assert st_.tick >= 2 * COUNT["malformed"]
    assert st_.streaming  # the same stream, still open
    warnings = [e for e in rig.server.logs
                if e.get("event") == "invalid_input" and e.get("session") == rig.client.session_id]
    assert 1 <= len(warnings) <= elapsed + 2  # at most one per second per cause
    reported = len(warnings) + sum(int(e.get("suppressed", 0)) for e in warnings)
    assert reported <= COUNT["malformed"]  # repeats are counted, not lost or doubled
    assert not [e for e in rig.server.logs if e.get("level") == "error"]
    assert not any("Traceback" in line for line in rig.server.raw_stderr)
    print(f"\n{COUNT['malformed']} malformed + {COUNT['valid']} valid messages in {elapsed:.1f} s;"
          f" per kind: {KIND_COUNT}")
