"""The multi-task trajectory CSV: one time column and one target column group per task.

A file drives several tasks of a configuration at once (e.g. a recorded wrist pose and elbow
position, or a tool pose and a posture). Its header names, besides ``t`` (s, strictly
increasing), one column group per driven task, ``<task>.<key>``:

| task kind                | columns of its group                       | units            |
|--------------------------|--------------------------------------------|------------------|
| frame, relative_frame    | ``x, y, z, qw, qx, qy, qz``                | m, unit quaternion (scalar first) |
| position, look_at        | ``x, y, z`` (look_at: the point looked at) | m, world         |
| orientation              | ``qw, qx, qy, qz``                         | unit quaternion  |
| posture                  | one column per task joint, ``<joint>``     | rad              |

e.g. ``t,tcp.x,tcp.y,tcp.z,tcp.qw,tcp.qx,tcp.qy,tcp.qz,posture.joint1,...``. A group must be
complete; tasks without a group keep their configured targets. Cartesian groups become a
:class:`~qpkin.trajectory.Waypoints` spline (C², clamped ends, analytic twist), a posture group
a :class:`JointWaypoints` spline; each drives its task through a
:class:`~qpkin.config.references.Reference` with the configuration's ``feedforward`` flag.
The file form with the columns ``t,x,y,z,qw,qx,qy,qz`` (no task prefix) is the single-task
waypoints CSV of :meth:`~qpkin.trajectory.Waypoints.from_csv`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..controller import Controller
from ..errors import InvalidInput
from ..robot import Robot
from ..tasks import KINDS, PoseReferenced
from ..trajectory import Waypoints, read_csv_table
from . import models as m
from .references import JointSample, Reference

Array = NDArray[np.float64]

__all__ = ["GROUP_COLUMNS", "JointWaypoints", "References", "group_columns", "read_multi_task"]

#: The columns of a Cartesian task's group, by the wire kind of its targets (``target_wire``):
#: every registered :class:`~qpkin.tasks.PoseReferenced` kind with one of these is drivable.
GROUP_COLUMNS: dict[str, tuple[str, ...]] = {
    "frame": ("x", "y", "z", "qw", "qx", "qy", "qz"),
    "position": ("x", "y", "z"),
    "orientation": ("qw", "qx", "qy", "qz"),
}
_FIELD = "trajectory.csv"


class JointWaypoints:
    """A posture reference through timed joint waypoints: a clamped cubic spline per joint.

    θ_d(t) = spline(t) (rad), θ̇_d(t) = spline'(t) (rad/s), with θ̇_d = 0 at the first and last
    time; outside [t_first, t_last] the end posture is held with zero velocity.
    """

    def __init__(self, times: Array, q: Array) -> None:
        self.times = np.asarray(times, dtype=np.float64)
        self.q = np.asarray(q, dtype=np.float64)
        from scipy.interpolate import CubicSpline  # here: scipy only for a config that needs it

        self._spline = CubicSpline(self.times, self.q, axis=0, bc_type="clamped")

    @property
    def duration(self) -> float:
        """Time of the last waypoint (s)."""
        return float(self.times[-1])

    def sample(self, t: float) -> JointSample:
        """θ_d and θ̇_d at t (s)."""
        x = float(t)
        if x <= self.times[0] or x >= self.times[-1]:
            k = 0 if x <= self.times[0] else -1
            return JointSample(self.q[k].copy(), np.zeros(self.q.shape[1]))
        return JointSample(
            np.asarray(self._spline(x), dtype=np.float64), np.asarray(self._spline(x, 1), dtype=np.float64)
        )


class References:
    """Several references applied in order each tick (one per driven task)."""

    def __init__(self, references: Sequence[Reference]) -> None:
        self.references = tuple(references)

    @property
    def duration(self) -> float:
        """The end time of the longest reference (s)."""
        return max((r.trajectory.duration for r in self.references), default=0.0)

    def apply(self, controller: Controller, t: float) -> dict[str, Any]:
        """Set every driven task's target for time t (s); returns the keys sent, by task."""
        return {r.task: r.apply(controller, t) for r in self.references}


def group_columns(spec: Any, robot: Robot) -> tuple[str, ...]:
    """The column keys (without the ``<task>.`` prefix) of a task's group; () if not drivable."""
    cls = KINDS.get(spec.kind)
    if issubclass(cls, PoseReferenced) and cls.target_wire in GROUP_COLUMNS:
        return GROUP_COLUMNS[cls.target_wire]
    if spec.kind == "posture":
        joints = getattr(spec, "joints", None)
        return tuple(joints) if joints is not None else robot.joint_names
    return ()


def read_multi_task(path: Path, cfg: m.ConfigBase, robot: Robot, feedforward: bool) -> References:
    """The references of a multi-task CSV (module docstring) for the tasks of ``cfg``.

    Errors are :class:`~qpkin.errors.InvalidInput` on ``trajectory.csv`` naming the file and
    line: unknown task or column, incomplete group, no group at all, the errors of
    :func:`~qpkin.trajectory.read_csv_table` and of :class:`~qpkin.trajectory.Waypoints`.
    """
    specs = {t.name: t for t in cfg.tasks}
    drivable = {name: group_columns(s, robot) for name, s in specs.items()}
    drivable = {k: v for k, v in drivable.items() if v}

    def check_header(header: list[str]) -> list[str]:
        problems: list[str] = []
        if "t" not in header:
            problems.append("missing column t")
        groups: dict[str, set[str]] = {}
        for col in header:
            if col == "t":
                continue
            task, dot, key = col.partition(".")
            if not dot or task not in drivable:
                problems.append(
                    f"column {col!r} is not <task>.<key> of a drivable task; tasks: {', '.join(drivable)}"
                )
                continue
            if key not in drivable[task]:
                problems.append(
                    f"column {col!r}: task {task!r} ({specs[task].kind}) has the columns "
                    f"{', '.join(task + '.' + c for c in drivable[task])}"
                )
                continue
            groups.setdefault(task, set()).add(key)
        for task, keys in groups.items():
            missing = [c for c in drivable[task] if c not in keys]
            if missing:
                problems.append(f"task {task!r} misses {', '.join(task + '.' + c for c in missing)}")
        if not groups and not problems:
            problems.append("no task column group")
        return problems

    table = read_csv_table(path, _FIELD, check_header, "t and one column group <task>.<key> per task")
    times = table.column_array(("t",))[:, 0]
    refs: list[Reference] = []
    tasks = [name for name in specs if any(c.startswith(name + ".") for c in table.header)]
    for name in tasks:
        kind = specs[name].kind
        cols = drivable[name]
        block = table.column_array([f"{name}.{c}" for c in cols])
        try:
            if kind == "posture":
                for k in range(1, times.shape[0]):
                    if not times[k] > times[k - 1]:
                        raise InvalidInput(
                            _FIELD, f"line {table.lines[k]}: time is not greater than the previous one"
                        )
                traj: Any = JointWaypoints(times, block)
            else:
                n = times.shape[0]
                pos = block[:, :3] if "x" in cols else np.zeros((n, 3))
                quat = block[:, cols.index("qw") : cols.index("qw") + 4] if "qw" in cols else _unit(n)
                traj = Waypoints(times, pos, quat)
        except InvalidInput as exc:
            raise InvalidInput(_FIELD, f"{path}: task {name!r}: {exc.problem}") from None
        refs.append(Reference(name, kind, traj, feedforward))
    return References(refs)


def _unit(n: int) -> Array:
    q = np.zeros((n, 4))
    q[:, 0] = 1.0
    return q
