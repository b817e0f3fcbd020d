"""The gRPC server (grpc.aio): the ControllerService, health, reflection, metrics, shutdown.

Everything gRPC runs on one asyncio loop; a tick runs inline (the solve is a few hundred µs
and a thread hop would cost as much). Configs are loaded and controllers built in a worker
thread, so opening a session does not stall the other sessions' ticks. The datagram tick
sockets (``--udp``, ``--uds``) have one thread each (:mod:`.datagram`); every session call of
either side holds :attr:`ControllerService.lock`.

Each Control stream has a reader task that moves requests into a queue; the handler takes them
one by one and writes one reply per request. On shutdown every handler is sent a sentinel
through its queue, answers with a final hold (``final = true``) and returns, so the stream ends
with status OK (the handler first waits up to :data:`FINAL_DRAIN_S` for the client to
half-close, so that a request already in flight does not hit a closed stream).
"""

from __future__ import annotations

import asyncio
import contextlib
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from .. import wire
from ..errors import ConfigError, InvalidInput, QpkinError
from ..proto.qpkin.v1 import controller_pb2 as pb
from ..proto.qpkin.v1 import controller_pb2_grpc as pb_grpc
from ..status import Status
from . import convert, framing
from .configs import SessionConfig, load_session_config, packaged_names
from .datagram import DatagramEndpoint, serve_datagrams
from .logs import EventLog
from .metrics import Metrics
from .security import AuthInterceptor, TlsFiles, UploadPolicy
from .session import (
    Client,
    ControlStream,
    Registry,
    Role,
    ServiceError,
    Session,
    TickResult,
)
from .warm import Warmup

SERVICE_NAME: str = pb.DESCRIPTOR.services_by_name["ControllerService"].full_name
#: Requests a client may pipeline before the reader stops reading (gRPC flow control then
#: pushes back).
MAX_PIPELINE = 64
#: After the final reply at shutdown, how long (s) a stream waits for the client to half-close.
FINAL_DRAIN_S = 1.0
#: Period of the lease / idle-client sweep (s). A lease is free the moment it is stale (the
#: session checks it on every attach and stream); the sweep only counts and logs the expiry
#: and detaches idle clients, so it runs rarely: every wake-up of the event loop competes with
#: the datagram threads for the GIL.
SWEEP_PERIOD_S = 0.25

_ROLE_FROM_PB = {
    pb.ROLE_UNSPECIFIED: Role.WRITER,
    pb.ROLE_WRITER: Role.WRITER,
    pb.ROLE_OBSERVER: Role.OBSERVER,
    pb.ROLE_COMMANDER: Role.COMMANDER,
}
ROLE_TO_PB = {Role.WRITER: pb.ROLE_WRITER, Role.OBSERVER: pb.ROLE_OBSERVER, Role.COMMANDER: pb.ROLE_COMMANDER}


class InvalidArgument(ServiceError):
    """A malformed request that is not tick input (config, ids, role)."""

    code = "INVALID_ARGUMENT"


class Unavailable(ServiceError):
    """The server is shutting down."""

    code = "UNAVAILABLE"


_SOLVED = (Status.OK, Status.CONSTRAINED, Status.NEAR_SINGULAR, Status.FALLBACK)
_EOF = object()
_SHUTDOWN = object()


