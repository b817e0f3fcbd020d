"""One adapter per library behind :class:`benchmarks.common.Adapter`.

Each module imports its library lazily (inside ``setup``), so the harness runs with whatever
peers are installed; :func:`make_adapter` builds one by library name.
"""

from __future__ import annotations

from typing import Any

from benchmarks.common import Adapter


def make_adapter(library: str, label: str, **options: Any) -> Adapter:
    """The adapter of ``library`` ("qpkin", "mink", "pink", "placo") with its options."""
    if library == "qpkin":
        from benchmarks.peers.qpkin_adapter import QpkinAdapter

        return QpkinAdapter(label, **options)
    if library == "mink":
        from benchmarks.peers.mink_adapter import MinkAdapter

        return MinkAdapter(label, **options)
    if library == "pink":
        from benchmarks.peers.pink_adapter import PinkAdapter

        return PinkAdapter(label, **options)
    if library == "placo":
        from benchmarks.peers.placo_adapter import PlacoAdapter

        return PlacoAdapter(label, **options)
    raise ValueError(f"unknown library {library!r}; known: qpkin, mink, pink, placo")
