"""The explicit solver registry: backend name → (factory, import check).

There is no discovery: a backend exists because it has a line in :data:`DIRECT`, or because
:func:`register` added it (a backend that lives outside qpkin; docs/extending.md). Importing this
module imports no solver library; each backend imports its library when it is constructed, and its
``is_installed`` check tries that import, so a missing library shows up as
:class:`~qpkin.errors.SolverUnavailable` from :func:`make`, never as an ImportError from
``import qpkin``.

Besides the direct backends, every solver that qpsolvers reports as installed is reachable as
``"qpsolvers:<name>"`` through the generic adapter.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from qpkin.errors import InvalidInput, SolverUnavailable
from qpkin.solvers import daqp_backend, osqp_backend, proxqp, qpsolvers_backend, quadprog_backend
from qpkin.solvers.base import Solver


@dataclass(frozen=True)
class Backend:
    """One registry entry: how to build the backend, and how to tell whether it can be built."""

    factory: Callable[..., Solver]
    is_installed: Callable[[], bool]


#: The direct backends, in the order :func:`available` lists them.
DIRECT: dict[str, Backend] = {
    proxqp.NAME: Backend(proxqp.ProxQPSolver, proxqp.is_installed),
    osqp_backend.NAME: Backend(osqp_backend.OSQPSolver, osqp_backend.is_installed),
    daqp_backend.NAME: Backend(daqp_backend.DAQPSolver, daqp_backend.is_installed),
    quadprog_backend.NAME: Backend(quadprog_backend.QuadprogSolver, quadprog_backend.is_installed),
}

#: The name of the backend that qpkin uses unless told otherwise: the fastest one on
#: ``benchmarks/solvers.py`` (n = 7 controller problems, warm-started sequences).
DEFAULT = "daqp"


def register(
    name: str, factory: Callable[..., Solver], is_installed: Callable[[], bool] = lambda: True
) -> None:
    """Add a backend under ``name``: :func:`make` then builds it with ``factory(**options)``, and
    YAML ``controller.solver`` accepts the name while ``is_installed()`` is true.

    Raises :class:`~qpkin.errors.InvalidInput` when the name is empty, starts with the
    qpsolvers prefix, or is taken by another factory (registering the same factory again is a
    no-op).
    """
    if not name or name.startswith(qpsolvers_backend.PREFIX):
        raise InvalidInput("solver.name", f"not a backend name: {name!r}")
    old = DIRECT.get(name)
    if old is not None and old.factory is not factory:
        raise InvalidInput("solver.name", f"backend {name!r} is already registered")
    DIRECT[name] = Backend(factory, is_installed)


def available() -> list[str]:
    """Installed direct backends, then ``"qpsolvers:<name>"`` for each solver qpsolvers reports."""
    names = [name for name, backend in DIRECT.items() if backend.is_installed()]
    names += [qpsolvers_backend.PREFIX + s for s in qpsolvers_backend.solver_names()]
    return names


def is_available(name: str) -> bool:
    """True when :func:`available` lists ``name``, importing only that backend's library (a
    direct backend) or qpsolvers (a ``"qpsolvers:<name>"``): the check of a configured solver."""
    backend = DIRECT.get(name)
    if backend is not None:
        return backend.is_installed()
    if name.startswith(qpsolvers_backend.PREFIX):
        return name[len(qpsolvers_backend.PREFIX) :] in qpsolvers_backend.solver_names()
    return False


def make(name: str, **options: Any) -> Solver:
    """Build the backend ``name`` with backend-specific ``options``.

    Raises :class:`~qpkin.errors.SolverUnavailable` (listing the installed backends) when ``name``
    is unknown or its library cannot be imported. Unknown options raise TypeError.
    """
    backend = DIRECT.get(name)
    try:
        if backend is not None:
            if backend.is_installed():
                return backend.factory(**options)
        elif name.startswith(qpsolvers_backend.PREFIX):
            inner = name[len(qpsolvers_backend.PREFIX) :]
            if inner in qpsolvers_backend.solver_names():
                return qpsolvers_backend.QpsolversSolver(inner, **options)
    except ImportError:  # the import check passed but the library still failed to load
        pass
    raise SolverUnavailable(name, available())
