"""The compiled kernels and the one tick path compute what the numpy code did.

The kernels: qpkin.linalg, qpkin.se3_kernels, qpkin.tasks.kernels, qpkin.limits.kernels.

Three layers:

1. each kernel against the numpy / LAPACK / qpkin.se3 formula it replaced, at seeded random
   inputs (tolerances in ``TOL``);
2. the controller's tick against a frozen copy of the pre-optimisation tick (``_reference_step``
   below: se3 + numpy + LAPACK ``dposv``, the backend when the unconstrained minimiser is
   infeasible), on the same inputs, over a few thousand ticks of the panda circle with limits
   active and not, body and space error, world and body feedforward, masks and both integration
   modes;
3. the controller's one assembly path against the strict hierarchy solved independently
   (equality form, quadprog) from the public value types (``Task.rows``, ``combine``), and
   against the damped least-squares law, over every supported combination of task kinds,
   limit sets and levels.

Plus: ``import qpkin`` imports no numba, and the kernels run as plain Python (QPKIN_NO_NUMBA=1)
with the same results.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from numpy.typing import NDArray
from scipy.linalg import lapack
from scipy.spatial.transform import Rotation

import qpkin
from qpkin import limits, linalg, se3, se3_kernels, tasks
from qpkin.controller import RESIDUAL_MEMORY
from qpkin.limits import TickState, combine
from qpkin.limits import kernels as limit_kernels
from qpkin.qp import ACTIVE_TOL, QP
from qpkin.solvers import make
from qpkin.tasks import kernels as task_kernels

Array = NDArray[np.float64]

#: Tolerances (absolute, in the unit of the compared quantity) of each comparison.
TOL = {
    "se3_log": 1e-13,  # rad, m: one closed form, summed in another order
    "rows": 1e-13,  # task rows e, A, b (m, rad, m/s)
    "boxes": 1e-12,  # rad/s (the position boxes divide by Δt = 2 ms)
    "normal_equations": 1e-13,
    "solve": 1e-12,  # θ̇ of an unconstrained solve (rad/s)
    "command": 1e-12,  # the bar of the optimisation: θ̇ (rad/s), q_next (rad), errors
}


def qdot_tol(H: Array, qdot: Array) -> float:
    """Tolerance on θ̇ against the reference: 1e-12, or what one ulp of H can move θ̇ by.

    θ̇ = −H⁻¹g moves by up to κ(H)·ε·‖θ̇‖ when H changes by one rounding (ε = 2.2e-16). With the
    posture weight 1e-2 entering H squared, κ(H) ≈ 3e4 on the panda circle, so that floor is
    ≈ 3e-12: a different summation order in H (BLAS vs the kernel) alone moves the *exact*
    minimiser by up to 1e-12 (measured, 40-digit solves). Both implementations are within 8e-13
    of the exact minimiser of their own H, g.
    """
    eps = np.finfo(np.float64).eps
    return max(TOL["command"], eps * float(np.linalg.cond(H)) * max(1.0, float(np.abs(qdot).max())))


# =============================================================================== helpers
def _random_pose(rng: np.random.Generator, angle: float | None = None) -> Array:
    T = np.eye(4)
    if angle is None:
        T[:3, :3] = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    else:
        axis = rng.normal(size=3)
        T[:3, :3] = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return T


def _random_q(robot: qpkin.Robot, rng: np.random.Generator, margin: float = 0.1) -> Array:
    lo = np.where(np.isfinite(robot.q_min), robot.q_min + margin, -np.pi)
    hi = np.where(np.isfinite(robot.q_max), robot.q_max - margin, np.pi)
    return rng.uniform(lo, hi)


# =============================================================================== 1. kernels
@pytest.mark.parametrize("angle", [None, 0.0, 1e-9, 1e-4, 0.2, 0.25, 0.3, 2.0, np.pi - 1e-6, np.pi])
def test_se3_log_matches_qpkin_se3(angle: float | None) -> None:
    rng = np.random.default_rng(1)
    out = np.empty(6)
    for _ in range(200):
        T = _random_pose(rng, angle)
        se3_kernels.se3_log(T, out)
        ref = se3.log(T)
        if angle is not None and angle == np.pi:
            # ω and −ω are both logarithms at θ = π: compare the exponentials instead
            np.testing.assert_allclose(se3.exp(out), T, atol=1e-9)
            continue
        np.testing.assert_allclose(out, ref, rtol=0, atol=TOL["se3_log"])


def _old_spatial_twist(Td: Array, V: Array, body: bool) -> Array:
    if body:
        return se3.adjoint_apply(Td, V)
    vx, vy, vz, wx, wy, wz = V.tolist()
    px, py, pz = Td[:3, 3].tolist()
    return np.array((vx - (wy * pz - wz * py), vy - (wz * px - wx * pz), vz - (wx * py - wy * px),
                     wx, wy, wz))  # fmt: skip


def _old_frame_ejf(robot: qpkin.Robot, fid: tuple[int, int], Td: Array, V: Array,
                   twist_body: bool, error_body: bool) -> tuple[Array, Array, Array]:
    """The pre-optimisation FrameTask.error_jacobian_feedforward (se3 + numpy)."""
    T = robot.pose(fid)
    Jwa = robot.jac_world_aligned(fid)
    T_inv = se3.inv(T)
    e_b = se3.log(T_inv @ Td)
    moving = bool(V.any())
    Vs = _old_spatial_twist(Td, V, twist_body) if moving else np.zeros(6)
    if error_body:
        n = Jwa.shape[1]
        J = np.matmul(T_inv[:3, :3], Jwa.reshape(2, 3, n)).reshape(6, n)
        return e_b, J, se3.adjoint_apply(T_inv, Vs)
    Js = Jwa.copy()
    Js[:3] += se3.hat(T[:3, 3]) @ Js[3:]
    return se3.adjoint_apply(T, e_b), Js, Vs


@pytest.mark.parametrize("robot_name", ["panda", "ur5e", "planar3r"])
def test_frame_kernel_matches_the_se3_formulas(robot_name: str) -> None:
    robot = qpkin.Robot.builtin(robot_name)
    rng = np.random.default_rng(2)
    fid = robot.frame_id("tcp")
    n = robot.n
    for k in range(300):
        q = _random_q(robot, rng)
        robot.update(q)
        Td = robot.pose(fid) @ se3.exp(rng.normal(scale=[0.1] * 3 + [1.0] * 3))
        V = rng.normal(size=6) if k % 3 else np.zeros(6)
        for twist_body, error_body in itertools.product((False, True), repeat=2):
            e, J, ff = np.empty(6), np.empty((6, n)), np.empty(6)
            xpos, xmat, i = robot.frame_arrays(fid)
            task_kernels.frame_error_jacobian_ff(xpos, xmat, i, robot.jac_world_aligned_model(fid),
                                            robot.dof_index, Td, V, twist_body, error_body,
                                            e, J, ff)
            e0, J0, ff0 = _old_frame_ejf(robot, fid, Td, V, twist_body, error_body)
            np.testing.assert_allclose(e, e0, rtol=0, atol=TOL["rows"])
            np.testing.assert_allclose(J, J0, rtol=0, atol=TOL["rows"])
            np.testing.assert_allclose(ff, ff0, rtol=0, atol=TOL["rows"])
            np.testing.assert_allclose(
                (out := np.empty(6), se3_kernels.spatial_twist(Td, V, twist_body, out))[0],
                _old_spatial_twist(Td, V, twist_body), rtol=0, atol=TOL["rows"])


def test_task_law_is_the_masked_weighted_numpy_law() -> None:
    rng = np.random.default_rng(3)
    for _ in range(100):
        d, n = int(rng.integers(1, 8)), int(rng.integers(1, 9))
        e, J, ff = rng.normal(size=d), rng.normal(size=(d, n)), rng.normal(size=d)
        gain, weight = rng.uniform(0, 30, d), rng.uniform(0, 2, d)
        mask = rng.random(d) < 0.7
        mask[rng.integers(d)] = True
        idx = np.flatnonzero(mask)
        m = idx.size
        A, b, Aw, bw = np.empty((m, n)), np.empty(m), np.empty((m, n)), np.empty(m)
        task_kernels.task_law(e, J, ff, gain, weight, idx, A, b, Aw, bw)
        b0 = (ff + gain * e)[idx]
        np.testing.assert_array_equal(A, J[idx])
        np.testing.assert_array_equal(b, b0)  # same operations, same order: bit-identical
        np.testing.assert_array_equal(Aw, weight[idx][:, None] * J[idx])
        np.testing.assert_array_equal(bw, weight[idx] * b0)


def test_residual_norm_matches_numpy() -> None:
    rng = np.random.default_rng(11)
    for _ in range(100):
        m, n = int(rng.integers(1, 8)), int(rng.integers(1, 9))
        Aw, bw, x = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
        r, b = task_kernels.residual_norm(Aw, bw, x)
        assert r == pytest.approx(float(np.linalg.norm(Aw @ x - bw)), rel=1e-14, abs=1e-15)
        assert b == pytest.approx(float(np.linalg.norm(bw)), rel=1e-14, abs=1e-15)


def _old_position_boxes(lim: limits.JointPositionLimit, q_base: Array, dt: float
                        ) -> tuple[Array, Array, Array, Array]:
    """JointPositionLimit.constraints written in numpy (the module docstring's formulas)."""
    n = q_base.shape[0]
    sign = np.concatenate((np.ones(n), -np.ones(n)))
    hi_lo = np.concatenate((lim._q_max, -lim._q_min))
    d = hi_lo - sign * np.concatenate((q_base, q_base))
    hard = d / dt
    if lim.a_brake is not None:
        brake = np.concatenate((lim.a_brake, lim.a_brake))
        adt = brake * dt
        hard = np.minimum(hard, -adt + np.sqrt(adt * adt + 2.0 * brake * np.maximum(d, 0.0)))
    x = d - lim.margin
    damp = (lim.gain / dt) * x
    if lim.a_brake is not None and lim.braking_damper:  # sign(x) min(γ|x|/Δt, braking(|x|))
        adt = brake * dt
        cap = -adt + np.sqrt(adt * adt + 2.0 * brake * np.abs(x))
        damp = np.sign(x) * np.minimum(np.abs(damp), cap)
    hard_ub, hard_lb = hard[:n], -hard[n:]
    damp_ub, damp_lb = damp[:n], -damp[n:]
    return hard_lb, np.maximum(hard_ub, hard_lb), damp_lb, np.maximum(damp_ub, damp_lb)


@pytest.mark.parametrize("accel", [False, True])
@pytest.mark.parametrize("braking_damper", [True, False])
@pytest.mark.parametrize("margin,gain", [(0.0, 0.5), (0.1, 1.0), (0.05, 0.2)])
def test_position_boxes_match_numpy(accel: bool, braking_damper: bool, margin: float,
                                    gain: float) -> None:
    robot = qpkin.Robot.builtin("panda")
    rng = np.random.default_rng(4)
    lim = limits.JointPositionLimit(margin=margin, gain=gain, braking_damper=braking_damper)
    sib: tuple[limits.Limit, ...] = (lim,)
    if accel:
        sib = (lim, limits.JointAccelerationLimit(rng.uniform(5, 30, robot.n)))
    lim.bind(robot, sib)
    out = np.empty((2, 2, robot.n))
    for _ in range(300):
        # inside, in the margin band, and outside the range
        q = rng.uniform(robot.q_min - 0.2, robot.q_max + 0.2)
        dt = float(rng.choice([0.001, 0.002, 0.01]))
        lim.write_boxes(q, np.zeros(robot.n), dt, out)
        old = _old_position_boxes(lim, q, dt)
        for got, want in zip((out[0, 0], out[0, 1], out[1, 0], out[1, 1]), old, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-15, atol=TOL["boxes"])


def test_braking_speed_broadcasts_like_numpy() -> None:
    d = np.linspace(-1.0, 2.0, 12).reshape(3, 4)
    a = np.array([1.0, 5.0, 10.0, 20.0])
    adt = a * 0.002
    want = -adt + np.sqrt(adt * adt + 2.0 * a * np.maximum(d, 0.0))
    np.testing.assert_allclose(limits.braking_speed(d, a, 0.002), want, rtol=1e-15, atol=0)


def test_combine_boxes_matches_the_rank_ordered_clip() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        k, n = int(rng.integers(1, 6)), 7
        lo = rng.normal(size=(k, n))
        boxes = np.stack((lo, lo + rng.normal(size=(k, n))), axis=1)  # some have ub < lb
        order = rng.permutation(k).astype(np.intp)
        lb, ub = np.empty(n), np.empty(n)
        limit_kernels.combine_boxes(boxes, order, lb, ub)
        l0, u0 = boxes[order[0], 0], boxes[order[0], 1]
        for j in order[1:]:
            l0, u0 = (np.minimum(np.maximum(boxes[j, 0], l0), u0),
                      np.minimum(np.maximum(boxes[j, 1], l0), u0))
        np.testing.assert_array_equal(lb, l0)
        np.testing.assert_array_equal(ub, u0)


def _old_sources_relaxed(boxes: list[Any]) -> tuple[list[str], list[str], tuple[str, ...]]:
    """The pre-optimisation Bounds.sources() and Bounds.relaxed() (numpy)."""
    n = boxes[0].lb.shape[0]
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    lb_src, ub_src, relaxed = [""] * n, [""] * n, []
    for box in boxes:
        if bool(np.any(box.lb > ub)) or bool(np.any(box.ub < lb)):
            relaxed.append(box.name)
        new_lb, new_ub = np.clip(box.lb, lb, ub), np.clip(box.ub, lb, ub)
        for i in np.flatnonzero(new_lb > lb):
            lb_src[i] = box.name
        for i in np.flatnonzero(new_ub < ub):
            ub_src[i] = box.name
        lb, ub = new_lb, new_ub
    return lb_src, ub_src, tuple(relaxed)


def test_box_provenance_matches_the_numpy_sources_and_relaxed() -> None:
    from qpkin.limits import Bounds, Box

    rng = np.random.default_rng(9)
    for _ in range(300):
        k, n = int(rng.integers(1, 6)), 7
        boxes = []
        for j in range(k):
            lo = rng.normal(size=n)
            hi = lo + rng.normal(size=n)  # some contradict the boxes above them
            if rng.random() < 0.3:
                lo[rng.random(n) < 0.5] = -np.inf
            boxes.append(Box(f"b{j}", lo, np.maximum(hi, lo), j))
        lb, ub = np.empty(n), np.empty(n)
        limit_kernels.combine_boxes(np.array([(b.lb, b.ub) for b in boxes]), np.arange(k), lb, ub)
        bounds = Bounds(lb, ub, np.zeros((0, n)), np.zeros(0), tuple(boxes), ())
        lb_src, ub_src, relaxed = _old_sources_relaxed(boxes)
        assert bounds.sources() == (lb_src, ub_src)
        assert bounds.relaxed() == relaxed


def test_primal_residual_matches_numpy() -> None:
    rng = np.random.default_rng(10)
    for _ in range(200):
        n, m, p = 5, int(rng.integers(0, 4)), int(rng.integers(0, 3))
        qp = QP(H=np.eye(n), g=np.zeros(n), lb=rng.normal(size=n) - 1, ub=rng.normal(size=n) + 1,
                G=rng.normal(size=(m, n)) if m else np.zeros((0, 0)), h=rng.normal(size=m),
                C=rng.normal(size=(p, n)) if p else np.zeros((0, 0)), d=rng.normal(size=p))
        x = rng.normal(size=n)
        want = max(0.0, float(np.max(qp.lb - x)), float(np.max(x - qp.ub)))
        if m:
            want = max(want, float(np.max(qp.G @ x - qp.h)))
        if p:
            want = max(want, float(np.max(np.abs(qp.C @ x - qp.d))))
        assert abs(qp.primal_residual(x) - want) <= 1e-14
    assert qp.primal_residual(np.full(n, np.nan)) == np.inf


def test_normal_equations_and_unconstrained_solve_match_numpy_and_lapack() -> None:
    rng = np.random.default_rng(6)
    for _ in range(300):
        m, n = int(rng.integers(1, 15)), int(rng.integers(1, 9))
        Aw, bw = rng.normal(size=(m, n)), rng.normal(size=m)
        lam = float(rng.choice([0.0, 1e-6, 1e-2]))
        H, g = np.empty((n, n)), np.empty(n)
        linalg.normal_equations(Aw, bw, lam, H, g)
        np.testing.assert_allclose(H, Aw.T @ Aw + lam * np.eye(n), rtol=0, atol=TOL["normal_equations"])
        np.testing.assert_allclose(g, -(Aw.T @ bw), rtol=0, atol=TOL["normal_equations"])
        _, x0, info = lapack.dposv(H, -g)
        if np.linalg.cond(Aw.T @ Aw + lam * np.eye(n)) > 1e10:
            continue  # singular normal equations (no damping, m < n): no unique minimiser
        x, L = np.empty(n), np.empty((n, n))
        box = rng.uniform(0.1, 3.0)
        lb, ub = np.full(n, -box), np.full(n, box)
        G = rng.normal(size=(2, n))
        h = rng.uniform(0.0, 2.0, 2)
        ok = linalg.solve_qp(H, g, lb, ub, G, h, L, x, 0) == 0  # 0 iterations: the minimiser alone
        if info != 0:
            assert not ok
            continue
        feasible = bool(np.all(x0 >= lb) and np.all(x0 <= ub) and np.all(G @ x0 <= h))
        if abs(np.abs(x0).max() - box) > 1e-9 and np.all(np.abs(G @ x0 - h) > 1e-9):
            assert ok == feasible
        if ok:
            scale = max(1.0, float(np.abs(x0).max())) * np.linalg.cond(H)
            np.testing.assert_allclose(x, x0, rtol=0, atol=1e-15 * scale)


def test_near_singularity_test_matches_lapack() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        m, n = int(rng.integers(1, 8)), int(rng.integers(1, 8))
        A = rng.normal(size=(m, n)) * rng.uniform(0.0, 1.0)
        s = float(rng.uniform(0.0, 1.0))
        M = A @ A.T if m <= n else A.T @ A
        if abs(np.linalg.svd(A, compute_uv=False).min() - s) < 1e-9:
            continue  # on the threshold: either answer is right
        want = lapack.dpotrf(M - s * s * np.eye(M.shape[0]))[1] != 0
        assert linalg.not_positive_definite_shifted(A, s * s) == want


@pytest.mark.parametrize(
    "value,field,message",
    [
        (np.eye(4), "", ""),
        (np.diag([1.0, 1.0, 1.0, 2.0]), "T", "last row"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "T rotation", "orthonormal"),
        (np.full((4, 4), np.nan), "T", "NaN"),
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "", ""),
    ],
)
def test_pose_validation_keeps_its_messages(value: Any, field: str, message: str) -> None:
    from qpkin.validation import pose

    if not message:
        np.testing.assert_array_equal(pose(value, "T"), np.eye(4))
        return
    with pytest.raises(qpkin.InvalidInput) as err:
        pose(value, "T")
    assert err.value.field == field and message in str(err.value)


