"""A synchronous client of the qpkin service.

>>> with Client("127.0.0.1:50051", config_name="panda_circle", name="driver") as c:  # doctest: +SKIP
...     cmd = c.tick(q)                      # the first reply holds q
...     cmd = c.tick(q, targets={"tcp": {"pose": T_d, "twist": V_d, "twist_frame": "world"}})
...     send_to_robot(cmd.qdot)

Targets use the keyword arguments of :meth:`qpkin.Controller.set_target` per task; the client
packs them by the target (wire) kind and keys the server announced for each task
(:mod:`qpkin.wire`), so a task kind defined outside qpkin needs nothing here. A commander on the same session:

>>> with Client(addr, session_id=c.session_id, role="commander") as cmdr:  # doctest: +SKIP
...     cmdr.set_targets({"tcp": {"pose": T_d}})

Obstacles move with the keyword arguments of :meth:`qpkin.Controller.set_obstacle`, from a
commander (e.g. a perception process at 30 Hz) or with a tick:

>>> cmdr.set_obstacle("ball", pose=T_ball, twist=V_ball)  # doctest: +SKIP
>>> cmd = c.tick(q, obstacles={"ball": {"pose": T_ball}})  # doctest: +SKIP
>>> cmd.distances  # doctest: +SKIP
{'panda_link5|ball': 0.083}

The tick is lockstep on every transport: :meth:`Client.tick` sends one request and waits for
its reply. ``transport="grpc"`` (default) ticks on the Control stream; the client runs a
private grpc.aio event loop on the calling thread, so a tick adds no thread hand-off of its own
(gRPC's threads still do theirs). ``transport="udp"`` or ``"uds"`` opens the session over gRPC
and ticks over the server's datagram socket (one blocking socket, :mod:`qpkin.transport`): a
reply that does not come within ``tick_timeout`` raises :class:`TickTimeout`, and the next tick
goes on with the next seq (the server answers it with a STALE_STATE hold: docs/service.md).
With ``busy_poll_us`` the datagram tick polls for its reply before it blocks (a driver on a
core of its own, against a server that polls too: docs/service.md, "For the tightest latency").

>>> with Client(addr, config_name="panda_circle", transport="udp") as c:  # doctest: +SKIP
...     cmd = c.tick(q)

A Client is not thread-safe: use one per thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import grpc
import numpy as np

from . import wire
from .errors import InvalidInput, QpkinError
from .proto.qpkin.v1 import controller_pb2 as pb
from .proto.qpkin.v1 import controller_pb2_grpc as pb_grpc
from .status import Status
from .transport import (
    DEFAULT_TICK_TIMEOUT_S,
    MAX_BUSY_POLL_S,
    TRANSPORTS,
    ChannelSecurity,
    DatagramTransport,
)

Array = wire.Array
Targets = Mapping[str, Mapping[str, Any]]
#: ``{obstacle: Controller.set_obstacle keyword arguments}`` (pose, twist, twist_frame).
Obstacles = Mapping[str, Mapping[str, Any]]

_ROLES = {"writer": pb.ROLE_WRITER, "observer": pb.ROLE_OBSERVER, "commander": pb.ROLE_COMMANDER}


class ServiceClosed(QpkinError):
    """The server ended the Control stream (it sent its final reply, or the call failed)."""


class TickTimeout(QpkinError):
    """No reply within the datagram transport's ``tick_timeout``: hold the robot (keep the last
    command's position, zero velocity) and tick again with the next seq."""


@dataclass(frozen=True)
class RemoteCommand:
    """The reply to one tick, shaped like :class:`qpkin.Command` plus the service's fields.

    ``q_next`` is empty when the server never had a valid measured q (hold where you are).
    """

    qdot: Array
    q_next: Array
    status: Status
    errors: dict[str, Array]
    active_limits: tuple[str, ...] = ()
    solve_time_s: float = 0.0
    message: str = ""
    seq: int = 0
    tick: int = 0
    field: str = ""
    final: bool = False
    #: ``"geomA|geomB"`` → distance (m) of every monitored pair within d_influence.
    distances: dict[str, float] = dataclasses.field(default_factory=dict)

    @classmethod
    def from_proto(cls, r: pb.ControlReply) -> RemoteCommand:
        return cls(
            qdot=wire.as_array(r.qdot),
            q_next=wire.as_array(r.q_next),
            status=wire.PB_TO_STATUS.get(r.status, Status.INVALID_INPUT),
            errors=wire.errors_from_proto(r.errors),
            active_limits=tuple(r.active_limits),
            solve_time_s=r.solve_time_us * 1e-6,
            message=r.message,
            seq=r.seq,
            tick=r.tick,
            field=r.field,
            final=r.final,
            distances=wire.distances_from_proto(r.distances),
        )


