"""Warm parts: a worker's built controllers and plants, kept per configuration and reused.

A worker that runs many files of one configuration builds its
:class:`~qpkin.run.runner.RunParts` (controller, plant, the reference's robot: three MuJoCo
models compiled, the tasks and limits bound, the solver backends created) once per
configuration and puts them back to their **as-built state** before every file, so a file's
trajectory is bit for bit the one a fresh build gives (the one ``qpkin run`` gives).

The as-built state is recorded right after the build (:class:`Pristine`):

- the controller's, every task's and every limit's attributes (deep copies; the robot, the
  tasks and the limits themselves are kept by reference), restored by replacing each
  object's ``__dict__`` with a fresh deep copy of the record, so targets a file set, the
  previous command, the tick count and anything added during a run are gone;
- the solver backends and the tick's buffers (:class:`~qpkin.hierarchy.TickProblem`,
  :class:`~qpkin.limits.LimitSet`) are made anew, as the controller's constructor makes them
  (no warm-start state survives);
- the plant is reset to q0 at rest (``plant.reset``: what its constructor ends with);
- the robots need nothing: their only state is the kinematics of the last θ, recomputed from θ.

Key: the configuration without its ``trajectory`` and ``run`` sections (the parts do not
depend on them), with the directory its relative paths resolve against, so each grid point
of a sweep has its own parts. At most :data:`MAX_CONFIGS` configurations are kept per worker
(least recently used dropped).

Guard: a new entry is checked once, on the file that creates it, by running
:data:`CHECK_TICKS` ticks on the fresh parts, restoring, running them again and comparing the
joint trajectories bit for bit; a configuration whose parts do not come back identical (or
cannot be recorded) is built fresh for every file instead (``warm`` is False in the job's
metrics).
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import QpkinConfig
from ..run.runner import RunParts, build_parts
from ..run.runner import run as run_loop
from ..solvers import make

__all__ = ["CHECK_TICKS", "MAX_CONFIGS", "Pristine", "WarmParts", "parts_key"]

#: Configurations (grid points) whose parts a worker keeps.
MAX_CONFIGS = 8
#: Ticks of the one-time check that restored parts run like fresh ones.
CHECK_TICKS = 20


def parts_key(cfg: QpkinConfig) -> str:
    """sha256 of the configuration without ``trajectory`` and ``run``, and its base directory."""
    body = cfg.model_dump(mode="json", exclude={"trajectory", "run"})
    base = str(getattr(cfg, "_base_dir", None) or Path.cwd())
    text = json.dumps([body, base], sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _record(obj: Any, keep: dict[int, Any]) -> dict[str, Any]:
    """A deep copy of ``obj.__dict__`` that shares the objects in ``keep`` (by id)."""
    return copy.deepcopy(vars(obj), dict(keep))


def _views(value: Any) -> list[np.ndarray[Any, Any]]:
    """The numpy views (arrays that share another array's memory, such as the robot's MuJoCo
    buffers) in ``value``, through tuples, lists and dicts: shared on restore, never copied,
    so that they keep reading the live buffers."""
    if isinstance(value, np.ndarray):
        return [value] if value.base is not None else []
    if isinstance(value, (tuple, list)):
        return [v for item in value for v in _views(item)]
    if isinstance(value, dict):
        return [v for item in value.values() for v in _views(item)]
    return []


def _restore(obj: Any, saved: dict[str, Any], keep: dict[int, Any]) -> None:
    state = copy.deepcopy(saved, dict(keep))
    obj.__dict__.clear()
    obj.__dict__.update(state)


class Pristine:
    """The as-built state of a :class:`~qpkin.run.runner.RunParts` (module docstring)."""

    def __init__(self, parts: RunParts, q0: np.ndarray[Any, Any]) -> None:
        ctrl = parts.controller
        self.q0 = np.array(q0, dtype=np.float64)
        # shared, never copied: the robots, the tasks, the limits, the solvers, the buffers
        keep: dict[int, Any] = {id(ctrl.robot): ctrl.robot, id(parts.reference_robot): parts.reference_robot}
        for obj in (*ctrl.tasks.values(), *ctrl.limits):
            keep[id(obj)] = obj
        for obj in (*ctrl.tasks.values(), *ctrl.limits):
            for view in _views(vars(obj)):  # e.g. a task's views of the robot's frame poses
                keep[id(view)] = view
        # what the constructor builds afresh (restore rebuilds it), shared rather than copied
        for name in ("_solvers", "_problem", "_limit_set", "_task_slots", "_damped"):
            keep[id(getattr(ctrl, name))] = getattr(ctrl, name)
        self._keep = keep
        self._tasks = {name: _record(t, keep) for name, t in ctrl.tasks.items()}
        self._limits = [_record(lim, keep) for lim in ctrl.limits]
        self._ctrl = _record(ctrl, keep)

    def restore(self, parts: RunParts) -> None:
        """Put the parts back to the recorded state (module docstring)."""
        ctrl = parts.controller
        for name, t in ctrl.tasks.items():
            _restore(t, self._tasks[name], self._keep)
        for lim, saved in zip(ctrl.limits, self._limits, strict=True):
            _restore(lim, saved, self._keep)
        _restore(ctrl, self._ctrl, self._keep)
        ctrl._solvers = [make(ctrl.solver_name) for _ in ctrl._solvers]
        ctrl._bind_buffers()
        parts.plant.reset(self.q0)


@dataclass
class _Entry:
    parts: RunParts
    pristine: Pristine | None  # None: built fresh for every file (the check failed)


def _same_run(a: Any, b: Any) -> bool:
    la, lb = a.log, b.log
    return bool(
        la.ticks == lb.ticks
        and np.array_equal(la.q, lb.q)
        and np.array_equal(la.qdot_cmd, lb.qdot_cmd)
        and np.array_equal(la.qdot_meas, lb.qdot_meas)
        and la.status == lb.status
    )


class WarmParts:
    """A worker's parts per configuration: :meth:`get` returns them in their as-built state."""

    def __init__(self, max_configs: int = MAX_CONFIGS) -> None:
        self.max_configs = max(1, int(max_configs))
        self._entries: OrderedDict[str, _Entry] = OrderedDict()
        #: files that got reused parts / fresh ones, and entries whose check failed
        self.hits = 0
        self.builds = 0
        self.refused: list[str] = []

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, cfg: QpkinConfig) -> tuple[RunParts, bool]:
        """Parts for a run of ``cfg`` in their as-built state, and whether they were reused."""
        key = parts_key(cfg)
        entry = self._entries.get(key)
        if entry is None:
            self.builds += 1
            entry = self._new_entry(cfg, key)
            return (entry.parts if entry.pristine is not None else build_parts(cfg)), False
        self._entries.move_to_end(key)
        if entry.pristine is None:
            self.builds += 1
            return build_parts(cfg), False
        entry.pristine.restore(entry.parts)
        self.hits += 1
        return entry.parts, True

    def _new_entry(self, cfg: QpkinConfig, key: str) -> _Entry:
        """Build, record and check the parts of a new configuration (module docstring)."""
        parts = build_parts(cfg)
        q0 = cfg.initial_q(parts.controller.robot)
        try:
            pristine: Pristine | None = Pristine(parts, q0)
        except (TypeError, ValueError, copy.Error):  # an attribute that cannot be copied
            pristine = None
        if pristine is not None:
            ticks = CHECK_TICKS * parts.controller.dt
            first = run_loop(cfg, duration=ticks, parts=parts)
            pristine.restore(parts)
            second = run_loop(cfg, duration=ticks, parts=parts)
            pristine.restore(parts)
            if not _same_run(first, second):
                pristine = None
        if pristine is None:
            self.refused.append(key)
        entry = _Entry(parts, pristine)
        self._entries[key] = entry
        while len(self._entries) > self.max_configs:
            self._entries.popitem(last=False)
        return entry
