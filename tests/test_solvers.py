"""The QP backends in ``qpkin.solvers``: protocol, registry and every installed backend.

Every backend runs the same problems. Reference solutions are derived independently of the
backends: by hand for small problems, and for random problems by solving the KKT system on an
active-set guess and *certifying* the result (primal feasible, multipliers of the right sign), which
for a strictly convex QP proves it is the unique optimum whatever produced the guess.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from qpkin.errors import SolverUnavailable
from qpkin.qp import QP, Array, Solution, SolveStatus
from qpkin.solvers import DEFAULT, Solver, available, make

INF = np.inf
REPO = Path(__file__).resolve().parents[1]

#: Per-backend accuracy: bound on |x − x*|∞ and on the KKT residuals (scaled by 1 + ‖H‖).
TOL: dict[str, float] = {
    "proxqp": 1e-6,
    "osqp": 1e-6,
    "daqp": 1e-8,
    "quadprog": 1e-8,
    "qpsolvers:daqp": 1e-8,
    "qpsolvers:osqp": 1e-6,
    "qpsolvers:proxqp": 1e-6,
    "qpsolvers:quadprog": 1e-8,
}
#: Tolerance for a qpsolvers solver that is installed here but not listed in TOL.
FALLBACK_TOL = 1e-5
#: Options given to make(): qpsolvers otherwise runs each solver with its own (loose) defaults.
OPTIONS: dict[str, dict[str, object]] = {
    "qpsolvers:proxqp": {"eps_abs": 1e-9, "check_duality_gap": True, "eps_duality_gap_abs": 1e-9},
    "qpsolvers:osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True, "max_iter": 20000},
}
#: Backends that pyproject.toml depends on: the suite must cover them.
REQUIRED = ("proxqp", "osqp", "daqp", "quadprog", "qpsolvers:proxqp", "qpsolvers:quadprog")
#: Direct backends must say INFEASIBLE (not merely FAILED) for a proven-infeasible problem.
DIRECT = ("proxqp", "osqp", "daqp", "quadprog")
#: Backends that keep a solver object alive between ticks, and the attribute holding it.
PERSISTENT = {"proxqp": "_qp", "osqp": "_osqp", "daqp": "_model"}

INSTALLED = available()

pytestmark = [
    # qpsolvers and the OSQP Python wrapper warn on every call of the qpsolvers adapter
    pytest.mark.filterwarnings("ignore:Converted matrix:UserWarning"),
    pytest.mark.filterwarnings("ignore:The default value of raise_error:PendingDeprecationWarning"),
    pytest.mark.filterwarnings("ignore:OSQP exited with status:UserWarning"),
]
BACKENDS = [
    pytest.param(
        name,
        TOL.get(name, FALLBACK_TOL),
        id=name,
        marks=pytest.mark.skipif(name not in INSTALLED, reason=f"{name} not installed"),
    )
    for name in sorted(set(TOL) | set(INSTALLED))
]


def new(name: str) -> Solver:
    return make(name, **OPTIONS.get(name, {}))


# ---------------------------------------------------------------------------------------------
# KKT machinery (independent of every backend)


def active_rows(qp: QP, x: Array, tol: float) -> tuple[Array, Array, Array]:
    """Constraints active at x, as rows ``a·x (≤ or =) b`` with a mask of which are inequalities.

    Equalities always; box bounds and G rows whose slack is below tol. Lower bounds are written
    ``−x_j ≤ −lb_j`` so that every inequality multiplier must be ≥ 0.
    """
    n = qp.n
    eye = np.eye(n)
    rows = [qp.C_full()]
    rhs = [qp.d]
    kinds = [np.zeros(qp.n_eq, dtype=bool)]
    up = qp.ub - x <= tol
    lo = x - qp.lb <= tol
    rows += [eye[up], -eye[lo]]
    rhs += [qp.ub[up], -qp.lb[lo]]
    kinds += [np.ones(int(up.sum()), dtype=bool), np.ones(int(lo.sum()), dtype=bool)]
    if qp.n_ineq:
        act = qp.h - qp.G @ x <= tol
        rows.append(qp.G[act])
        rhs.append(qp.h[act])
        kinds.append(np.ones(int(act.sum()), dtype=bool))
    return np.vstack(rows).reshape(-1, n), np.concatenate(rhs), np.concatenate(kinds)


def kkt_solve(qp: QP, A: Array, b: Array) -> tuple[Array, Array]:
    """Minimiser of the QP with the rows A x = b imposed as equalities, and their multipliers."""
    n, k = qp.n, A.shape[0]
    K = np.block([[qp.H, A.T], [A, np.zeros((k, k))]])
    sol = np.linalg.solve(K, np.concatenate([-qp.g, b]))
    return sol[:n], sol[n:]


def certified_reference(qp: QP, guess: Array, tol: float) -> Array:
    """The optimum x*, from the KKT system on the active set detected at ``guess``, certified."""
    A, b, ineq = active_rows(qp, guess, tol)
    x, lam = kkt_solve(qp, A, b)
    assert qp.primal_residual(x) <= 1e-9, "reference not primal feasible: active-set guess wrong"
    assert np.all(lam[ineq] >= -1e-9), "reference has a negative multiplier: guess wrong"
    return x


def kkt_residuals(qp: QP, x: Array, tol: float) -> dict[str, float]:
    """Stationarity, dual feasibility, complementarity and primal feasibility at x.

    Multipliers are fitted by least squares on the constraints active at x (slack ≤ tol);
    inactive constraints get multiplier 0, so their complementarity holds by construction.
    """
    A, b, ineq = active_rows(qp, x, tol)
    grad = qp.H @ x + qp.g
    lam = np.linalg.lstsq(A.T, -grad, rcond=None)[0] if A.shape[0] else np.zeros(0)
    slack = b - A @ x
    return {
        "stationarity": float(np.max(np.abs(grad + A.T @ lam), initial=0.0)),
        "dual_feasibility": float(np.max(-lam[ineq], initial=0.0)),
        "complementarity": float(np.max(np.abs(lam * slack), initial=0.0)),
        "primal_feasibility": qp.primal_residual(x),
    }


def random_qp(seed: int, n: int, n_ineq: int, n_eq: int, inf_frac: float = 0.2) -> QP:
    """A feasible, strictly convex QP with some active constraints (seeded)."""
    return _random_qp(seed, n, n_ineq, n_eq, inf_frac)[0]


def _random_qp(seed: int, n: int, n_ineq: int, n_eq: int, inf_frac: float = 0.2) -> tuple[QP, Array]:
    """The QP, and a point x0 strictly inside its box and G rows that satisfies C x0 = d."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    H = M.T @ M / n + 0.1 * np.eye(n)
    g = rng.standard_normal(n) * 2.0
    lb = -rng.uniform(0.2, 1.0, n)
    ub = rng.uniform(0.2, 1.0, n)
    lb[rng.random(n) < inf_frac] = -INF
    ub[rng.random(n) < inf_frac] = INF
    x0 = rng.uniform(0.5, 0.9) * np.where(np.isfinite(lb), lb, -1.0) * rng.random(n)
    G = rng.standard_normal((n_ineq, n))
    h = G @ x0 + rng.uniform(0.05, 0.5, n_ineq)
    C = rng.standard_normal((n_eq, n))
    d = C @ x0
    return QP(H=H, g=g, lb=lb, ub=ub, G=G, h=h, C=C, d=d), x0


