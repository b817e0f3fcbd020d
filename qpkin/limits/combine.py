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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .base import Array, Box, Inequalities, Limit, TickState


@dataclass(frozen=True)
class Bounds:
    """The combined limits of one tick.

    ``lb ≤ θ̇ ≤ ub``, ``G θ̇ ≤ h``. ``lb_source``/``ub_source`` give, per joint, the name of the
    limit that set each side; ``relaxed`` names the limits that had to give way this tick.
    """

    lb: Array
    ub: Array
    G: Array
    h: Array
    lb_source: tuple[str, ...]
    ub_source: tuple[str, ...]
    ineq_names: tuple[str, ...]
    relaxed: tuple[str, ...]


def combine(limits: tuple[Limit, ...], state: TickState) -> Bounds:
    """One box and one inequality block from every limit at ``state`` (see module docstring)."""
    n = state.robot.n
    boxes: list[Box] = []
    ineqs: list[Inequalities] = []
    for limit in limits:
        for c in limit.constraints(state):
            (boxes if isinstance(c, Box) else ineqs).append(c)
    boxes.sort(key=lambda b: b.rank)
    lb = np.full(n, -np.inf)
    ub = np.full(n, np.inf)
    lb_src: NDArray[np.object_] = np.full(n, "", dtype=object)
    ub_src: NDArray[np.object_] = np.full(n, "", dtype=object)
    relaxed: list[str] = []
    for box in boxes:
        new_lb = np.clip(box.lb, lb, ub)
        new_ub = np.clip(box.ub, lb, ub)
        if np.any(box.lb > ub) or np.any(box.ub < lb):
            relaxed.append(box.name)
        tighter_lb = new_lb > lb
        tighter_ub = new_ub < ub
        lb_src[tighter_lb] = box.name
        ub_src[tighter_ub] = box.name
        lb, ub = new_lb, new_ub
    if ineqs:
        G = np.vstack([i.G for i in ineqs])
        h = np.concatenate([i.h for i in ineqs])
        names = tuple(r for i in ineqs for r in i.row_names)
    else:
        G, h, names = np.zeros((0, n)), np.zeros(0), ()
    return Bounds(lb, ub, G, h, tuple(lb_src), tuple(ub_src), names, tuple(relaxed))
