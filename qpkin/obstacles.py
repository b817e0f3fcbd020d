"""Obstacles and the collision scene: the geoms whose distances the collision limit watches.

Public names (relied on by the YAML loader, the service, the report and the view):

- :class:`Obstacle` ``(name, shape, size, pose, twist=0)``: a rigid primitive in the world.
  ``shape`` is one of :data:`SHAPES` with MuJoCo's size conventions (m):

  ========  ==========================================================
  sphere    (radius,)
  capsule   (radius, half-length of the segment along local z)
  cylinder  (radius, half-height along local z)
  box       (half-x, half-y, half-z)
  plane     (half-x, half-y) or (half-x, half-y, grid spacing); 0 = infinite; the
            free side is local +z
  ========  ==========================================================

  ``pose`` is the 4×4 homogeneous transform T_wo of the obstacle frame o in the world w (the
  convention of :mod:`qpkin.se3`, as task targets). ``twist`` = (v, ω) (m/s, rad/s): v the
  velocity of the obstacle frame's origin, ω its angular velocity, both in world coordinates.
- ``Controller(robot, tasks, limits, obstacles=[Obstacle, ...])`` and
  ``Controller.set_obstacle(name, pose=None, twist=None, twist_frame="world")``: a new pose
  and/or twist at run time (``twist_frame="local"``: (v, ω) given in the obstacle frame's axes,
  rotated into the world as (R v, R ω)). An unknown name raises :class:`UnknownObstacle`
  (a KeyError listing the known ones); a bad value raises :class:`qpkin.InvalidInput` naming
  the field (``obstacle[<name>].pose``, ...). The controller never moves an obstacle by itself:
  the twist is the obstacle's velocity over the coming tick, which enters ḋ.
- Geoms of the robot's own model (named geoms of its file, e.g. a table) can be named as
  obstacles in :class:`qpkin.limits.CollisionAvoidanceLimit` too; they move with their body.
- ``Command.distances``: pair name → distance (m) for every monitored pair closer than its
  limit's ``d_influence`` at this tick. A pair is named ``"<robot geom>|<other geom>"``; a
  self-collision pair puts the geom that comes first in the model first.
- ``Command.active_limits`` names a binding pair as ``"collision:<robot geom>|<other geom>"``.

Geom names: a named geom keeps its name; an unnamed collision geom is called after its body
(``"link5"``), with ``"#k"`` added when the body has several (``"link4#1"``).

:class:`Scene` holds one MuJoCo model with a copy of every robot collision geom, every named
robot geom and every obstacle, all attached to the world; each tick :meth:`Scene.sync` copies
the robot geoms' world poses from the robot's ``MjData`` and writes the obstacles' poses, so
that ``mujoco.mj_geomDistance`` can measure any pair. Nothing is added to the robot's model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInput, UnknownObstacle
from .robot import Robot
from .validation import Array, pose, vector

#: Obstacle shapes and how many size entries each takes (MuJoCo's conventions).
SHAPES: dict[str, tuple[int, ...]] = {
    "sphere": (1,),
    "capsule": (2,),
    "cylinder": (2,),
    "box": (3,),
    "plane": (2, 3),
}
_MJ_TYPE = {
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "plane": mujoco.mjtGeom.mjGEOM_PLANE,
}
TwistFrame = Literal["world", "local"]


def _twist(value: Any, field_name: str) -> Array:
    return vector(value, 6, field_name).copy()


@dataclass
class Obstacle:
    """A rigid obstacle (module docstring for the shapes, sizes and frames).

    Args:
        name: Unique name (also the name in pair names and ``active_limits``).
        shape: sphere, capsule, cylinder, box or plane.
        size: MuJoCo sizes of the shape, m (all > 0; a plane's half-sizes may be 0 = infinite).
        pose: 4×4 pose T_wo of the obstacle frame in the world.
        twist: (v, ω) of the obstacle frame in world coordinates, m/s and rad/s (default 0).
    """

    name: str
    shape: str
    size: Sequence[float] | Array
    pose: Array
    twist: Array = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "|" in self.name:
            raise InvalidInput("obstacle.name", f"must be a non-empty string without '|', got {self.name!r}")
        where = f"obstacle[{self.name}]"
        if self.shape not in SHAPES:
            raise InvalidInput(f"{where}.shape", f"unknown shape {self.shape!r}; shapes: {', '.join(SHAPES)}")
        try:
            size = np.asarray(self.size, dtype=np.float64).ravel()
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"{where}.size", f"not numeric ({exc})") from None
        counts = SHAPES[self.shape]
        if size.shape[0] not in counts:
            raise InvalidInput(
                f"{where}.size",
                f"a {self.shape} takes {' or '.join(map(str, counts))} sizes, got {size.shape[0]}",
            )
        if not np.all(np.isfinite(size)):
            raise InvalidInput(f"{where}.size", "contains NaN or Inf")
        positive = size[:2] if self.shape == "plane" else size
        if np.any(positive < 0.0) if self.shape == "plane" else np.any(positive <= 0.0):
            raise InvalidInput(
                f"{where}.size",
                f"sizes must be {'≥' if self.shape == 'plane' else '>'} 0 m, got {size.tolist()}",
            )
        if self.shape == "plane" and size.shape[0] == 3 and not size[2] > 0.0:
            raise InvalidInput(f"{where}.size", f"a plane's grid spacing must be > 0 m, got {size[2]!r}")
        self.size = size.copy()
        self.pose = pose(self.pose, f"{where}.pose").copy()
        self.twist = _twist(self.twist, f"{where}.twist")


@dataclass(frozen=True)
class SceneGeom:
    """One geom of the scene: ``robot_geom`` its id in the robot's model (−1 for an obstacle),
    ``body`` the robot body it moves with (0 for the world and for obstacles), ``core`` how its
    distance rows are built (0: the witness point; 1: a sphere's centre; 2: a capsule's two
    segment end points), ``radius`` the core's radius (m), ``half_length`` (m, capsule)."""

    name: str
    robot_geom: int
    body: int
    core: int
    radius: float
    half_length: float


class Scene:
    """The robot's collision geoms, its named geoms and the obstacles in one MuJoCo model.

    Scene geom i is robot geom ``geoms[i].robot_geom`` (i < n_robot) or obstacle
    ``obstacles[i - n_robot]``. ``model``/``data`` are for ``mujoco.mj_geomDistance``; poses are
    written by :meth:`sync` (no kinematics runs on this model).
    """

    def __init__(self, robot: Robot, obstacles: Sequence[Obstacle] = ()) -> None:
        self.robot = robot
        m = robot.model
        names = [o.name for o in obstacles]
        for o in obstacles:
            if not isinstance(o, Obstacle):
                raise InvalidInput("obstacles", f"expected qpkin.Obstacle values, got {type(o).__name__}")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InvalidInput("obstacles", f"obstacle name used twice: {', '.join(dup)}")
        robot_ids = [g for g in range(m.ngeom) if int(m.geom_contype[g]) or int(m.geom_conaffinity[g])]
        collision = set(robot_ids)
        robot_ids += [g for g in range(m.ngeom) if g not in collision and m.geom(g).name]
        labels = _labels(m, robot_ids)
        clash = sorted(set(names) & set(labels))
        if clash:
            raise InvalidInput("obstacles", f"obstacle name already a geom of the robot: {', '.join(clash)}")
        #: Robot geoms with nonzero contype or conaffinity (the self-collision candidates).
        self.collision_geoms: tuple[str, ...] = tuple(labels[: len(collision)])
        spec = mujoco.MjSpec()
        geoms: list[SceneGeom] = []
        mesh_names: dict[int, str] = {}
        for label, g in zip(labels, robot_ids, strict=True):
            gtype = int(m.geom_type[g])
            kw: dict[str, Any] = {"type": mujoco.mjtGeom(gtype), "size": m.geom_size[g].copy()}
            if gtype == mujoco.mjtGeom.mjGEOM_MESH:
                mid = int(m.geom_dataid[g])
                if mid not in mesh_names:
                    mesh_names[mid] = f"mesh{mid}"
                    a, k = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
                    fa, fk = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
                    spec.add_mesh(
                        name=mesh_names[mid],
                        uservert=m.mesh_vert[a : a + k].ravel().tolist(),
                        userface=m.mesh_face[fa : fa + fk].ravel().tolist(),
                    )
                kw["meshname"] = mesh_names[mid]
            spec.worldbody.add_geom(name=label, **kw)
            geoms.append(_scene_geom(label, g, int(m.geom_bodyid[g]), gtype, m.geom_size[g]))
        for o in obstacles:
            size = np.zeros(3)
            size[: len(o.size)] = o.size
            if o.shape == "plane" and len(o.size) == 2:
                size[2] = 1.0  # MuJoCo needs a grid spacing > 0; it does not change a distance
            spec.worldbody.add_geom(name=o.name, type=_MJ_TYPE[o.shape], size=size)
            geoms.append(_scene_geom(o.name, -1, 0, int(_MJ_TYPE[o.shape]), size))
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.geoms: tuple[SceneGeom, ...] = tuple(geoms)
        self.n_robot = len(robot_ids)
        self.index: dict[str, int] = {g.name: i for i, g in enumerate(geoms)}
        self.obstacles: dict[str, Obstacle] = {o.name: o for o in obstacles}
        #: Robot-model geom id of scene geoms 0..n_robot−1.
        self.robot_ids = np.array(robot_ids, dtype=np.intp)
        # A compiled mesh may be re-centred: T_w,scene = T_w,robot geom · offset.
        sm = self.model
        self._offset_pos = sm.geom_pos[: self.n_robot].copy()
        self._offset_mat = np.array([_quat_mat(sm.geom_quat[i]) for i in range(self.n_robot)]).reshape(
            -1, 3, 3
        )
        #: True when every robot geom of the scene has the robot geom's own frame (no mesh
        #: re-centring): its pose is a plain copy of the robot's geom_xpos/geom_xmat row.
        self.plain = bool(np.allclose(self._offset_pos, 0.0) and np.allclose(self._offset_mat, np.eye(3)))
        #: Bounding-sphere radius of each scene geom, m (MuJoCo's geom_rbound; inf for an
        #: infinite plane).
        self.rbound = sm.geom_rbound.copy()
        for i in range(len(geoms)):
            if int(sm.geom_type[i]) == mujoco.mjtGeom.mjGEOM_PLANE:
                sz = sm.geom_size[i]
                self.rbound[i] = np.inf if (sz[0] == 0.0 or sz[1] == 0.0) else float(np.hypot(sz[0], sz[1]))
        #: World twist (v, ω) at the obstacle origin of every scene geom (zero for robot geoms).
        self.twists = np.zeros((len(geoms), 6))
        for o in obstacles:
            self.twists[self.index[o.name]] = o.twist
        self._xpos_robot = self.data.geom_xpos[: self.n_robot]  # views the sync writes into
        self._xmat_robot = self.data.geom_xmat[: self.n_robot]
        self._write_obstacle_poses()
        self.sync()

    # ------------------------------------------------------------------ run time
    def set_obstacle(
        self,
        name: str,
        pose: Any | None = None,
        twist: Any | None = None,
        twist_frame: TwistFrame = "world",
    ) -> None:
        """A new pose (4×4 T_wo) and/or twist (v, ω; m/s, rad/s) of an obstacle (module docstring).

        Everything is checked before anything changes."""
        o = self.obstacles.get(name) if isinstance(name, str) else None
        if o is None:
            raise UnknownObstacle(str(name), self.obstacles)
        where = f"obstacle[{name}]"
        if twist_frame not in ("world", "local"):
            raise InvalidInput(f"{where}.twist_frame", f"must be 'world' or 'local', got {twist_frame!r}")
        T = o.pose if pose is None else _pose_copy(pose, f"{where}.pose")
        V = None if twist is None else _twist(twist, f"{where}.twist")
        if V is not None and twist_frame == "local":
            R = T[:3, :3]
            V = np.concatenate((R @ V[:3], R @ V[3:]))
        o.pose = T
        i = self.index[name]
        self.data.geom_xpos[i] = T[:3, 3]
        self.data.geom_xmat[i] = T[:3, :3].ravel()
        if V is not None:
            o.twist = V
            self.twists[self.index[name]] = V

    def sync(self) -> None:
        """Write the robot geoms' world poses from the robot's ``MjData`` (at its last
        ``update``). The obstacles' poses are written when they are set (construction and
        :meth:`set_obstacle`), not every tick."""
        rd, sd = self.robot.data, self.data
        nr = self.n_robot
        ids = self.robot_ids
        xpos, xmat = sd.geom_xpos, sd.geom_xmat
        if self.plain:
            np.take(rd.geom_xpos, ids, axis=0, out=self._xpos_robot)  # no temporaries
            np.take(rd.geom_xmat, ids, axis=0, out=self._xmat_robot)
        else:
            R = rd.geom_xmat[ids].reshape(-1, 3, 3)
            xpos[:nr] = rd.geom_xpos[ids] + np.einsum("kij,kj->ki", R, self._offset_pos)
            xmat[:nr] = np.einsum("kij,kjl->kil", R, self._offset_mat).reshape(-1, 9)

    def _write_obstacle_poses(self) -> None:
        """Every obstacle's pose into the scene's ``MjData``."""
        xpos, xmat = self.data.geom_xpos, self.data.geom_xmat
        for i, o in enumerate(self.obstacles.values(), start=self.n_robot):
            xpos[i] = o.pose[:3, 3]
            xmat[i] = o.pose[:3, :3].ravel()

    def resolve(self, name: str, field_name: str) -> int:
        """The scene index of a geom or obstacle name; InvalidInput listing the names otherwise."""
        i = self.index.get(name)
        if i is None:
            raise InvalidInput(
                field_name, f"unknown geom or obstacle {name!r}; known: {', '.join(self.index)}"
            )
        return i


def _pose_copy(value: Any, field_name: str) -> Array:
    return pose(value, field_name).copy()


def _quat_mat(q: Array) -> Array:
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, dtype=np.float64))
    return R.reshape(3, 3)


