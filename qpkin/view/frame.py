"""What the view draws at one instant: :class:`ViewFrame`, a small copy taken off the tick.

A frame is built from what the tick already computed (the measured θ, the command's status,
errors, active limits and solve time) plus each Cartesian task's target. It holds copies, so
the controller can go on while a frame travels to the view's process. Nothing here imports a
drawing library: the run loop and the telemetry client build frames, the view adapter draws
them.

Units: t in s, θ in rad, errors as the controller reports them (m, rad), solve time in s,
target poses as 4×4 ``T_wd`` (a position-only target is a pose with identity rotation),
obstacle poses as 4×4 ``T_wo``, distances in m.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Segment:
    """A closest-distance segment between two bodies (or a body and an obstacle).

    ``p_a`` and ``p_b`` are the witness points in the world (m), ``distance`` their distance
    (m; negative when penetrating). The view draws every segment a frame carries
    (:func:`segments`: the pairs of a collision limit within its d_influence).
    """

    p_a: Array
    p_b: Array
    distance: float


@dataclass(frozen=True)
class ViewFrame:
    """One instant of a run or a served session, as the view draws it."""

    tick: int
    t: float
    q: Array
    status: str
    solve_time_s: float
    errors: Mapping[str, Array]
    targets: Mapping[str, Array]
    active_limits: tuple[str, ...] = ()
    segments: Mapping[str, Segment] = field(default_factory=dict)
    final: bool = False
    #: Obstacle name → its pose T_wo (4×4, m) at this instant.
    obstacles: Mapping[str, Array] = field(default_factory=dict)
    #: task → why it makes no progress (Command.stalled: "unreachable", "held by …")
    stalled: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class ObstacleShape:
    """What the view needs to draw an obstacle: its name, shape and MuJoCo size (m)."""

    name: str
    shape: str
    size: tuple[float, ...]


def obstacle_shapes(scene: Any) -> tuple[ObstacleShape, ...]:
    """The obstacles of a controller's scene (``Controller.scene``; None: no obstacles), as the
    view draws them."""
    if scene is None:
        return ()
    return tuple(
        ObstacleShape(name, o.shape, tuple(float(x) for x in o.size)) for name, o in scene.obstacles.items()
    )


def obstacle_poses(scene: Any) -> dict[str, Array]:
    """Obstacle name → its current pose T_wo (a copy), from a controller's scene (None: none)."""
    if scene is None:
        return {}
    return {name: np.array(o.pose, dtype=np.float64) for name, o in scene.obstacles.items()}


def segments(scene: Any, distances: Mapping[str, float]) -> dict[str, Segment]:
    """The closest-distance segment of each pair ``"geomA|geomB"`` of ``distances``.

    The witness points come from ``mujoco.mj_geomDistance`` on the controller's scene
    (``Controller.scene``) as the last tick left it (its geoms at the measured θ, the
    obstacles where they were), ``fromto`` = (point on A, point on B) in the world (m).
    """
    import mujoco

    out: dict[str, Segment] = {}
    fromto = np.zeros(6)
    for pair, d in distances.items():
        a, _, b = pair.partition("|")
        ia, ib = scene.index.get(a), scene.index.get(b)
        if ia is None or ib is None:
            continue
        dist = mujoco.mj_geomDistance(scene.model, scene.data, ia, ib, float(d) + 1.0, fromto)
        out[pair] = Segment(fromto[:3].copy(), fromto[3:].copy(), float(dist))
    return out

def position_pose(p: Any) -> Array:
    """A 4×4 pose with identity rotation at the point p (m): how position targets are drawn."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(p, dtype=np.float64).reshape(3)
    return T


def task_targets(tasks: Mapping[str, Any]) -> dict[str, Array]:
    """The current target of every Cartesian task of a controller, as 4×4 poses (copies).

    Frame tasks give ``target_pose`` (in the world, or in the task's ``root`` frame for a
    relative task: :class:`TaskFrame` says which), position tasks ``target_position`` (identity
    rotation), orientation tasks ``target_rotation`` (NaN translation: drawn at the current
    frame). Tasks without a target yet and joint-space tasks are left out.
    """
    out: dict[str, Array] = {}
    for name, task in tasks.items():
        pose = getattr(task, "target_pose", None)
        point = getattr(task, "target_position", None)
        rot = getattr(task, "target_rotation", None)
        if pose is not None:
            out[name] = np.array(pose, dtype=np.float64)
        elif point is not None:
            out[name] = position_pose(point)
        elif rot is not None:
            T = np.eye(4)
            T[:3, :3] = rot
            T[:3, 3] = np.nan
            out[name] = T
    return out


@dataclass(frozen=True)
class TaskFrame:
    """A task bound to a robot frame: its target is drawn next to that frame.

    ``root`` is the frame a relative task's target is expressed in (None: the world).
    """

    task: str
    frame: str
    root: str | None = None


def task_frames(tasks: Mapping[str, Any]) -> tuple[TaskFrame, ...]:
    """The :class:`TaskFrame` of every task of a controller that is bound to a frame."""
    out = []
    for name, t in tasks.items():
        frame = getattr(t, "frame", None)
        if isinstance(frame, str):
            root = getattr(t, "root", None)
            out.append(TaskFrame(name, frame, root if isinstance(root, str) else None))
    return tuple(out)