def assert_close(sol: Solution, x_star: Array, tol: float) -> None:
    assert sol.status is SolveStatus.SOLVED, sol
    assert sol.ok
    np.testing.assert_allclose(sol.x, x_star, rtol=0, atol=tol)


def assert_no_solution(sol: Solution) -> None:
    assert sol.status in (SolveStatus.INFEASIBLE, SolveStatus.FAILED), sol
    assert not sol.ok
    assert np.all(np.isnan(sol.x))


# ---------------------------------------------------------------------------------------------
# The registry


def test_required_backends_are_installed() -> None:
    assert set(REQUIRED) <= set(INSTALLED), INSTALLED


def test_available_lists_direct_then_qpsolvers() -> None:
    import qpsolvers

    direct = [n for n in INSTALLED if ":" not in n]
    adapted = [n for n in INSTALLED if ":" in n]
    assert direct + adapted == INSTALLED
    assert direct == [n for n in ("proxqp", "osqp", "daqp", "quadprog") if n in direct]
    assert adapted == [f"qpsolvers:{s}" for s in qpsolvers.available_solvers]


def test_default_is_an_installed_direct_backend() -> None:
    assert DEFAULT in INSTALLED
    assert ":" not in DEFAULT


@pytest.mark.parametrize("name", ["nope", "qpsolvers:nope", "qpsolvers:", "QUADPROG", ""])
def test_unknown_backend_raises_solver_unavailable_listing_installed(name: str) -> None:
    with pytest.raises(SolverUnavailable) as info:
        make(name)
    assert info.value.name == name
    assert info.value.installed == tuple(INSTALLED)
    message = str(info.value)
    assert repr(name) in message
    for installed in INSTALLED:
        assert installed in message


