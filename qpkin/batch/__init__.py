"""Offline runs of a configuration over many inputs, on Ray (``pip install 'qpkin[batch]'``).

- :func:`run`: retarget a dataset of trajectory files (and sweep a grid of settings); each
  file runs exactly as ``qpkin run`` would (:mod:`qpkin.batch.execute`).
- :func:`reach`: a reachability and manipulability map of a frame over a grid of positions.

See docs/batch.md. The core of qpkin never imports this package.
"""

from __future__ import annotations

from .reachability import GridSpec, ReachResult, reach
from .retarget import BatchResult, run

__all__ = ["BatchResult", "GridSpec", "ReachResult", "reach", "run"]
