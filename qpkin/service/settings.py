"""The service settings of one session (the ``service`` section of a config).

Their defaults are the ones the YAML schema shows: ``qpkin.config`` reads them from here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field


@dataclass(frozen=True)
class ServiceSettings:
    """The service section of a config.

    ``target_timeout_s``: targets older than this (s) make the command decelerate to zero.
    ``state_timeout_s``: a gap between states longer than this (s) gives a hold, and a writer
    silent for longer loses its lease. ``telemetry_decimation``: one telemetry frame every N
    ticks. ``obstacle_max_age_s``: obstacle name → the age (s) past which its last update is
    stale (the session then decelerates to a stop, as for stale targets: docs/service.md);
    obstacles not listed never go stale.
    """

    target_timeout_s: float = 0.1
    state_timeout_s: float = 0.1
    telemetry_decimation: int = 10
    obstacle_max_age_s: Mapping[str, float] = field(default_factory=dict)
