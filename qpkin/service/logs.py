"""Structured logs: one JSON object per line, and at most one repeated warning per second per cause.

>>> log = EventLog(logging.getLogger("qpkin.service"))
>>> log.warning("invalid_input:abc", "invalid_input", session="abc", field="q[2]")

The first warning of a cause is written at once; repeats within ``period_s`` are counted and
the count is reported as ``suppressed`` on the next one that is written.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

_RESERVED = set(logging.LogRecord("", 0, "", 0, "", (), None).__dict__) | {"message", "asctime"}


class JsonFormatter(logging.Formatter):
    """``{"ts": …, "level": …, "logger": …, "event": …, <fields>}`` on one line."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "ts": round(record.created, 6),
            "level": record.levelname.lower(),
            "logger": record.name,
            "event": record.getMessage(),
        }
        for k, v in record.__dict__.items():
            if k not in _RESERVED and not k.startswith("_"):
                out[k] = v
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str, allow_nan=False)


def setup(level: int | str = logging.INFO, stream: TextIO | None = None) -> logging.Logger:
    """Send the ``qpkin`` loggers to ``stream`` (stderr) as JSON lines; returns ``qpkin.service``."""
    root = logging.getLogger("qpkin")
    handler = logging.StreamHandler(stream or sys.stderr)
    handler.setFormatter(JsonFormatter())
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False
    return logging.getLogger("qpkin.service")


class RateLimiter:
    """Allow one event per ``period_s`` per cause; count the rest."""

    def __init__(self, period_s: float = 1.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.period_s = period_s
        self.clock = clock
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def allow(self, cause: str) -> tuple[bool, int]:
        """(True, n suppressed since the last allowed one) or (False, 0)."""
        now = self.clock()
        if now - self._last.get(cause, -math.inf) >= self.period_s:
            self._last[cause] = now
            return True, self._suppressed.pop(cause, 0)
        self._suppressed[cause] = self._suppressed.get(cause, 0) + 1
        return False, 0

    def forget(self, prefix: str) -> None:
        """Drop the state of causes starting with ``prefix`` (e.g. a closed session)."""
        for d in (self._last, self._suppressed):
            for k in [k for k in d if k.startswith(prefix)]:
                del d[k]


def _clean(fields: dict[str, Any]) -> dict[str, Any]:
    """Fields safe for ``extra=``: no clash with LogRecord attributes, no NaN/Inf floats."""
    out: dict[str, Any] = {}
    for k, v in fields.items():
        key = f"f_{k}" if k in _RESERVED else k
        out[key] = repr(v) if isinstance(v, float) and not math.isfinite(v) else v
    return out


class EventLog:
    """Structured events on a logger; warnings rate-limited per cause."""

    def __init__(self, logger: logging.Logger, period_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.logger = logger
        self.limiter = RateLimiter(period_s, clock)

    def info(self, event: str, **fields: Any) -> None:
        self.logger.info(event, extra=_clean(fields))

    def error(self, event: str, **fields: Any) -> None:
        self.logger.error(event, extra=_clean(fields))

    def warning(self, cause: str, event: str, **fields: Any) -> bool:
        """Log unless ``cause`` was logged within the period; True when written."""
        ok, suppressed = self.limiter.allow(cause)
        if ok:
            if suppressed:
                fields["suppressed"] = suppressed
            self.logger.warning(event, extra=_clean(fields))
        return ok
