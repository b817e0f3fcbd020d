"""The status of one controller tick."""

from __future__ import annotations

import enum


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