def test_missing_library_is_solver_unavailable_not_import_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "proxsuite", None)  # makes `import proxsuite` fail
    assert "proxqp" not in available()
    with pytest.raises(SolverUnavailable) as info:
        make("proxqp")
    assert "proxqp" not in info.value.installed
    assert "quadprog" in info.value.installed


def test_importing_qpkin_solvers_imports_no_solver_library() -> None:
    code = (
        "import sys, qpkin.solvers\n"
        "libs = ['proxsuite', 'osqp', 'daqp', 'quadprog', 'qpsolvers']\n"
        "print(','.join(m for m in libs if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_unknown_option_is_a_type_error() -> None:
    with pytest.raises(TypeError):
        make("quadprog", eps_abs=1e-9)


@pytest.mark.parametrize(("name", "tol"), BACKENDS)
def test_make_returns_a_named_solver(name: str, tol: float) -> None:
    solver = new(name)
    assert isinstance(solver, Solver)
    assert solver.name == name
    qp = QP(H=np.eye(2), g=np.array([1.0, -1.0]), lb=np.full(2, -INF), ub=np.full(2, INF))
    sol = solver.solve(qp)
    assert sol.solver == name
    solver.reset()


# ---------------------------------------------------------------------------------------------
# Problems with hand-derived solutions


def _hand_problems() -> Iterator[tuple[str, QP, Array]]:
    rng = np.random.default_rng(7)
    M = rng.standard_normal((5, 5))
    H = M.T @ M + np.eye(5)
    g = rng.standard_normal(5)
    x_unc = -np.linalg.solve(H, g)
    yield "unconstrained", QP(H=H, g=g, lb=np.full(5, -INF), ub=np.full(5, INF)), x_unc
    yield "inactive bounds", QP(H=H, g=g, lb=x_unc - 1, ub=x_unc + 1), x_unc

    # min ½xᵀ[[2,1],[1,2]]x − 4x₀ − 4x₁, x₀ ≤ 1. Unconstrained optimum (4/3, 4/3) violates x₀ ≤ 1;
    # with x₀ = 1: 2x₁ + 1 − 4 = 0 → x₁ = 1.5; multiplier −(2·1 + 1.5 − 4) = 0.5 > 0.
    H2 = np.array([[2.0, 1.0], [1.0, 2.0]])
    yield (
        "active upper bound",
        QP(H=H2, g=np.array([-4.0, -4.0]), lb=np.array([-5.0, -5.0]), ub=np.array([1.0, INF])),
        np.array([1.0, 1.5]),
    )
    # mirrored: x₀ ≥ −1 active from below → x₁ = −1.5
    yield (
        "active lower bound",
        QP(H=H2, g=np.array([4.0, 4.0]), lb=np.array([-1.0, -INF]), ub=np.array([5.0, 5.0])),
        np.array([-1.0, -1.5]),
    )
    # projection of (1, 1, 1) on x₀ + x₁ + x₂ ≤ 1.5: (1, 1, 1) − (3 − 1.5)/3 · (1, 1, 1)
    yield (
        "active general inequality",
        QP(
            H=np.eye(3),
            g=-np.ones(3),
            lb=np.full(3, -2.0),
            ub=np.full(3, 2.0),
            G=np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.0]]),
            h=np.array([1.5, 3.0]),
        ),
        np.full(3, 0.5),
    )
    # projection of c = (1, 2, 3) on x₀ + x₁ + x₂ = 3: c + (3 − 6)/3 · (1, 1, 1) = (0, 1, 2)
    yield (
        "equality",
        QP(
            H=np.eye(3),
            g=-np.array([1.0, 2.0, 3.0]),
            lb=np.full(3, -INF),
            ub=np.full(3, INF),
            C=np.ones((1, 3)),
            d=np.array([3.0]),
        ),
        np.array([0.0, 1.0, 2.0]),
    )
    # equality plus an active bound: x₀ ≤ −0.5 forces x₁ + x₂ = 3.5 → min ½(x₁−2)² + ½(x₂−3)²
    # on that line: (2, 3) + (3.5 − 5)/2 · (1, 1) = (1.25, 2.25)
    yield (
        "equality and active bound",
        QP(
            H=np.eye(3),
            g=-np.array([1.0, 2.0, 3.0]),
            lb=np.full(3, -INF),
            ub=np.array([-0.5, INF, INF]),
            C=np.ones((1, 3)),
            d=np.array([3.0]),
        ),
        np.array([-0.5, 1.25, 2.25]),
    )
    # diagonal H: the optimum is the clip of −g/diag(H) = (1, −1, 1, −2) to mixed ±inf bounds
    yield (
        "±inf bounds",
        QP(
            H=np.diag([1.0, 2.0, 4.0, 1.0]),
            g=np.array([-1.0, 2.0, -4.0, 2.0]),
            lb=np.array([-INF, 0.0, -INF, -INF]),
            ub=np.array([0.5, INF, INF, INF]),
        ),
        np.array([0.5, 0.0, 1.0, -2.0]),
    )
    yield (
        "G with zero rows (shape (0, n))",
        QP(
            H=H,
            g=g,
            lb=np.full(5, -INF),
            ub=np.full(5, INF),
            G=np.zeros((0, 5)),
            h=np.zeros(0),
            C=np.zeros((0, 5)),
            d=np.zeros(0),
        ),
        x_unc,
    )
    # an all-zero row 0·x ≤ 1 is always satisfied (stored explicitly by the OSQP backend)
    yield (
        "G with an all-zero row",
        QP(
            H=np.eye(3),
            g=-np.ones(3),
            lb=np.full(3, -2.0),
            ub=np.full(3, 2.0),
            G=np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]),
            h=np.array([1.0, 1.5]),
        ),
        np.full(3, 0.5),
    )