@dataclass(frozen=True)
class SessionInfo:
    """What OpenSession returned."""

    session_id: str
    client_id: str
    role: str
    robot: str
    joint_names: tuple[str, ...]
    dt: float
    task_names: tuple[str, ...]
    task_kinds: dict[str, str]
    target_kinds: dict[str, str]
    target_keys: dict[str, tuple[str, ...]]
    config_hash: str
    q_min: Array
    q_max: Array
    v_max: Array
    a_max: Array
    target_timeout_s: float
    state_timeout_s: float
    telemetry_decimation: int
    #: The session's obstacles: name → (shape, size in m, max_age_s with 0 = never stale).
    obstacles: dict[str, tuple[str, tuple[float, ...], float]] = field(default_factory=dict)
    raw: pb.OpenSessionResponse = field(repr=False, compare=False, default_factory=pb.OpenSessionResponse)


class Client:
    """A session handle on a qpkin server (a context manager).

    Args:
        address: ``host:port`` of the server.
        config_yaml: the YAML text of a new session's config, or
        config_name: a packaged config (e.g. ``"panda_circle"``); neither: the server's default.
        name: this client's name (shown in GetStatus and the logs).
        role: ``"writer"`` (streams ticks), ``"commander"`` (sets targets) or ``"observer"``.
        session_id: join this existing session instead of creating one.
        timeout: seconds to wait for the server and for each unary call.
        transport: where :meth:`tick` goes: ``"grpc"`` (the Control stream), ``"udp"`` or
            ``"uds"`` (the server's datagram socket, ``serve --udp`` / ``--uds``).
        tick_timeout: seconds a datagram tick waits for its reply (:class:`TickTimeout`).
        busy_poll_us: on ``udp`` and ``uds``, poll for each reply without blocking for up to
            this long (µs) before blocking for the rest of ``tick_timeout`` (0, the default:
            block at once). It spares the tick the wake-up of a sleeping thread, and costs the
            CPU it spins; docs/service.md, "For the tightest latency".
        datagram_address: override the datagram endpoint the server announced
            (``(host, port)`` for UDP, a path for UDS).
        security: TLS and the auth token (:class:`qpkin.transport.ChannelSecurity`).

    Raises ``grpc.RpcError`` when the server refuses (INVALID_ARGUMENT for a bad config,
    FAILED_PRECONDITION when the session already has a writer).
    """

    def __init__(
        self,
        address: str,
        config_yaml: str | None = None,
        config_name: str | None = None,
        *,
        name: str = "qpkin-client",
        role: str = "writer",
        session_id: str | None = None,
        timeout: float = 10.0,
        transport: str = "grpc",
        tick_timeout: float = DEFAULT_TICK_TIMEOUT_S,
        busy_poll_us: float = 0.0,
        datagram_address: Any = None,
        security: ChannelSecurity | None = None,
    ) -> None:
        if role not in _ROLES:
            raise InvalidInput("role", f"must be one of {', '.join(_ROLES)}, got {role!r}")
        if transport not in TRANSPORTS:
            raise InvalidInput("transport", f"must be one of {', '.join(TRANSPORTS)}, got {transport!r}")
        if not tick_timeout > 0:
            raise InvalidInput("tick_timeout", f"must be > 0 s, got {tick_timeout!r}")
        busy_poll_s = _busy_poll_s(busy_poll_us, transport)
        self.address = address
        self.timeout = timeout
        self.transport = transport
        self.security = security or ChannelSecurity()
        self._metadata = self.security.metadata()
        self._datagram: DatagramTransport | None = None
        self._loop = asyncio.new_event_loop()
        self._channel: Any = None
        self._call: Any = None
        self._seq = 0
        self._closed = False
        try:
            self._run(self._open(config_yaml, config_name, name, role, session_id))
            if transport != "grpc":
                self._datagram = self._open_datagram(transport, datagram_address, tick_timeout, busy_poll_s)
        except BaseException:
            self._shutdown_loop()
            raise

    # ------------------------------------------------------------------ plumbing
    def _run(self, coro: Any) -> Any:
        return self._loop.run_until_complete(coro)

    def _unary(self, method: str, request: Any) -> Any:
        """Call a unary RPC; the call object is created inside the client's own loop."""

        async def call() -> Any:
            return await getattr(self._stub, method)(request, timeout=self.timeout, metadata=self._metadata)

        return self._run(call())

    async def _open(
        self, config_yaml: str | None, config_name: str | None, name: str, role: str, session_id: str | None
    ) -> None:
        self._channel = self.security.aio_channel(self.address)
        self._stub = pb_grpc.ControllerServiceStub(self._channel)
        await asyncio.wait_for(self._channel.channel_ready(), self.timeout)
        req = pb.OpenSessionRequest(client_name=name, role=_ROLES[role], session_id=session_id or "")
        if config_yaml is not None:
            req.config_yaml = config_yaml
        elif config_name is not None:
            req.config_name = config_name
        r = await self._stub.OpenSession(req, timeout=self.timeout, metadata=self._metadata)
        roles = {v: k for k, v in _ROLES.items()}
        self.info = SessionInfo(
            session_id=r.session_id,
            client_id=r.client_id,
            role=roles.get(r.role, role),
            robot=r.robot,
            joint_names=tuple(r.joint_names),
            dt=r.dt,
            task_names=tuple(r.task_names),
            task_kinds={t.name: t.kind for t in r.tasks},
            target_kinds={t.name: t.target_kind for t in r.tasks},
            target_keys={t.name: tuple(t.target_keys) for t in r.tasks},
            config_hash=r.config_hash,
            q_min=wire.as_array(r.limits.q_min),
            q_max=wire.as_array(r.limits.q_max),
            v_max=wire.as_array(r.limits.v_max),
            a_max=wire.as_array(r.limits.a_max),
            target_timeout_s=r.target_timeout_s,
            state_timeout_s=r.state_timeout_s,
            telemetry_decimation=r.telemetry_decimation,
            obstacles={o.name: (o.shape, tuple(o.size), o.max_age_s) for o in r.obstacles},
            raw=r,
        )

    def _open_datagram(self, transport: str, address: Any, tick_timeout: float,
                       busy_poll_s: float) -> DatagramTransport:
        r = self.info.raw
        if not r.session_token:
            raise InvalidInput("transport", f"a {self.info.role} gets no session token; only a writer ticks")
        if address is None:
            if transport == "udp":
                if not r.udp_port:
                    raise InvalidInput("transport", "the server has no UDP tick socket (serve --udp PORT)")
                address = (self.address.rsplit(":", 1)[0].strip("[]"), r.udp_port)
            else:
                if not r.uds_path:
                    raise InvalidInput("transport", "the server has no Unix tick socket (serve --uds PATH)")
                address = r.uds_path
        return DatagramTransport(transport, address, r.session_token, tick_timeout, busy_poll_s)

    @property
    def datagram(self) -> DatagramTransport | None:
        """The datagram transport of :meth:`tick` (None on ``transport="grpc"``)."""
        return self._datagram

    def leave_open(self) -> None:
        """Close this client's sockets but keep the session and this writer attached, so that
        another process (e.g. the C++ client) can tick with :attr:`session_token`. The writer
        is detached after 60 s without a tick (``CLIENT_IDLE_TIMEOUT_S``)."""
        self._closed = True
        if self._datagram is not None:
            self._datagram.close()
            self._datagram = None
        self._shutdown_loop()

    @property
    def session_token(self) -> bytes:
        """The writer's datagram token (16 bytes; empty for other roles): a secret."""
        return bytes(self.info.raw.session_token)

    @property
    def session_id(self) -> str:
        return self.info.session_id

    @property
    def client_id(self) -> str:
        return self.info.client_id

    def _ids(self) -> dict[str, str]:
        return {"session_id": self.info.session_id, "client_id": self.info.client_id}

    def pack_targets(self, targets: Targets) -> list[pb.TaskTarget]:
        """``{task: set_target kwargs}`` → TaskTarget messages (by the target kind and keys the
        server announced for each task)."""
        out = []
        for task, kw in targets.items():
            kind = self.info.target_kinds.get(task, "")
            if not kind:
                known = ", ".join(self.info.task_names)
                raise InvalidInput(
                    f"targets.{task}", f"unknown task or a task without targets; tasks: {known}"
                )
            out.append(wire.target_to_proto(task, kind, kw, self.info.target_keys.get(task)))
        return out

    def pack_obstacles(self, obstacles: Obstacles) -> list[pb.ObstacleUpdate]:
        """``{obstacle: set_obstacle kwargs}`` → ObstacleUpdate messages; InvalidInput naming
        the field for an obstacle the session does not have, an unknown key or a wrong shape."""
        out = []
        for name, kw in obstacles.items():
            if name not in self.info.obstacles:
                known = ", ".join(self.info.obstacles) or "(none)"
                raise InvalidInput(f"obstacles.{name}", f"unknown obstacle; obstacles: {known}")
            extra = [k for k in kw if k not in ("pose", "twist", "twist_frame")]
            if extra:
                raise InvalidInput(
                    f"obstacles.{name}.{extra[0]}", "unknown key; takes pose, twist, twist_frame"
                )
            out.append(wire.obstacle_to_proto(name, kw.get("pose"), kw.get("twist"), kw.get("twist_frame")))
        return out

    # ------------------------------------------------------------------ the tick
    async def _exchange(self, req: pb.ControlRequest) -> pb.ControlReply | None:
        if self._call is None:
            self._call = self._stub.Control(metadata=self._metadata)
        try:
            await self._call.write(req)
        except (grpc.RpcError, grpc.aio.UsageError, asyncio.InvalidStateError):
            # The server ended the stream (shutdown) after a final reply we have not read yet:
            # return that one (its seq is the last the server processed), else re-raise.
            try:
                leftover = await self._call.read()
            except (grpc.RpcError, grpc.aio.UsageError, asyncio.InvalidStateError):
                leftover = grpc.aio.EOF
            if leftover is not grpc.aio.EOF and leftover.final:
                return leftover  # type: ignore[no-any-return]
            raise
        reply = await self._call.read()
        if reply is grpc.aio.EOF:
            return None
        if reply.final:  # the server is shutting down: tell it we are done at once
            with contextlib.suppress(grpc.RpcError, grpc.aio.UsageError, asyncio.InvalidStateError):
                await self._call.done_writing()
        return reply  # type: ignore[no-any-return]

    def send(self, request: pb.ControlRequest) -> pb.ControlReply:
        """Send one raw ControlRequest and return the raw reply (on gRPC the ids are filled in
        when empty; a datagram carries the token instead). :class:`TickTimeout` when a datagram
        reply does not come in time."""
        if self._closed:
            raise ServiceClosed("the Control stream has ended")
        if self._datagram is not None:
            dgram = self._datagram.exchange(request.seq, request.SerializeToString())
            if dgram is None:
                raise TickTimeout(
                    f"no reply to seq {request.seq} within {self._datagram.timeout:g} s "
                    f"({self.transport}); hold, and tick again with the next seq"
                )
            if dgram.final:
                self._closed = True
            return dgram
        if not request.session_id:
            request.session_id = self.info.session_id
        if not request.client_id:
            request.client_id = self.info.client_id
        try:
            reply: pb.ControlReply | None = self._run(self._exchange(request))
        except grpc.RpcError:
            self._closed = True
            raise
        if reply is None:
            self._closed = True
            raise ServiceClosed("the server ended the Control stream")
        if reply.final:
            self._closed = True
        return reply

    def tick(
        self,
        q: Any,
        qdot: Any | None = None,
        targets: Targets | None = None,
        *,
        obstacles: Obstacles | None = None,
        seq: int | None = None,
        timestamp_s: float | None = None,
    ) -> RemoteCommand:
        """Send the measured q (rad), optionally q̇ (rad/s), targets and obstacle updates
        (``{name: {"pose": T, "twist": V, "twist_frame": "world"}}``); return the command.

        ``seq`` defaults to the previous + 1 (starting at 1); ``timestamp_s`` to
        ``time.monotonic()``. A reply with ``final`` set (the server is shutting down: a hold,
        echoing the last seq the server processed) ends the stream; further ticks raise
        :class:`ServiceClosed`. On a datagram transport, no reply within ``tick_timeout``
        raises :class:`TickTimeout` (the seq still advances: hold, and tick next period).
        """
        self._seq = self._seq + 1 if seq is None else int(seq)
        req = pb.ControlRequest(
            seq=self._seq,
            timestamp_s=time.monotonic() if timestamp_s is None else timestamp_s,
            q=np.asarray(q, dtype=np.float64).ravel().tolist(),
        )
        if qdot is not None:
            req.qdot.extend(np.asarray(qdot, dtype=np.float64).ravel().tolist())
        if targets:
            req.targets.extend(self.pack_targets(targets))
        if obstacles:
            req.obstacles.extend(self.pack_obstacles(obstacles))
        return RemoteCommand.from_proto(self.send(req))

    # ------------------------------------------------------------------ unary calls
    def set_targets(self, targets: Targets | None = None, **by_task: Mapping[str, Any]) -> int:
        """Latest-value targets (``{task: set_target kwargs}``); returns the targets version.

        Raises :class:`qpkin.InvalidInput` naming the field when the server rejects them
        (nothing is applied).
        """
        all_targets = dict(targets or {}, **by_task)
        req = pb.SetTargetsRequest(targets=self.pack_targets(all_targets), **self._ids())
        r = self._unary("SetTargets", req)
        if r.status != pb.STATUS_OK:
            _raise_invalid(r.field or "targets", r.message)
        return int(r.targets_version)

    def set_obstacles(self, obstacles: Obstacles) -> int:
        """Latest-value obstacle updates (``{name: set_obstacle kwargs}``, all or nothing);
        returns the obstacles version. Raises :class:`qpkin.InvalidInput` naming the field when
        the server rejects them (nothing is applied)."""
        req = pb.SetObstaclesRequest(obstacles=self.pack_obstacles(obstacles), **self._ids())
        r = self._unary("SetObstacles", req)
        if r.status != pb.STATUS_OK:
            _raise_invalid(r.field or "obstacles", r.message)
        return int(r.obstacles_version)

    def set_obstacle(
        self, name: str, pose: Any = None, twist: Any = None, twist_frame: str | None = None
    ) -> int:
        """One obstacle's new pose (4×4, m) and/or twist ((v, ω) in m/s, rad/s; in the world or,
        with ``twist_frame="local"``, the obstacle's axes), as ``Controller.set_obstacle``;
        returns the obstacles version (:meth:`set_obstacles`)."""
        kw: dict[str, Any] = {}
        for key, value in (("pose", pose), ("twist", twist), ("twist_frame", twist_frame)):
            if value is not None:
                kw[key] = value
        return self.set_obstacles({name: kw})

    def status(self) -> pb.GetStatusResponse:
        """A snapshot of the session (GetStatus)."""
        return self._unary("GetStatus", pb.GetStatusRequest(**self._ids()))  # type: ignore[no-any-return]

    def telemetry(self, decimation: int = 0, max_frames: int | None = None) -> Iterator[pb.Telemetry]:
        """Telemetry frames (one every ``decimation`` ticks; 0: the config's), until the stream
        ends or ``max_frames`` frames were read."""
        request = pb.WatchTelemetryRequest(decimation=decimation, **self._ids())

        async def start() -> Any:
            return self._stub.WatchTelemetry(request, metadata=self._metadata)

        call = self._run(start())
        count = 0
        try:
            while max_frames is None or count < max_frames:
                frame = self._run(call.read())
                if frame is grpc.aio.EOF:
                    return
                count += 1
                yield frame
        finally:
            call.cancel()

    # ------------------------------------------------------------------ closing
    async def _close(self) -> None:
        if self._call is not None:
            try:
                await self._call.done_writing()
                while await self._call.read() is not grpc.aio.EOF:
                    pass
            except (grpc.RpcError, grpc.aio.UsageError, asyncio.InvalidStateError):
                pass
            self._call = None
        if self._channel is not None:
            with contextlib.suppress(grpc.RpcError):  # the server may be gone already
                await self._stub.CloseSession(pb.CloseSessionRequest(**self._ids()), timeout=self.timeout,
                                              metadata=self._metadata)
            await self._channel.close()
            self._channel = None

    def close(self) -> None:
        """End the stream, detach from the session (CloseSession) and close the channel."""
        if self._loop.is_closed():
            return
        if self._datagram is not None:
            self._datagram.close()
            self._datagram = None
        try:
            self._run(self._close())
        finally:
            self._closed = True
            self._shutdown_loop()

    def _shutdown_loop(self) -> None:
        if self._loop.is_closed():
            return
        try:
            if self._channel is not None:
                self._loop.run_until_complete(self._channel.close())
        finally:
            self._loop.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _busy_poll_s(busy_poll_us: Any, transport: str) -> float:
    """The busy-poll window of a Client (s) from its ``busy_poll_us``; InvalidInput naming the
    field when it is not a number in [0, MAX_BUSY_POLL_S] or the transport is gRPC."""
    limit_us = MAX_BUSY_POLL_S * 1e6
    if isinstance(busy_poll_us, bool) or not isinstance(busy_poll_us, (int, float)) \
            or not 0.0 <= busy_poll_us <= limit_us:  # also False for NaN
        raise InvalidInput("busy_poll_us", f"must be a number of µs in [0, {limit_us:g}], "
                                           f"got {busy_poll_us!r}")
    if busy_poll_us and transport == "grpc":
        raise InvalidInput("busy_poll_us", "applies to the datagram transports (udp, uds), not grpc")
    return float(busy_poll_us) * 1e-6


def _raise_invalid(field_name: str, message: str) -> None:
    """Raise the server's INVALID_INPUT answer as :class:`qpkin.InvalidInput` (``message`` without
    its ``"<field>: "`` prefix)."""
    prefix = f"{field_name}: "
    raise InvalidInput(field_name, message[len(prefix):] if message.startswith(prefix) else message)
