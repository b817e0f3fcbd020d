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
- :func:`health`: one standard gRPC health check; 0 when the server answers SERVING within
  ``timeout`` s, 1 otherwise. It waits for the server to come up for at most ``timeout``.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from ..realtime import DEFAULT_CPU_LATENCY_US, DEFAULT_PRIORITY, RealtimeTuning

#: Defaults shared with qpkin.cli.
DEFAULT_SERVE_HOST = "0.0.0.0"
DEFAULT_HEALTH_HOST = "127.0.0.1"
DEFAULT_PORT = 50051
DEFAULT_METRICS_PORT = 9100
DEFAULT_HEALTH_TIMEOUT_S = 3.0


def serve(
    config: Path | None, host: str, port: int, metrics_port: int, realtime: RealtimeTuning | None = None
) -> int:
    """Serve until SIGTERM/SIGINT; returns the process exit code.

    ``realtime``: applied once the server's threads exist, released at exit (None: none).
    """
    from . import logs

    logger = logs.setup()
    try:
        return asyncio.run(_serve(config, host, port, metrics_port, logs.EventLog(logger), realtime))
    except KeyboardInterrupt:  # a second Ctrl-C during shutdown
        return 130


async def _serve(
    config: Path | None,
    host: str,
    port: int,
    metrics_port: int,
    log: object,
    realtime: RealtimeTuning | None = None,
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
    server = Server(host=host, port=port, metrics_port=metrics_port, config=config, log=log)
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


def health(host: str, port: int, timeout: float) -> int:
    """Standard gRPC health check of the whole server; prints the status; exit code."""
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    target = f"{host}:{port}"
    with grpc.insecure_channel(target) as channel:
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
    p_health = sub.add_parser("health", help="gRPC health probe (exit 0 when SERVING)")
    p_health.add_argument("--host", default=DEFAULT_HEALTH_HOST)
    p_health.add_argument("--port", type=int, default=DEFAULT_PORT)
    p_health.add_argument("--timeout", type=float, default=DEFAULT_HEALTH_TIMEOUT_S)
    args = parser.parse_args(argv)
    if args.command == "serve":
        try:
            rt = realtime_tuning(args.realtime, args.rt_priority, args.cpu_latency_us, args.cpus)
        except ValueError as exc:
            parser.error(str(exc))
        return serve(args.config, args.host, args.port, args.metrics_port, rt)
    return health(args.host, args.port, args.timeout)


if __name__ == "__main__":
    sys.exit(main())