HAND = list(_hand_problems())


@pytest.mark.parametrize(("name", "tol"), BACKENDS)
@pytest.mark.parametrize(("label", "qp", "x_star"), HAND, ids=[h[0] for h in HAND])
def test_hand_derived_solution(name: str, tol: float, label: str, qp: QP, x_star: Array) -> None:
    assert_close(new(name).solve(qp), x_star, tol)


# ---------------------------------------------------------------------------------------------
# Random problems: agreement with a certified reference, and KKT conditions

RANDOM_CASES = [
    (seed, n, n_ineq, n_eq)
    for seed, n in enumerate((3, 4, 5, 7, 9, 12, 15, 20))
    for n_ineq, n_eq in ((0, 0), (n // 2 + 1, 0), (n // 2, 1), (2 * n, 2))
]


@pytest.mark.parametrize(("name", "tol"), BACKENDS)
@pytest.mark.parametrize(
    ("seed", "n", "n_ineq", "n_eq"),
    RANDOM_CASES,
    ids=[f"s{c[0]}-n{c[1]}-m{c[2]}-p{c[3]}" for c in RANDOM_CASES],
)
def test_random_problem(name: str, tol: float, seed: int, n: int, n_ineq: int, n_eq: int) -> None:
    qp = random_qp(1000 + seed * 17 + n_ineq, n, n_ineq, n_eq)
    sol = new(name).solve(qp)
    assert sol.ok, sol
    x_star = certified_reference(qp, sol.x, tol=max(10 * tol, 1e-7))
    np.testing.assert_allclose(sol.x, x_star, rtol=0, atol=tol)
    scale = 1.0 + float(np.max(np.abs(qp.H)))
    res = kkt_residuals(qp, sol.x, tol=max(10 * tol, 1e-7))
    assert res["stationarity"] <= tol * scale * 10, res
    assert res["dual_feasibility"] <= tol * scale * 10, res
    assert res["complementarity"] <= tol * scale * 10, res
    assert res["primal_feasibility"] <= tol, res


def test_random_problems_have_active_constraints() -> None:
    """The random set exercises active bounds, active G rows and equalities (not just interiors)."""
    ref = make("quadprog")
    n_box = n_rows = 0
    for seed, n, n_ineq, n_eq in RANDOM_CASES:
        qp = random_qp(1000 + seed * 17 + n_ineq, n, n_ineq, n_eq)
        sol = ref.solve(qp)
        n_box += int(sol.active_lower(qp).sum() + sol.active_upper(qp).sum())
        n_rows += int(sol.active_ineq(qp).sum())
    assert n_box >= len(RANDOM_CASES)
    assert n_rows >= len(RANDOM_CASES) // 2


# ---------------------------------------------------------------------------------------------
# Warm start


def drifting(n: int, n_ineq: int, n_eq: int, ticks: int, seed: int = 3) -> Iterator[QP]:
    """Slowly changing problems (every matrix and vector drifts); the active set changes too."""
    base, x0 = _random_qp(seed, n, n_ineq, n_eq, inf_frac=0.0)
    rng = np.random.default_rng(seed + 1)
    dg = rng.standard_normal(n)
    dH = rng.standard_normal((n, n))
    dH += dH.T
    dH *= 0.5 * np.linalg.eigvalsh(base.H)[0] / np.linalg.norm(dH, 2)  # H stays positive definite
    dG = 0.2 * rng.standard_normal((n_ineq, n))
    dC = 0.2 * rng.standard_normal((n_eq, n))
    slack = base.h - base.G @ x0
    for k in range(ticks):
        s = np.sin(2 * np.pi * k / ticks)
        G = base.G + s * dG
        C = base.C + s * dC
        yield QP(
            H=base.H + s * dH,
            g=base.g + 2.0 * s * dg,
            lb=base.lb,
            ub=base.ub,
            G=G,
            h=G @ x0 + slack * (1 + 0.5 * s),
            C=C,
            d=C @ x0,
        )


#: (backend, n_ineq, n_eq) of the warm-start sequences where a backend is known to fail.
#: (proxsuite's false PRIMAL_INFEASIBLE on ticks 39 and 51 of (4, 0) is re-checked by both the
#: direct backend and the qpsolvers adapter: see test_proxqp_double_checks_infeasibility_claims.)
KNOWN_BAD_SEQUENCES: dict[tuple[str, int, int], str] = {}
SEQUENCES = [
    pytest.param(
        *backend.values,
        n_ineq,
        n_eq,
        id=f"{backend.id}-m{n_ineq}-p{n_eq}",
        marks=[
            *backend.marks,
            *(
                [pytest.mark.xfail(strict=True, reason=KNOWN_BAD_SEQUENCES[key])]
                if (key := (backend.values[0], n_ineq, n_eq)) in KNOWN_BAD_SEQUENCES
                else []
            ),
        ],
    )
    for backend in BACKENDS
    for n_ineq, n_eq in [(0, 0), (4, 0), (3, 1)]
]


@pytest.mark.parametrize(("name", "tol", "n_ineq", "n_eq"), SEQUENCES)
def test_warm_started_sequence_matches_fresh_solves(name: str, tol: float, n_ineq: int, n_eq: int) -> None:
    persistent = new(name)
    active_sets = set()
    for qp in drifting(7, n_ineq, n_eq, ticks=60):
        warm = persistent.solve(qp)
        cold = new(name).solve(qp)
        assert warm.ok and cold.ok, (warm, cold)
        np.testing.assert_allclose(warm.x, cold.x, rtol=0, atol=2 * tol)
        active_sets.add((*cold.active_lower(qp, 1e-6), *cold.active_upper(qp, 1e-6)))
    assert len(active_sets) > 1, "the sequence never changed its active set"


#: (seed, n_ineq, n_eq, tick) of drifting() problems on which proxsuite claims PRIMAL_INFEASIBLE.
PROXSUITE_FALSE_INFEASIBLE = [(3, 4, 0, 39), (35, 3, 1, 31), (35, 8, 2, 4)]


@pytest.mark.parametrize("name", ["proxqp", "qpsolvers:proxqp"])
@pytest.mark.parametrize(("seed", "n_ineq", "n_eq", "tick"), PROXSUITE_FALSE_INFEASIBLE)
def test_proxqp_double_checks_infeasibility_claims(
    seed: int, n_ineq: int, n_eq: int, tick: int, name: str
) -> None:
    from proxsuite import proxqp

    qp = list(drifting(7, n_ineq, n_eq, ticks=60, seed=seed))[tick]
    x_star = certified_reference(qp, make("quadprog").solve(qp).x, tol=1e-7)
    # the raw proxsuite claim, so that this test notices when upstream fixes it
    raw = proxqp.dense.QP(7, n_eq, n_ineq, True)
    raw.settings.eps_abs = 1e-9
    raw.init(
        qp.H,
        qp.g,
        qp.C if n_eq else None,
        qp.d if n_eq else None,
        qp.G if n_ineq else None,
        np.full(n_ineq, -1e20) if n_ineq else None,
        qp.h if n_ineq else None,
        qp.lb,
        qp.ub,
    )
    raw.solve()
    assert raw.results.info.status == proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE
    assert_close(new(name).solve(qp), x_star, TOL[name])


def test_qpsolvers_proxqp_confirms_a_real_infeasibility_claim() -> None:
    """The adapter's second opinion says INFEASIBLE (not FAILED) when the claim is true."""
    qp = QP(
        H=np.eye(3),
        g=np.zeros(3),
        lb=np.full(3, -10.0),
        ub=np.full(3, 10.0),
        G=np.array([[1.0, 0, 0], [-1.0, 0, 0]]),
        h=np.array([-1.0, -1.0]),
    )
    assert new("qpsolvers:proxqp").solve(qp).status is SolveStatus.INFEASIBLE


#: random_qp() arguments on which a round-off row (below) misled proxsuite without the presolve:
#: SOLVED 4.9 (direct proxqp), 1.8 and 2.5 (qpsolvers:proxqp) away from the optimum.
ROUNDOFF_CASES = [(11, 6, 3, 0), (19, 4, 2, 1), (34, 4, 2, 1)]


def _roundoff_row_qp(case: tuple[int, int, int, int], h_row: float) -> tuple[QP, QP]:
    """(random QP plus one row of G that is 1e-17 noise, the QP without it).

    The row is ``1e-17·x*/‖x*‖ · x ≤ h_row``: zero to working precision (as a limit row that a
    null-space projection should annihilate), but read literally a half-space that cuts off x*.
    """
    plain = random_qp(*case)
    x_star = make("quadprog").solve(plain).x
    noise = 1e-17 * x_star / np.linalg.norm(x_star)
    qp = QP(
        H=plain.H, g=plain.g, lb=plain.lb, ub=plain.ub, G=np.vstack([plain.G, noise]),
        h=np.append(plain.h, h_row), C=plain.C, d=plain.d,
    )  # fmt: skip
    return qp, plain


@pytest.mark.parametrize(("name", "tol"), BACKENDS)
@pytest.mark.parametrize("case", ROUNDOFF_CASES, ids=[f"seed{c[0]}" for c in ROUNDOFF_CASES])
def test_roundoff_rows_do_not_constrain(name: str, tol: float, case: tuple[int, int, int, int]) -> None:
    """A row that is 0·x ≤ 0 to working precision constrains nothing, for every backend."""
    qp, plain = _roundoff_row_qp(case, 0.0)
    x_star = certified_reference(plain, make("quadprog").solve(plain).x, tol=1e-7)
    assert_close(new(name).solve(qp), x_star, tol)


def test_without_roundoff_rows_keeps_rows_that_matter() -> None:
    from qpkin.solvers.base import without_roundoff_rows

    qp, plain = _roundoff_row_qp(ROUNDOFF_CASES[0], 0.0)
    reduced = without_roundoff_rows(qp)
    np.testing.assert_array_equal(reduced.G, plain.G)
    np.testing.assert_array_equal(reduced.h, plain.h)
    assert without_roundoff_rows(plain) is plain
    kept, _ = _roundoff_row_qp(ROUNDOFF_CASES[0], -1.0)  # 0 ≤ −1: infeasible, for the backend
    assert without_roundoff_rows(kept) is kept
    # an absent row (h = +inf) must not make 0 ≤ −1 look like round-off
    infinite_h = QP(
        H=kept.H, g=kept.g, lb=kept.lb, ub=kept.ub, G=np.vstack([kept.G, np.ones(kept.n)]),
        h=np.append(kept.h, np.inf),
    )  # fmt: skip
    assert without_roundoff_rows(infinite_h) is infinite_h


@pytest.mark.parametrize("name", sorted(PERSISTENT))
def test_backend_object_reused_while_dims_stay_and_rebuilt_when_they_change(name: str) -> None:
    attr = PERSISTENT[name]
    solver = new(name)
    qps = list(drifting(6, 3, 0, ticks=10))
    solver.solve(qps[0])
    first = getattr(solver, attr)
    assert first is not None
    for qp in qps[1:]:
        assert solver.solve(qp).ok
        assert getattr(solver, attr) is first, "re-created although the dimensions did not change"

    # one more inequality row: new dimensions → a new backend object, and a correct answer
    qp = qps[-1]
    grown = QP(
        H=qp.H,
        g=qp.g,
        lb=qp.lb,
        ub=qp.ub,
        G=np.vstack([qp.G, np.ones(6)]),
        h=np.append(qp.h, -0.5),
    )
    sol = solver.solve(grown)
    second = getattr(solver, attr)
    assert second is not first
    assert_close(sol, make("quadprog").solve(grown).x, TOL[name])
    # back to the old dimensions: rebuilt again
    assert solver.solve(qp).ok
    assert getattr(solver, attr) is not second

    solver.reset()
    assert getattr(solver, attr) is None
    assert_close(solver.solve(qp), make("quadprog").solve(qp).x, TOL[name])


# ---------------------------------------------------------------------------------------------
# Infeasible and ill-posed problems


def _infeasible() -> Iterator[tuple[str, QP]]:
    box = {"lb": np.full(3, -10.0), "ub": np.full(3, 10.0)}
    yield "lb > ub", QP(H=np.eye(3), g=np.zeros(3), lb=np.array([1.0, -1, -1]), ub=np.array([0.0, 1, 1]))
    yield (
        "contradictory G rows",  # x₀ ≤ −1 and x₀ ≥ 1
        QP(
            H=np.eye(3),
            g=np.zeros(3),
            G=np.array([[1.0, 0, 0], [-1.0, 0, 0]]),
            h=np.array([-1.0, -1.0]),
            **box,
        ),
    )
    yield (
        "equality outside the box",  # x₀ = 20 with |x₀| ≤ 10
        QP(H=np.eye(3), g=np.zeros(3), C=np.array([[1.0, 0, 0]]), d=np.array([20.0]), **box),
    )


INFEASIBLE = list(_infeasible())


@pytest.mark.parametrize(("name", "tol"), BACKENDS)
@pytest.mark.parametrize(("label", "qp"), INFEASIBLE, ids=[c[0] for c in INFEASIBLE])
def test_infeasible_is_never_reported_solved(name: str, tol: float, label: str, qp: QP) -> None:
    solver = new(name)
    feasible = QP(H=np.eye(3), g=-np.ones(3), lb=np.full(3, -2.0), ub=np.full(3, 2.0))
    assert_close(solver.solve(feasible), np.ones(3), tol)  # a warm state to be disturbed
    sol = solver.solve(qp)
    assert_no_solution(sol)
    if name in DIRECT:
        assert sol.status is SolveStatus.INFEASIBLE, sol
    # the same solver object recovers on the next feasible problem
    assert_close(solver.solve(feasible), np.ones(3), tol)


@pytest.mark.parametrize("name", ["quadprog", "daqp", "osqp", "qpsolvers:quadprog"])
def test_indefinite_hessian_fails_cleanly(name: str) -> None:
    """An H that is not positive (semi)definite is FAILED, never an exception or a SOLVED."""
    qp = QP(H=np.diag([1.0, -1.0]), g=np.zeros(2), lb=np.full(2, -1.0), ub=np.full(2, 1.0))
    assert_no_solution(new(name).solve(qp))


@pytest.mark.parametrize("name", ["daqp", "osqp"])
def test_rejected_update_is_not_reported_as_the_old_solution(name: str) -> None:
    """DAQP and OSQP reject an indefinite H on *update* with an error code, after which their
    solve() still reports success for stale data: the backend must turn that into FAILED."""
    solver = new(name)
    good = QP(H=np.eye(2), g=np.array([-0.5, 0.5]), lb=np.full(2, -1.0), ub=np.full(2, 1.0))
    assert_close(solver.solve(good), np.array([0.5, -0.5]), 1e-6)
    bad = QP(H=np.diag([1.0, -1.0]), g=good.g, lb=good.lb, ub=good.ub)
    assert_no_solution(solver.solve(bad))
    assert_close(solver.solve(good), np.array([0.5, -0.5]), 1e-6)


def test_quadprog_positive_semidefinite_hessian_is_failed() -> None:
    """quadprog needs a strictly positive-definite H; nothing is added to make it so."""
    qp = QP(H=np.diag([1.0, 0.0]), g=np.array([1.0, 1.0]), lb=np.full(2, -1.0), ub=np.full(2, 1.0))
    sol = make("quadprog").solve(qp)
    assert sol.status is SolveStatus.FAILED
    assert np.all(np.isnan(sol.x))


def test_quadprog_programming_errors_propagate() -> None:
    """Only quadprog's numerical ValueErrors become a status; a shape mismatch is raised."""
    qp = QP(H=np.eye(3), g=np.zeros(2), lb=np.full(2, -1.0), ub=np.full(2, 1.0))
    with pytest.raises(ValueError, match="dimension"):
        make("quadprog").solve(qp)


def test_solved_helper_downgrades_non_finite_x_to_failed() -> None:
    from qpkin.solvers.base import solved

    qp = QP(H=np.eye(2), g=np.zeros(2), lb=np.full(2, -1.0), ub=np.full(2, 1.0))
    assert solved(qp, np.array([0.0, 0.0]), "x").status is SolveStatus.SOLVED
    for bad in (np.array([np.nan, 0.0]), np.array([np.inf, 0.0]), np.zeros(3)):
        sol = solved(qp, bad, "x")
        assert sol.status is SolveStatus.FAILED
        assert sol.x.shape == (2,)
        assert np.all(np.isnan(sol.x))