def _labels(m: mujoco.MjModel, ids: Sequence[int]) -> list[str]:
    """Names of the geoms ``ids`` (module docstring: the body's name, '#k' when it has several)."""
    per_body: dict[int, list[int]] = {}
    for g in ids:
        if not m.geom(g).name:
            per_body.setdefault(int(m.geom_bodyid[g]), []).append(g)
    out = []
    for g in ids:
        name = m.geom(g).name
        if not name:
            b = int(m.geom_bodyid[g])
            body = m.body(b).name or f"body{b}"
            same = per_body[b]
            name = body if len(same) == 1 else f"{body}#{same.index(g)}"
        out.append(name)
    return out


def _scene_geom(name: str, robot_geom: int, body: int, gtype: int, size: Array) -> SceneGeom:
    if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
        return SceneGeom(name, robot_geom, body, 1, float(size[0]), 0.0)
    if gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return SceneGeom(name, robot_geom, body, 2, float(size[0]), float(size[1]))
    return SceneGeom(name, robot_geom, body, 0, 0.0, 0.0)


#: One collision limit's monitored pairs within its d_influence at one tick (a copy, which later
#: ticks do not change): (the name of each of its pairs, the indices of the near ones, their
#: distances in m).
NearPairs = tuple[tuple[str, ...], NDArray[np.intp], Array]


def distances_of(near: Sequence[NearPairs]) -> dict[str, float]:
    """``Command.distances`` from the near pairs of each collision limit, in the limits' order:
    {pair name: distance (m)}, a later limit's value of a pair replacing an earlier one's."""
    out: dict[str, float] = {}
    for names, index, dist in near:
        for c, d in zip(index.tolist(), dist.tolist(), strict=True):
            out[names[c]] = d
    return out


def check_obstacles(obstacles: Any) -> tuple[Obstacle, ...]:
    """``obstacles`` as a tuple of :class:`Obstacle` (InvalidInput naming ``obstacles`` otherwise)."""
    if obstacles is None:
        return ()
    try:
        out = tuple(obstacles)
    except TypeError:
        raise InvalidInput(
            "obstacles", f"expected a list of qpkin.Obstacle, got {type(obstacles).__name__}"
        ) from None
    for o in out:
        if not isinstance(o, Obstacle):
            raise InvalidInput("obstacles", f"expected qpkin.Obstacle values, got {type(o).__name__}")
    return out


__all__ = [
    "SHAPES", "NearPairs", "Obstacle", "Scene", "SceneGeom", "UnknownObstacle", "check_obstacles",
    "distances_of",
]  # fmt: skip