# =============================================================================== 2. reference tick
@dataclass
class _Ref:
    """A frozen copy of the pre-optimisation tick (numpy, se3, LAPACK), for one controller."""

    ctrl: qpkin.Controller
    solver: Any
    #: ‖w ⊙ (A θ̇ − b)‖ of each task at the previous tick (residual damping, qpkin.tasks.base)
    residual: dict[str, float] = field(default_factory=dict)

    def rows(self, robot: qpkin.Robot, q: Array) -> list[tuple[str, int, Array, Array, Array, Array]]:
        out = []
        for t in self.ctrl.tasks.values():
            if isinstance(t, tasks.FrameTask):
                assert t.target_pose is not None
                e, J, ff = _old_frame_ejf(robot, t._fid, t.target_pose, t.target_twist,
                                          t.twist_frame == "body", t.error_frame == "body")
            elif isinstance(t, tasks.PostureTask):
                assert t.target_q is not None and t.target_qdot is not None
                e, J, ff = t.target_q - q[t.joint_index], np.eye(robot.n)[t.joint_index], t.target_qdot
            else:  # pragma: no cover - the reference scenarios use these two only
                raise TypeError(type(t))
            b = ff + t.gain * e
            idx = t._rows_idx
            out.append((t.name, t.priority, J[idx], b[idx], t.weight[idx], e))
        return out

    def bounds(self, q_base: Array, qdot_prev: Array, dt: float) -> tuple[Array, Array, list[Any]]:
        boxes: list[tuple[str, Array, Array, int]] = []
        for lim in self.ctrl.limits:
            if isinstance(lim, limits.JointPositionLimit):
                hl, hu, dl, du = _old_position_boxes(lim, q_base, dt)
                boxes += [(lim.name, hl, hu, 1), (lim.name + "_damper", dl, du, 3)]
            elif isinstance(lim, limits.JointVelocityLimit):
                boxes.append((lim.name, -lim.v_max, lim.v_max, 0))
            elif isinstance(lim, limits.JointAccelerationLimit):
                step = lim.a_max * dt
                boxes.append((lim.name, qdot_prev - step, qdot_prev + step, 2))
        boxes.sort(key=lambda b: b[3])
        n = q_base.shape[0]
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        if boxes:
            lb, ub = boxes[0][1], boxes[0][2]
            for _, bl, bu, _ in boxes[1:]:
                lb, ub = np.minimum(np.maximum(bl, lb), ub), np.minimum(np.maximum(bu, lb), ub)
        return lb, ub, boxes

    def step(self, q: Array, qdot_prev: Array, q_ref: Array | None) -> dict[str, Any]:
        ctrl, robot = self.ctrl, self.ctrl.robot
        robot.update(q)
        q_base = q if ctrl.integrate_from == "measured" or q_ref is None else q_ref
        rows = self.rows(robot, q)
        lb, ub, boxes = self.bounds(q_base, qdot_prev, ctrl.dt)
        A = np.vstack([r[2] for r in rows])
        b = np.concatenate([r[3] for r in rows])
        w = np.concatenate([r[4] for r in rows])
        Aw, bw = w[:, None] * A, w * b
        lam = ctrl.damping + sum(2.0 * ctrl.dt * ctrl.tasks[r[0]].residual_damping
                                 * self.residual.get(r[0], 0.0) for r in rows)
        H = Aw.T @ Aw + lam * np.eye(robot.n)
        g = -(Aw.T @ bw)
        _, x, info = lapack.dposv(H, -g)
        if info != 0 or (x < lb).any() or (x > ub).any() or not math.isfinite(float(x @ x)):
            sol = self.solver.solve(QP(H=H, g=g, lb=lb, ub=ub))
            assert sol.ok and QP(H=H, g=g, lb=lb, ub=ub).primal_residual(sol.x) <= 1e-6
            x = sol.x
        qdot = np.minimum(np.maximum(x, lb), ub)
        q_next = np.minimum(np.maximum(q_base + qdot * ctrl.dt, robot.q_min), robot.q_max)
        # ‖r̃_k‖ = max(‖r_k‖, RESIDUAL_MEMORY ‖r̃_{k−1}‖) (qpkin.controller)
        self.residual = {r[0]: max(float(np.linalg.norm(r[4] * (r[2] @ qdot - r[3]))),
                                   RESIDUAL_MEMORY * self.residual.get(r[0], 0.0)) for r in rows}
        # active bounds, named by the box that set them (Bounds.sources)
        lo_src, hi_src = [""] * robot.n, [""] * robot.n
        cl, cu = np.full(robot.n, -np.inf), np.full(robot.n, np.inf)
        relaxed = []
        for name, bl, bu, _ in boxes:
            if np.any(bl > cu) or np.any(bu < cl):
                relaxed.append(name)
            nl, nu = np.clip(bl, cl, cu), np.clip(bu, cl, cu)
            for i in np.flatnonzero(nl > cl):
                lo_src[i] = name
            for i in np.flatnonzero(nu < cu):
                hi_src[i] = name
            cl, cu = nl, nu
        names = robot.joint_names
        active = tuple(
            [f"{lo_src[i]}:{names[i]}:lower" for i in np.flatnonzero(qdot - lb <= ACTIVE_TOL)]
            + [f"{hi_src[i]}:{names[i]}:upper" for i in np.flatnonzero(ub - qdot <= ACTIVE_TOL)]
        )
        singular = False
        if ctrl.singular_threshold > 0:
            for name, p, At, *_ in rows:
                if isinstance(ctrl.tasks[name], tasks.FrameTask) and p == 0:
                    M = At @ At.T - ctrl.singular_threshold**2 * np.eye(At.shape[0])
                    singular |= lapack.dpotrf(M)[1] != 0
        status = qpkin.Status.CONSTRAINED if active else (
            qpkin.Status.NEAR_SINGULAR if singular else qpkin.Status.OK)
        return {"qdot": qdot, "q_next": q_next, "errors": {r[0]: r[5] for r in rows},
                "active": active, "relaxed": tuple(relaxed) if active else (), "status": status,
                "H": H, "g": g, "lb": lb, "ub": ub}


