"""Distances computed by the tests themselves, never through qpkin's collision scene or limit.

:class:`DistanceTruth` loads the robot's MJCF file into its own MuJoCo model, adds each obstacle as
a world geom (MuJoCo's size convention), and at a joint vector θ runs ``mj_kinematics``, writes
the obstacles' poses and takes ``mujoco.mj_geomDistance`` of every robot collision geom (nonzero
``contype`` or ``conaffinity``) against every obstacle.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

_TYPES = {
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "plane": mujoco.mjtGeom.mjGEOM_PLANE,
}


class DistanceTruth:
    """Robot collision geoms against obstacles, on a model of the tests' own (module docstring)."""

    def __init__(
        self, model_path: Path, joints: Sequence[str], obstacles: Mapping[str, tuple[str, Sequence[float]]]
    ) -> None:
        spec = mujoco.MjSpec.from_file(str(model_path))
        for name, (shape, size) in obstacles.items():
            padded = list(size) + [0.0] * (3 - len(size))
            spec.worldbody.add_geom(
                name=f"truth:{name}", type=_TYPES[shape], size=padded, contype=0, conaffinity=0
            )
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.obstacle_ids = {
            name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"truth:{name}") for name in obstacles
        }
        ids = set(self.obstacle_ids.values())
        self.robot_geoms = [
            g
            for g in range(m.ngeom)
            if g not in ids
            and int(m.geom_bodyid[g]) != 0
            and (int(m.geom_contype[g]) or int(m.geom_conaffinity[g]))
        ]
        assert self.robot_geoms, f"{model_path} has no collision geoms"
        self.qpos_adr = np.array([int(m.joint(j).qposadr[0]) for j in joints])

    def distances(self, q: Array, poses: Mapping[str, Array]) -> dict[tuple[int, str], float]:
        """(robot geom id, obstacle) → distance (m) at θ = q with the obstacles at ``poses``."""
        m, d = self.model, self.data
        d.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        for name, g in self.obstacle_ids.items():
            T = np.asarray(poses[name], dtype=np.float64)
            d.geom_xpos[g] = T[:3, 3]
            d.geom_xmat[g] = T[:3, :3].ravel()
        fromto = np.zeros(6)
        return {
            (a, name): float(mujoco.mj_geomDistance(m, d, a, b, 10.0, fromto))
            for name, b in self.obstacle_ids.items()
            for a in self.robot_geoms
        }

    def min_distance(self, q: Array, poses: Mapping[str, Array]) -> float:
        """The smallest robot–obstacle distance (m) at θ = q."""
        return min(self.distances(q, poses).values())
