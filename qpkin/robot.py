"""Robot kinematics on MuJoCo: model loading, frames, limits, forward kinematics, Jacobians.

Conventions (docs/derivations.md): poses are 4×4 ``T_wf`` (frame f in world w), Jacobians are
6×n with rows (v, ω). Three Jacobian references are offered:

- ``"world_aligned"``: v = ṗ (velocity of the frame origin) and ω, both in world coordinates;
- ``"body"``: the body twist V_b = (Rᵀṗ, Rᵀω), [V_b] = T⁻¹Ṫ;
- ``"space"``: the spatial twist V_s = (ṗ − ω × p, ω), [V_s] = ṪT⁻¹.

Units: rad, rad/s, m.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from . import kernels, se3
from .errors import InvalidInput, QpkinError, UnknownFrame
from .validation import vector

Array = NDArray[np.float64]
JacobianRef = Literal["world_aligned", "body", "space"]

#: Velocity limit used for a joint when neither the model nor the caller gives one (rad/s).
DEFAULT_V_MAX = 2.0
#: Prefix of the MJCF custom numerics that carry per-joint velocity limits (rad/s).
V_MAX_NUMERIC_PREFIX = "qpkin/v_max/"
BUILTINS = ("panda", "iiwa14", "ur5e", "planar3r")

_ONE_DOF_JOINTS = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
_EYE4 = np.eye(4)
_F64 = np.dtype(np.float64)
_FRAME_SITE = 0
_FRAME_BODY = 1


class UnknownRobot(QpkinError, KeyError):
    """A builtin robot name does not exist."""

    def __init__(self, name: str) -> None:
        self.name = name
        super().__init__(name)

    def __str__(self) -> str:
        return f"unknown builtin robot {self.name!r}; builtins: {', '.join(BUILTINS)}"


def builtin_model_path(name: str, ext: str = "xml") -> Path:
    """Path of a packaged model file (``ext`` = "xml" for MJCF, "urdf" for URDF)."""
    if name not in BUILTINS:
        raise UnknownRobot(name)
    return Path(str(resources.files("qpkin") / "models" / f"{name}.{ext}"))


def _urdf_velocity_limits(path: Path) -> dict[str, float]:
    """``<limit velocity=…>`` of every joint of a URDF file, in rad/s."""
    limits: dict[str, float] = {}
    for joint in ET.parse(path).getroot().iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("velocity") is not None:
            limits[joint.get("name", "")] = float(limit.get("velocity", "nan"))
    return limits


#: MuJoCo compiler settings for URDF: keep fixed links (tool frames) as bodies, drop visuals, and
#: accept kinematics-only files without <inertial> (tiny bounded masses; kinematics unaffected).
_URDF_COMPILER = (
    '<mujoco><compiler discardvisual="true" fusestatic="false" '
    'boundmass="1e-6" boundinertia="1e-9"/></mujoco>'
)


def urdf_text_for_mujoco(path: Path) -> str:
    """The URDF text with :data:`_URDF_COMPILER` added (unless it has its own <mujoco> block)."""
    text = path.read_text()
    if "<mujoco" in text:
        return text
    return re.sub(r"(<robot[^>]*>)", r"\1" + _URDF_COMPILER, text, count=1)


def model_spec(path: Path) -> mujoco.MjSpec:
    """An MjSpec of an MJCF or URDF file, parsed exactly as :meth:`Robot.load` parses it.

    For editing a copy of a robot's model (e.g. adding actuators for simulation).
    """
    if path.suffix.lower() == ".urdf":
        spec = mujoco.MjSpec.from_string(urdf_text_for_mujoco(path))
        spec.modelfiledir = str(path.parent) + "/"
        return spec
    return mujoco.MjSpec.from_file(str(path))


def _load_urdf(path: Path) -> mujoco.MjModel:
    """Load a URDF through MuJoCo, keeping fixed links (tool frames) as bodies."""
    return mujoco.MjModel.from_xml_string(urdf_text_for_mujoco(path))


def rotate_jacobian(R: Array, J: Array) -> Array:
    """[R J_v; R J_ω] for a 6×n Jacobian J (one batched matmul), e.g. R = Rᵀ_wf for the body."""
    n = J.shape[1]
    out: Array = np.matmul(R, J.reshape(2, 3, n)).reshape(6, n)
    return out


def space_from_world_aligned(p: Array, J: Array) -> Array:
    """J_s = [J_p + [p]× J_ω; J_ω] from a world-aligned J at origin p (v_s = ṗ − ω × p), in place."""
    J[:3] += se3.hat(p) @ J[3:]
    return J


class Robot:
    """A serial arm: the MuJoCo model, the controlled joints, their limits, and its frames.

    Build it with :meth:`load` (MJCF or URDF) or :meth:`builtin`. The controlled joints are a
    subset of the model's 1-DoF joints (hinge or slide); the others stay at their reference
    position ``qpos0``. The robot owns its ``MjData``: it never touches a caller's model.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        joints: Sequence[str] | None = None,
        velocity_limits: Mapping[str, float] | None = None,
        default_v_max: float = DEFAULT_V_MAX,
        name: str = "robot",
    ) -> None:
        self.name = name
        #: The file the model was loaded from (None when built from an MjModel).
        self.source_path: Path | None = None
        self.model = model
        self.data = mujoco.MjData(model)
        all_joints = [
            model.joint(j).name
            for j in range(model.njnt)
            if int(model.jnt_type[j]) in _ONE_DOF_JOINTS
        ]
        chosen = list(joints) if joints is not None else all_joints
        for j in chosen:
            if j not in all_joints:
                raise UnknownFrame(j, all_joints, kind="joint")
        if len(set(chosen)) != len(chosen):
            raise InvalidInput("joints", "a joint is listed twice")
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in chosen]
        self.joint_names: tuple[str, ...] = tuple(chosen)
        self.n = len(ids)
        self._q_shape = (self.n,)
        self._qpos_adr = np.array([model.jnt_qposadr[i] for i in ids], dtype=np.intp)
        self._dof_adr = np.array([model.jnt_dofadr[i] for i in ids], dtype=np.intp)
        lo = np.full(self.n, -np.inf)
        hi = np.full(self.n, np.inf)
        for k, i in enumerate(ids):
            if model.jnt_limited[i]:
                lo[k], hi[k] = model.jnt_range[i]
        self.q_min: Array = lo
        self.q_max: Array = hi
        self.v_max: Array = self._velocity_limits(velocity_limits or {}, default_v_max)
        self.q_home: Array = self._home()
        self._frames: dict[str, tuple[int, int]] = {}
        for s in range(model.nsite):
            self._frames.setdefault(model.site(s).name, (_FRAME_SITE, s))
        for b in range(1, model.nbody):
            self._frames.setdefault(model.body(b).name, (_FRAME_BODY, b))
        self._frames.pop("", None)
        self._jac = np.zeros((6, model.nv))
        self._jacp, self._jacr = self._jac[:3], self._jac[3:]
        # When the controlled joints are exactly dofs 0..n-1, columns are a slice, not a gather.
        self._all_dofs = bool(np.array_equal(self._dof_adr, np.arange(model.nv)))
        self._q_key: bytes | None = None
        # Views into MjData, fetched once (each attribute access of MjData builds a new view).
        self._qpos = self.data.qpos
        self._frame_arrays = (
            (self.data.site_xpos, self.data.site_xmat),
            (self.data.xpos, self.data.xmat),
        )

    # ------------------------------------------------------------------ construction
    @classmethod
    def load(
        cls,
        path: str | Path,
        joints: Sequence[str] | None = None,
        velocity_limits: Mapping[str, float] | None = None,
        default_v_max: float = DEFAULT_V_MAX,
    ) -> Robot:
        """Load an MJCF (``.xml``) or URDF (``.urdf``) file.

        Velocity limits (rad/s), in order of precedence: ``velocity_limits`` (joint → value),
        the URDF ``<limit velocity=…>`` or MJCF custom numeric ``qpkin/v_max/<joint>``, then
        ``default_v_max``.
        """
        p = Path(path)
        if not p.is_file():
            raise InvalidInput("path", f"no such model file: {p}")
        limits: dict[str, float] = {}
        try:
            if p.suffix.lower() == ".urdf":
                model = _load_urdf(p)
                limits.update(_urdf_velocity_limits(p))
            else:
                model = mujoco.MjModel.from_xml_path(str(p))
        except ValueError as exc:  # MuJoCo reports parse/compile errors as ValueError
            raise InvalidInput("path", f"MuJoCo could not load {p}: {exc}") from None
        limits.update(velocity_limits or {})
        robot = cls(model, joints, limits, default_v_max, name=p.stem)
        robot.source_path = p.resolve()
        return robot

    @classmethod
    def builtin(
        cls,
        name: str,
        joints: Sequence[str] | None = None,
        velocity_limits: Mapping[str, float] | None = None,
    ) -> Robot:
        """One of the packaged models: ``panda``, ``iiwa14``, ``ur5e``, ``planar3r``."""
        robot = cls.load(builtin_model_path(name), joints, velocity_limits)
        robot.name = name
        return robot

    def _velocity_limits(self, given: Mapping[str, float], default: float) -> Array:
        names = set(self.joint_names)
        for j in given:
            if j not in names:
                raise UnknownFrame(j, self.joint_names, kind="joint")
        v = np.full(self.n, float(default))
        for k, j in enumerate(self.joint_names):
            key = V_MAX_NUMERIC_PREFIX + j
            nid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_NUMERIC, key)
            if nid >= 0:
                v[k] = float(self.model.numeric_data[self.model.numeric_adr[nid]])
            if j in given:
                v[k] = float(given[j])
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise InvalidInput("velocity_limits", "every joint velocity limit must be finite and > 0")
        return v

    def _home(self) -> Array:
        kid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "home")
        qpos = self.model.key_qpos[kid] if kid >= 0 else self.model.qpos0
        q = np.array(qpos[self._qpos_adr], dtype=np.float64)
        mid = np.where(np.isfinite(self.q_min + self.q_max), 0.5 * (self.q_min + self.q_max), 0.0)
        inside = (q >= self.q_min) & (q <= self.q_max)
        return np.where(inside, q, mid)

    # ------------------------------------------------------------------ frames
    @property
    def frames(self) -> tuple[str, ...]:
        """Names of every frame: sites first, then bodies (a body named like a site is hidden)."""
        return tuple(self._frames)

    def frame_id(self, frame: str) -> tuple[int, int]:
        """(kind, MuJoCo id) of a frame; raises UnknownFrame listing the frames that exist."""
        try:
            return self._frames[frame]
        except KeyError:
            raise UnknownFrame(frame, self._frames) from None

    def check_q(self, q: object, field: str = "q") -> Array:
        """q as a finite length-n vector, or InvalidInput naming ``field``."""
        if type(q) is np.ndarray and q.dtype == _F64 and q.shape == self._q_shape and kernels.all_finite(q):
            return q  # the tick's common case, what vector() returns for it
        return vector(q, self.n, field)

    # ------------------------------------------------------------------ kinematics
    def update(self, q: Array) -> None:
        """Compute the kinematics at q (rad). Later ``pose``/``jac`` calls read this state.

        This is the fast path used every tick: no validation, no copies of the result.
        """
        key = q.tobytes()
        if key == self._q_key:
            return
        self._qpos[self._qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        self._q_key = key

    def pose(self, fid: tuple[int, int]) -> Array:
        """4×4 world pose of a frame at the last :meth:`update`."""
        xpos, xmat = self._frame_arrays[fid[0]]
        i = fid[1]
        T = _EYE4.copy()
        T[:3, :3] = xmat[i].reshape(3, 3)
        T[:3, 3] = xpos[i]
        return T

    def frame_arrays(self, fid: tuple[int, int]) -> tuple[Array, Array, int]:
        """(xpos (·, 3), xmat (·, 9), row) holding the frame's world pose in MuJoCo's data.

        Views into ``MjData`` (valid for the robot's life, updated by :meth:`update`): row
        ``row`` of ``xpos`` is the origin p (m), of ``xmat`` the rotation R, row-major. For the
        compiled kernels, which read the pose without building a 4×4.
        """
        xpos, xmat = self._frame_arrays[fid[0]]
        return xpos, xmat, fid[1]

    @property
    def dof_index(self) -> NDArray[np.intp]:
        """Column of each controlled joint in a model Jacobian (MuJoCo dof address)."""
        return self._dof_adr

    def jac_world_aligned_model(self, fid: tuple[int, int]) -> Array:
        """6×nv world-aligned Jacobian of a frame on *all* model dofs, at the last :meth:`update`.

        The robot's own buffer, not a copy: the next call overwrites it. Columns
        :attr:`dof_index` are :meth:`jac_world_aligned`. For the compiled kernels.
        """
        kind, i = fid
        if kind == _FRAME_SITE:
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, i)
        else:
            mujoco.mj_jacBody(self.model, self.data, self._jacp, self._jacr, i)
        return self._jac

    def jac_world_aligned(self, fid: tuple[int, int]) -> Array:
        """6×n world-aligned Jacobian (ṗ, ω) of a frame at the last :meth:`update`."""
        kind, i = fid
        if kind == _FRAME_SITE:
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, i)
        else:
            mujoco.mj_jacBody(self.model, self.data, self._jacp, self._jacr, i)
        if self._all_dofs:
            return self._jac.copy()
        return self._jac[:, self._dof_adr]

    def fk(self, q: object, frame: str) -> Array:
        """4×4 pose T_wf of ``frame`` at joint positions q (rad)."""
        fid = self.frame_id(frame)
        self.update(self.check_q(q))
        return self.pose(fid)

    def jacobian(self, q: object, frame: str, ref: JacobianRef = "world_aligned") -> Array:
        """6×n Jacobian of ``frame`` at q, rows (v, ω), in the reference ``ref``.

        world_aligned: J_wa = [J_p; J_ω] (MuJoCo's jacp, jacr)
        body:          J_b = [Rᵀ J_p; Rᵀ J_ω]
        space:         J_s = [J_p + [p]× J_ω; J_ω]     (v_s = ṗ − ω × p)
        """
        fid = self.frame_id(frame)
        self.update(self.check_q(q))
        return self.jac(fid, ref)

    def jac(self, fid: tuple[int, int], ref: JacobianRef) -> Array:
        """6×n Jacobian of a frame in reference ``ref`` at the last :meth:`update`."""
        J = self.jac_world_aligned(fid)
        if ref == "world_aligned":
            return J
        T = self.pose(fid)
        if ref == "body":
            return rotate_jacobian(T[:3, :3].T, J)
        if ref == "space":
            return space_from_world_aligned(T[:3, 3], J)
        raise InvalidInput("ref", f"unknown Jacobian reference {ref!r}; use world_aligned, body or space")

    def dof_precedes(self) -> NDArray[np.bool_]:
        """(n, n) mask: entry [k, j] is True when joint k lies between the base and joint j."""
        out = np.zeros((self.n, self.n), dtype=bool)
        where = {int(d): k for k, d in enumerate(self._dof_adr)}
        for j, d in enumerate(self._dof_adr):
            parent = int(self.model.dof_parentid[d])
            while parent >= 0:
                if parent in where:
                    out[where[parent], j] = True
                parent = int(self.model.dof_parentid[parent])
        return out

    def clip_to_limits(self, q: Array) -> Array:
        """q clipped into [q_min, q_max]."""
        return np.clip(q, self.q_min, self.q_max)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n={self.n}, joints={list(self.joint_names)})"
