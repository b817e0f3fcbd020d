"""The framing of the datagram tick path, shared by the server, the Python client and (in C++)
``clients/cpp``: pure bytes, no sockets, no protobuf.

A request datagram is ::

    b"QPK1" | token (16 bytes) | ControlRequest (protobuf)

and a reply datagram is ``b"QPK1" | ControlReply (protobuf)``. The token is the
``session_token`` that OpenSession gave the writer: 128 random bits, a bearer secret that names
the session and the client, so a request carries no ids. A request datagram longer than
:data:`MAX_REQUEST_BYTES` is dropped unread.
"""

from __future__ import annotations

import secrets

MAGIC = b"QPK1"
TOKEN_BYTES = 16
HEADER_BYTES = len(MAGIC) + TOKEN_BYTES
#: The largest request datagram the server reads (bytes); a 7-joint request with a frame
#: target is about 200 bytes, :data:`qpkin.service.convert.MAX_TARGETS` targets fit easily.
MAX_REQUEST_BYTES = 16384
#: A reply never exceeds this (bytes): what a client's receive buffer must hold.
MAX_REPLY_BYTES = 65507


def new_token() -> bytes:
    """A fresh session token: :data:`TOKEN_BYTES` bytes from the OS's CSPRNG (``secrets``)."""
    return secrets.token_bytes(TOKEN_BYTES)


def pack_request(token: bytes, payload: bytes) -> bytes:
    """The request datagram for a serialised ControlRequest."""
    return MAGIC + token + payload


def pack_reply(payload: bytes) -> bytes:
    """The reply datagram for a serialised ControlReply."""
    return MAGIC + payload


def reply_payload(datagram: bytes) -> bytes | None:
    """The ControlReply bytes of a reply datagram, or None when it is not one."""
    if len(datagram) < len(MAGIC) or datagram[: len(MAGIC)] != MAGIC:
        return None
    return datagram[len(MAGIC):]
