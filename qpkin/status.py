"""The status of one controller tick."""

from __future__ import annotations

import enum
from collections.abc import Mapping


class Status(enum.Enum):
    """What happened in one tick, from best to worst.

    - ``OK``: the QP was solved and no inequality was active.
    - ``CONSTRAINED``: solved, with at least one limit active (the tasks were compromised).
    - ``NEAR_SINGULAR``: solved, but a primary task Jacobian is close to singular
      (smallest singular value below the controller's threshold).
    - ``FALLBACK``: the solver failed or the bounds contradicted; the command is the
      documented safe fallback (damped least squares clipped to the bounds, or a hold).
    - ``STALE_TARGET`` / ``STALE_STATE`` / ``INVALID_INPUT``: used by the service watchdog.
    """

    OK = "ok"
    CONSTRAINED = "constrained"
    NEAR_SINGULAR = "near_singular"
    FALLBACK = "fallback"
    STALE_TARGET = "stale_target"
    STALE_STATE = "stale_state"
    INVALID_INPUT = "invalid_input"


#: How Command.message starts when a task makes no progress (and nothing else is to be said).
NO_PROGRESS = "no progress: "


def stall_message(stalled: Mapping[str, str]) -> str:
    """``Command.message`` for the stalled tasks: ``"no progress: tcp (unreachable); …"``."""
    return NO_PROGRESS + "; ".join(f"{name} ({why})" for name, why in stalled.items())


def stalled_from_message(message: str) -> dict[str, str]:
    """The stalled tasks a :func:`stall_message` names (task → reason), for readers of the wire
    (the service sends the message, not the mapping); {} for any other message."""
    if not message.startswith(NO_PROGRESS):
        return {}
    out: dict[str, str] = {}
    for part in message[len(NO_PROGRESS):].split("; "):
        name, sep, why = part.partition(" (")
        if sep and why.endswith(")"):
            out[name] = why[:-1]
    return out
