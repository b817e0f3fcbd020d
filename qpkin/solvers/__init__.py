"""QP solver backends behind one :class:`Solver` protocol.

Usage::

    from qpkin import solvers

    solver = solvers.make(solvers.DEFAULT)   # or "proxqp", "osqp", "qpsolvers:quadprog", …
    solution = solver.solve(qp)              # a qpkin.qp.Solution; check solution.ok

:func:`make` builds a backend by name, :func:`available` lists what is installed
(:func:`is_available` checks one name),
:func:`register` adds a backend from outside qpkin, :data:`DEFAULT`
is the fastest backend on ``benchmarks/solvers.py``. See :mod:`qpkin.solvers.registry`.
"""

from __future__ import annotations

from qpkin.solvers.base import Solver
from qpkin.solvers.registry import DEFAULT, available, is_available, make, register

__all__ = ["DEFAULT", "Solver", "available", "is_available", "make", "register"]
