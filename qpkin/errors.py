"""The qpkin exception hierarchy.

Every exception qpkin raises on purpose derives from :class:`QpkinError`. Messages name the
offending field and, where it helps, what would have been valid.
"""

from __future__ import annotations

from collections.abc import Iterable


class QpkinError(Exception):
    """Base class of every error raised by qpkin."""


class InvalidInput(QpkinError, ValueError):
    """An input value is malformed: NaN/Inf, wrong shape, non-orthonormal rotation, out of range.

    ``field`` names the offending input (e.g. ``"q_measured"`` or ``"tcp.pose"``).
    """

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


class UnknownFrame(QpkinError, KeyError):
    """A frame or joint name does not exist in the robot model."""

    def __init__(self, name: str, known: Iterable[str], kind: str = "frame") -> None:
        self.name = name
        self.known = tuple(known)
        self.kind = kind
        super().__init__(name)

    def __str__(self) -> str:
        return f"unknown {self.kind} {self.name!r}; known {self.kind}s: {', '.join(self.known)}"


class UnknownTask(QpkinError, KeyError):
    """A task name is not part of the controller."""

    def __init__(self, name: str, known: Iterable[str]) -> None:
        self.name = name
        self.known = tuple(known)
        super().__init__(name)

    def __str__(self) -> str:
        return f"unknown task {self.name!r}; tasks: {', '.join(self.known) or '(none)'}"


class UnknownObstacle(QpkinError, KeyError):
    """An obstacle name that the controller's scene does not hold."""

    def __init__(self, name: str, known: Iterable[str]) -> None:
        self.name = name
        self.known = tuple(known)
        super().__init__(name)

    def __str__(self) -> str:
        return f"unknown obstacle {self.name!r}; obstacles: {', '.join(self.known) or '(none)'}"


class SolverUnavailable(QpkinError):
    """The requested QP solver is not known or not installed."""

    def __init__(self, name: str, installed: Iterable[str]) -> None:
        self.name = name
        self.installed = tuple(installed)
        super().__init__(
            f"solver {name!r} is not available; installed: {', '.join(self.installed) or '(none)'}"
        )


class ConfigError(QpkinError):
    """A configuration file or text is invalid. ``problems`` holds one message per problem."""

    def __init__(self, problems: Iterable[str], source: str = "") -> None:
        self.problems = tuple(problems)
        self.source = source
        head = f"{source}: " if source else ""
        super().__init__(head + "; ".join(self.problems))


class ModelWarning(UserWarning):
    """A robot model was loaded with something left out or defaulted (a mesh, a velocity limit).

    The message names the files, links or joints concerned and what qpkin did instead.
    """
