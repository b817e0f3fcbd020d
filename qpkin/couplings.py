"""Joint couplings: dependent (follower) joints that move with a leader joint.

A URDF ``<mimic joint="L" multiplier="a1" offset="a0"/>`` on joint F and an MJCF
``<equality><joint joint1="F" joint2="L" polycoef="a0 a1 a2 a3 a4"/>`` both say (MuJoCo reads
the mimic tag as that equality)

    q_F − q_F⁰ = a0 + a1 (q_L − q_L⁰) + a2 (q_L − q_L⁰)² + a3 (q_L − q_L⁰)³ + a4 (q_L − q_L⁰)⁴,

with q⁰ the joints' reference positions (MuJoCo ``qpos0``; 0 for URDF). Without a leader
(MJCF ``joint2`` omitted) the follower is held at q_F⁰ + a0.

qpkin eliminates the follower: it is not a controlled joint. Forward kinematics sets it from
its leader, and by the chain rule the leader's Jacobian column absorbs the follower's,

    J_L ← J_L + (dq_F/dq_L) J_F,     dq_F/dq_L = a1 + 2 a2 Δ + 3 a3 Δ² + 4 a4 Δ³,  Δ = q_L − q_L⁰,

so every task sees the follower follow its leader exactly. Followers of followers are folded
from the last follower back to the first leader (reverse topological order).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInput

Array = NDArray[np.float64]
_ONE_DOF_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


@dataclass(frozen=True)
class Coupling:
    """One follower joint and the polynomial that drives it from its leader (see module doc).

    ``leader`` is None for a follower held at ``follower_ref + polycoef[0]``. ``*_ref`` are the
    reference positions q⁰ (rad or m); ``*_qpos``/``*_dof`` the MuJoCo addresses (−1: none).
    """

    follower: str
    leader: str | None
    polycoef: tuple[float, float, float, float, float]
    follower_ref: float
    leader_ref: float
    follower_qpos: int
    follower_dof: int
    leader_qpos: int
    leader_dof: int

    @property
    def linear(self) -> bool:
        """True when a2 = a3 = a4 = 0: q_F = q_F⁰ + a0 + a1 (q_L − q_L⁰)."""
        return not any(self.polycoef[2:])

    def position(self, q_leader: float) -> float:
        """q_F for the leader at ``q_leader`` (module doc formula)."""
        d = q_leader - self.leader_ref
        a = self.polycoef
        return self.follower_ref + a[0] + d * (a[1] + d * (a[2] + d * (a[3] + d * a[4])))

    def slope(self, q_leader: float) -> float:
        """dq_F/dq_L at ``q_leader``."""
        d = q_leader - self.leader_ref
        a = self.polycoef
        return a[1] + d * (2.0 * a[2] + d * (3.0 * a[3] + d * 4.0 * a[4]))

    def curvature(self, q_leader: float) -> float:
        """d²q_F/dq_L² at ``q_leader``."""
        d = q_leader - self.leader_ref
        a = self.polycoef
        return 2.0 * a[2] + d * (6.0 * a[3] + d * 12.0 * a[4])

    def describe(self) -> str:
        """The law in words, for ``qpkin robots --inspect``.

        Linear: ``F = a1·L + c`` with c = q_F⁰ + a0 − a1 q_L⁰; else the polynomial in Δ.
        """
        a = self.polycoef
        if self.leader is None:
            return f"{self.follower} held at {self.follower_ref + a[0]:.6g}"
        if self.linear:
            c = self.follower_ref + a[0] - a[1] * self.leader_ref
            return f"{self.follower} = {a[1]:.6g}·{self.leader} {'-' if c < 0 else '+'} {abs(c):.6g}"
        terms = [f"{a[1]:.6g}·Δ"] + [f"{c:.6g}·Δ^{k}" for k, c in enumerate(a[2:], start=2) if c]
        base = self.follower_ref + a[0]
        return (
            f"{self.follower} = {base:.6g} + {' + '.join(terms)}, Δ = {self.leader} − {self.leader_ref:.6g}"
        )


def read_couplings(model: mujoco.MjModel) -> tuple[Coupling, ...]:
    """The active joint equalities of ``model`` as couplings, in topological order.

    A leader comes before its followers. Raises InvalidInput for a joint that follows two
    leaders, a cycle, or a coupling of a joint that is not a hinge or slide.
    """
    by_follower: dict[str, Coupling] = {}
    for e in range(model.neq):
        if int(model.eq_type[e]) != int(mujoco.mjtEq.mjEQ_JOINT) or not bool(model.eq_active0[e]):
            continue
        f, lead = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
        for j in (f, lead):
            if j >= 0 and int(model.jnt_type[j]) not in _ONE_DOF_JOINTS:
                raise InvalidInput(
                    "couplings", f"joint {model.joint(j).name!r} is coupled but is not a hinge or slide joint"
                )
        fname = model.joint(f).name
        if fname in by_follower:
            raise InvalidInput("couplings", f"joint {fname!r} follows two leaders")
        coef = tuple(float(c) for c in model.eq_data[e][:5])
        by_follower[fname] = Coupling(
            follower=fname,
            leader=model.joint(lead).name if lead >= 0 else None,
            polycoef=(coef[0], coef[1], coef[2], coef[3], coef[4]),
            follower_ref=float(model.qpos0[model.jnt_qposadr[f]]),
            leader_ref=float(model.qpos0[model.jnt_qposadr[lead]]) if lead >= 0 else 0.0,
            follower_qpos=int(model.jnt_qposadr[f]),
            follower_dof=int(model.jnt_dofadr[f]),
            leader_qpos=int(model.jnt_qposadr[lead]) if lead >= 0 else -1,
            leader_dof=int(model.jnt_dofadr[lead]) if lead >= 0 else -1,
        )
    ordered: list[Coupling] = []
    state: dict[str, int] = {}  # 1: visiting, 2: done

    def visit(c: Coupling, path: tuple[str, ...]) -> None:
        if state.get(c.follower) == 2:
            return
        if state.get(c.follower) == 1:
            raise InvalidInput("couplings", f"coupling cycle: {' -> '.join((*path, c.follower))}")
        state[c.follower] = 1
        if c.leader is not None and c.leader in by_follower:
            visit(by_follower[c.leader], (*path, c.follower))
        state[c.follower] = 2
        ordered.append(c)

    for c in by_follower.values():
        visit(c, ())
    return tuple(ordered)


class CouplingState:
    """The couplings of a robot, applied to MuJoCo's ``qpos`` and folded into Jacobians."""

    def __init__(self, couplings: Sequence[Coupling]) -> None:
        self.couplings = tuple(couplings)
        self.slopes: Array = np.zeros(len(self.couplings))

    def __bool__(self) -> bool:
        return bool(self.couplings)

    def apply(self, qpos: Array) -> None:
        """Set every follower in ``qpos`` from its leader (in order) and record dq_F/dq_L."""
        for k, c in enumerate(self.couplings):
            x = float(qpos[c.leader_qpos]) if c.leader_qpos >= 0 else c.leader_ref
            qpos[c.follower_qpos] = c.position(x)
            self.slopes[k] = c.slope(x) if c.leader_qpos >= 0 else 0.0

    def groups(self, qpos: Array, dof_index: Sequence[int]) -> list[list[tuple[int, float, float]]]:
        """Per controlled joint k, the model dofs it drives: (dof, dq_dof/dθ_k, d²q_dof/dθ_k²).

        The joint itself is (dof_k, 1, 0); a follower F of a dof with (s, c) in group k adds
        (dof_F, p′ s, p″ s² + p′ c) by the chain rule (p the coupling polynomial at its leader).
        """
        where = {int(d): k for k, d in enumerate(dof_index)}
        out: list[list[tuple[int, float, float]]] = [[(int(d), 1.0, 0.0)] for d in dof_index]
        entry: dict[int, tuple[int, float, float]] = {int(d): (k, 1.0, 0.0) for d, k in where.items()}
        for c in self.couplings:
            if c.leader_dof < 0 or c.leader_dof not in entry:
                continue
            k, s, cv = entry[c.leader_dof]
            x = float(qpos[c.leader_qpos])
            p1, p2 = c.slope(x), c.curvature(x)
            item = (k, p1 * s, p2 * s * s + p1 * cv)
            entry[c.follower_dof] = item
            out[k].append((c.follower_dof, item[1], item[2]))
        return out

    def fold(self, J: Array) -> None:
        """J_L += (dq_F/dq_L) J_F for every coupling, last follower first, in place (6×nv)."""
        for k in range(len(self.couplings) - 1, -1, -1):
            c = self.couplings[k]
            if c.leader_dof >= 0:
                J[:, c.leader_dof] += self.slopes[k] * J[:, c.follower_dof]
