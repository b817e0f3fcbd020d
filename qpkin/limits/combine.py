"""Combine every limit into one box and one set of inequalities on θ̇, deterministically.

Boxes are intersected in rank order (lower rank first). When a box contradicts what the
higher-ranked ones allow, it is clipped into them — the higher rank wins and the lower one is
reported as *relaxed*. The order is:

    0 joint velocity (hardware)  >  1 position range, with braking  >  2 acceleration
    >  3 position damper (margin band)

so a command never exceeds the velocity bound and never leaves the position range; the
acceleration bound gives way only when honouring it would leave the range (which the braking
condition prevents for states the controller itself produced), and the damper gives way to
the acceleration bound. General inequalities (frame speed) cannot be clipped: if they
contradict the box, the QP is infeasible and the controller falls back.

Which limit set each side of the box, and which were relaxed, is worked out only on demand
(:meth:`Bounds.sources`, :meth:`Bounds.relaxed`): a relaxed box always leaves an active bound,
so the per-tick path never needs it when nothing is active.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..robot import Robot
from . import kernels
from .base import RANK_ACCELERATION, Array, Box, Limit, TickState


@dataclass(frozen=True)
class Bounds:
    """The combined limits of one tick: ``lb ≤ θ̇ ≤ ub`` and ``G θ̇ ≤ h``.

    ``boxes`` are the contributing boxes in rank order; ``ineq_names`` name the rows of G.
    """

    lb: Array
    ub: Array
    G: Array
    h: Array
    boxes: tuple[Box, ...]
    ineq_names: tuple[str, ...]

    def _provenance(self) -> tuple[list[int], list[int], list[bool]]:
        n, k = self.lb.shape[0], len(self.boxes)
        lb_src, ub_src = np.empty(n, dtype=np.intp), np.empty(n, dtype=np.intp)
        relaxed = np.zeros(k, dtype=np.bool_)
        if k:
            stacked = np.array([(b.lb, b.ub) for b in self.boxes], dtype=np.float64).reshape(k, 2, n)
            kernels.box_provenance(stacked, np.arange(k), lb_src, ub_src, relaxed)
        else:
            lb_src[:] = ub_src[:] = -1
        return lb_src.tolist(), ub_src.tolist(), relaxed.tolist()

    def sources(self) -> tuple[list[str], list[str]]:
        """Per joint, the name of the limit that set the lower and the upper bound ("" if none).

        Replays the rank-ordered combination (:func:`qpkin.limits.kernels.box_provenance`).
        """
        lb_src, ub_src, _ = self._provenance()
        names = [b.name for b in self.boxes]
        return [names[j] if j >= 0 else "" for j in lb_src], [names[j] if j >= 0 else "" for j in ub_src]

    def relaxed(self) -> tuple[str, ...]:
        """Names of the boxes that contradicted higher-ranked ones and were clipped into them."""
        _, _, relaxed = self._provenance()
        return tuple(b.name for b, r in zip(self.boxes, relaxed, strict=True) if r)


class LimitSet:
    """The limits of one controller and the buffers they write every tick.

    Bound limits in; per tick, :meth:`write` fills, without building value types:

    - ``boxes`` (k, 2, n): one slot per box of every limit, in declaration order (its
      :meth:`~Limit.box_layout`), combined in rank order into ``lb``, ``ub``
      (:func:`qpkin.limits.kernels.combine_boxes`);
    - ``G`` (m_max, n), ``h`` (m_max,): one slot of rows per inequality limit (its
      :meth:`~Limit.inequality_layout`, sized here), compacted so that the tick's rows are
      ``G[:n_rows]``, ``h[:n_rows]``.

    A limit with neither layout (only :meth:`~Limit.constraints`) is asked for its value types
    every tick and copied into its slots; the slots are re-sized when its output changes size.
    :meth:`bounds`, :meth:`sources`, :meth:`relaxed` and :meth:`active` read the buffers.
    """

    def __init__(self, limits: tuple[Limit, ...], n: int) -> None:
        self.limits = tuple(limits)
        self.n = n
        self.lb, self.ub = np.full(n, -np.inf), np.full(n, np.inf)
        self._generic_sizes: dict[int, tuple[int, int]] = {}
        self._layout()

    # ------------------------------------------------------------------ layout (bind time)
    def _layout(self) -> None:
        n = self.n
        box_names: list[tuple[str, int]] = []
        row_slots = 0
        self._plan: list[tuple[Limit, int, int, int, int, int]] = []  # (lim, kind, b0, b1, r0, r1)
        for j, lim in enumerate(self.limits):
            boxes = lim.box_layout()
            rows = lim.inequality_layout()
            b0, r0 = len(box_names), row_slots
            if boxes is None and rows is None:
                nb, nr = self._generic_sizes.get(j, (0, 0))
                box_names += [("", 0)] * nb  # named when written
                row_slots += nr
                kind = _GENERIC
            else:
                box_names += list(boxes or ())
                row_slots += len(rows or ())
                kind = (_BOXES if boxes is not None else 0) | (_ROWS if rows is not None else 0)
            self._plan.append((lim, kind, b0, len(box_names), r0, row_slots))
        self.box_names = box_names
        self.boxes = np.zeros((len(box_names), 2, n))
        self.G, self.h = np.zeros((row_slots, n)), np.zeros(row_slots)
        #: per limit: its slots as views (made once), for the tick's writes
        self._slots = [
            (lim, kind, self.boxes[b0:b1], self.G[r0:r1], self.h[r0:r1], r0, r1)
            for lim, kind, b0, b1, r0, r1 in self._plan
        ]
        #: per limit: the names of its rows of this tick (a generic limit), else how many rows
        #: it wrote, named on demand (:meth:`row_names`)
        self._row_names: list[tuple[str, ...]] = [() for _ in self._plan]
        self._row_counts = [0 for _ in self._plan]
        self._sort_boxes()
        # the common case, limits that only write boxes: their writers and slots, bound once
        boxes_only = all(kind == _BOXES for _, kind, *_ in self._plan)
        self._box_writers = (
            [(lim.write_boxes, self.boxes[b0:b1]) for lim, _, b0, b1, _, _ in self._plan]
            if boxes_only else None
        )  # fmt: skip
        self._set_rows(0)

    def _set_rows(self, m: int) -> None:
        """This tick's rows: ``G_tick = G[:m]``, ``h_tick = h[:m]`` (views, kept while m holds)."""
        self.n_rows = m
        #: This tick's rows of G and entries of h (views of the slots' buffers).
        self.G_tick: Array = self.G[:m]
        self.h_tick: Array = self.h[:m]

    def _sort_boxes(self) -> None:
        """Rank order (stable: declaration order within a rank), as :func:`combine` sorts."""
        names = self.box_names
        self.order = np.array(sorted(range(len(names)), key=lambda j: names[j][1]), dtype=np.intp)

    # ------------------------------------------------------------------ the tick
    def write(self, robot: Robot, q: Array, q_base: Array, qdot_prev: Array, dt: float) -> None:
        """Every limit's boxes and rows at this tick, and the combined box (class docstring)."""
        writers = self._box_writers
        if writers is not None:
            for write_boxes, out in writers:
                write_boxes(q_base, qdot_prev, dt, out)
            if writers:
                kernels.combine_boxes(self.boxes, self.order, self.lb, self.ub)
            return
        G, h = self.G, self.h
        m = 0
        counts = self._row_counts
        for j, (lim, kind, box_slot, G_slot, h_slot, r0, r1) in enumerate(self._slots):
            if kind == _GENERIC:
                if self._write_generic(j, lim, TickState(robot, q, q_base, qdot_prev, dt), m):
                    return self.write(robot, q, q_base, qdot_prev, dt)  # re-sized: once more
                k = r1 - r0
            else:
                if kind & _BOXES:
                    lim.write_boxes(q_base, qdot_prev, dt, box_slot)
                if not kind & _ROWS:
                    continue
                k = lim.write_inequalities(robot, q_base, qdot_prev, dt, G_slot, h_slot)
                counts[j] = k
            if m != r0:  # an earlier slot was not full: keep the tick's rows contiguous
                G[m : m + k] = G[r0 : r0 + k]
                h[m : m + k] = h[r0 : r0 + k]
            m += k
        if m != self.n_rows:
            self._set_rows(m)
        if self.order.shape[0]:
            kernels.combine_boxes(self.boxes, self.order, self.lb, self.ub)
        else:
            self.lb.fill(-np.inf)
            self.ub.fill(np.inf)

    def _write_generic(self, j: int, lim: Limit, state: TickState, m: int) -> bool:
        """Copy a limit's value types into its slots; True when the slots had to be re-sized."""
        cs = lim.constraints(state)
        boxes = [c for c in cs if isinstance(c, Box)]
        ineqs = [c for c in cs if not isinstance(c, Box)]
        sizes = (len(boxes), sum(int(i.h.shape[0]) for i in ineqs))
        _, _, b0, b1, r0, r1 = self._plan[j]
        if sizes != (b1 - b0, r1 - r0):
            self._generic_sizes[j] = sizes
            self._layout()
            return True
        for i, bx in enumerate(boxes):
            self.boxes[b0 + i, 0] = bx.lb
            self.boxes[b0 + i, 1] = bx.ub
            if self.box_names[b0 + i] != (bx.name, bx.rank):
                self.box_names[b0 + i] = (bx.name, bx.rank)
                self._sort_boxes()
        r = r0
        for iq in ineqs:
            k = int(iq.h.shape[0])
            self.G[r : r + k] = iq.G
            self.h[r : r + k] = iq.h
            r += k
        self._row_names[j] = tuple(name for iq in ineqs for name in iq.row_names)
        return False

    # ------------------------------------------------------------------ reading the buffers
    def hard_box(self) -> tuple[Array, Array]:
        """(lb, ub) of the boxes ranked above the acceleration bound alone (joint velocity and the
        position range with braking): the box of the collision fallback (the stop, the evasion,
        the escape: docs/derivations.md §11.5), which may break the acceleration bound (the rank
        order of the module docstring, with collision rows ranked with the position range)."""
        lb, ub = np.full(self.n, -np.inf), np.full(self.n, np.inf)
        hard = np.array([j for j in self.order.tolist() if self.box_names[j][1] < RANK_ACCELERATION],
                        dtype=np.intp)  # fmt: skip
        if hard.shape[0]:
            kernels.combine_boxes(self.boxes, hard, lb, ub)
        return lb, ub

    def left_boxes(self, qdot: Array, tol: float) -> tuple[str, ...]:
        """Names of this tick's boxes that ``qdot`` leaves by more than ``tol`` (rad/s), in rank
        order (what a command outside the combined box, e.g. the collision evasion, relaxed)."""
        boxes = self.boxes
        out = [self.box_names[j][0] for j in self.order.tolist()
               if np.any(qdot < boxes[j, 0] - tol) or np.any(qdot > boxes[j, 1] + tol)]  # fmt: skip
        return tuple(dict.fromkeys(out))

    def row_names(self) -> tuple[str, ...]:
        """The names of this tick's rows of G θ̇ ≤ h, in order: a generic limit's as written,
        the others' asked for now (``inequality_row_names`` names the rows of a limit's last
        write, this tick's until the next :meth:`write`)."""
        out: list[str] = []
        for j, (lim, kind, *_) in enumerate(self._plan):
            if kind == _GENERIC:
                out += self._row_names[j]
            elif kind & _ROWS:
                out += lim.inequality_row_names(self._row_counts[j])
        return tuple(out)

    def _provenance(self) -> tuple[list[int], list[int], list[bool]]:
        n, k = self.n, self.boxes.shape[0]
        lb_src, ub_src = np.empty(n, dtype=np.intp), np.empty(n, dtype=np.intp)
        relaxed = np.zeros(k, dtype=np.bool_)
        if k:
            kernels.box_provenance(self.boxes, self.order, lb_src, ub_src, relaxed)
        else:
            lb_src[:] = ub_src[:] = -1
        return lb_src.tolist(), ub_src.tolist(), relaxed.tolist()

    def sources(self) -> tuple[list[str], list[str]]:
        """Per joint, the name of the limit that set the lower and the upper bound ("" if none)."""
        lb_src, ub_src, _ = self._provenance()
        names = [name for name, _ in self.box_names]
        return [names[j] if j >= 0 else "" for j in lb_src], [names[j] if j >= 0 else "" for j in ub_src]

    def relaxed(self) -> tuple[str, ...]:
        """Names of the boxes that contradicted higher-ranked ones, in rank order."""
        _, _, rel = self._provenance()
        return tuple(self.box_names[j][0] for j in self.order.tolist() if rel[j])

    def active(
        self, qdot: Array, joint_names: tuple[str, ...] | list[str], tol: float
    ) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Names of the bounds that hold with equality at qdot (e.g.
        "joint_velocity:joint3:upper", then the rows of G), and, when any does, the names of the
        relaxed boxes (a relaxed box always leaves one active); one kernel,
        :func:`qpkin.limits.kernels.active_bounds`."""
        n, k = self.n, self.boxes.shape[0]
        low, high = np.empty(n, dtype=np.intp), np.empty(n, dtype=np.intp)
        rows = np.zeros(self.n_rows, dtype=np.bool_)
        relaxed = np.zeros(k, dtype=np.bool_)
        if not kernels.active_bounds(qdot, self.lb, self.ub, self.G_tick, self.h_tick, self.boxes,
                                     self.order, tol, low, high, rows, relaxed):
            return (), ()
        box = [name for name, _ in self.box_names] + [""]  # index −1: no box set it
        lo, hi = low.tolist(), high.tolist()
        out = [f"{box[j]}:{joint_names[i]}:lower" for i, j in enumerate(lo) if j != -2]
        out += [f"{box[j]}:{joint_names[i]}:upper" for i, j in enumerate(hi) if j != -2]
        if self.n_rows:
            names = self.row_names()
            out += list(dict.fromkeys(names[r] for r in np.flatnonzero(rows).tolist()))
        rel = relaxed.tolist()
        return tuple(out), tuple(self.box_names[j][0] for j in self.order.tolist() if rel[j])

    def bounds(self) -> Bounds:
        """The :class:`Bounds` value of this tick (copies; boxes in rank order)."""
        boxes = tuple(
            Box(self.box_names[j][0], self.boxes[j, 0].copy(), self.boxes[j, 1].copy(),
                self.box_names[j][1])
            for j in self.order.tolist()
        )  # fmt: skip
        return Bounds(self.lb.copy(), self.ub.copy(), self.G_tick.copy(), self.h_tick.copy(), boxes,
                      self.row_names())


_BOXES, _ROWS, _GENERIC = 1, 2, 4


def combine(limits: tuple[Limit, ...], state: TickState) -> Bounds:
    """One box and one inequality block from every (bound) limit at ``state`` (module docstring):
    a :class:`LimitSet` written once and read as a :class:`Bounds`."""
    out = LimitSet(tuple(limits), state.robot.n)
    out.write(state.robot, state.q, state.q_base, state.qdot_prev, state.dt)
    return out.bounds()
