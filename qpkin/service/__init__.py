"""The qpkin controller as a gRPC service (``qpkin serve``).

- :mod:`.session`: sessions, the writer lease, the watchdog, the tick (pure logic);
- :mod:`.convert`: protobuf ↔ numpy and the validation of client input;
- :mod:`.server`: the grpc.aio server, health, reflection, shutdown;
- :mod:`.metrics`, :mod:`.logs`: Prometheus metrics, structured rate-limited logs;
- :mod:`.commands`: ``serve`` and ``health``;
- :mod:`.configs`: the hook to ``qpkin.config``;
- :mod:`.warm`: the start-up warm-up that health waits for (numba cache seed, kernels, a dry
  session, a frozen heap);
- :mod:`.probe`: a checking session against a running server (``python -m qpkin.service.probe``).

The client is :class:`qpkin.client.Client`. See docs/service.md.
"""
