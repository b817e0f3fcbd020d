"""Run ``qpkin serve`` as a child process (for tests, benchmarks and examples).

>>> with ServerProcess() as srv:                  # doctest: +SKIP
...     with Client(srv.address, config_name="panda_circle") as c:
...         ...
...     code = srv.terminate()                    # SIGTERM; 0 on a clean stop

The server logs JSON lines on stderr; :class:`ServerProcess` collects them (``logs``) and reads
the ports it bound from the ``serving`` event, so ``port=0`` (any free port) is safe to use
in parallel runs.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any


class ServerProcess:
    """``python -m qpkin.service.commands serve`` in a subprocess.

    Args:
        config: the default config file (``--config``).
        host, port, metrics_port: as for ``qpkin serve`` (0: any free port).
        command: run this argv instead (it must log the ``serving`` event on stderr).
        env: extra environment variables.
        startup_timeout: seconds to wait for the ``serving`` event.
        realtime: pass ``--realtime`` (SCHED_FIFO and a CPU latency request, best effort).
        cpus: pass ``--cpus`` (e.g. ``"1"``: the server's threads on CPU 1).
        udp: pass ``--udp`` (0: any free port; read back as :attr:`udp_port`).
        uds: pass ``--uds PATH``.
        args: more ``qpkin serve`` arguments (``--tls-cert``, ``--allow-config-upload``, ...).
    """

    def __init__(
        self,
        config: str | Path | None = None,
        host: str = "127.0.0.1",
        port: int = 0,
        metrics_port: int = 0,
        *,
        command: Sequence[str] | None = None,
        env: dict[str, str] | None = None,
        startup_timeout: float = 60.0,
        realtime: bool = False,
        cpus: str | None = None,
        udp: int | None = None,
        uds: str | Path | None = None,
        args: Sequence[str] = (),
    ) -> None:
        if command is None:
            command = [sys.executable, "-m", "qpkin.service.commands", "serve",
                       "--host", host, "--port", str(port), "--metrics-port", str(metrics_port)]
            if config is not None:
                command += ["--config", str(config)]
            if realtime:
                command.append("--realtime")
            if cpus:
                command += ["--cpus", cpus]
            if udp is not None:
                command += ["--udp", str(udp)]
            if uds is not None:
                command += ["--uds", str(uds)]
            command += list(args)
        self.command = list(command)
        self.host = host
        self.env = dict(os.environ, **(env or {}))
        self.startup_timeout = startup_timeout
        self.logs: list[dict[str, Any]] = []
        self.raw_stderr: list[str] = []
        self.port = 0
        self.metrics_port: int | None = None
        self.udp_port: int | None = None
        self.uds_path: str | None = None
        self.proc: subprocess.Popen[str] | None = None
        self._serving = threading.Event()
        self._reader: threading.Thread | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> ServerProcess:
        """Start and wait for the ``serving`` event (RuntimeError with the logs if it fails)."""
        self.proc = subprocess.Popen(
            self.command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, env=self.env,
        )
        if self.proc.stderr is None:  # Popen(stderr=PIPE) always sets it
            raise RuntimeError("no stderr pipe")
        self._reader = threading.Thread(target=self._read, args=(self.proc.stderr,), daemon=True)
        self._reader.start()
        deadline = time.monotonic() + self.startup_timeout
        while not self._serving.wait(0.05):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.kill()
                raise RuntimeError(
                    f"server did not start (exit {self.proc.returncode}):\n" + "".join(self.raw_stderr[-40:])
                )
        return self

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self.raw_stderr.append(line)
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(event, dict):
                continue
            self.logs.append(event)
            if event.get("event") == "serving":
                self.port = int(event["port"])
                mp = event.get("metrics_port")
                self.metrics_port = int(mp) if mp is not None else None
                up = event.get("udp_port")
                self.udp_port = int(up) if up is not None else None
                self.uds_path = event.get("uds_path")
                self._serving.set()

    @property
    def address(self) -> str:
        """``host:port`` of the gRPC endpoint."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"{host}:{self.port}"

    @property
    def metrics_url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.metrics_port}/metrics"

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def terminate(self, timeout: float = 15.0) -> int:
        """SIGTERM and wait; returns the exit code (killed after ``timeout`` s: −9)."""
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        if self._reader is not None:
            self._reader.join(5.0)
        return int(self.proc.returncode)

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10.0)

    def events(self, name: str) -> list[dict[str, Any]]:
        """The logged events called ``name``."""
        return [e for e in list(self.logs) if e.get("event") == name]

    def __enter__(self) -> ServerProcess:
        return self.start() if self.proc is None else self

    def __exit__(self, *exc: object) -> None:
        self.terminate()
