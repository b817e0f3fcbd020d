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

from .. import kernels
from .base import Array, Box, Inequalities, Limit, TickState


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

        Replays the rank-ordered combination (:func:`qpkin.kernels.box_provenance`).
        """
        lb_src, ub_src, _ = self._provenance()
        names = [b.name for b in self.boxes]
        return [names[j] if j >= 0 else "" for j in lb_src], [names[j] if j >= 0 else "" for j in ub_src]

    def relaxed(self) -> tuple[str, ...]:
        """Names of the boxes that contradicted higher-ranked ones and were clipped into them."""
        _, _, relaxed = self._provenance()
        return tuple(b.name for b, r in zip(self.boxes, relaxed, strict=True) if r)


def combine(limits: tuple[Limit, ...], state: TickState) -> Bounds:
    """One box and one inequality block from every limit at ``state`` (see module docstring)."""
    n = state.robot.n
    boxes: list[Box] = []
    ineqs: list[Inequalities] = []
    for limit in limits:
        for c in limit.constraints(state):
            if isinstance(c, Box):
                boxes.append(c)
            else:
                ineqs.append(c)
    boxes.sort(key=lambda b: b.rank)
    if boxes:
        # clip(new, lb, ub) for both sides in rank order; the higher-ranked box always wins.
        stacked = np.array([(b.lb, b.ub) for b in boxes], dtype=np.float64).reshape(len(boxes), 2, n)
        lb, ub = np.empty(n), np.empty(n)
        kernels.combine_boxes(stacked, np.arange(len(boxes)), lb, ub)
    else:
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    if ineqs:
        G = np.vstack([i.G for i in ineqs])
        h = np.concatenate([i.h for i in ineqs])
        names = tuple(r for i in ineqs for r in i.row_names)
    else:
        G, h, names = np.zeros((0, n)), np.zeros(0), ()
    return Bounds(lb, ub, G, h, tuple(boxes), names)
