"""The robot as the view draws it, read from its MuJoCo model: geoms, body poses, limit colours.

No drawing library here: :func:`robot_geoms` lists the visual geoms of a model (primitives with
their MuJoCo sizes, meshes with their vertices and faces, each in its body's frame), and
:class:`Kinematics` gives the world pose of every body and frame at a joint vector θ with
``mj_kinematics`` on a private ``MjData``. :func:`limit_closeness` turns θ into how close each
joint is to its range's ends, which the view maps to a colour.

Units: m, rad. Quaternions are MuJoCo's (w, x, y, z).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: MuJoCo geom types the view draws (planes, height fields and SDFs are skipped).
GEOM_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}
#: Geom groups drawn (MuJoCo's convention puts collision-only geoms in group 3 and above).
VISUAL_GROUPS = (0, 1, 2)
#: Colour of a joint at its limit (RGB, 0..255).
LIMIT_RGB = np.array([230.0, 40.0, 30.0])


@dataclass(frozen=True)
class Geom:
    """One visual geom, in the frame of its body.

    ``size`` is MuJoCo's ``geom_size``: sphere (r), capsule and cylinder (r, half length along
    the local z), ellipsoid (three semi-axes), box (three half sizes). A mesh carries its
    ``vertices`` (m, n×3) and ``faces`` (m×3 vertex indices) in the geom frame.
    """

    name: str
    kind: str
    body: str
    pos: Array
    quat: Array
    size: Array
    rgba: Array
    vertices: Array | None = None
    faces: NDArray[np.int32] | None = None


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int, fallback: str) -> str:
    name = mujoco.mj_id2name(model, obj, i)
    return name if name else fallback


def robot_geoms(model: mujoco.MjModel) -> tuple[Geom, ...]:
    """The visual geoms of a model (groups :data:`VISUAL_GROUPS`; every drawable geom when
    none is in them), bodies other than the world's first."""
    ids = [g for g in range(model.ngeom) if int(model.geom_type[g]) in GEOM_KINDS]
    visual = [g for g in ids if int(model.geom_group[g]) in VISUAL_GROUPS]
    out = []
    for g in visual or ids:
        kind = GEOM_KINDS[int(model.geom_type[g])]
        body = int(model.geom_bodyid[g])
        rgba = np.array(model.geom_rgba[g], dtype=np.float64)
        mat = int(model.geom_matid[g])
        if mat >= 0:
            rgba = np.array(model.mat_rgba[mat], dtype=np.float64)
        verts = faces = None
        if kind == "mesh":
            m = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[m]), int(model.mesh_vertnum[m])
            f0, nf = int(model.mesh_faceadr[m]), int(model.mesh_facenum[m])
            verts = np.array(model.mesh_vert[v0 : v0 + nv], dtype=np.float64)
            faces = np.array(model.mesh_face[f0 : f0 + nf], dtype=np.int32)
        out.append(
            Geom(
                name=_name(model, mujoco.mjtObj.mjOBJ_GEOM, g, f"geom{g}"),
                kind=kind,
                body=_name(model, mujoco.mjtObj.mjOBJ_BODY, body, f"body{body}"),
                pos=np.array(model.geom_pos[g], dtype=np.float64),
                quat=np.array(model.geom_quat[g], dtype=np.float64),
                size=np.array(model.geom_size[g], dtype=np.float64),
                rgba=rgba,
                vertices=verts,
                faces=faces,
            )
        )
    return tuple(out)


def joint_bodies(model: mujoco.MjModel, joints: Sequence[str]) -> dict[str, int]:
    """Body name → index into ``joints`` of the joint that moves it directly (its own joint)."""
    out: dict[str, int] = {}
    for k, j in enumerate(joints):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if jid >= 0:
            b = int(model.jnt_bodyid[jid])
            out[_name(model, mujoco.mjtObj.mjOBJ_BODY, b, f"body{b}")] = k
    return out


class Kinematics:
    """World poses of the bodies and frames of a model at θ (its own MjData, ``mj_kinematics``)."""

    def __init__(self, model: mujoco.MjModel, joints: Sequence[str]) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
        missing = [j for j, i in zip(joints, ids, strict=True) if i < 0]
        if missing:
            raise KeyError(f"joints not in the model: {', '.join(missing)}")
        self._adr = np.array([model.jnt_qposadr[i] for i in ids], dtype=np.intp)
        self.bodies = tuple(
            _name(model, mujoco.mjtObj.mjOBJ_BODY, b, f"body{b}") for b in range(model.nbody)
        )

    def update(self, q: Array) -> None:
        """Set θ (rad) and run the forward kinematics."""
        self.data.qpos[self._adr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def body_pose(self, b: int) -> tuple[Array, Array]:
        """(position m, quaternion (w, x, y, z)) of body b in the world, after :meth:`update`."""
        return np.array(self.data.xpos[b]), np.array(self.data.xquat[b])

    def frame_pose(self, frame: str) -> Array:
        """4×4 world pose of a site or body named ``frame`` (sites first, as :class:`qpkin.Robot`)."""
        sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, frame)
        T = np.eye(4)
        if sid >= 0:
            T[:3, :3] = self.data.site_xmat[sid].reshape(3, 3)
            T[:3, 3] = self.data.site_xpos[sid]
            return T
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, frame)
        if bid < 0:
            raise KeyError(f"no site or body named {frame!r}")
        T[:3, :3] = self.data.xmat[bid].reshape(3, 3)
        T[:3, 3] = self.data.xpos[bid]
        return T


def limit_closeness(q: Array, q_min: Array, q_max: Array, margin: float = 0.0) -> Array:
    """How close each joint is to the nearer end of its range, in [0, 1].

    With d = min(θ − θ_min, θ_max − θ) and the warning band w = max(3·margin, 0.1·(θ_max − θ_min)),
    closeness = clip(1 − d / w, 0, 1): 0 farther than w from both ends, 1 at (or beyond) an end.
    An unlimited joint (infinite range) is 0.
    """
    span = q_max - q_min
    finite = np.isfinite(span)
    d = np.minimum(q - q_min, q_max - q)
    w = np.maximum(3.0 * margin, 0.1 * np.where(finite, span, 1.0))
    c = np.clip(1.0 - d / w, 0.0, 1.0)
    return np.asarray(np.where(finite, c, 0.0), dtype=np.float64)


def limit_rgb(base_rgb: Array, closeness: float) -> Array:
    """The colour of a link whose joint has the given closeness: base (0) → :data:`LIMIT_RGB` (1)."""
    c = float(np.clip(closeness, 0.0, 1.0))
    return np.asarray((1.0 - c) * base_rgb + c * LIMIT_RGB, dtype=np.float64)
