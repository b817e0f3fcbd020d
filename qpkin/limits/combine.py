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

    def sources(self) -> tuple[list[str], list[str]]:
        """Per joint, the name of the limit that set the lower and the upper bound."""
        n = self.lb.shape[0]
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        lb_src, ub_src = [""] * n, [""] * n
        for box in self.boxes:
            new_lb, new_ub = np.clip(box.lb, lb, ub), np.clip(box.ub, lb, ub)
            for i in np.flatnonzero(new_lb > lb):
                lb_src[i] = box.name
            for i in np.flatnonzero(new_ub < ub):
                ub_src[i] = box.name
            lb, ub = new_lb, new_ub
        return lb_src, ub_src

    def relaxed(self) -> tuple[str, ...]:
        """Names of the boxes that contradicted higher-ranked ones and were clipped into them."""
        n = self.lb.shape[0]
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        out: list[str] = []
        for box in self.boxes:
            if bool(np.any(box.lb > ub)) or bool(np.any(box.ub < lb)):
                out.append(box.name)
            lb, ub = np.clip(box.lb, lb, ub), np.clip(box.ub, lb, ub)
        return tuple(out)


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
        lb, ub = boxes[0].lb, boxes[0].ub
        for box in boxes[1:]:
            # clip(new, lb, ub) for both sides; the higher-ranked box always wins.
            lb, ub = np.minimum(np.maximum(box.lb, lb), ub), np.minimum(np.maximum(box.ub, lb), ub)
    else:
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    if ineqs:
        G = np.vstack([i.G for i in ineqs])
        h = np.concatenate([i.h for i in ineqs])
        names = tuple(r for i in ineqs for r in i.row_names)
    else:
        G, h, names = np.zeros((0, n)), np.zeros(0), ()
    return Bounds(lb, ub, G, h, tuple(boxes), names)
