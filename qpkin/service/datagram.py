"""The lockstep datagram tick path: ``qpkin serve --udp PORT`` and ``--uds PATH``.

One socket per endpoint, served by **one dedicated thread** with a blocking ``recvfrom_into``:
receive → check the frame and the token → parse (:func:`convert.parse_control`) → the
session's tick (:meth:`Session.tick`, the same rules as the gRPC stream) → pack → ``sendto``
the sender. No asyncio and no hand-off between threads on the way; the only shared state is
the sessions, guarded by the service's lock (``ControllerService.lock``), which the gRPC side
holds for its own (short) session calls.

Framing is :mod:`.framing`. What the thread does with a datagram, first rule that applies:

1. longer than :data:`framing.MAX_REQUEST_BYTES` → dropped, counted ``oversized``;
2. shorter than the header or without the magic → dropped, ``malformed``;
3. a token that no attached writer holds → dropped, ``bad_token`` (never answered: a sender
   without the token learns nothing, not even that a session exists);
4. a payload that is not a ControlRequest → a hold with STATUS_INVALID_INPUT, ``field`` =
   ``datagram``, ``seq`` 0 (so the next tick meets a seq gap: STALE_STATE, then normal);
5. the first datagram of a token from a new sender address opens a new stream for that writer
   (as a new gRPC Control stream would: its first tick is a hold at the measured state);
6. a protocol fault (the lease was taken by another writer, the session ended) → a ``final``
   reply with an empty command and the fault in ``message``; the client stops ticking;
7. otherwise the session's tick, and its reply goes back to the sender's address.

Replies are sent with ``MSG_DONTWAIT``: a client whose socket is full or gone costs a counted
``send_failed``, never a blocked thread. At shutdown every datagram stream gets a final hold
(``final = true``) before the threads stop.

**Busy polling** (opt-in, ``qpkin serve --busy-poll-us N``): after each datagram the thread
polls the socket without blocking (``MSG_DONTWAIT``) for up to N µs before it blocks again.
A blocked thread pays, on the next datagram, the kernel's wake-up and, on a virtual machine,
cold caches: measured here, the same session tick takes ≈ 2–3× longer right after a 1 ms sleep
than back to back (on a machine busy with other work the caches are cold anyway, and polling
saves the wake-up only; docs/service.md). A thread that polls through the whole period of its
clients (N ≥ the tick period, e.g. 1000 at 1 kHz) never sleeps while they tick, and costs one
CPU core at 100 % for as long as they do; with N = 0 (the default) it blocks at once and costs
nothing between ticks. Between polls the thread holds no lock and releases the GIL in every ``recv`` call.
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import stat
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from google.protobuf.message import DecodeError

from ..errors import InvalidInput
from ..proto.qpkin.v1 import controller_pb2 as pb
from ..transport import MAX_BUSY_POLL_S as MAX_BUSY_POLL_S  # the limit of every busy-poll window
from ..transport import poll_receive
from . import convert, framing
from .logs import EventLog
from .metrics import Metrics
from .session import ControlStream, NotFound, Registry, ServiceError, Session, TickResult

#: Receive buffer requested for each tick socket (bytes; the kernel caps it at rmem_max), so a
#: burst of garbage does not push a legitimate request out of the queue.
RCVBUF_BYTES = 4 << 20
#: Mode of the Unix socket file: owner and group may send.
UDS_MODE = 0o660


class TokenBinding(Protocol):
    """What the datagram path needs from the service: sessions, their lock, and the tokens."""

    registry: Registry
    lock: threading.Lock
    tokens: dict[bytes, tuple[str, str]]
    metrics: Metrics
    log: EventLog

    def observe(self, session: Session, r: TickResult, tick_s: float) -> None: ...


@dataclass
class _Stream:
    """A writer's datagram stream: the peer address its replies go to."""

    session: Session
    stream: ControlStream
    addr: Any


Address = Any  # (host, port) for UDP, a path (str or bytes, abstract) for UDS