@dataclass(frozen=True)
class _Case:
    id: str
    error: str = "body"
    twist_frame: str = "world"
    limits: Callable[[], list[limits.Limit]] = lambda: [limits.JointPositionLimit(),
                                                         limits.JointVelocityLimit()]
    mask: tuple[bool, ...] | None = None
    integrate_from: str = "measured"
    radius: float = 0.1
    start: str = "home"  # or "near_upper": joints 1 and 4 close to their upper limits
    ticks: int = 600


_CASES = [
    _Case("body-free"),
    _Case("space-free", error="space"),
    _Case("body-velocity-and-acceleration-active", radius=0.4,
          limits=lambda: [limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit(0.3),
                          limits.JointAccelerationLimit(4.0)]),
    _Case("space-body-twist-acceleration", error="space", twist_frame="body", radius=0.3,
          limits=lambda: [limits.JointPositionLimit(), limits.JointVelocityLimit(),
                          limits.JointAccelerationLimit(3.0)]),
    _Case("position-limit-active-reference-integration", start="near_upper", radius=0.25,
          integrate_from="reference",
          limits=lambda: [limits.JointPositionLimit(margin=0.2, gain=0.3), limits.JointVelocityLimit()]),
    _Case("masked-no-limits", mask=(True, True, True, False, False, True), limits=lambda: []),
]


