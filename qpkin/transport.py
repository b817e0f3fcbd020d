"""The client's transports: the gRPC channel (plaintext or TLS, with the auth token) and the
lockstep datagram socket of the tick path (UDP or a Unix datagram socket).

:class:`DatagramTransport` is one blocking socket, used only by the calling thread:
``exchange(seq, payload)`` sends one request datagram and waits at most ``timeout`` s for
the reply that echoes ``seq``; replies to earlier seqs (late ones) and datagrams that are not
replies are discarded. On a timeout it returns None and the caller moves on with the next seq:
the server then sees a seq gap and answers that next tick with a STALE_STATE hold (see
docs/service.md, "Loss").

**Busy polling** (opt-in, ``busy_poll_s``): after sending, the socket is read without blocking
(``MSG_DONTWAIT``) for up to that long before the receive blocks for the rest of the timeout.
A blocked thread pays, when its reply comes, the kernel's wake-up and, on a virtual machine, the
wake-up of a halted vCPU; a polling one is already running. The same helper,
:func:`poll_receive`, serves the server's tick thread (``qpkin serve --busy-poll-us``).
"""

from __future__ import annotations

import math
import os
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import grpc
from google.protobuf.message import DecodeError

from .proto.qpkin.v1 import controller_pb2 as pb
from .service import framing

#: The per-tick reply timeout of the datagram transports (s), when the client gives none.
DEFAULT_TICK_TIMEOUT_S = 0.05
TRANSPORTS = ("grpc", "udp", "uds")
#: The longest busy-poll window accepted, on the server and in the client (s): beyond a tick
#: period it only burns CPU.
MAX_BUSY_POLL_S = 0.1

R = TypeVar("R")


def poll_receive(recv: Callable[..., R], window_s: float, *args: Any) -> R | None:
    """``recv(*args, MSG_DONTWAIT)`` retried until it returns or ``window_s`` s have passed
    (then None). The socket stays blocking for every other call."""
    clock = time.perf_counter
    deadline = clock() + window_s
    while True:
        try:
            return recv(*args, socket.MSG_DONTWAIT)
        except BlockingIOError:
            if clock() >= deadline:
                return None


@dataclass(frozen=True)
class ChannelSecurity:
    """How the client reaches a secured server.

    ``tls_ca``: PEM of the CA that signed the server's certificate (TLS on; None with
    ``tls=True``: the system's roots). ``tls_cert``/``tls_key``: this client's certificate and
    key for mutual TLS. ``auth_token``: sent as ``authorization: Bearer <token>`` on every call.
    ``server_name``: the name to check the server's certificate against (default: the host).
    """

    tls: bool = False
    tls_ca: Path | None = None
    tls_cert: Path | None = None
    tls_key: Path | None = None
    auth_token: str | None = None
    server_name: str | None = None

    @property
    def uses_tls(self) -> bool:
        return self.tls or self.tls_ca is not None or self.tls_cert is not None

    def credentials(self) -> grpc.ChannelCredentials:
        def read(p: Path | None) -> bytes | None:
            return p.read_bytes() if p is not None else None

        return grpc.ssl_channel_credentials(read(self.tls_ca), read(self.tls_key), read(self.tls_cert))

    def options(self) -> list[tuple[str, Any]]:
        return [("grpc.ssl_target_name_override", self.server_name)] if self.server_name else []

    def metadata(self) -> tuple[tuple[str, str], ...]:
        return (("authorization", f"Bearer {self.auth_token}"),) if self.auth_token else ()

    def aio_channel(self, address: str) -> grpc.aio.Channel:
        if self.uses_tls:
            return grpc.aio.secure_channel(address, self.credentials(), self.options())
        return grpc.aio.insecure_channel(address)

    def channel(self, address: str) -> grpc.Channel:
        if self.uses_tls:
            return grpc.secure_channel(address, self.credentials(), self.options())
        return grpc.insecure_channel(address)


