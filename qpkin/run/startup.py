"""The start-up of ``qpkin run``: what a one-shot process can skip before its first tick.

Two things cost a warm ``qpkin run`` time without changing what it computes:

- **The garbage collector during the imports.** Importing pydantic, MuJoCo and numba (and
  numba's target, which imports scipy.linalg) allocates ~3·10⁵ long-lived objects; the
  collector walks the growing heap again and again while they load (0.1–0.4 s on a 2-core
  machine, measured with ``gc.callbacks``). :func:`collector_paused` turns it off for the
  start-up and then *freezes* that heap (``gc.freeze()``: later collections skip it) instead of
  collecting it, so the loop runs with the collector on and only the objects it creates are
  ever scanned. A cycle of garbage made during the imports stays until the process exits: a
  few kB in a process that exits after one run.
- **MuJoCo's OpenGL context.** ``import mujoco`` loads glfw and its C header parser (≈0.1 s) to
  offer ``mujoco.GLContext`` unless ``MUJOCO_GL`` says ``disable``; ``qpkin run`` never renders
  with MuJoCo (the view draws with rerun). :func:`import_mujoco_headless` imports it with
  ``MUJOCO_GL=disable`` and restores the variable, unless the user set ``MUJOCO_GL`` or MuJoCo
  is already imported.
"""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def collector_paused() -> Iterator[None]:
    """Run the block with the garbage collector off, then freeze the heap and turn it back on.

    It is only turned back on if it was on when the block started.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if was_enabled:
            gc.enable()


def import_mujoco_headless() -> None:
    """``import mujoco`` without its OpenGL context (module docstring); a no-op when MuJoCo is
    imported already or ``MUJOCO_GL`` is set."""
    if "mujoco" in sys.modules or "MUJOCO_GL" in os.environ:
        return
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco  # noqa: F401
    finally:
        del os.environ["MUJOCO_GL"]