def _circle(T0: Array, k: int, dt: float, radius: float) -> tuple[Array, Array]:
    w, t = np.pi, k * dt
    T = T0.copy()
    T[0, 3] += radius * (np.cos(w * t) - 1.0)
    T[1, 3] += radius * np.sin(w * t)
    return T, np.array([-radius * w * np.sin(w * t), radius * w * np.cos(w * t), 0.0, 0.0, 0.0, 0.3])


@pytest.mark.parametrize("case", _CASES, ids=[c.id for c in _CASES])
def test_tick_matches_the_pre_optimisation_tick(case: _Case) -> None:
    robot = qpkin.Robot.builtin("panda")
    ctrl = qpkin.Controller(
        robot,
        tasks=[tasks.FrameTask("tcp", frame="tcp", gain=25.0, weight=1.0, error=case.error,
                               twist_frame=case.twist_frame, mask=case.mask),
               tasks.PostureTask("posture", gain=1.0, weight=1e-2)],
        limits=case.limits(), dt=0.002, solver="daqp", integrate_from=case.integrate_from,
    )
    ref = _Ref(ctrl, make("daqp"))
    q = robot.q_home.copy()
    if case.start == "near_upper":
        q[[1, 3]] = robot.q_max[[1, 3]] - 0.1
    T0 = robot.fk(q, "tcp")
    if case.start == "near_upper":
        T0[:3, 3] += 0.05  # pulls the arm further into the limits
    n_active = n_solver = 0
    worst = 0.0
    for k in range(case.ticks):
        T, V = _circle(T0, k, ctrl.dt, case.radius)
        if case.twist_frame == "body":
            V = se3.adjoint(se3.inv(T)) @ np.concatenate((V[:3] - np.cross(V[3:], T[:3, 3]), V[3:]))
        ctrl.set_target("tcp", pose=T, twist=V)
        if k == 0:
            ctrl.set_target("posture", q=q.copy())
        qdot_prev = ctrl.qdot_prev.copy()
        q_ref = None if ctrl.q_ref is None else ctrl.q_ref.copy()
        cmd = ctrl.step(q)
        want = ref.step(q, qdot_prev, q_ref)
        np.testing.assert_allclose(cmd.qdot, want["qdot"], rtol=0, atol=qdot_tol(want["H"], want["qdot"]))
        worst = max(worst, float(np.abs(cmd.qdot - want["qdot"]).max()))
        np.testing.assert_allclose(cmd.q_next, want["q_next"], rtol=0, atol=TOL["command"])
        for name, e in want["errors"].items():
            np.testing.assert_allclose(cmd.errors[name], e, rtol=0, atol=TOL["command"])
        assert cmd.active_limits == want["active"], k
        assert cmd.relaxed_limits == want["relaxed"], k
        assert cmd.status is want["status"], k
        res = ctrl.last_result
        bounds = ctrl.last_bounds
        assert res is not None and bounds is not None
        np.testing.assert_allclose(res.qps[0].H, want["H"], rtol=0, atol=TOL["command"])
        np.testing.assert_allclose(res.qps[0].g, want["g"], rtol=0, atol=TOL["command"])
        np.testing.assert_allclose(bounds.lb, want["lb"], rtol=0, atol=TOL["command"])
        np.testing.assert_allclose(bounds.ub, want["ub"], rtol=0, atol=TOL["command"])
        n_active += bool(cmd.active_limits)
        n_solver += res.solutions[0].solver != "unconstrained"
        # the plant: the robot follows q_next, with a small tracking error in reference mode
        q = cmd.q_next if case.integrate_from == "measured" else cmd.q_next - 1e-4 * cmd.qdot
    print(f"{case.id}: max |Δθ̇| = {worst:.2e} rad/s over {case.ticks} ticks")
    if "free" in case.id or "no-limits" in case.id:
        assert n_active == 0
    else:
        assert n_active > 20 and n_solver > 20, (n_active, n_solver)


