"""The service's security options: TLS on the gRPC port, a shared auth token, config uploads.

Defaults (``qpkin serve`` with no option): bind 127.0.0.1, plaintext gRPC (loopback only), no
auth token, config uploads refused. Each option:

- **TLS** (``--tls-cert``, ``--tls-key``; PEM files): the gRPC port speaks TLS only, a
  plaintext client fails its handshake. ``--tls-client-ca`` adds mutual TLS: a client must
  present a certificate signed by that CA.
- **Auth token** (``--auth-token-file``): every RPC of the ControllerService (and reflection)
  must carry the metadata ``authorization: Bearer <token>`` (compared in constant time), else
  it ends with UNAUTHENTICATED. The standard health service stays open, so a probe needs no
  secret; it says only whether the server is SERVING.
- **Config uploads** (OpenSession with ``config_yaml``) are refused (PERMISSION_DENIED) unless
  ``--allow-config-upload``; even then every file the config names (``robot.model``,
  ``trajectory.path``, any ``model:``/``path:`` string) must resolve, symlinks followed, to a
  file under ``--model-dir``. Builtin robots and packaged configs (``config_name``) are always
  allowed. A refusal names the field and the path the client sent, never a file's contents:
  the check runs before anything is read.

The datagram tick path has its own secret, the per-writer session token (:mod:`.framing`),
handed out over this (possibly TLS, possibly authenticated) gRPC channel.
"""

from __future__ import annotations

import hmac
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import grpc
import yaml

from .session import PermissionDenied

#: Metadata key of the shared auth token (value ``Bearer <token>``).
AUTH_METADATA_KEY = "authorization"
#: Services reachable without the auth token.
OPEN_SERVICES = ("/grpc.health.v1.Health/",)
#: Config keys whose string values are file paths.
PATH_KEYS = frozenset({"model", "path"})


@dataclass(frozen=True)
class TlsFiles:
    """PEM files of the gRPC port's TLS: the server's certificate chain and key, and the CA of
    client certificates (mutual TLS) or None."""

    cert: Path
    key: Path
    client_ca: Path | None = None

    def server_credentials(self) -> grpc.ServerCredentials:
        """The credentials for ``add_secure_port`` (OSError when a file cannot be read)."""
        ca = self.client_ca.read_bytes() if self.client_ca is not None else None
        return grpc.ssl_server_credentials(
            [(self.key.read_bytes(), self.cert.read_bytes())],
            root_certificates=ca,
            require_client_auth=ca is not None,
        )


def read_token(path: Path) -> str:
    """The auth token in ``path`` (surrounding whitespace stripped); ValueError when empty."""
    token = path.read_text(encoding="utf-8").strip()
    if not token:
        raise ValueError(f"--auth-token-file {path}: the file is empty")
    return token


class AuthInterceptor(grpc.aio.ServerInterceptor):  # type: ignore[misc]
    """UNAUTHENTICATED for every call without ``authorization: Bearer <token>`` (except
    :data:`OPEN_SERVICES`)."""

    def __init__(self, token: str) -> None:
        self._expected = f"Bearer {token}".encode()

        async def deny(request: Any, context: grpc.aio.ServicerContext) -> None:
            await context.abort(grpc.StatusCode.UNAUTHENTICATED,
                                "missing or wrong auth token (metadata 'authorization: Bearer ...')")

        self._deny_unary = grpc.unary_unary_rpc_method_handler(deny)
        self._deny_stream = grpc.stream_stream_rpc_method_handler(deny)

    async def intercept_service(
        self,
        continuation: Callable[[grpc.HandlerCallDetails], Awaitable[grpc.RpcMethodHandler]],
        details: grpc.HandlerCallDetails,
    ) -> grpc.RpcMethodHandler:
        method: str = details.method or ""
        if method.startswith(OPEN_SERVICES) or self.authorised(details.invocation_metadata or ()):
            return await continuation(details)
        handler = await continuation(details)
        if handler is None:
            return None
        streaming = handler.request_streaming or handler.response_streaming
        return self._deny_stream if streaming else self._deny_unary

    def authorised(self, metadata: Any) -> bool:
        for key, value in metadata:
            if key == AUTH_METADATA_KEY:
                given = value.encode() if isinstance(value, str) else bytes(value)
                return hmac.compare_digest(given, self._expected)
        return False


@dataclass(frozen=True)
class UploadPolicy:
    """Whether OpenSession may carry ``config_yaml``, and the one directory its files may be in."""

    allow: bool = False
    model_dir: Path | None = None

    def check(self, text: str) -> Path | None:
        """Refuse (:class:`PermissionDenied`) or return the base directory of the upload's
        relative paths (``model_dir``; None: the config names no file)."""
        if not self.allow:
            raise PermissionDenied(
                "config uploads are disabled on this server (qpkin serve --allow-config-upload); "
                "open a packaged config by name (config_name) instead"
            )
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError:
            return self.model_dir  # not YAML: the validation reports it, nothing is read
        root = self.model_dir.resolve() if self.model_dir is not None else None
        for where, value in _path_values(data, ()):
            if root is None:
                raise PermissionDenied(
                    f"{where}: an uploaded config may name only builtin robots on this server "
                    "(no --model-dir); it names a file"
                )
            p = Path(value)
            resolved = (p if p.is_absolute() else root / p).resolve()
            if not resolved.is_relative_to(root):
                raise PermissionDenied(
                    f"{where}: {value!r} is outside the server's model directory; an uploaded "
                    "config may name only builtin robots or files under --model-dir"
                )
        return self.model_dir


def _path_values(node: Any, where: tuple[str, ...]) -> list[tuple[str, str]]:
    """(field path, value) of every string under a key in :data:`PATH_KEYS`."""
    out: list[tuple[str, str]] = []
    if isinstance(node, dict):
        for k, v in node.items():
            here = (*where, str(k))
            if str(k) in PATH_KEYS and isinstance(v, str):
                out.append((".".join(here), v))
            else:
                out += _path_values(v, here)
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _path_values(v, (*where, str(i)))
    return out
