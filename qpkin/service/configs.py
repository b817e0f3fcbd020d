"""Where the service gets its configs: the one hook between the service and ``qpkin.config``.

:func:`load_session_config` turns a YAML text, a packaged config name or a file into a
:class:`SessionConfig`: the text's hash, the service settings (watchdog timeouts, telemetry
decimation) and a factory that builds a fresh :class:`qpkin.Controller` per session.

It is the only place that touches ``qpkin.config`` (``loads``, ``read_text``, ``packaged``, ``PACKAGED``,
``config_hash``, ``cfg.service``, ``cfg.obstacles``, ``cfg.build_controller``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .. import config as qconfig
from ..controller import Controller
from ..errors import ConfigError
from .settings import ServiceSettings

__all__ = ["ServiceSettings", "SessionConfig", "load_session_config", "packaged_names"]

@dataclass(frozen=True)
class SessionConfig:
    """A validated config: ``build()`` returns a new controller each call."""

    source: str
    config_hash: str
    service: ServiceSettings
    build: Callable[[], Controller]


def packaged_names() -> tuple[str, ...]:
    """Names accepted as ``config_name``."""
    return tuple(qconfig.PACKAGED)


def load_session_config(
    *,
    yaml_text: str | None = None,
    name: str | None = None,
    path: str | Path | None = None,
    base_dir: Path | None = None,
) -> SessionConfig:
    """Exactly one of ``yaml_text``, ``name`` (packaged) or ``path`` → a SessionConfig.

    ``base_dir``: where the relative paths of a ``yaml_text`` resolve (default: the cwd).

    Raises :class:`qpkin.ConfigError` (``.problems``: one message per problem).
    """
    given = [x is not None for x in (yaml_text, name, path)]
    if sum(given) != 1:
        raise ConfigError(["give exactly one of a YAML text, a packaged config name or a path"])
    if name is not None:
        if name not in qconfig.PACKAGED:
            raise ConfigError(
                [f"unknown packaged config {name!r}; packaged: {', '.join(qconfig.PACKAGED)}"],
                "config_name",
            )
        path = qconfig.packaged(name)
    if path is not None:
        p = Path(path)
        text, source, base_dir = qconfig.read_text(p), str(p), p.resolve().parent
    else:
        text, source = str(yaml_text), "<config_yaml>"
    cfg = qconfig.loads(text, source, base_dir)
    svc = cfg.service
    settings = ServiceSettings(
        target_timeout_s=float(svc.target_timeout_s),
        state_timeout_s=float(svc.state_timeout_s),
        telemetry_decimation=int(svc.telemetry_decimation),
        obstacle_max_age_s={o.name: float(o.max_age_s) for o in cfg.obstacles if o.max_age_s is not None},
    )
    return SessionConfig(source, qconfig.config_hash(text), settings, cfg.build_controller)
