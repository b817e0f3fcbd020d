"""``qpkin serve`` and ``qpkin health``: the service's two commands (exit codes returned).

``qpkin.cli`` registers them; ``python -m qpkin.service.commands serve|health`` runs the same
code without the CLI.

- :func:`serve`: health answers NOT_SERVING until the tick path is warm (the kernels loaded and
  a dry session of ``--config`` run, :mod:`qpkin.service.warm`), then SERVING; it runs until
  SIGTERM or SIGINT, then health goes NOT_SERVING, every open Control
  stream gets a final hold reply, and it returns 0. A bad ``--config`` returns 2, a port that
  cannot be bound 1. ``--realtime`` runs the server's threads under SCHED_FIFO and holds a CPU
  wake-up latency request (:mod:`qpkin.realtime`); what the process may not do is logged as a
  ``realtime_unavailable`` warning and the server serves anyway. ``--cpus`` pins its threads.
  ``--udp PORT`` / ``--uds PATH`` add the datagram tick path (:mod:`.datagram`), and
  ``--busy-poll-us`` its opt-in busy polling (the process also shortens the GIL switch
  interval, :data:`GIL_SWITCH_INTERVAL_S`); ``--tls-*``,
  ``--auth-token-file``, ``--allow-config-upload`` and ``--model-dir`` are the security options
  (:mod:`.security`). It binds 127.0.0.1 unless ``--host`` says otherwise.
- :func:`health`: one standard gRPC health check; 0 when the server answers SERVING within
  ``timeout`` s, 1 otherwise. It waits for the server to come up for at most ``timeout``. It
  speaks TLS with ``--tls-ca`` (and mutual TLS with ``--tls-cert``/``--tls-key``).
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..realtime import DEFAULT_CPU_LATENCY_US, DEFAULT_PRIORITY, RealtimeTuning

#: Defaults shared with qpkin.cli.
DEFAULT_SERVE_HOST = "127.0.0.1"
DEFAULT_HEALTH_HOST = "127.0.0.1"
DEFAULT_PORT = 50051
DEFAULT_METRICS_PORT = 9100
DEFAULT_HEALTH_TIMEOUT_S = 3.0
#: The GIL switch interval of a ``qpkin serve`` process (s; Python's default is 5 ms). A
#: datagram thread woken by a request while another thread runs Python (a session being built,
#: a gRPC tick on the event loop) waits for the GIL until that thread blocks or this interval
#: ends; 5 ms would be five 1 kHz ticks. At 100 µs a waiting tick thread gets the GIL within
#: about 0.1 ms and the other thread loses little (it is only asked to switch while one waits).
GIL_SWITCH_INTERVAL_S = 1e-4
#: The largest ``--busy-poll-us`` (µs): a window beyond the tick period only burns CPU.
MAX_BUSY_POLL_US = 100_000


def serve(
    config: Path | None,
    host: str,
    port: int,
    metrics_port: int,
    realtime: RealtimeTuning | None = None,
    **server_options: Any,
) -> int:
    """Serve until SIGTERM/SIGINT; returns the process exit code.

    ``realtime``: applied once the server's threads exist, released at exit (None: none).
    ``server_options``: the keyword arguments of :class:`.server.Server` (``udp_port``,
    ``uds_path``, ``tls``, ``auth_token``, ``uploads``); see :func:`server_options`.
    """
    from . import logs

    logger = logs.setup()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    try:
        return asyncio.run(
            _serve(config, host, port, metrics_port, logs.EventLog(logger), realtime, server_options)
        )
    except KeyboardInterrupt:  # a second Ctrl-C during shutdown
        return 130


async def _serve(
    config: Path | None,
    host: str,
    port: int,
    metrics_port: int,
    log: object,
    realtime: RealtimeTuning | None = None,
    server_options: dict[str, Any] | None = None,
) -> int:
    from ..errors import ConfigError
    from .logs import EventLog
    from .server import Server

    assert isinstance(log, EventLog)
    # from the start, so that a SIGTERM during the warm-up or right after SERVING is a clean stop
    # (it takes effect once start() returns) and not the default action's death by signal
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    server = Server(host=host, port=port, metrics_port=metrics_port, config=config, log=log,
                    **(server_options or {}))
    try:
        await server.start()
    except ConfigError as exc:
        log.error("bad_config", source=exc.source, problems=list(exc.problems))
        await server.stop(0.0)
        return 2
    except (OSError, RuntimeError) as exc:  # bind failures (grpc raises RuntimeError)
        log.error("cannot_start", detail=str(exc))
        await server.stop(0.0)
        return 1
    try:
        return await _run_until_signal(server, log, realtime, stop)
    finally:
        if realtime is not None:
            realtime.close()


async def _run_until_signal(
    server: object, log: object, realtime: RealtimeTuning | None, stop: asyncio.Event
) -> int:
    from .logs import EventLog
    from .server import Server

    assert isinstance(server, Server) and isinstance(log, EventLog)
    if realtime is not None:  # after start: the gRPC threads exist now and are included
        realtime.__enter__()
        if realtime.applied:
            log.info("realtime", applied=realtime.applied)
        if realtime.problems:
            log.warning("realtime_unavailable", "realtime_unavailable", problems=realtime.problems)
    await stop.wait()
    log.info("signal", detail="stopping: final hold to open streams")
    await server.stop()
    return 0


def realtime_tuning(
    enabled: bool, priority: int, cpu_latency_us: int, cpus: str | None = None
) -> RealtimeTuning | None:
    """The ``--realtime`` and ``--cpus`` options as a :class:`RealtimeTuning` (None: neither).

    ``cpu_latency_us < 0`` leaves the CPU latency alone; ``cpus`` is a comma-separated list of
    CPU numbers (applies with or without ``--realtime``). Raises :class:`qpkin.InvalidInput`
    for a priority outside 1–99 or CPUs this process may not use.
    """
    cpu_set = parse_cpus(cpus) if cpus else None
    if not enabled and cpu_set is None:
        return None
    return RealtimeTuning(
        priority=priority if enabled else None,
        cpu_latency_us=cpu_latency_us if enabled and cpu_latency_us >= 0 else None,
        cpus=cpu_set,
    )


def parse_cpus(text: str) -> frozenset[int]:
    """``"1"`` or ``"0,2"`` → the CPU set (:class:`qpkin.InvalidInput` naming ``cpus``)."""
    from ..errors import InvalidInput
    from ..realtime import check_cpus

    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise InvalidInput("cpus", f"must be comma-separated CPU numbers, got {text!r}") from None
    return check_cpus(values)


def server_options(
    udp: int | None = None,
    uds: str | None = None,
    tls_cert: Path | None = None,
    tls_key: Path | None = None,
    tls_client_ca: Path | None = None,
    auth_token_file: Path | None = None,
    allow_config_upload: bool = False,
    model_dir: Path | None = None,
    busy_poll_us: int = 0,
) -> dict[str, Any]:
    """The datagram and security options of ``qpkin serve`` as :class:`.server.Server` keyword
    arguments. Raises ValueError naming the option when they do not fit together or a file
    cannot be read."""
    from .security import TlsFiles, UploadPolicy, read_token

    if (tls_cert is None) != (tls_key is None):
        raise ValueError("--tls-cert and --tls-key go together")
    if tls_client_ca is not None and tls_cert is None:
        raise ValueError("--tls-client-ca (mutual TLS) needs --tls-cert and --tls-key")
    if not 0 <= busy_poll_us <= MAX_BUSY_POLL_US:
        raise ValueError(f"--busy-poll-us {busy_poll_us}: must be in [0, {MAX_BUSY_POLL_US}]")
    if busy_poll_us and udp is None and uds is None:
        raise ValueError("--busy-poll-us applies to the datagram tick path: give --udp or --uds")
    if model_dir is not None and not model_dir.is_dir():
        raise ValueError(f"--model-dir {model_dir}: not a directory")
    for opt, p in (("--tls-cert", tls_cert), ("--tls-key", tls_key), ("--tls-client-ca", tls_client_ca),
                   ("--auth-token-file", auth_token_file)):
        if p is not None and not p.is_file():
            raise ValueError(f"{opt} {p}: no such file")
    out: dict[str, Any] = {"udp_port": udp, "uds_path": uds, "busy_poll_us": busy_poll_us,
                           "uploads": UploadPolicy(allow_config_upload, model_dir)}
    if tls_cert is not None and tls_key is not None:
        out["tls"] = TlsFiles(tls_cert, tls_key, tls_client_ca)
    if auth_token_file is not None:
        out["auth_token"] = read_token(auth_token_file)
    return out


def health(
    host: str,
    port: int,
    timeout: float,
    tls_ca: Path | None = None,
    tls_cert: Path | None = None,
    tls_key: Path | None = None,
) -> int:
    """Standard gRPC health check of the whole server; prints the status; exit code.

    ``tls_ca``: speak TLS, checking the server against this CA (PEM); ``tls_cert``/``tls_key``:
    this probe's client certificate for a mutual-TLS server.
    """
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    from ..transport import ChannelSecurity

    target = f"{host}:{port}"
    security = ChannelSecurity(tls=tls_ca is not None, tls_ca=tls_ca, tls_cert=tls_cert, tls_key=tls_key)
    with security.channel(target) as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        try:
            resp = stub.Check(
                health_pb2.HealthCheckRequest(service=""), timeout=timeout, wait_for_ready=True
            )
        except grpc.RpcError as exc:
            code = exc.code().name if hasattr(exc, "code") else "UNKNOWN"
            print(f"{target}: {code}", file=sys.stderr)
            return 1
    name = health_pb2.HealthCheckResponse.ServingStatus.Name(resp.status)
    print(f"{target}: {name}")
    return 0 if resp.status == health_pb2.HealthCheckResponse.SERVING else 1


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m qpkin.service.commands serve|health [...]``."""
    parser = argparse.ArgumentParser(prog="python -m qpkin.service.commands")
    sub = parser.add_subparsers(dest="command", required=True)
    p_serve = sub.add_parser("serve", help="run the gRPC controller service")
    p_serve.add_argument("--config", type=Path, default=None, help="default YAML config for sessions")
    p_serve.add_argument("--host", default=DEFAULT_SERVE_HOST)
    p_serve.add_argument("--port", type=int, default=DEFAULT_PORT, help="gRPC port (0: any free)")
    p_serve.add_argument("--metrics-port", type=int, default=DEFAULT_METRICS_PORT,
                         help="Prometheus port (0: any free, <0: none)")
    p_serve.add_argument("--realtime", action="store_true",
                         help="SCHED_FIFO threads and a CPU wake-up latency request (qpkin.realtime)")
    p_serve.add_argument("--rt-priority", type=int, default=DEFAULT_PRIORITY,
                         help="SCHED_FIFO priority with --realtime (1-99)")
    p_serve.add_argument("--cpu-latency-us", type=int, default=DEFAULT_CPU_LATENCY_US,
                         help="CPU wake-up latency request with --realtime, µs (-1: none)")
    p_serve.add_argument("--cpus", default=None,
                         help="run the server's threads on these CPUs, e.g. 1 or 0,2")
    p_serve.add_argument("--udp", type=int, default=None, metavar="PORT",
                         help="serve the datagram tick path on this UDP port (0: any free)")
    p_serve.add_argument("--uds", default=None, metavar="PATH",
                         help="serve the datagram tick path on this Unix datagram socket")
    p_serve.add_argument("--busy-poll-us", type=int, default=0, metavar="US",
                         help="datagram threads poll this long (µs) after each tick before "
                              "blocking: lower latency for a CPU core (0: off)")
    p_serve.add_argument("--tls-cert", type=Path, default=None, help="TLS certificate chain (PEM)")
    p_serve.add_argument("--tls-key", type=Path, default=None, help="TLS private key (PEM)")
    p_serve.add_argument("--tls-client-ca", type=Path, default=None,
                         help="CA of client certificates: mutual TLS (PEM)")
    p_serve.add_argument("--auth-token-file", type=Path, default=None,
                         help="require this shared token (metadata authorization: Bearer ...)")
    p_serve.add_argument("--allow-config-upload", action="store_true",
                         help="accept OpenSession config_yaml (files only from --model-dir)")
    p_serve.add_argument("--model-dir", type=Path, default=None,
                         help="the directory uploaded configs may name model files in")
    p_health = sub.add_parser("health", help="gRPC health probe (exit 0 when SERVING)")
    p_health.add_argument("--host", default=DEFAULT_HEALTH_HOST)
    p_health.add_argument("--port", type=int, default=DEFAULT_PORT)
    p_health.add_argument("--timeout", type=float, default=DEFAULT_HEALTH_TIMEOUT_S)
    p_health.add_argument("--tls-ca", type=Path, default=None, help="speak TLS; the server's CA (PEM)")
    p_health.add_argument("--tls-cert", type=Path, default=None, help="client certificate (mutual TLS)")
    p_health.add_argument("--tls-key", type=Path, default=None, help="client key (mutual TLS)")
    args = parser.parse_args(argv)
    if args.command == "serve":
        try:
            rt = realtime_tuning(args.realtime, args.rt_priority, args.cpu_latency_us, args.cpus)
            opts = server_options(args.udp, args.uds, args.tls_cert, args.tls_key, args.tls_client_ca,
                                  args.auth_token_file, args.allow_config_upload, args.model_dir,
                                  args.busy_poll_us)
        except ValueError as exc:
            parser.error(str(exc))
        return serve(args.config, args.host, args.port, args.metrics_port, rt, **opts)
    return health(args.host, args.port, args.timeout, args.tls_ca, args.tls_cert, args.tls_key)


if __name__ == "__main__":
    sys.exit(main())
