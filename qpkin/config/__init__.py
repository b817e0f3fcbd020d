"""YAML task stacks: schema (pydantic v2), loader with line numbers, builders.

>>> import qpkin.config
>>> cfg = qpkin.config.load(qpkin.config.packaged("panda_circle"))
>>> ctrl = cfg.build_controller()

:func:`load` and :func:`loads` return a validated :class:`QpkinConfig` or raise
:class:`qpkin.ConfigError` whose ``problems`` hold one message per problem, each
``"<field.path> (line N): <what is wrong>"``. The schema is documented in docs/yaml.md and
printed by ``qpkin schema`` (:func:`json_schema`).
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .models import config_hash
from .schema import QpkinConfig, config_model
from .validate import validate_text

__all__ = [
    "PACKAGED",
    "QpkinConfig",
    "config_hash",
    "config_model",
    "json_schema",
    "load",
    "loads",
    "packaged",
    "read_text",
]


def _configs_dir() -> Path:
    return Path(str(resources.files("qpkin") / "configs"))


#: Names (without ``.yaml``) of the configurations shipped in the package, sorted.
PACKAGED: tuple[str, ...] = tuple(sorted(p.stem for p in _configs_dir().glob("*.yaml")))
#: The configuration ``qpkin run`` uses when none is given.
DEFAULT = "panda_circle"


def packaged(name: str) -> Path:
    """Path of a packaged configuration by name (``"panda_circle"`` or ``"panda_circle.yaml"``)."""
    stem = name[:-5] if name.endswith(".yaml") else name
    if stem not in PACKAGED:
        raise ConfigError(
            [f"config: no packaged configuration {name!r}; packaged: {', '.join(PACKAGED)}"], name
        )
    return _configs_dir() / f"{stem}.yaml"


def loads(text: str, source: str = "<string>", base_dir: Path | None = None) -> QpkinConfig:
    """Validate a YAML text; relative paths in it resolve against ``base_dir`` (default: cwd)."""
    return validate_text(text, source, base_dir)


def read_text(path: str | Path) -> str:
    """The UTF-8 text of a configuration file, or ConfigError naming why it cannot be read."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ConfigError([f"config: cannot read {p}: {reason}"], str(p)) from None


def load(
    path: str | Path, on_schema_valid: Callable[[QpkinConfig], None] | None = None
) -> QpkinConfig:
    """Read and validate a YAML file; relative paths in it resolve against its directory.

    ``on_schema_valid`` is called with the configuration once it matches the schema, before
    the checks against its robot (:func:`qpkin.config.validate.validate_text`).
    """
    p = Path(path)
    return validate_text(read_text(p), str(p), p.resolve().parent, on_schema_valid)


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a configuration file, generated from the pydantic models of the kinds
    registered now (:func:`config_model`)."""
    schema = config_model().model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "qpkin task stack"
    return schema
