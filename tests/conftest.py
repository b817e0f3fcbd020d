"""Shared fixtures and helpers for the qpkin test suite.

- A hypothesis profile ``ci`` (derandomized, no deadline) is registered and loaded, so every
  property test is reproducible run to run.
- Robots are built fresh for each use (``Robot.builtin`` takes ~3 ms): a robot owns its
  ``MjData``, so sharing one between tests would share kinematic state.
- Random numbers come only from ``np.random.default_rng(seed)`` with explicit seeds.
- :func:`make_controller` builds a controller whose problems really reach the named solver
  backend (qpkin otherwise takes the exact unconstrained minimiser of a level when it is
  feasible, and no backend runs); the pseudo-backend :data:`SHORTCUT` names that exact path.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import settings
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

import qpkin
from qpkin.solvers import available, make

Array = NDArray[np.float64]

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("ci")

ROBOTS: tuple[str, ...] = ("panda", "iiwa14", "ur5e", "planar3r")

#: Installed solver backends (direct ones and "qpsolvers:<name>").
SOLVERS: tuple[str, ...] = tuple(available())
#: Pseudo-backend: the controller's exact unconstrained shortcut (x = −H⁻¹g when feasible).
SHORTCUT = "shortcut"
#: Every way a level can be solved: each backend, forced, plus the shortcut path.
SOLVE_PATHS: tuple[str, ...] = (SHORTCUT, *SOLVERS)

#: Options for backends built by these tests. qpsolvers otherwise runs each solver with its own
#: (loose) defaults. OSQP's polishing prints a line per solve even with verbose=False, so it is
#: off (as in qpkin's own OSQP backend); eps 1e-10 gives the accuracy instead.
SOLVER_OPTIONS: dict[str, dict[str, Any]] = {
    "qpsolvers:proxqp": {"eps_abs": 1e-9, "check_duality_gap": True, "eps_duality_gap_abs": 1e-9},
    "qpsolvers:osqp": {
        "eps_abs": 1e-10,
        "eps_rel": 1e-10,
        "polishing": False,
        "max_iter": 20000,
        "verbose": False,
    },
}
#: Iterative (first-order / proximal) backends: they stop on a dual residual of ~1e-9, so along
#: a direction where the Hessian has eigenvalue λ (the damping, in a redundant arm's task null
#: space) their x is only accurate to ~eps/λ. Tolerance tables use this to scale their bound.
ITERATIVE: frozenset[str] = frozenset(
    {"proxqp", "osqp", "qpsolvers:proxqp", "qpsolvers:osqp"}
)
#: Frame rows a 3-DoF planar arm can control: x, y and the rotation about z.
PLANAR_MASK = (True, True, False, False, False, True)


def _has_shortcut() -> bool:
    return "shortcut" in inspect.signature(qpkin.Controller).parameters


def make_solver(name: str) -> qpkin.solvers.Solver:
    """A backend instance with the options of :data:`SOLVER_OPTIONS`."""
    return make(name, **SOLVER_OPTIONS.get(name, {}))


def make_controller(
    robot: qpkin.Robot,
    tasks: Sequence[qpkin.tasks.Task],
    limits: Sequence[qpkin.limits.Limit] = (),
    *,
    solver: str | None = None,
    **kw: Any,
) -> qpkin.Controller:
    """A controller on ``solver`` (a backend name, :data:`SHORTCUT`, or None for the default).

    For a backend name, every level goes to that backend (the unconstrained shortcut is off),
    built with :data:`SOLVER_OPTIONS`.
    """
    if solver is None or solver == SHORTCUT:
        return qpkin.Controller(robot, tasks, limits, **kw)
    if _has_shortcut():
        kw.setdefault("shortcut", False)
    ctrl = qpkin.Controller(robot, tasks, limits, solver=solver, **kw)
    ctrl._solvers = [make_solver(solver) for _ in ctrl._solvers]
    return ctrl


def used_solvers(ctrl: qpkin.Controller) -> set[str]:
    """Names of what solved the levels of the last tick (``"unconstrained"`` for the shortcut)."""
    assert ctrl.last_result is not None
    return {s.solver for s in ctrl.last_result.solutions}


def assert_solved_by(ctrl: qpkin.Controller, solver: str) -> None:
    """The last tick's levels were solved by ``solver`` (so the test exercised it)."""
    want = "unconstrained" if solver == SHORTCUT else solver
    got = used_solvers(ctrl)
    assert got == {want}, f"levels solved by {got}, expected {want}"


