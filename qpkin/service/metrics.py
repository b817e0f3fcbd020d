"""Prometheus metrics of the service (prometheus-client), on their own registry.

=================================  =========  ==============================================
name                               type       meaning
=================================  =========  ==============================================
``qpkin_ticks_total``              counter    Control messages answered
``qpkin_tick_seconds``             histogram  server time per tick: message in → reply out
``qpkin_solve_seconds``            histogram  QP solve time of the ticks that solved
``qpkin_status_total{status}``     counter    replies per status (ok, constrained, ...)
``qpkin_watchdog_trips_total``     counter    watchdog episodes, ``cause`` = stale_target,
                                              stale_obstacle, stale_state, lease_expired
``qpkin_sessions``                 gauge      open sessions
``qpkin_clients{role}``            gauge      attached clients per role
``qpkin_rejected_inputs_total``    counter    malformed inputs, ``field`` = the top-level
                                              field (q, qdot, targets, timestamp_s, ...)
``qpkin_rpc_errors_total``         counter    RPCs ended with a gRPC error, by method, code
``qpkin_datagrams_total``          counter    datagrams received on a tick socket, by
                                              ``transport`` (udp, uds)
``qpkin_datagrams_dropped_total``  counter    datagrams not answered, by ``transport`` and
                                              ``reason`` (bad_token, malformed, oversized,
                                              send_failed, error)
=================================  =========  ==============================================
"""

from __future__ import annotations

import re
import threading
from wsgiref.simple_server import WSGIServer

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, start_http_server

from ..status import Status

#: Histogram buckets (s): fine below 1 ms, where a 500 Hz loop lives.
TIME_BUCKETS = (
    25e-6, 50e-6, 100e-6, 200e-6, 300e-6, 400e-6, 500e-6, 750e-6,
    1e-3, 1.5e-3, 2e-3, 5e-3, 10e-3, 50e-3, 0.25,
)
_ROOT = re.compile(r"^[A-Za-z_]+")


class Metrics:
    """The service's metrics. Pass ``registry`` to share one; by default each has its own."""

    def __init__(self, registry: CollectorRegistry | None = None) -> None:
        self.registry = registry or CollectorRegistry()
        r = self.registry
        self.ticks = Counter("qpkin_ticks", "Control messages answered", registry=r)
        self.tick_seconds = Histogram(
            "qpkin_tick_seconds", "Server time per tick (message in to reply out), s",
            buckets=TIME_BUCKETS, registry=r,
        )
        self.solve_seconds = Histogram(
            "qpkin_solve_seconds", "QP solve time per solved tick, s", buckets=TIME_BUCKETS, registry=r
        )
        self.status = Counter("qpkin_status", "Replies per status", ["status"], registry=r)
        self.watchdog_trips = Counter(
            "qpkin_watchdog_trips", "Watchdog episodes by cause", ["cause"], registry=r
        )
        self.sessions = Gauge("qpkin_sessions", "Open sessions", registry=r)
        self.clients = Gauge("qpkin_clients", "Attached clients per role", ["role"], registry=r)
        self.rejected = Counter(
            "qpkin_rejected_inputs", "Malformed inputs by top-level field", ["field"], registry=r
        )
        self.rpc_errors = Counter(
            "qpkin_rpc_errors", "RPCs ended with a gRPC error", ["method", "code"], registry=r
        )
        self.datagrams = Counter(
            "qpkin_datagrams", "Datagrams received on a tick socket", ["transport"], registry=r
        )
        self.datagram_drops = Counter(
            "qpkin_datagrams_dropped", "Datagrams not answered, by reason", ["transport", "reason"],
            registry=r,
        )
        # children bound once: the tick path does no label lookups
        self._status = {s: self.status.labels(s.value) for s in Status}
        for cause in ("stale_target", "stale_obstacle", "stale_state", "lease_expired"):
            self.watchdog_trips.labels(cause)
        self._http: WSGIServer | None = None
        self._thread: threading.Thread | None = None

    def observe_tick(self, status: Status, tick_s: float, solve_s: float | None) -> None:
        """Count one answered tick."""
        self.ticks.inc()
        self._status[status].inc()
        self.tick_seconds.observe(tick_s)
        if solve_s is not None:
            self.solve_seconds.observe(solve_s)

    def rejected_input(self, field: str) -> None:
        """Count a malformed input; ``field`` is reduced to its root (``targets[0].x`` → targets)."""
        m = _ROOT.match(field)
        self.rejected.labels(m.group(0) if m else "other").inc()

    def trip(self, cause: str) -> None:
        """Count a watchdog episode."""
        self.watchdog_trips.labels(cause).inc()

    def serve(self, host: str, port: int) -> int:
        """Expose ``/metrics`` over HTTP on ``port`` (0: any free port); returns the port."""
        self._http, self._thread = start_http_server(port, addr=host, registry=self.registry)
        return int(self._http.server_port)

    def stop(self) -> None:
        """Stop the HTTP endpoint."""
        if self._http is not None:
            self._http.shutdown()
            self._http.server_close()
            self._http = None