# =============================================================================== 3. the one path
def _reference_hierarchy(rows: Sequence[Any], bounds: Any, damping: float,
                         extra: dict[int, float] | None = None) -> tuple[Array, list[Array]]:
    """θ̇ of the strict hierarchy, from the rows and bounds alone, by another formulation and
    another solver: level k minimises ½‖W_k(A_k θ̇ − b_k)‖² + ½λ‖θ̇‖² subject to the box, G θ̇ ≤ h
    and the equalities W_j A_j θ̇ = W_j A_j θ̇*_{k−1} of every level above (design notes §3),
    solved by quadprog through qpsolvers (where quadprog rejects a degenerate vertex: the
    null-space form with scipy's basis and daqp). ``extra`` adds to λ per priority (residual
    damping). Returns θ̇ and the weighted rows of each level."""
    import qpsolvers

    levels: list[tuple[Array, Array]] = []
    for p in sorted({r.priority for r in rows}):
        mine = [r for r in rows if r.priority == p]
        A = np.vstack([r.A for r in mine])
        w = np.concatenate([r.w for r in mine])
        levels.append((w[:, None] * A, w * np.concatenate([r.b for r in mine]),
                       damping + (extra or {}).get(p, 0.0)))
    n = bounds.lb.shape[0]
    x = np.zeros(n)
    above = np.zeros((0, n))
    G = bounds.G if bounds.h.shape[0] else None
    h = bounds.h if bounds.h.shape[0] else None
    for Aw, bw, lam in levels:
        if above.shape[0] and np.linalg.matrix_rank(above) >= n:
            break
        P = Aw.T @ Aw + lam * np.eye(n)
        qv = -(Aw.T @ bw)
        A_eq = above if above.shape[0] else None
        b_eq = above @ x if above.shape[0] else None
        sol = qpsolvers.solve_qp(P, qv, G, h, A_eq, b_eq, lb=bounds.lb, ub=bounds.ub, solver="quadprog")
        if sol is None:
            # quadprog rejects the degenerate vertices of box + equalities (a box corner where
            # the equalities leave a point: rounding b_eq makes it "infeasible"). The same level
            # in the null-space form: scipy's SVD basis Z, θ̇ = θ̇* + Z z, the box and G as rows
            # in z with their right-hand sides clipped at 0, daqp (then proxqp) in z.
            Z = scipy.linalg.null_space(above, rcond=1e-9)
            AZ = Aw @ Z
            G_z = np.vstack([Z, -Z] + ([bounds.G @ Z] if G is not None else []))
            h_z = np.concatenate([bounds.ub - x, x - bounds.lb]
                                 + ([bounds.h - bounds.G @ x] if h is not None else []))
            keep = np.isfinite(h_z)
            for solver in ("daqp", "proxqp"):
                z = qpsolvers.solve_qp(AZ.T @ AZ + lam * np.eye(Z.shape[1]),
                                       Z.T @ (Aw.T @ (Aw @ x - bw) + lam * x),
                                       G_z[keep], np.maximum(h_z[keep], 0.0), solver=solver)
                if z is not None:
                    sol = x + Z @ z
                    break
        assert sol is not None
        x = np.minimum(np.maximum(sol, bounds.lb), bounds.ub)
        above = np.vstack([above, Aw])
    return x, [Aw for Aw, _, _ in levels]


