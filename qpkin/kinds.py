"""The registry of kinds: every task and limit class that a YAML file, the service and the client
can name.

A kind is a class that declares, as class attributes, what everything outside the core needs:

- ``kind``: its name in YAML (``kind: frame``) and in the service's session description;
- for a task, ``target_keys`` (the keyword arguments of its ``set_target``) and
  ``target_wire``, the wire kind its targets travel as (``"frame"``, ``"position"``,
  ``"orientation"``, ``"posture"`` or the generic ``"values"``; ``""`` for a task without a
  target).

Its YAML parameters are its constructor's keyword parameters (their defaults are the
constructor's own); the description of each comes from the ``Args:`` section of the class
docstring. ``qpkin.config`` builds the schema from that, the builder calls the constructor, the
service and the client pick the conversions by ``target_wire``.

A class joins with the decorator of its registry (:func:`qpkin.tasks.register`,
:func:`qpkin.limits.register`), from inside or outside the package. A separately installed
package can also name a module in the entry-point group ``qpkin.kinds``: the first lookup in any
registry imports every such module (whose decorators then register its kinds), so ``qpkin run``
and ``qpkin serve`` know them without any flag. See docs/extending.md.
"""

from __future__ import annotations

import importlib.metadata
import warnings
from typing import Generic, TypeVar

from .errors import InvalidInput

#: The entry-point group whose modules are imported before the first lookup.
ENTRY_POINT_GROUP = "qpkin.kinds"

K = TypeVar("K", bound=type)

_entry_points_loaded = False


def load_entry_points() -> None:
    """Import every module named in the ``qpkin.kinds`` entry-point group (once per process).

    A module that fails to import is skipped with a :class:`RuntimeWarning` naming it and the
    error, so one broken plug-in does not take the built-in kinds down with it.
    """
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            ep.load()
        except Exception as exc:  # any error of foreign code: reported, not hidden
            warnings.warn(
                f"qpkin: entry point {ep.name} = {ep.value} ({ENTRY_POINT_GROUP}) failed to load: "
                f"{type(exc).__name__}: {exc}",
                RuntimeWarning,
                stacklevel=2,
            )


class Registry(Generic[K]):
    """Kind name → class, for the subclasses of ``base`` (tasks or limits).

    ``version`` increases with every registration, so derived artefacts (the config schema)
    know when to rebuild.
    """

    def __init__(self, what: str, base: type) -> None:
        self.what = what
        self.base: type = base
        self._classes: dict[str, K] = {}
        self.version = 0

    def register(self, cls: K) -> K:
        """Class decorator: add ``cls`` under ``cls.kind``.

        Raises :class:`qpkin.InvalidInput` when ``cls`` is not a ``base`` subclass, declares
        no ``kind``, or the kind is taken by another class (re-registering the same class, or a
        class of the same module and name, as when a module is imported twice, replaces it).
        """
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise InvalidInput(f"{self.what}.register", f"{cls!r} is not a {self.base.__name__} subclass")
        kind = cls.__dict__.get("kind")
        if not isinstance(kind, str) or not kind.isidentifier():
            raise InvalidInput(
                f"{self.what}.register",
                f"{cls.__name__} must declare its own kind = '<name>' (a Python identifier)",
            )
        old = self._classes.get(kind)
        if old is not None and old is not cls and (old.__module__, old.__qualname__) != (
            cls.__module__,
            cls.__qualname__,
        ):
            raise InvalidInput(
                f"{self.what}.register",
                f"{self.what} kind {kind!r} is already {old.__module__}.{old.__qualname__}",
            )
        self._classes[kind] = cls
        self.version += 1
        return cls

    def classes(self) -> dict[str, K]:
        """Every registered kind → class, in registration order (entry points loaded first)."""
        load_entry_points()
        return dict(self._classes)

    def kinds(self) -> tuple[str, ...]:
        """The registered kind names, in registration order."""
        return tuple(self.classes())

    def get(self, kind: str) -> K:
        """The class of ``kind``; InvalidInput listing the kinds when there is none."""
        classes = self.classes()
        if kind not in classes:
            raise InvalidInput("kind", f"unknown {self.what} kind {kind!r}; kinds: {', '.join(classes)}")
        return classes[kind]

    def __contains__(self, kind: object) -> bool:
        return kind in self.classes()