class DatagramEndpoint:
    """One tick socket and the thread that serves it.

    Args:
        sock: a bound datagram socket (AF_INET/AF_INET6 or AF_UNIX); blocking.
        transport: ``"udp"`` or ``"uds"`` (metrics label and logs).
        service: the sessions, lock, tokens and metrics (:class:`TokenBinding`).
        busy_poll_s: after each datagram, poll without blocking for this long (s) before
            blocking (module docstring; 0: block at once).
    """

    def __init__(self, sock: socket.socket, transport: str, service: TokenBinding,
                 busy_poll_s: float = 0.0) -> None:
        if not (math.isfinite(busy_poll_s) and 0.0 <= busy_poll_s <= MAX_BUSY_POLL_S):
            raise ValueError(f"busy_poll_s must be in [0, {MAX_BUSY_POLL_S:g}] s, got {busy_poll_s!r}")
        self.busy_poll_s = float(busy_poll_s)
        sock.setblocking(True)
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self.sock = sock
        self.transport = transport
        self.service = service
        self.streams: dict[bytes, _Stream] = {}
        self.closing = False
        self._wake = framing.new_token()  # a stop datagram only this process can forge
        self._thread = threading.Thread(target=self._serve, name=f"qpkin-{transport}", daemon=True)
        m = service.metrics
        self._drops = {r: m.datagram_drops.labels(transport, r) for r in DROP_REASONS}
        self._received = m.datagrams.labels(transport)

    @property
    def address(self) -> Address:
        """The bound address (``(host, port)`` or the socket path)."""
        return self.sock.getsockname()

    def start(self) -> None:
        self._thread.start()

    # ------------------------------------------------------------------ the thread
    def _serve(self) -> None:
        buf = bytearray(framing.MAX_REQUEST_BYTES + 1)
        view = memoryview(buf)
        recv = self.sock.recvfrom_into
        poll_s = self.busy_poll_s
        while not self.closing:
            try:
                got = poll_receive(recv, poll_s, buf, 0) if poll_s > 0.0 else None
                n, addr = got if got is not None else recv(buf)
            except OSError:
                if self.closing:
                    return
                continue
            t0 = time.perf_counter()
            try:
                self._handle(view, n, addr, t0)
            except Exception as exc:  # the loop must survive anything
                self._drop("error", detail=repr(exc))

    def _handle(self, view: memoryview, n: int, addr: Address, t0: float) -> None:
        self._received.inc()
        if n > framing.MAX_REQUEST_BYTES:
            return self._drop("oversized", size=n)
        if n < framing.HEADER_BYTES or view[: len(framing.MAGIC)] != framing.MAGIC:
            return self._drop("malformed", size=n)
        token = bytes(view[len(framing.MAGIC) : framing.HEADER_BYTES])
        if token == self._wake:
            return
        svc = self.service
        now = time.monotonic()
        with svc.lock:
            if self.closing:
                return None
            binding = svc.tokens.get(token)
            if binding is None:
                self.streams.pop(token, None)
                return self._drop("bad_token", size=n)
            try:
                entry = self._stream(token, binding, addr, now)
                inp = self._parse(view[framing.HEADER_BYTES : n], entry.session, binding)
                result = entry.session.tick(entry.stream, inp, now)
            except ServiceError as exc:
                self.streams.pop(token, None)
                reply = pb.ControlReply(status=pb.STATUS_STALE_STATE, final=True,
                                        message=f"{exc.code}: {exc}")
                self._send(reply, addr)
                svc.log.warning(f"datagram_fault:{binding[0]}", "datagram_fault", transport=self.transport,
                                session=binding[0], code=exc.code, detail=str(exc))
                return None
            reply = convert.control_reply(result)
        self._send(reply, addr)
        svc.observe(entry.session, result, time.perf_counter() - t0)
        return None

    def _stream(self, token: bytes, binding: tuple[str, str], addr: Address, now: float) -> _Stream:
        session_id, client_id = binding
        entry = self.streams.get(token)
        if entry is not None and entry.addr == addr and not entry.stream.closed:
            return entry
        session = self.service.registry.get(session_id)
        if client_id not in session.clients:
            raise NotFound(f"client {client_id!r} is not attached to session {session_id}")
        if entry is not None and not entry.stream.closed:
            entry.session.close_stream(entry.stream)
        stream = session.open_stream(client_id, now)
        entry = _Stream(session, stream, addr)
        self.streams[token] = entry
        self.service.log.info("stream_opened", session=session_id, client_id=client_id,
                              transport=self.transport)
        return entry

    @staticmethod
    def _parse(payload: memoryview, session: Session, binding: tuple[str, str]) -> convert.ControlInput:
        try:
            req = pb.ControlRequest.FromString(bytes(payload))
        except DecodeError:
            return convert.ControlInput(0, 0.0, None, None, (),
                                        InvalidInput("datagram", "not a serialised ControlRequest"))
        inp = convert.parse_control(req, session.ctrl)
        if inp.error is None and (
            (req.session_id and req.session_id != binding[0])
            or (req.client_id and req.client_id != binding[1])
        ):
            fld = "session_id" if req.session_id and req.session_id != binding[0] else "client_id"
            inp = convert.ControlInput(inp.seq, 0.0, inp.q, None, (),
                                       InvalidInput(fld, "differs from the session of the token"))
        return inp

    def _send(self, reply: pb.ControlReply, addr: Address) -> None:
        try:
            self.sock.sendto(framing.pack_reply(reply.SerializeToString()), socket.MSG_DONTWAIT, addr)
        except OSError as exc:
            self._drop("send_failed", detail=repr(exc))

    def _drop(self, reason: str, **fields: Any) -> None:
        self._drops[reason].inc()
        self.service.log.warning(f"datagram_dropped:{self.transport}:{reason}", "datagram_dropped",
                                 transport=self.transport, reason=reason, **fields)

    # ------------------------------------------------------------------ shutdown
    def final_holds(self, message: str) -> int:
        """Send every open datagram stream its final hold; returns how many were sent.

        Holds the service lock, so no tick is half done; after it the thread answers nothing.
        """
        sent = 0
        with self.service.lock:
            self.closing = True
            for entry in self.streams.values():
                if entry.stream.closed or entry.session.stream is not entry.stream:
                    continue
                r = entry.session.final_hold(entry.stream, message)
                entry.session.close_stream(entry.stream)
                self._send(convert.control_reply(r), entry.addr)
                sent += 1
            self.streams.clear()
        return sent

    def stop(self, timeout: float = 1.0) -> None:
        """Stop the thread (after :meth:`final_holds`, or without them) and close the socket."""
        self.closing = True
        if self._thread.is_alive():
            with contextlib.suppress(OSError), socket.socket(self.sock.family, socket.SOCK_DGRAM) as s:
                s.sendto(framing.pack_request(self._wake, b""), self.sock.getsockname())
            self._thread.join(timeout)
        path = self.address if self.sock.family == socket.AF_UNIX else None
        self.sock.close()
        if isinstance(path, str) and path:
            with contextlib.suppress(OSError):
                os.unlink(path)