class ControllerService(pb_grpc.ControllerServiceServicer):
    """The qpkin.v1.ControllerService on top of a :class:`Registry`."""

    def __init__(
        self,
        metrics: Metrics,
        log: EventLog,
        default_config: Path | None = None,
        registry: Registry | None = None,
        uploads: UploadPolicy | None = None,
    ) -> None:
        self.metrics = metrics
        self.log = log
        self.default_config = default_config
        self.registry = registry or Registry()
        self.uploads = uploads or UploadPolicy()
        #: Held around every session call, by the asyncio handlers and the datagram threads.
        self.lock = threading.Lock()
        #: session token → (session_id, client_id) of the writer it was given to.
        self.tokens: dict[bytes, tuple[str, str]] = {}
        #: What OpenSession announces: the UDP port and the Unix socket path (set by Server).
        self.udp_port = 0
        self.uds_path = ""
        self.closing = False
        self._inboxes: set[asyncio.Queue[object]] = set()
        self._telemetry: dict[tuple[str, str], set[asyncio.Queue[pb.Telemetry | None]]] = {}
        self._handlers_done = asyncio.Event()
        self._active_handlers = 0

    # ------------------------------------------------------------------ helpers
    async def _abort(self, context: Any, method: str, exc: ServiceError) -> NoReturn:
        self.metrics.rpc_errors.labels(method, exc.code).inc()
        self.log.warning(f"rpc_error:{method}:{exc.code}", "rpc_error", method=method, code=exc.code,
                         detail=str(exc))
        await context.abort(getattr(grpc.StatusCode, exc.code), str(exc))
        raise AssertionError("context.abort returned")  # pragma: no cover - abort raises

    def _resolve(self, session_id: str, client_id: str, now: float) -> tuple[Session, Client]:
        if not session_id or not client_id:
            raise InvalidArgument("session_id and client_id are required (from OpenSession)")
        session = self.registry.get(session_id)
        return session, session.client(client_id, now)

    def _load(self, request: pb.OpenSessionRequest) -> SessionConfig:
        which = request.WhichOneof("config")
        if which == "config_yaml":
            base = self.uploads.check(request.config_yaml)
            return load_session_config(yaml_text=request.config_yaml, base_dir=base)
        if which == "config_name":
            return load_session_config(name=request.config_name)
        if self.default_config is None:
            raise ConfigError(
                [
                    "no config given and the server has no default (serve --config FILE); "
                    f"send config_yaml or one of the packaged names: {', '.join(packaged_names())}"
                ]
            )
        return load_session_config(path=self.default_config)

    def _update_gauges(self) -> None:
        self.metrics.sessions.set(len(self.registry.sessions))
        counts = dict.fromkeys(Role, 0)
        for s in self.registry.sessions.values():
            for c in s.clients.values():
                counts[c.role] += 1
        for role, k in counts.items():
            self.metrics.clients.labels(role.value).set(k)

    def _session_info(self, session: Session, client: Client) -> pb.OpenSessionResponse:
        ctrl = session.ctrl
        robot = ctrl.robot
        out = pb.OpenSessionResponse(
            session_id=session.session_id,
            client_id=client.client_id,
            role=ROLE_TO_PB[client.role],
            robot=robot.name,
            dt=ctrl.dt,
            config_hash=session.config.config_hash,
            target_timeout_s=session.settings.target_timeout_s,
            state_timeout_s=session.settings.state_timeout_s,
            telemetry_decimation=session.settings.telemetry_decimation,
            udp_port=self.udp_port,
            uds_path=self.uds_path,
        )
        if client.role is Role.WRITER:
            token = framing.new_token()
            self.tokens[token] = (session.session_id, client.client_id)
            out.session_token = token
        out.joint_names.extend(robot.joint_names)
        out.task_names.extend(ctrl.tasks)
        for t in ctrl.tasks.values():
            frame, root = getattr(t, "frame", ""), getattr(t, "root", "")
            out.tasks.add(
                name=t.name,
                kind=t.kind,
                priority=t.priority,
                axes=list(t.axes),
                target_kind=t.target_wire,
                target_keys=list(t.target_keys),
                frame=frame if isinstance(frame, str) else "",
                root=root if isinstance(root, str) else "",
            )
        lim = out.limits
        lim.q_min.extend(robot.q_min.tolist())
        lim.q_max.extend(robot.q_max.tolist())
        v_max = robot.v_max.copy()
        for limit in ctrl.limits:
            vm = getattr(limit, "v_max", None)
            if limit.name == "joint_velocity" and vm is not None and len(vm) == robot.n:
                v_max = v_max.clip(max=vm)
        lim.v_max.extend(v_max.tolist())
        if session.a_max is not None:
            lim.a_max.extend(session.a_max.tolist())
        ages = session.settings.obstacle_max_age_s
        for name, o in session.obstacles.items():
            out.obstacles.add(name=name, shape=o.shape, size=[float(x) for x in o.size],
                              pose=wire.pose_to_proto(o.pose), max_age_s=ages.get(name, 0.0))
        return out

    # ------------------------------------------------------------------ OpenSession
    async def OpenSession(self, request: pb.OpenSessionRequest, context: Any) -> pb.OpenSessionResponse:
        try:
            if self.closing:
                raise Unavailable("the server is shutting down")
            role = _ROLE_FROM_PB.get(request.role)
            if role is None:
                raise InvalidArgument(f"role: unknown Role value {request.role}")
            if request.session_id:
                if request.WhichOneof("config") is not None:
                    raise InvalidArgument("give a session_id to join or a config to create, not both")
                with self.lock:
                    session = self.registry.get(request.session_id)
            else:
                try:
                    cfg = await asyncio.to_thread(self._load, request)
                    ctrl = await asyncio.to_thread(cfg.build)
                except ServiceError:  # the upload policy's refusal
                    raise
                except ConfigError as exc:
                    head = f"{exc.source}: " if exc.source else ""
                    raise InvalidArgument(head + "invalid config\n" + "\n".join(exc.problems)) from None
                except QpkinError as exc:
                    raise InvalidArgument(f"invalid config: {exc}") from None
                with self.lock:
                    session = self.registry.create(cfg, ctrl, time.monotonic())
                self.log.info("session_created", session=session.session_id, source=cfg.source,
                              config_hash=cfg.config_hash)
            with self.lock:
                client = session.attach(request.client_name, role, time.monotonic())
                info = self._session_info(session, client)
        except ServiceError as exc:
            await self._abort(context, "OpenSession", exc)
        self.log.info("client_attached", session=session.session_id, client=client.name,
                      client_id=client.client_id, role=role.value)
        self._update_gauges()
        return info

    # ------------------------------------------------------------------ Control
    async def _read_into(self, context: Any, inbox: asyncio.Queue[object]) -> None:
        try:
            while True:
                req = await context.read()
                if req is grpc.aio.EOF:
                    break
                inbox.put_nowait(req)
                while inbox.qsize() > MAX_PIPELINE and not self.closing:
                    await asyncio.sleep(0.001)
        finally:
            inbox.put_nowait(_EOF)

    @staticmethod
    async def _drain(inbox: asyncio.Queue[object], timeout: float) -> None:
        """After the final reply: keep the stream open until the client half-closes (or
        ``timeout`` s), so a request already in flight does not meet a closed stream before the
        client has read the final reply. Requests arriving meanwhile are not answered."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while (left := deadline - loop.time()) > 0:
            try:
                item = await asyncio.wait_for(inbox.get(), left)
            except asyncio.TimeoutError:
                return
            if item is _EOF:
                return

    def _bind(self, req: pb.ControlRequest, now: float) -> tuple[Session, ControlStream]:
        if not req.session_id or not req.client_id:
            raise InvalidArgument(
                "the first ControlRequest of a stream must carry session_id and client_id"
            )
        with self.lock:
            session = self.registry.get(req.session_id)
            stream = session.open_stream(req.client_id, now)
            session.client(req.client_id).streams += 1
        self.log.info("stream_opened", session=session.session_id, client_id=req.client_id)
        return session, stream

    # grpc.aio's read/write style (the stubs only model the iterator style)
    async def Control(self, request_iterator: Any, context: Any) -> None:  # type: ignore[override]
        inbox: asyncio.Queue[object] = asyncio.Queue()
        reader = asyncio.create_task(self._read_into(context, inbox))
        self._inboxes.add(inbox)
        self._active_handlers += 1
        self._handlers_done.clear()
        session: Session | None = None
        stream: ControlStream | None = None
        try:
            if self.closing:
                raise Unavailable("the server is shutting down")
            while True:
                item = await inbox.get()
                if item is _EOF:
                    return
                if item is _SHUTDOWN:
                    if session is not None and stream is not None and not stream.closed:
                        with self.lock:
                            final = session.final_hold(stream, "server shutting down: hold")
                        await context.write(convert.control_reply(final))
                        await self._drain(inbox, FINAL_DRAIN_S)
                    return
                t0 = time.perf_counter()
                now = time.monotonic()
                req: pb.ControlRequest = item  # type: ignore[assignment]
                if session is None or stream is None:
                    session, stream = self._bind(req, now)
                with self.lock:
                    inp = convert.parse_control(req, session.ctrl)
                    if inp.error is None and (
                        (req.session_id and req.session_id != session.session_id)
                        or (req.client_id and req.client_id != stream.client_id)
                    ):
                        fld = "session_id" if req.session_id != session.session_id else "client_id"
                        inp = convert.ControlInput(
                            inp.seq, 0.0, inp.q, None, (),
                            InvalidInput(fld, "differs from the first message of this stream"),
                        )
                    result = session.tick(stream, inp, now)
                    reply = convert.control_reply(result)
                await context.write(reply)
                self.observe(session, result, time.perf_counter() - t0)
        except ServiceError as exc:
            await self._abort(context, "Control", exc)
        finally:
            self._inboxes.discard(inbox)
            reader.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await reader
            if session is not None and stream is not None:
                with self.lock:
                    session.close_stream(stream)
                    c = session.clients.get(stream.client_id)
                    if c is not None:
                        c.streams = max(0, c.streams - 1)
                self.log.info("stream_closed", session=session.session_id, client_id=stream.client_id)
            self._active_handlers -= 1
            if self._active_handlers == 0:
                self._handlers_done.set()

    def observe(self, session: Session, r: TickResult, tick_s: float) -> None:
        """Metrics and rate-limited logs of one answered tick (either transport)."""
        solved = r.status in _SOLVED and r.solve_time_s > 0
        self.metrics.observe_tick(r.status, tick_s, r.solve_time_s if solved else None)
        sid = session.session_id
        if r.status is Status.INVALID_INPUT:
            self.metrics.rejected_input(r.field)
            self.log.warning(f"invalid_input:{sid}", "invalid_input", session=sid, seq=r.seq,
                             field=r.field, detail=r.message)
        elif r.trip:
            self.metrics.trip(r.watchdog)
            self.log.warning(f"{r.watchdog}:{sid}", r.watchdog, session=sid, seq=r.seq, detail=r.message)
        elif r.status is Status.FALLBACK:
            self.log.warning(f"fallback:{sid}", "fallback", session=sid, seq=r.seq, detail=r.message)

    # ------------------------------------------------------------------ SetTargets, SetObstacles
    def _latest_values(
        self, request: Any, what: str, apply: Callable[[Session, float], int]
    ) -> tuple[int, int, str, str]:
        """A latest-value update (targets or obstacles): ``apply(session, now)`` parses and
        applies it (all or nothing) and returns the new version. Returns (status, version,
        message, field): STATUS_OK, or STATUS_INVALID_INPUT naming the field when the update
        is bad (nothing applied; counted and logged). Raises ServiceError for a fault."""
        now = time.monotonic()
        with self.lock:
            session, _client = self._resolve(request.session_id, request.client_id, now)
        try:
            with self.lock:
                return pb.STATUS_OK, apply(session, now), "", ""
        except ServiceError:
            raise
        except QpkinError as exc:  # InvalidInput, UnknownTask: a bad update, not a fault
            fld = exc.field if isinstance(exc, InvalidInput) else what
            self.metrics.rejected_input(fld)
            self.log.warning(f"invalid_{what}:{session.session_id}", "invalid_input",
                             session=session.session_id, field=fld, detail=str(exc))
            version = session.targets_version if what == "targets" else session.obstacles_version
            return pb.STATUS_INVALID_INPUT, version, str(exc), fld

    async def SetTargets(self, request: pb.SetTargetsRequest, context: Any) -> pb.SetTargetsResponse:
        def apply(session: Session, now: float) -> int:
            updates = convert.parse_targets(request.targets, session.ctrl)
            return session.set_targets(request.client_id, updates, now)

        try:
            status, version, message, fld = self._latest_values(request, "targets", apply)
        except ServiceError as exc:
            await self._abort(context, "SetTargets", exc)
        return pb.SetTargetsResponse(status=status, message=message, field=fld,  # type: ignore[arg-type]
                                     targets_version=version)

    async def SetObstacles(self, request: pb.SetObstaclesRequest, context: Any) -> pb.SetObstaclesResponse:
        def apply(session: Session, now: float) -> int:
            updates = convert.parse_obstacles(request.obstacles, session.ctrl)
            return session.set_obstacles(request.client_id, updates, now)

        try:
            status, version, message, fld = self._latest_values(request, "obstacles", apply)
        except ServiceError as exc:
            await self._abort(context, "SetObstacles", exc)
        return pb.SetObstaclesResponse(status=status, message=message, field=fld,  # type: ignore[arg-type]
                                       obstacles_version=version)

    # ------------------------------------------------------------------ GetStatus
    async def GetStatus(self, request: pb.GetStatusRequest, context: Any) -> pb.GetStatusResponse:
        now = time.monotonic()
        try:
            with self.lock:
                session, _ = self._resolve(request.session_id, request.client_id, now)
                snap = session.snapshot(now)
        except ServiceError as exc:
            await self._abort(context, "GetStatus", exc)
        return convert.status_response(snap, ROLE_TO_PB)

    # ------------------------------------------------------------------ CloseSession
    async def CloseSession(self, request: pb.CloseSessionRequest, context: Any) -> pb.CloseSessionResponse:
        now = time.monotonic()
        try:
            with self.lock:
                self._resolve(request.session_id, request.client_id, now)
                ended = self.registry.detach(request.session_id, request.client_id)
                self._forget_tokens()
        except ServiceError as exc:
            await self._abort(context, "CloseSession", exc)
        for q in self._telemetry.pop((request.session_id, request.client_id), set()):
            q.put_nowait(None)
        self.log.info("client_detached", session=request.session_id, client_id=request.client_id,
                      session_ended=ended)
        if ended:
            self.log.limiter.forget(f":{request.session_id}")
        self._update_gauges()
        return pb.CloseSessionResponse(session_ended=ended)

    # ------------------------------------------------------------------ WatchTelemetry
    async def WatchTelemetry(  # type: ignore[override]  # write style, as Control
        self, request: pb.WatchTelemetryRequest, context: Any
    ) -> None:
        now = time.monotonic()
        try:
            if self.closing:
                raise Unavailable("the server is shutting down")
            with self.lock:
                session, client = self._resolve(request.session_id, request.client_id, now)
        except ServiceError as exc:
            await self._abort(context, "WatchTelemetry", exc)
        queue: asyncio.Queue[pb.Telemetry | None] = asyncio.Queue(maxsize=16)
        loop = asyncio.get_running_loop()
        loop_thread = threading.get_ident()

        def put(frame: pb.Telemetry) -> None:
            if queue.full():  # latest value wins: drop the oldest frame
                queue.get_nowait()
            queue.put_nowait(frame)

        def sink(r: TickResult, s: Session) -> None:
            frame = convert.telemetry(r, s, time.monotonic())
            if threading.get_ident() == loop_thread:
                put(frame)
            else:  # a datagram thread's tick: hand the frame to the loop
                loop.call_soon_threadsafe(put, frame)

        with self.lock:
            key = session.subscribe(sink, request.decimation)
        ident = (session.session_id, client.client_id)
        self._telemetry.setdefault(ident, set()).add(queue)
        client.streams += 1
        try:
            while True:
                frame = await queue.get()
                if frame is None:
                    return
                await context.write(frame)
                client.last_seen = time.monotonic()
        finally:
            with self.lock:
                session.unsubscribe(key)
            self._telemetry.get(ident, set()).discard(queue)
            client.streams = max(0, client.streams - 1)

    # ------------------------------------------------------------------ lifecycle
    def sweep(self, now: float) -> None:
        """Expire leases, detach idle clients; the tokens and gauges are refreshed only when
        that changed something (the sweep shares the GIL with the datagram threads, so a sweep
        that finds nothing to do stays short)."""
        with self.lock:
            before = len(self.registry.sessions)
            detached, expired = self.registry.sweep(now)
            changed = bool(detached) or len(self.registry.sessions) != before
            if changed:
                self._forget_tokens()
        for sid in expired:
            self.metrics.trip("lease_expired")
            self.log.warning(f"lease_expired:{sid}", "lease_expired", session=sid)
        for sid, cid in detached:
            self.log.info("client_expired", session=sid, client_id=cid)
        if changed:
            self._update_gauges()

    def _forget_tokens(self) -> None:
        """Drop the tokens of detached clients and ended sessions (call with the lock held)."""
        sessions = self.registry.sessions
        self.tokens = {
            t: (sid, cid) for t, (sid, cid) in self.tokens.items()
            if sid in sessions and cid in sessions[sid].clients
        }

    async def shutdown(self, timeout: float) -> None:
        """Send every open stream its final reply and wait (≤ timeout s) for the handlers."""
        self.closing = True
        for inbox in list(self._inboxes):
            inbox.put_nowait(_SHUTDOWN)
        for queues in self._telemetry.values():
            for q in queues:
                if q.full():
                    q.get_nowait()
                q.put_nowait(None)
        if self._active_handlers:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._handlers_done.wait(), timeout)


class Server:
    """A serving process: gRPC (service, health, reflection) and the metrics endpoint.

    Args:
        host: interface to bind (both gRPC and metrics).
        port: gRPC port (0: any free port; see :attr:`port` after :meth:`start`).
        metrics_port: HTTP port of ``/metrics`` (0: any free port; negative: no endpoint).
        config: the default config (a YAML file) for sessions that name none; validated at
            start (a bad file raises :class:`qpkin.ConfigError`).
        udp_port: serve the datagram tick path on this UDP port of ``host`` (0: any free port;
            None: no UDP socket).
        uds_path: serve the datagram tick path on this Unix datagram socket (None: none).
        tls: serve gRPC over TLS (mutual TLS with ``tls.client_ca``); None: plaintext.
        auth_token: require ``authorization: Bearer <auth_token>`` on every RPC but health.
        uploads: whether ``config_yaml`` is accepted, and from which model directory.
        busy_poll_us: the datagram threads poll their socket without blocking for this long
            (µs) after each datagram before they block (:mod:`.datagram`; 0: block at once).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 50051,
        metrics_port: int = 9100,
        config: Path | None = None,
        log: EventLog | None = None,
        *,
        udp_port: int | None = None,
        uds_path: str | Path | None = None,
        tls: TlsFiles | None = None,
        auth_token: str | None = None,
        uploads: UploadPolicy | None = None,
        busy_poll_us: int = 0,
    ) -> None:
        import logging

        self.host = host
        self.requested_port = port
        self.requested_metrics_port = metrics_port
        self.config = config
        self.requested_udp_port = udp_port
        #: absolute, so that a client in another working directory finds it
        self.uds_path = str(Path(uds_path).absolute()) if uds_path is not None else None
        self.tls = tls
        self.auth_token = auth_token
        self.uploads = uploads or UploadPolicy()
        self.busy_poll_us = busy_poll_us
        self.udp_port: int | None = None
        self.datagram: list[DatagramEndpoint] = []
        self.log = log or EventLog(logging.getLogger("qpkin.service"))
        self.metrics = Metrics()
        self.port = 0
        self.metrics_port: int | None = None
        self.health = health.aio.HealthServicer()
        self.service: ControllerService | None = None
        self._grpc: Any = None
        self._sweeper: asyncio.Task[None] | None = None
        self._warmup: Warmup | None = None

    async def start(self) -> None:
        """Validate the default config, bind, warm the tick path, then mark health SERVING.

        From the moment the port is bound until the warm-up is done (:mod:`qpkin.service.warm`:
        kernels loaded, a dry session of the default config run) health answers NOT_SERVING, and
        the ``listening`` event is logged; ``tick_path_warm`` reports the warm-up, and
        ``serving`` is logged once health says SERVING. A warm-up that fails raises
        RuntimeError: a server that cannot tick does not report SERVING.
        """
        self._warmup = await asyncio.to_thread(Warmup)  # before anything touches a kernel
        cfg = None
        if self.config is not None:
            cfg = await asyncio.to_thread(load_session_config, path=self.config)
            await asyncio.to_thread(cfg.build)
        for name in ("", SERVICE_NAME):
            await self.health.set(name, health_pb2.HealthCheckResponse.NOT_SERVING)
        self.service = ControllerService(self.metrics, self.log, self.config, uploads=self.uploads)
        interceptors = [AuthInterceptor(self.auth_token)] if self.auth_token else []
        server = grpc.aio.server(options=[("grpc.so_reuseport", 0)], interceptors=interceptors)
        pb_grpc.add_ControllerServiceServicer_to_server(self.service, server)
        health_pb2_grpc.add_HealthServicer_to_server(self.health, server)
        reflection.enable_server_reflection(
            (SERVICE_NAME, health.SERVICE_NAME, reflection.SERVICE_NAME), server
        )
        address = f"{self.host}:{self.requested_port}"
        if self.tls is not None:
            self.port = server.add_secure_port(address, self.tls.server_credentials())
        else:
            self.port = server.add_insecure_port(address)
        if self.port == 0:
            raise OSError(f"cannot bind {self.host}:{self.requested_port}")
        udp = (self.host, self.requested_udp_port) if self.requested_udp_port is not None else None
        self.datagram = serve_datagrams(self.service, udp, self.uds_path,
                                        busy_poll_s=self.busy_poll_us * 1e-6)
        for endpoint in self.datagram:
            if endpoint.transport == "udp":
                self.udp_port = int(endpoint.address[1])
                self.service.udp_port = self.udp_port
            else:
                self.service.uds_path = str(self.uds_path)
        await server.start()
        self._grpc = server
        if self.requested_metrics_port >= 0:
            self.metrics_port = await asyncio.to_thread(
                self.metrics.serve, self.host, self.requested_metrics_port
            )
        self.log.info("listening", host=self.host, port=self.port, metrics_port=self.metrics_port)
        await self._warm(cfg)
        for name in ("", SERVICE_NAME):
            await self.health.set(name, health_pb2.HealthCheckResponse.SERVING)
        self._sweeper = asyncio.create_task(self._sweep_forever())
        self.log.info("serving", host=self.host, port=self.port, metrics_port=self.metrics_port,
                      udp_port=self.udp_port, uds_path=self.uds_path, tls=self.tls is not None,
                      mtls=self.tls is not None and self.tls.client_ca is not None,
                      auth_token=self.auth_token is not None, config_upload=self.uploads.allow,
                      busy_poll_us=self.busy_poll_us, gil_switch_interval_s=sys.getswitchinterval(),
                      config=str(self.config) if self.config else None)

    async def _warm(self, cfg: SessionConfig | None) -> None:
        """Warm the tick path off the event loop (health answers NOT_SERVING meanwhile)."""
        assert self._warmup is not None  # made at the top of start()
        try:
            report = await asyncio.to_thread(self._warmup.run, cfg)
        except Exception as exc:
            raise RuntimeError(f"warming the tick path failed: {exc!r}") from exc
        self.log.info("tick_path_warm", **report.as_log())
        log = self.log

        def late(name: str) -> None:  # a kernel compiled on the tick path: worth knowing
            log.warning(f"late_compile:{name}", "late_compile", kernel=name)

        self._warmup.serving(late)

    async def _sweep_forever(self) -> None:
        while True:
            await asyncio.sleep(SWEEP_PERIOD_S)
            if self.service is not None:
                self.service.sweep(time.monotonic())

    async def stop(self, grace: float = 2.0) -> None:
        """Health NOT_SERVING, final hold on every open stream, then stop (≤ grace s)."""
        await self.health.enter_graceful_shutdown()
        if self._sweeper is not None:
            self._sweeper.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._sweeper
        for endpoint in self.datagram:
            sent = endpoint.final_holds("server shutting down: hold")
            if sent:
                self.log.info("final_holds", transport=endpoint.transport, streams=sent)
        if self.service is not None:
            await self.service.shutdown(grace)
        for endpoint in self.datagram:
            await asyncio.to_thread(endpoint.stop)
        self.datagram = []
        if self._grpc is not None:
            await self._grpc.stop(grace)
        self.metrics.stop()
        if self._warmup is not None:
            self._warmup.close()
        self.log.info("stopped")