_TASK_SETS: dict[str, Callable[[], list[tasks.Task]]] = {
    "frame-body+posture": lambda: [tasks.FrameTask("f", frame="tcp", gain=20.0),
                                   tasks.PostureTask("p", weight=1e-2)],
    "frame-space-masked+posture": lambda: [
        tasks.FrameTask("f", frame="tcp", gain=[5, 5, 5, 2, 2, 2], error="space",
                        weight=[1, 1, 1, 0.5, 0.5, 0.5], mask=(True, False, True, True, True, False)),
        tasks.PostureTask("p", weight=1e-2, joints=["joint2", "joint4", "joint7"])],
    "position+orientation+damping": lambda: [tasks.PositionTask("pos", frame="tcp", gain=10.0),
                                             tasks.OrientationTask("rot", frame="tcp", gain=5.0),
                                             tasks.DampingTask("d", weight=1e-2)],
    "frame-body-on-a-body-frame+posture": lambda: [tasks.FrameTask("f", frame="link5", gain=10.0),
                                                   tasks.PostureTask("p", weight=1e-1)],
    "two-levels": lambda: [tasks.FrameTask("f", frame="tcp", gain=20.0),
                           tasks.PostureTask("p", gain=2.0, priority=1)],
    "three-levels": lambda: [tasks.PositionTask("pos", frame="tcp", gain=10.0),
                             tasks.OrientationTask("rot", frame="tcp", gain=5.0, priority=1),
                             tasks.PostureTask("p", gain=2.0, priority=2)],
}
_LIMIT_SETS: dict[str, Callable[[], list[limits.Limit]]] = {
    "none": lambda: [],
    "position": lambda: [limits.JointPositionLimit(margin=0.1)],
    "velocity": lambda: [limits.JointVelocityLimit(0.4)],
    "acceleration": lambda: [limits.JointAccelerationLimit(8.0)],
    "position+velocity": lambda: [limits.JointPositionLimit(), limits.JointVelocityLimit(0.5)],
    "all-joint": lambda: [limits.JointAccelerationLimit(6.0), limits.JointPositionLimit(margin=0.05),
                          limits.JointVelocityLimit(0.5)],
    "two-velocity-limits": lambda: [limits.JointVelocityLimit(0.6), limits.JointPositionLimit(),
                                    limits.JointVelocityLimit([0.3, 1, 1, 0.3, 1, 1, 1])],
    "with-frame-speed": lambda: [limits.JointPositionLimit(), limits.JointVelocityLimit(),
                                 limits.FrameSpeedLimit("tcp", 0.05)],
}