class DatagramTransport:
    """A lockstep tick socket to a qpkin server's ``--udp`` or ``--uds`` endpoint.

    Args:
        transport: ``"udp"`` or ``"uds"``.
        address: ``(host, port)`` for UDP, the server's socket path for UDS.
        token: the ``session_token`` from OpenSession.
        timeout: seconds to wait for each reply.
        busy_poll_s: poll for the reply without blocking for up to this long (s) before
            blocking (module docstring; 0: block at once). At most :data:`MAX_BUSY_POLL_S`.
    """

    def __init__(self, transport: str, address: Any, token: bytes, timeout: float,
                 busy_poll_s: float = 0.0) -> None:
        if not (math.isfinite(busy_poll_s) and 0.0 <= busy_poll_s <= MAX_BUSY_POLL_S):
            raise ValueError(f"busy_poll_s must be in [0, {MAX_BUSY_POLL_S:g}] s, got {busy_poll_s!r}")
        if transport == "udp":
            host, port = address
            family = socket.AF_INET6 if ":" in host else socket.AF_INET
            self.sock = socket.socket(family, socket.SOCK_DGRAM)
            self.sock.connect((host, int(port)))  # replies from anyone else are filtered by the kernel
        elif transport == "uds":
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self.sock.bind("")  # Linux autobind: an abstract address the server can answer
            self.sock.connect(os.fspath(address))
        else:
            raise ValueError(f"transport must be udp or uds, got {transport!r}")
        self.transport = transport
        self.token = token
        self.timeout = timeout
        self.busy_poll_s = float(busy_poll_s)
        # polling reads need a socket in blocking mode (a timeout socket waits before reading)
        self.sock.settimeout(None if self.busy_poll_s > 0.0 else timeout)
        self._receive = self._receive_polling if self.busy_poll_s > 0.0 else self._receive_blocking
        #: Ticks that got no reply within the timeout, and datagrams discarded while waiting.
        self.timeouts = 0
        self.discarded = 0

    def exchange(self, seq: int, payload: bytes) -> pb.ControlReply | None:
        """Send one serialised ControlRequest; the reply echoing ``seq`` (or a ``final`` one),
        or None after ``timeout`` s."""
        self.sock.send(framing.pack_request(self.token, payload))
        deadline = time.monotonic() + self.timeout
        receive, first = self._receive, True
        try:
            while True:
                data = receive(deadline, first)
                if data is None:
                    self.timeouts += 1
                    return None
                reply = _reply(data)
                if reply is not None and (reply.seq == seq or reply.final):
                    return reply
                self.discarded += 1  # a late reply to an earlier seq, or not a reply
                if time.monotonic() >= deadline:
                    self.timeouts += 1
                    return None
                first = False
        finally:
            if not first and self.busy_poll_s == 0.0:  # the blocking receive shortened the timeout
                self.sock.settimeout(self.timeout)

    def _receive_blocking(self, deadline: float, first: bool) -> bytes | None:
        """One datagram before ``deadline`` (time.monotonic), blocking; None after it. The
        first read of an exchange waits the socket's own timeout; a later one (after a
        discarded datagram) what is left of it."""
        if not first:
            wait = deadline - time.monotonic()
            if wait <= 0:
                return None
            self.sock.settimeout(wait)  # a system call: only when the wait changes
        try:
            return self.sock.recv(framing.MAX_REPLY_BYTES)
        except (TimeoutError, BlockingIOError):
            return None

    def _receive_polling(self, deadline: float, first: bool) -> bytes | None:
        """One datagram before ``deadline``: polled for up to ``busy_poll_s``, then waited for
        with ``select`` (the socket is in blocking mode, so ``MSG_DONTWAIT`` reads never wait;
        ``first`` does not matter: the socket's timeout is never changed)."""
        window = min(self.busy_poll_s, deadline - time.monotonic())
        data = poll_receive(self.sock.recv, window, framing.MAX_REPLY_BYTES) if window > 0 else None
        while data is None:
            wait = deadline - time.monotonic()
            if wait <= 0:
                return None
            ready, _, _ = select.select([self.sock], [], [], wait)
            if ready:
                data = poll_receive(self.sock.recv, 0.0, framing.MAX_REPLY_BYTES)
        return data

    def close(self) -> None:
        self.sock.close()


def _reply(datagram: bytes) -> pb.ControlReply | None:
    body = framing.reply_payload(datagram)
    if body is None:
        return None
    try:
        return pb.ControlReply.FromString(body)
    except DecodeError:
        return None