DROP_REASONS = ("oversized", "malformed", "bad_token", "send_failed", "error")
def udp_socket(host: str, port: int) -> socket.socket:
    """A UDP socket bound to ``host:port`` (0: any free port)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    return sock


def uds_socket(path: str | Path) -> socket.socket:
    """A Unix datagram socket bound to ``path`` (mode :data:`UDS_MODE`).

    A stale socket file at ``path`` (left by a killed server) is replaced; any other file is an
    error, never overwritten.
    """
    p = Path(path)
    if p.exists() or p.is_symlink():
        if not stat.S_ISSOCK(p.lstat().st_mode):
            raise OSError(f"--uds {p}: exists and is not a socket; not replacing it")
        p.unlink()
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        sock.bind(str(p))
        os.chmod(p, UDS_MODE)
    except OSError:
        sock.close()
        raise
    return sock


def serve_datagrams(
    service: TokenBinding, udp: tuple[str, int] | None, uds: str | Path | None,
    make: Callable[..., DatagramEndpoint] = DatagramEndpoint, busy_poll_s: float = 0.0,
) -> list[DatagramEndpoint]:
    """Bind and start the requested endpoints (OSError when one cannot be bound);
    ``busy_poll_s`` is each endpoint's busy-poll window (:class:`DatagramEndpoint`)."""
    endpoints: list[DatagramEndpoint] = []
    try:
        if udp is not None:
            endpoints.append(make(udp_socket(*udp), "udp", service, busy_poll_s))
        if uds is not None:
            endpoints.append(make(uds_socket(uds), "uds", service, busy_poll_s))
    except OSError:
        for e in endpoints:
            e.stop()
        raise
    for e in endpoints:
        e.start()
    return endpoints