#: |θ̇ − reference| (rad/s): two exact solvers of the same strictly convex QPs, whose Hessians
#: have κ ≈ 1e6 (λ = 1e-6 fixes the redundant direction), so round-off moves x by ≲ 1e-10.
HIERARCHY_TOL = 1e-7
#: |A_j θ̇ − A_j θ̇*_j| of a higher level j after the lower ones (rad/s, m/s): round-off.
STRICT_TOL = 1e-9


@pytest.mark.parametrize("shortcut", [True, False])
@pytest.mark.parametrize("limit_set", list(_LIMIT_SETS))
@pytest.mark.parametrize("task_set", list(_TASK_SETS))
def test_the_tick_is_the_strict_hierarchy_of_its_rows(task_set: str, limit_set: str, shortcut: bool) -> None:
    """Every task stack and limit set through the one assembly path: each tick's θ̇ equals the
    hierarchy solved independently (:func:`_reference_hierarchy`: equality form, quadprog) from
    the public value types (``Task.rows``, ``combine``); higher levels keep their achieved
    task velocity; with one level and no active bound θ̇ is the damped least-squares law; and
    the ticks with active bounds are solved in the kernels (the compiled active-set method)
    with the shortcut, by the backend without it."""
    robot = qpkin.Robot.builtin("panda")
    ts = _TASK_SETS[task_set]()
    ctrl = qpkin.Controller(robot, ts, _LIMIT_SETS[limit_set](), dt=0.002, solver="daqp",
                            shortcut=shortcut)
    rng = np.random.default_rng(8)
    q = robot.q_home.copy()
    targets = {}
    for t in ts:
        if isinstance(t, tasks.FrameTask):
            T = robot.fk(q, t.frame) @ se3.exp(np.array([0.1, -0.05, 0.08, 0.2, -0.1, 0.3]))
            targets[t.name] = lambda k, T=T: {"pose": T, "twist": np.array([0.1, 0, 0, 0, 0, 0.2])
                                              * np.cos(k / 20)}
        elif isinstance(t, tasks.PositionTask):
            p = robot.fk(q, "tcp")[:3, 3] + np.array([0.1, -0.1, 0.05])
            targets[t.name] = lambda k, p=p: {"position": p, "velocity": np.array([0.0, 0.05, 0.0])}
        elif isinstance(t, tasks.OrientationTask):
            R = robot.fk(q, "tcp")[:3, :3] @ se3.so3_exp(np.array([0.3, 0.0, -0.2]))
            targets[t.name] = lambda k, R=R: {"rotation": R}
        elif isinstance(t, tasks.PostureTask):
            qd = q[t.joint_index] + 0.4
            targets[t.name] = lambda k, qd=qd: {"q": qd}
    n_active = n_compiled = 0
    worst = 0.0
    #: ‖w ⊙ (A θ̇ − b)‖ of each task at the previous tick (residual damping, qpkin.tasks.base)
    residual: dict[str, float] = {}
    for k in range(60):
        for name, f in targets.items():
            ctrl.set_target(name, **f(k))
        qdot_prev = ctrl.qdot_prev.copy()
        q_base = q_meas = q + rng.normal(scale=1e-4, size=robot.n)
        cmd = ctrl.step(q_meas)
        assert cmd.status is not qpkin.Status.FALLBACK
        robot.update(q_meas)
        rows = [t.rows(robot, q_meas) for t in ctrl.tasks.values()]
        bounds = combine(ctrl.limits, TickState(robot, q_meas, q_base, qdot_prev, ctrl.dt))
        got_bounds = ctrl.last_bounds
        assert got_bounds is not None
        for fld in ("lb", "ub", "G", "h"):
            np.testing.assert_array_equal(getattr(got_bounds, fld), getattr(bounds, fld), err_msg=fld)
        assert got_bounds.ineq_names == bounds.ineq_names
        extra: dict[int, float] = {}
        for r in rows:  # λ_task = 2 Δt κ ‖r‖ of the previous tick, per level
            lam = 2.0 * ctrl.dt * ctrl.tasks[r.name].residual_damping * residual.get(r.name, 0.0)
            extra[r.priority] = extra.get(r.priority, 0.0) + lam
        want, weighted = _reference_hierarchy(rows, bounds, ctrl.damping, extra)
        residual = {r.name: max(float(np.linalg.norm(r.w * (r.A @ cmd.qdot - r.b))),
                                RESIDUAL_MEMORY * residual.get(r.name, 0.0)) for r in rows}
        np.testing.assert_allclose(cmd.qdot, want, rtol=0, atol=HIERARCHY_TOL)
        worst = max(worst, float(np.abs(cmd.qdot - want).max()))
        for r in rows:
            np.testing.assert_allclose(cmd.errors[r.name], r.error, rtol=0, atol=TOL["command"])
        res = ctrl.last_result
        assert res is not None and res.ok
        # strictness: what level j achieved (θ̇ after level j) is kept by every level below
        x_j = res.solutions[0].x
        np.testing.assert_allclose(weighted[0] @ cmd.qdot,
                                   weighted[0] @ np.clip(x_j, bounds.lb, bounds.ub), rtol=0,
                                   atol=STRICT_TOL)
        if len(weighted) == 1 and not cmd.active_limits:
            Aw, bw = weighted[0], np.concatenate([r.w * r.b for r in rows])
            # the law with the level's λ: damping + its residual damping (qpkin.tasks.base)
            law = qpkin.laws.damped_least_squares(Aw, bw, ctrl.damping + sum(extra.values()))
            np.testing.assert_allclose(cmd.qdot, law, rtol=0, atol=HIERARCHY_TOL)
        n_active += bool(cmd.active_limits)
        solvers = {s.solver for s in res.solutions}
        n_compiled += "active_set" in solvers
        if not shortcut:
            assert solvers == {"daqp"}
        q = cmd.q_next
    print(f"{task_set} / {limit_set} / shortcut={shortcut}: max |θ̇ − reference| = {worst:.1e} rad/s")
    if limit_set in ("velocity", "acceleration", "all-joint", "two-velocity-limits"):
        assert n_active > 0
        if shortcut:
            assert n_compiled > 0


