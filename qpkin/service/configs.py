"""Where the service gets its configs: the one hook between the service and ``qpkin.config``.

:func:`load_session_config` turns a YAML text, a packaged config name or a file into a
:class:`SessionConfig`: the text's hash, the service settings (watchdog timeouts, telemetry
decimation) and a factory that builds a fresh :class:`qpkin.Controller` per session.

It uses ``qpkin.config`` (``loads``, ``load``, ``packaged``, ``PACKAGED``, ``config_hash``,
``cfg.service``, ``cfg.build_controller``). While that module is not part of the installed
package, a small built-in table stands in for the packaged configs (``panda_circle``), and a
YAML text is refused with a :class:`qpkin.ConfigError` that says so.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..controller import Controller
from ..errors import ConfigError

#: Watchdog defaults (s) and telemetry decimation (ticks), used when a config has no service
#: section.
DEFAULT_TARGET_TIMEOUT_S = 0.1
DEFAULT_STATE_TIMEOUT_S = 0.1
DEFAULT_TELEMETRY_DECIMATION = 10


@dataclass(frozen=True)
class ServiceSettings:
    """The service section of a config.

    ``target_timeout_s``: targets older than this (s) make the command decelerate to zero.
    ``state_timeout_s``: a gap between states longer than this (s) gives a hold, and a writer
    silent for longer loses its lease. ``telemetry_decimation``: one telemetry frame every N
    ticks.
    """

    target_timeout_s: float = DEFAULT_TARGET_TIMEOUT_S
    state_timeout_s: float = DEFAULT_STATE_TIMEOUT_S
    telemetry_decimation: int = DEFAULT_TELEMETRY_DECIMATION


@dataclass(frozen=True)
class SessionConfig:
    """A validated config: ``build()`` returns a new controller each call."""

    source: str
    config_hash: str
    service: ServiceSettings
    build: Callable[[], Controller]


def config_module_available() -> bool:
    """True when ``qpkin.config`` (the YAML schema) is installed."""
    return importlib.util.find_spec("qpkin.config") is not None


def packaged_names() -> tuple[str, ...]:
    """Names accepted as ``config_name``."""
    if config_module_available():
        cfgmod: Any = importlib.import_module("qpkin.config")
        return tuple(cfgmod.PACKAGED)
    return tuple(_BUILTIN)


def load_session_config(
    *, yaml_text: str | None = None, name: str | None = None, path: str | Path | None = None
) -> SessionConfig:
    """Exactly one of ``yaml_text``, ``name`` (packaged) or ``path`` → a SessionConfig.

    Raises :class:`qpkin.ConfigError` (``.problems``: one message per problem).
    """
    given = [x is not None for x in (yaml_text, name, path)]
    if sum(given) != 1:
        raise ConfigError(["give exactly one of a YAML text, a packaged config name or a path"])
    if not config_module_available():
        return _fallback(yaml_text=yaml_text, name=name, path=path)
    cfgmod: Any = importlib.import_module("qpkin.config")
    if name is not None:
        if name not in tuple(cfgmod.PACKAGED):
            raise ConfigError(
                [f"unknown packaged config {name!r}; packaged: {', '.join(cfgmod.PACKAGED)}"],
                "config_name",
            )
        path = Path(cfgmod.packaged(name))
    if path is not None:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError([f"cannot read {p}: {exc.strerror or exc}"], str(p)) from None
        cfg = cfgmod.loads(text, str(p), base_dir=p.parent)
        source = str(p)
    else:
        assert yaml_text is not None  # exactly one was given (checked above)
        text = yaml_text
        source = "<config_yaml>"
        cfg = cfgmod.loads(text, source)
    svc = getattr(cfg, "service", None)
    settings = ServiceSettings(
        target_timeout_s=float(getattr(svc, "target_timeout_s", DEFAULT_TARGET_TIMEOUT_S)),
        state_timeout_s=float(getattr(svc, "state_timeout_s", DEFAULT_STATE_TIMEOUT_S)),
        telemetry_decimation=int(getattr(svc, "telemetry_decimation", DEFAULT_TELEMETRY_DECIMATION)),
    )
    build: Callable[[], Controller] = cfg.build_controller
    return SessionConfig(source, str(cfgmod.config_hash(text)), settings, build)


# ---------------------------------------------------------------------- stand-in configs
def _panda_circle() -> Controller:
    """panda, FrameTask "tcp" (K 20/s) over PostureTask "posture" (K 1/s), position (margin
    0.05 rad), velocity and acceleration (20 rad/s²) limits, dt 2 ms."""
    from .. import limits, tasks
    from ..robot import Robot

    robot = Robot.builtin("panda")
    return Controller(
        robot,
        tasks=[
            tasks.FrameTask("tcp", frame="tcp", gain=20.0, priority=0),
            tasks.PostureTask("posture", gain=1.0, priority=1),
        ],
        limits=[
            limits.JointPositionLimit(margin=0.05),
            limits.JointVelocityLimit(),
            limits.JointAccelerationLimit(20.0),
        ],
        dt=0.002,
    )


_BUILTIN: dict[str, Callable[[], Controller]] = {"panda_circle": _panda_circle}


def _fallback(
    *, yaml_text: str | None, name: str | None, path: str | Path | None
) -> SessionConfig:
    if name is None:
        raise ConfigError(
            [
                "this build has no YAML config support (qpkin.config is missing); "
                f"use a packaged config name: {', '.join(_BUILTIN)}"
            ],
            "config_yaml" if yaml_text is not None else str(path),
        )
    if name not in _BUILTIN:
        raise ConfigError(
            [f"unknown packaged config {name!r}; packaged: {', '.join(_BUILTIN)}"], "config_name"
        )
    factory = _BUILTIN[name]
    digest = hashlib.sha256(f"builtin:{name}:{factory.__doc__}".encode()).hexdigest()
    return SessionConfig(f"<builtin {name}>", digest, ServiceSettings(), factory)