@pytest.fixture(autouse=True)
def _quiet_qpsolvers() -> Any:
    """qpsolvers warns on every dense→sparse conversion for OSQP: not what these tests test."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Converted matrix.*")
        yield


# ---------------------------------------------------------------------------------------------
# configurations
# ---------------------------------------------------------------------------------------------


def sigma_min(J: Array) -> float:
    """Smallest singular value of J."""
    return float(np.linalg.svd(J, compute_uv=False).min())


def random_config(
    robot: qpkin.Robot,
    rng: np.random.Generator,
    *,
    margin: float = 0.3,
    spread: float = 0.8,
    min_sigma: float = 0.08,
    frame: str = "tcp",
    rows: Sequence[bool] | None = None,
    tries: int = 1000,
) -> Array:
    """A random q at least ``margin`` rad inside the limits, near ``q_home`` (±``spread``), whose
    body Jacobian of ``frame`` (rows ``rows``) has σ_min ≥ ``min_sigma`` (away from singularities).
    """
    lo = np.maximum(robot.q_min + margin, robot.q_home - spread)
    hi = np.minimum(robot.q_max - margin, robot.q_home + spread)
    for _ in range(tries):
        q = rng.uniform(lo, hi)
        J = robot.jacobian(q, frame, "body")
        if rows is not None:
            J = J[np.asarray(rows)]
        if sigma_min(J) >= min_sigma:
            return q
    raise AssertionError(f"no configuration with σ_min ≥ {min_sigma} found for {robot.name}")


def random_pose_offset(rng: np.random.Generator, lin: float, ang: float) -> Array:
    """A random rigid displacement: translation of norm ``lin`` (m), rotation of ``ang`` (rad)."""
    p = rng.normal(size=3)
    w = rng.normal(size=3)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(ang * w / np.linalg.norm(w)).as_matrix()
    T[:3, 3] = lin * p / np.linalg.norm(p)
    return T


# ---------------------------------------------------------------------------------------------
# finite differences (independent of qpkin.se3: rotations go through scipy)
# ---------------------------------------------------------------------------------------------


def rotvec(R: Array) -> Array:
    """vee(log R) through scipy (independent of qpkin.se3)."""
    return np.asarray(Rotation.from_matrix(R).as_rotvec())


def central_difference(f: Callable[[Array], Array], q: Array, h: float) -> Array:
    """(f(q + h e_i) − f(q − h e_i)) / 2h, one column per coordinate of q."""
    cols = []
    for i in range(q.shape[0]):
        dq = np.zeros_like(q)
        dq[i] = h
        cols.append((np.asarray(f(q + dq)) - np.asarray(f(q - dq))) / (2.0 * h))
    return np.array(cols).T


def fd_world_aligned_jacobian(robot: qpkin.Robot, q: Array, frame: str, h: float) -> Array:
    """(ṗ, ω) per joint by central differences of fk; ω from vee(log(R(q+h) R(q−h)ᵀ)) / 2h."""
    cols = []
    for i in range(robot.n):
        dq = np.zeros(robot.n)
        dq[i] = h
        Tp, Tm = robot.fk(q + dq, frame), robot.fk(q - dq, frame)
        v = (Tp[:3, 3] - Tm[:3, 3]) / (2.0 * h)
        w = rotvec(Tp[:3, :3] @ Tm[:3, :3].T) / (2.0 * h)
        cols.append(np.concatenate((v, w)))
    return np.array(cols).T


@pytest.fixture
def rng(request: pytest.FixtureRequest) -> np.random.Generator:
    """A generator seeded from the test's node id: stable run to run, different per test."""
    seed = sum(ord(c) * (i + 1) for i, c in enumerate(request.node.nodeid)) % (2**32)
    return np.random.default_rng(seed)


#: Known backend limitations, run as strict xfails so that a fix upstream shows up as XPASS.
#: Each names the test node id fragment and why it fails (see docs/solvers.md).
KNOWN_BACKEND_LIMITATIONS: dict[str, str] = {}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        for fragment, reason in KNOWN_BACKEND_LIMITATIONS.items():
            if item.nodeid.endswith(fragment):
                item.add_marker(pytest.mark.xfail(strict=True, reason=reason))