def test_last_result_is_a_snapshot_of_its_tick() -> None:
    robot = qpkin.Robot.builtin("panda")
    ctrl = qpkin.Controller(robot, [tasks.FrameTask("f", frame="tcp", gain=10.0)])
    q = robot.q_home.copy()
    ctrl.set_target("f", pose=robot.fk(q, "tcp") @ se3.exp(np.full(6, 0.01)))
    cmd = ctrl.step(q)
    first = ctrl.last_result
    assert first is not None and ctrl.last_result is first  # built once per tick
    H = first.qps[0].H.copy()
    x = first.solutions[0].x.copy()
    ctrl.step(cmd.q_next)
    assert ctrl.last_result is not first
    np.testing.assert_array_equal(first.qps[0].H, H)  # not overwritten by the next tick
    np.testing.assert_array_equal(first.solutions[0].x, x)
    ctrl.last_result = None
    assert ctrl.last_result is None


# =============================================================================== import and plain Python
_SCRIPT = """
import json, sys, numpy as np, qpkin
from qpkin import tasks, limits, jit
assert "numba" not in sys.modules, "import qpkin imported numba"
robot = qpkin.Robot.builtin("panda")
ctrl = qpkin.Controller(robot, [tasks.FrameTask("f", frame="tcp", gain=25.0, error="space"),
                                tasks.PostureTask("p", weight=1e-2)],
                        [limits.JointPositionLimit(), limits.JointVelocityLimit(0.3),
                         limits.JointAccelerationLimit(5.0)])
assert "numba" not in sys.modules, "building a Controller imported numba"
q = robot.q_home.copy()
T = robot.fk(q, "tcp")
out = []
for k in range(40):
    T[0, 3] += 5e-4
    ctrl.set_target("f", pose=T, twist=np.array([0.25, 0, 0, 0, 0, 0.1]))
    cmd = ctrl.step(q)
    q = cmd.q_next
    out.append(cmd.qdot)
print(jit.compiled())
print(json.dumps(np.array(out).tolist()))
"""


def _run(env_extra: dict[str, str]) -> tuple[bool, Array]:
    env = {**os.environ, **env_extra}
    res = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, env=env,
                         timeout=240, check=False)
    assert res.returncode == 0, res.stderr[-3000:]
    flag, data = res.stdout.strip().splitlines()[-2:]
    return flag == "True", np.array(json.loads(data))


def test_import_compiles_nothing_and_plain_python_kernels_agree() -> None:
    compiled, a = _run({"QPKIN_NO_NUMBA": "0"})
    plain, b = _run({"QPKIN_NO_NUMBA": "1"})
    assert compiled and not plain
    np.testing.assert_allclose(a, b, rtol=0, atol=TOL["command"])


def test_null_space_terms_match_the_numpy_formulas() -> None:
    """H_z = (WAZ)ᵀ(WAZ) + λI, g_z = Zᵀ(AᵀW²(Aθ̇* − b) + λθ̇*), rows for finite bounds and G."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        m, n = int(rng.integers(1, 14)), int(rng.integers(2, 9))
        Aw, bw = rng.normal(size=(m, n)), rng.normal(size=m)
        Z = np.linalg.qr(rng.normal(size=(n, n)))[0][:, : int(rng.integers(1, n + 1))]
        k = Z.shape[1]
        lam = float(rng.choice([0.0, 1e-6, 1e-2]))
        lb, ub = -rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n)
        lb[rng.random(n) < 0.3] = -np.inf
        ub[rng.random(n) < 0.3] = np.inf
        x = rng.uniform(-0.4, 0.4, n)
        G = rng.normal(size=(int(rng.integers(0, 4)), n))
        h = rng.uniform(2.0, 4.0, G.shape[0])
        H, g = np.empty((k, k)), np.empty(k)
        Gz, hz = np.empty((2 * n + G.shape[0], k)), np.empty(2 * n + G.shape[0])
        rows = linalg.null_space_terms(Aw, bw, Z, x, lb, ub, G, h, lam, H, g, Gz, hz)
        AZ = Aw @ Z
        np.testing.assert_allclose(H, AZ.T @ AZ + lam * np.eye(k), rtol=0, atol=TOL["normal_equations"])
        g_ref = Z.T @ (Aw.T @ (Aw @ x - bw) + lam * x)
        np.testing.assert_allclose(g, g_ref, rtol=0, atol=TOL["normal_equations"])
        up, lo = np.isfinite(ub), np.isfinite(lb)
        G_ref = np.vstack([Z[up], -Z[lo], G @ Z])
        h_ref = np.maximum(np.concatenate([ub[up] - x[up], x[lo] - lb[lo], h - G @ x]), 0.0)
        assert rows == G_ref.shape[0]
        np.testing.assert_allclose(Gz[:rows], G_ref, rtol=0, atol=TOL["normal_equations"])
        np.testing.assert_allclose(hz[:rows], h_ref, rtol=0, atol=TOL["normal_equations"])
