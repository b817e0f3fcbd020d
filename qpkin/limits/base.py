"""What every limit produces: a box on θ̇ or linear inequalities G θ̇ ≤ h, for one tick.

Each concrete limit class declares its ``kind`` (its YAML name; its YAML parameters are its
constructor's) and joins the registry :data:`KINDS` with :func:`register` (:mod:`qpkin.kinds`).

A limit states them in one of two ways: as value types (:meth:`Limit.constraints`, the simple
way, e.g. for a user's own limit), or by writing them into the tick's buffers
(:meth:`Limit.write_boxes`, :meth:`Limit.write_inequalities`, with their layouts fixed at bind
time: :class:`BoxLimit`, :class:`InequalityLimit`), which keeps the tick free of allocation.
Both end up in the same buffers (:class:`qpkin.limits.LimitSet`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from ..kinds import Registry
from ..robot import Robot

Array = NDArray[np.float64]

#: Resolution ranks of the joint boxes (lower wins when boxes contradict); see
#: qpkin.limits.combine.
RANK_VELOCITY = 0
RANK_POSITION_HARD = 1
RANK_ACCELERATION = 2
RANK_POSITION_DAMPER = 3


@dataclass(frozen=True)
class TickState:
    """What limits may read at one tick.

    ``q`` is the measured position (rad); ``q_base`` the position the command is integrated from
    (the measured q in closed loop, the internal reference θ_d otherwise); ``qdot_prev`` the
    previous command (rad/s); ``dt`` the tick (s). ``robot.update(q)`` has been called.
    """

    robot: Robot
    q: Array
    q_base: Array
    qdot_prev: Array
    dt: float


@dataclass(frozen=True)
class Box:
    """lb ≤ θ̇ ≤ ub (rad/s). ``rank`` orders conflict resolution: a lower rank wins."""

    name: str
    lb: Array
    ub: Array
    rank: int


@dataclass(frozen=True)
class Inequalities:
    """G θ̇ ≤ h. Row names go into the active-limit report."""

    name: str
    G: Array
    h: Array
    row_names: tuple[str, ...]


class Limit(ABC):
    """A limit on θ̇ for the coming tick. Pure math: no I/O."""

    name: str = "limit"
    #: The kind's name in YAML (declared by each registered class).
    kind: ClassVar[str] = ""

    def bind(self, robot: Robot, siblings: tuple[Limit, ...]) -> None:  # noqa: B027
        """Size per-joint parameters for ``robot``; ``siblings`` are the controller's limits."""

    @abstractmethod
    def constraints(self, state: TickState) -> tuple[Box | Inequalities, ...]:
        """The boxes and/or inequalities of this limit at ``state``."""

    def box_layout(self) -> tuple[tuple[str, int], ...] | None:
        """(name, rank) of each box :meth:`write_boxes` writes (its slots in the tick's box
        buffer, sized at bind time), or None if the limit has no :meth:`write_boxes`. A limit
        with neither layout is asked for :meth:`constraints` every tick instead, and its output
        copied into slots of the same buffers (:class:`qpkin.limits.LimitSet`)."""
        return None

    def write_boxes(self, q_base: Array, qdot_prev: Array, dt: float, out: Array) -> None:
        """Write this limit's boxes into ``out`` (k, 2, n): out[j] = (lb, ub) of box j of
        :meth:`box_layout`, the same boxes :meth:`constraints` returns, without value types."""
        raise NotImplementedError(f"{type(self).__name__} has no write_boxes")

    def inequality_layout(self) -> tuple[str, ...] | None:
        """Names of the rows of G θ̇ ≤ h that :meth:`write_inequalities` may write (its slot in
        the tick's inequality buffer, sized at bind time), or None if the limit has no
        :meth:`write_inequalities`."""
        return None

    def write_inequalities(
        self, robot: Robot, q_base: Array, qdot_prev: Array, dt: float, G: Array, h: Array
    ) -> int:
        """Write this tick's rows into G (k_max, n) and h (k_max,), the limit's slot; return how
        many rows k ≤ k_max it wrote (the first k; they are named by
        :meth:`inequality_row_names`). ``robot.update(q)`` has been called."""
        raise NotImplementedError(f"{type(self).__name__} has no write_inequalities")

    def inequality_row_names(self, k: int) -> tuple[str, ...]:
        """Names of the k rows written this tick (default: the first k of the layout)."""
        layout = self.inequality_layout()
        return () if layout is None else layout[:k]


class BoxLimit(Limit):
    """A limit made only of boxes, computed by :meth:`write_boxes` (and so by one kernel).

    :meth:`constraints` wraps what :meth:`write_boxes` writes into :class:`Box` values.
    """

    @abstractmethod
    def box_layout(self) -> tuple[tuple[str, int], ...]:
        """(name, rank) of each box."""

    @abstractmethod
    def write_boxes(self, q_base: Array, qdot_prev: Array, dt: float, out: Array) -> None:
        """See :meth:`Limit.write_boxes`."""

    def constraints(self, state: TickState) -> tuple[Box | Inequalities, ...]:
        layout = self.box_layout()
        out = np.empty((len(layout), 2, state.robot.n))
        self.write_boxes(state.q_base, state.qdot_prev, state.dt, out)
        return tuple(Box(name, out[j, 0], out[j, 1], rank) for j, (name, rank) in enumerate(layout))


class InequalityLimit(Limit):
    """A limit made only of inequality rows, computed by :meth:`write_inequalities`.

    :meth:`constraints` wraps what :meth:`write_inequalities` writes into one
    :class:`Inequalities` value.
    """

    @abstractmethod
    def inequality_layout(self) -> tuple[str, ...]:
        """Names of the rows of the limit's slot."""

    @abstractmethod
    def write_inequalities(
        self, robot: Robot, q_base: Array, qdot_prev: Array, dt: float, G: Array, h: Array
    ) -> int:
        """See :meth:`Limit.write_inequalities`."""

    def constraints(self, state: TickState) -> tuple[Box | Inequalities, ...]:
        k_max = len(self.inequality_layout())
        G, h = np.empty((k_max, state.robot.n)), np.empty(k_max)
        k = self.write_inequalities(state.robot, state.q_base, state.qdot_prev, state.dt, G, h)
        return (Inequalities(self.name, G[:k], h[:k], self.inequality_row_names(k)),)


#: Every limit kind: YAML name → class (see :mod:`qpkin.kinds`).
KINDS: Registry[type[Limit]] = Registry("limit", Limit)
#: Class decorator that adds a limit class to :data:`KINDS` under its ``kind``.
register = KINDS.register
