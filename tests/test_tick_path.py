"""The pieces of the one tick path that have no older twin to compare with.

- the compiled dual active-set solve (:func:`qpkin.linalg.active_set`) against quadprog on
  seeded random QPs with boxes (some infinite, some collapsed) and inequality rows, its
  infeasibility answer, and the KKT conditions of its answers;
- the kernel null-space basis (pivoted Householder QR) against the rank and null space of
  numpy's SVD on rank-deficient matrices;
- :class:`qpkin.limits.LimitSet`: inequality slots, a limit written only as value types (its
  slots re-sized when its output changes size, its rows compacted when it writes fewer), and
  the frame-speed rows against ±J_p.
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from hypothesis import given, settings
from hypothesis import strategies as st

import qpkin
from qpkin import limits, linalg
from qpkin.hierarchy import ACTIVE_SET_MAX_ITER, null_space_basis
from qpkin.limits import Box, Inequalities, Limit, LimitSet, TickState

#: |x − quadprog| (same unit as x) on well-conditioned random QPs (κ(H) ≲ 1e4): round-off.
QP_TOL = 1e-9
#: KKT: stationarity residual ‖Hx + g − Σ multipliers‖ is not computed by the kernel; we check
#: primal feasibility to this slack instead, and optimality against quadprog.
FEAS_TOL = 1e-10


def _random_qp(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    n = int(rng.integers(1, 12))
    m = int(rng.integers(0, 8))
    A = rng.normal(size=(n + 2, n))
    H = A.T @ A + 1e-2 * np.eye(n)
    g = rng.normal(size=n) * 3.0
    lb, ub = -rng.uniform(0.05, 1.0, n), rng.uniform(0.05, 1.0, n)
    lb[rng.random(n) < 0.2] = -np.inf
    ub[rng.random(n) < 0.2] = np.inf
    fixed = rng.random(n) < 0.1
    lb[fixed] = ub[fixed] = 0.0  # x = 0 stays feasible: every problem has a solution
    G = rng.normal(size=(m, n))
    h = rng.uniform(0.05, 1.0, m)
    return H, g, lb, ub, G, h


def _compiled(H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray, G: np.ndarray,
              h: np.ndarray) -> tuple[int, np.ndarray]:
    n = g.shape[0]
    x, L = np.empty(n), np.empty((n, n))
    return int(linalg.solve_qp(H, g, lb, ub, G, h, L, x, ACTIVE_SET_MAX_ITER)), x


def test_active_set_equals_quadprog_on_random_qps() -> None:
    rng = np.random.default_rng(2026)
    worst, iters = 0.0, []
    for _ in range(1500):
        H, g, lb, ub, G, h = _random_qp(rng)
        it, x = _compiled(H, g, lb, ub, G, h)
        assert it >= 0
        iters.append(it)
        assert np.all(x >= lb - FEAS_TOL) and np.all(x <= ub + FEAS_TOL)
        assert np.all(G @ x <= h + FEAS_TOL)
        Gq, hq = (G, h) if h.size else (None, None)
        want = qpsolvers.solve_qp(H, g, Gq, hq, lb=lb, ub=ub, solver="quadprog")
        if want is None:  # quadprog rejects lb = ub (dependent normals): daqp instead
            want = qpsolvers.solve_qp(H, g, Gq, hq, lb=lb, ub=ub, solver="daqp")
        assert want is not None
        worst = max(worst, float(np.abs(x - want).max()))
        np.testing.assert_allclose(x, want, rtol=0, atol=QP_TOL)
    print(f"max |x − quadprog| = {worst:.1e}; iterations up to {max(iters)}, "
          f"{sum(i > 0 for i in iters)} of {len(iters)} constrained")
    assert sum(i > 0 for i in iters) > 1000  # the active-set method ran, not only the shortcut


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(1, 8), st.floats(0.1, 2.0))
def test_active_set_reports_infeasible_problems(n: int, gap: float) -> None:
    """x_0 ≥ gap and x_0 ≤ −gap (as a row of G) cannot both hold: −1, never a wrong answer."""
    H, g = np.eye(n), np.zeros(n)
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    lb[0] = gap
    G = np.zeros((1, n))
    G[0, 0] = 1.0
    it, _ = _compiled(H, g, lb, ub, G, np.array([-gap]))
    assert it == -1


@pytest.mark.parametrize("rank", [0, 1, 3, 5])
def test_null_space_basis_finds_the_rank_of_deficient_matrices(rank: int) -> None:
    rng = np.random.default_rng(rank)
    for m in (rank, rank + 2, 9):
        A = rng.normal(size=(m, rank)) @ rng.normal(size=(rank, 7)) if rank else np.zeros((m, 7))
        Z = null_space_basis(A)
        assert Z.shape == (7, 7 - (np.linalg.matrix_rank(A) if A.size else 0)) == (7, 7 - rank)
        np.testing.assert_allclose(A @ Z, 0.0, atol=1e-12)
        np.testing.assert_allclose(Z.T @ Z, np.eye(Z.shape[1]), atol=1e-13)
        if 0 < rank < 7:  # the same space as numpy's SVD basis: projectors agree
            Vt = np.linalg.svd(A)[2][rank:]
            np.testing.assert_allclose(Z @ Z.T, Vt.T @ Vt, atol=1e-12)


class _HalfSpaces(Limit):
    """A limit written only as value types: a box, and k(t) rows a_i θ̇ ≤ b_i."""

    name = "half_spaces"

    def __init__(self) -> None:
        self.rows = 2

    def constraints(self, state: TickState) -> tuple[Box | Inequalities, ...]:
        n = state.robot.n
        G = np.tile(np.arange(1.0, n + 1.0), (self.rows, 1)) * np.arange(1, self.rows + 1)[:, None]
        return (Box("half_spaces_box", np.full(n, -0.5), np.full(n, 0.5), 2),
                Inequalities(self.name, G, np.full(self.rows, 0.1),
                             tuple(f"{self.name}:{i}" for i in range(self.rows))))


class _Varying(limits.InequalityLimit):
    """Slot of 4 rows; writes `k` of them (θ̇_0 ≤ 0.1 i for i < k)."""

    name = "varying"

    def __init__(self) -> None:
        self.k = 4

    def inequality_layout(self) -> tuple[str, ...]:
        return tuple(f"varying:{i}" for i in range(4))

    def write_inequalities(self, robot: qpkin.Robot, q_base: np.ndarray, qdot_prev: np.ndarray,
                           dt: float, G: np.ndarray, h: np.ndarray) -> int:
        G[: self.k] = 0.0
        G[: self.k, 0] = 1.0
        h[: self.k] = 0.1 * np.arange(1, self.k + 1)
        return self.k


def test_limit_set_slots_compaction_and_value_type_limits() -> None:
    robot = qpkin.Robot.builtin("panda")
    varying, half = _Varying(), _HalfSpaces()
    lims = (limits.JointVelocityLimit(), varying, limits.FrameSpeedLimit("tcp", 0.2), half)
    for lim in lims:
        lim.bind(robot, lims)
    ls = LimitSet(lims, robot.n)
    q = robot.q_home.copy()
    robot.update(q)
    Jp = robot.jac_world_aligned(robot.frame_id("tcp"))[:3]
    for k, rows in ((4, 2), (1, 2), (1, 3), (0, 1)):
        varying.k, half.rows = k, rows
        ls.write(robot, q, q, np.zeros(robot.n), 0.002)
        b = ls.bounds()
        half_G = np.tile(np.arange(1.0, robot.n + 1), (rows, 1)) * np.arange(1, rows + 1)[:, None]
        want_G = np.vstack([np.eye(robot.n)[[0] * k], Jp, -Jp, half_G])
        want_h = np.concatenate([0.1 * np.arange(1, k + 1), np.full(6, 0.2), np.full(rows, 0.1)])
        np.testing.assert_allclose(b.G, want_G, atol=1e-15)
        np.testing.assert_array_equal(b.h, want_h)
        assert b.ineq_names == (tuple(f"varying:{i}" for i in range(k))
                                + tuple(f"frame_speed[tcp]:{s}{a}" for s in "+-" for a in "xyz")
                                + tuple(f"half_spaces:{i}" for i in range(rows)))
        assert [bx.name for bx in b.boxes] == ["joint_velocity", "half_spaces_box"]
        np.testing.assert_array_equal(b.lb, np.maximum(-robot.v_max, -0.5))
        np.testing.assert_array_equal(b.ub, np.minimum(robot.v_max, 0.5))


def test_a_value_type_limit_drives_the_controller() -> None:
    """A limit with only ``constraints`` (as a user's own limit) stays on the one path: its row
    is obeyed and named in the report."""
    robot = qpkin.Robot.builtin("panda")

    class SlowJoint0(Limit):
        name = "slow_joint0"

        def constraints(self, state: TickState) -> tuple[Box | Inequalities, ...]:
            G = np.zeros((1, state.robot.n))
            G[0, 0] = 1.0
            return (Inequalities(self.name, G, np.array([0.01]), ("slow_joint0:+",)),)

    ctrl = qpkin.Controller(robot, [qpkin.tasks.PostureTask("p", gain=5.0)], [SlowJoint0()])
    ctrl.set_target("p", q=robot.q_home + 0.5)
    cmd = ctrl.step(robot.q_home)
    assert cmd.qdot[0] == pytest.approx(0.01, abs=1e-12)
    assert cmd.active_limits == ("slow_joint0:+",)
    # the others: (1 + λ)⁻¹ K e, K e = 5 · 0.5 (the posture rows are decoupled)
    np.testing.assert_allclose(cmd.qdot[1:], 2.5 / (1.0 + ctrl.damping), rtol=0, atol=1e-12)
