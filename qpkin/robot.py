"""Robot kinematics on MuJoCo: model loading, frames, limits, forward kinematics, Jacobians.

Conventions (docs/derivations.md): poses are 4×4 ``T_wf`` (frame f in world w), Jacobians are
6×n with rows (v, ω). Three Jacobian references are offered:

- ``"world_aligned"``: v = ṗ (velocity of the frame origin) and ω, both in world coordinates;
- ``"body"``: the body twist V_b = (Rᵀṗ, Rᵀω), [V_b] = T⁻¹Ṫ;
- ``"space"``: the spatial twist V_s = (ṗ − ω × p, ω), [V_s] = ṪT⁻¹.

Units: rad, rad/s, m.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from . import linalg, se3
from .couplings import Coupling, CouplingState, read_couplings
from .errors import InvalidInput, ModelWarning, QpkinError, UnknownFrame
from .urdf import DroppedMesh, PreparedUrdf, prepare_urdf
from .validation import vector

Array = NDArray[np.float64]
JacobianRef = Literal["world_aligned", "body", "space"]

#: Velocity limit used for a joint when neither the model nor the caller gives one (rad/s).
DEFAULT_V_MAX = 2.0
#: Prefix of the MJCF custom numerics that carry per-joint velocity limits (rad/s).
V_MAX_NUMERIC_PREFIX = "qpkin/v_max/"
BUILTINS = ("panda", "iiwa14", "ur5e", "planar3r")
#: Default distance (rad or m) of the default home pose from each joint limit.
HOME_MARGIN = 0.05
#: ... but never more than this fraction of the joint's range.
HOME_RANGE_FRACTION = 0.1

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


def _compile_urdf(
    path: Path, package_dirs: Sequence[str | Path], dynamic: bool
) -> tuple[mujoco.MjSpec, mujoco.MjModel, PreparedUrdf]:
    """Parse and compile a URDF; a collision mesh MuJoCo cannot compile is dropped and recorded.

    MuJoCo names a URDF mesh asset after its file name and reports a bad mesh (too many faces,
    zero volume, …) with that name or path; such a mesh is excluded and the file compiled
    again, so one broken mesh does not shut out the kinematics.
    """
    exclude: dict[str, str] = {}
    while True:
        prepared = prepare_urdf(path, package_dirs, dynamic=dynamic, exclude=exclude)
        try:
            spec = mujoco.MjSpec.from_string(prepared.text)
            spec.modelfiledir = str(path.parent) + "/"
            return spec, spec.compile(), prepared
        except ValueError as exc:
            msg = str(exc)
            bad = [
                f
                for files in prepared.collision_meshes.values()
                for f in files
                if f not in exclude and (f in msg or f"'{Path(f).stem}'" in msg)
            ]
            if not bad:
                raise
            first_line = msg.strip().splitlines()[0] if msg.strip() else "compile error"
            for f in bad:
                exclude[f] = f"MuJoCo could not compile it ({first_line})"


def model_spec(path: Path, package_dirs: Sequence[str | Path] = ()) -> mujoco.MjSpec:
    """An MjSpec of an MJCF or URDF file for a simulated plant (inertias kept).

    URDF goes through :func:`qpkin.urdf.prepare_urdf` like :meth:`Robot.load` (same mesh
    resolution, compiler settings and dropped meshes) but keeps ``<inertial>``. For editing a
    copy of a robot's model (e.g. adding actuators for simulation).
    """
    if path.suffix.lower() == ".urdf":
        return _compile_urdf(path, package_dirs, dynamic=True)[0]
    return mujoco.MjSpec.from_file(str(path))


def _ad_stack(S: Array) -> Array:
    """ad_{S_e} = [[ω̂, v̂], [0, ω̂]] (m, 6, 6) for each column S_e = (v, ω) of S (6, m)."""
    m = S.shape[1]
    out = np.zeros((m, 6, 6))
    for off, rows in ((0, S[3:]), (3, S[:3])):  # ω̂ on the diagonal blocks, v̂ top right
        x, y, z = rows
        blocks = [(0, off)] if off else [(0, 0), (3, 3)]
        for r, c in blocks:
            out[:, r + 0, c + 1], out[:, r + 0, c + 2] = -z, y
            out[:, r + 1, c + 0], out[:, r + 1, c + 2] = z, -x
            out[:, r + 2, c + 0], out[:, r + 2, c + 1] = -y, x
    return out


def rotate_jacobian(R: Array, J: Array) -> Array:
    """[R J_v; R J_ω] for a 6×n Jacobian J (one batched matmul), e.g. R = Rᵀ_wf for the body."""
    n = J.shape[1]
    out: Array = np.matmul(R, J.reshape(2, 3, n)).reshape(6, n)
    return out


def space_from_world_aligned(p: Array, J: Array) -> Array:
    """J_s = [J_p + [p]× J_ω; J_ω] from a world-aligned J at origin p (v_s = ṗ − ω × p), in place."""
    J[:3] += se3.hat(p) @ J[3:]
    return J


@dataclass(frozen=True)
class JointInfo:
    """What qpkin understood about one 1-DoF joint (``qpkin robots --inspect``).

    ``role``: ``"controlled"`` (in :attr:`Robot.joint_names`), ``"follower"`` (driven by a
    coupling) or ``"held"`` (not selected: stays at its reference position). ``lower``/``upper``
    in rad (hinge) or m (slide), ±inf when unlimited; ``v_max`` in rad/s or m/s (controlled
    joints only, else nan). ``*_source`` say where each value came from.
    """

    name: str
    kind: str
    role: str
    lower: float
    upper: float
    range_source: str
    v_max: float
    v_source: str
    home: float


@dataclass(frozen=True)
class ModelSummary:
    """Everything :meth:`Robot.summary` reports: joints, couplings, frames, geometry, notes."""

    name: str
    source: str
    joints: tuple[JointInfo, ...]
    couplings: tuple[Coupling, ...]
    held_multi_dof: tuple[str, ...]
    frames: tuple[str, ...]
    collision_geoms: Mapping[str, tuple[str, ...]]
    dropped_meshes: tuple[DroppedMesh, ...]
    notes: tuple[str, ...]


def _geom_label(model: mujoco.MjModel, g: int) -> str:
    name = model.geom(g).name
    kind = mujoco.mjtGeom(int(model.geom_type[g])).name.removeprefix("mjGEOM_").lower()
    if kind == "mesh" and int(model.geom_dataid[g]) >= 0:
        kind = f"mesh {model.mesh(int(model.geom_dataid[g])).name}"
    return f"{name} ({kind})" if name else kind


class Robot:
    """A robot's kinematic model: the MuJoCo model, the controlled joints, limits and frames.

    Build it with :meth:`load` (MJCF or URDF) or :meth:`builtin`. The controlled joints are a
    subset of the model's 1-DoF joints (hinge or slide) that are not followers of a coupling
    (:mod:`qpkin.couplings`); followers move with their leader, every other joint (unselected
    1-DoF joints, a floating root's free joint, ball joints) stays at its reference position
    ``qpos0``. The robot owns its ``MjData``: it never touches a caller's model.

    Home pose :attr:`q_home` (rad, m): ``home`` when given (a mapping joint → value, the other
    joints from the default, or one value per controlled joint; each inside its range); else
    the model's ``home`` keyframe when it lies inside the ranges; else the reference pose
    (zero for URDF) clipped into [q_min + m, q_max − m] with m = min(``home_margin``,
    ``HOME_RANGE_FRACTION``·(q_max − q_min)), so the default start sits off every limit.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        joints: Sequence[str] | None = None,
        velocity_limits: Mapping[str, float] | None = None,
        default_v_max: float = DEFAULT_V_MAX,
        name: str = "robot",
        *,
        home: Mapping[str, float] | Sequence[float] | Array | None = None,
        home_margin: float = HOME_MARGIN,
        model_velocity_limits: Mapping[str, float] | None = None,
        unspecified_velocity: Sequence[str] = (),
    ) -> None:
        self.name = name
        #: The file the model was loaded from (None when built from an MjModel).
        self.source_path: Path | None = None
        #: Folders searched for ``package://`` URIs when loading (and re-reading) the file.
        self.package_dirs: tuple[str, ...] = ()
        #: Collision meshes of the file that were left out (missing file, unsupported format).
        self.dropped_meshes: tuple[DroppedMesh, ...] = ()
        self.model = model
        self.data = mujoco.MjData(model)
        self._couplings = CouplingState(read_couplings(model))
        self._coupled = bool(self._couplings)  # a plain bool for the per-tick checks
        self._ancestors: NDArray[np.bool_] | None = None
        followers = {c.follower: c for c in self._couplings.couplings}
        one_dof = [
            model.joint(j).name for j in range(model.njnt) if int(model.jnt_type[j]) in _ONE_DOF_JOINTS
        ]
        independent = [j for j in one_dof if j not in followers]
        if joints is not None:
            chosen = list(joints)
            if not chosen:
                raise InvalidInput(
                    "joints", "the joint list is empty; give at least one hinge or slide joint"
                )
            for j in chosen:
                if j in followers:
                    leader = followers[j].leader
                    raise InvalidInput(
                        "joints",
                        f"joint {j!r} is a follower of a coupling (it follows {leader!r}); select "
                        f"its leader instead: it is not a controlled joint",
                    )
                if j not in independent:
                    raise UnknownFrame(j, independent, kind="joint")
            if len(set(chosen)) != len(chosen):
                raise InvalidInput("joints", "a joint is listed twice")
        else:
            chosen = independent
            if model.nbody <= 1:
                raise InvalidInput("path", "the model is empty: it has no body besides the world")
            if not chosen:
                raise InvalidInput(
                    "path",
                    f"the model has no independent hinge or slide joint to control "
                    f"({model.njnt} joints, {len(followers)} of them followers): qpkin controls "
                    f"1-DoF joints",
                )
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in chosen]
        self.joint_names: tuple[str, ...] = tuple(chosen)
        self.n = len(ids)
        self._q_shape = (self.n,)
        self._qpos_adr = np.array([model.jnt_qposadr[i] for i in ids], dtype=np.intp)
        self._dof_adr = np.array([model.jnt_dofadr[i] for i in ids], dtype=np.intp)
        self._range_source: dict[str, str] = {}
        self._range_notes: list[str] = []
        self.q_min, self.q_max = self._ranges(ids)
        self._v_source: dict[str, str] = {}
        self.v_max: Array = self._velocity_limits(
            velocity_limits or {}, model_velocity_limits or {}, unspecified_velocity, default_v_max
        )
        self._given_v = dict(velocity_limits or {})
        self._file_v = dict(model_velocity_limits or {})
        self._unspecified_v = tuple(unspecified_velocity)
        self.home_margin = float(home_margin)
        self.q_home: Array = self._home(home)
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
        # the controlled joints' entries of qpos: a view when their addresses are contiguous
        # (a slice assignment is cheaper than a scatter), else None (scattered through _qpos_adr)
        a = self._qpos_adr
        self._qpos_slice: Array | None = (
            self._qpos[a[0] : a[0] + self.n]
            if self.n and bool(np.array_equal(a, np.arange(a[0], a[0] + self.n))) else None
        )  # fmt: skip
        self._frame_arrays = (
            (self.data.site_xpos, self.data.site_xmat),
            (self.data.xpos, self.data.xmat),
        )
        self._couplings.apply(self._qpos)

    # ------------------------------------------------------------------ construction
    @classmethod
    def load(
        cls,
        path: str | Path,
        joints: Sequence[str] | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        home: Mapping[str, float] | Sequence[float] | Array | None = None,
        *,
        velocity_limits: Mapping[str, float] | None = None,
        default_v_max: float = DEFAULT_V_MAX,
        home_margin: float = HOME_MARGIN,
    ) -> Robot:
        """Load an MJCF (``.xml``) or URDF (``.urdf``) file.

        URDF: mesh URIs (``package://``, ``file://``, relative) resolve as
        :mod:`qpkin.urdf` documents, searching ``package_dirs`` first; visual geometry and
        inertias are not read (kinematics only); a collision mesh that cannot be found or read
        is dropped with one :class:`ModelWarning` naming the files and their links; a
        ``<mimic>`` joint becomes a follower (:mod:`qpkin.couplings`), as does the follower
        ``joint1`` of an MJCF ``<equality><joint>``.

        Velocity limits (rad/s or m/s), in order of precedence: ``velocity_limits`` (joint →
        value, controlled joints only), the URDF ``<limit velocity=…>`` or MJCF custom numeric
        ``qpkin/v_max/<joint>``, then ``default_v_max``. ``velocity="0"`` in a URDF means "not
        given" (the default applies, with a warning naming the joint). Limits that the file
        gives for joints that are not controlled are ignored. ``home``: see :class:`Robot`.
        """
        p = Path(path).expanduser()
        if not p.is_file():
            raise InvalidInput("path", f"no such model file: {p}")
        dirs = tuple(str(Path(d).expanduser()) for d in (package_dirs or ()))
        urdf: PreparedUrdf | None = None
        try:
            if p.suffix.lower() == ".urdf":
                _, model, urdf = _compile_urdf(p, dirs, dynamic=False)
            else:
                model = mujoco.MjModel.from_xml_path(str(p))
        except ValueError as exc:  # MuJoCo reports parse/compile errors as ValueError
            if isinstance(exc, InvalidInput):
                raise
            raise InvalidInput("path", f"MuJoCo could not load {p}: {exc}") from None
        robot = cls(
            model,
            joints,
            velocity_limits,
            default_v_max,
            name=p.stem,
            home=home,
            home_margin=home_margin,
            model_velocity_limits=urdf.velocity_limits if urdf else None,
            unspecified_velocity=urdf.unspecified_velocity if urdf else (),
        )
        robot.source_path = p.resolve()
        robot.package_dirs = dirs
        if urdf is not None:
            robot.dropped_meshes = urdf.dropped_meshes
            robot._notes = tuple(
                f"floating joint {j!r} is held at its reference pose (read as fixed)"
                for j in urdf.held_floating
            )
            independent = [m for m in urdf.ignored_mimics if m.independent]
            if independent:
                warnings.warn(
                    f"{p.name}: <mimic> ignored: "
                    + "; ".join(f"{m.joint}: {m.reason}" for m in independent)
                    + " (fix the file, or leave the joint out of joints=)",
                    ModelWarning,
                    stacklevel=2,
                )
            robot._notes += tuple(f"<mimic> of {m.joint} ignored: {m.reason}" for m in urdf.ignored_mimics)
            for j in urdf.unspecified_range:
                if j in robot._range_source and robot._range_source[j] == "unlimited":
                    robot._range_source[j] = "unlimited (URDF lower = upper: not given)"
            if urdf.dropped_meshes:
                warnings.warn(
                    f"{p.name}: {len(urdf.dropped_meshes)} collision mesh(es) left out, the "
                    f"kinematics are complete: "
                    + "; ".join(d.describe() for d in urdf.dropped_meshes)
                    + " (give package_dirs, or see `qpkin robots --inspect`)",
                    ModelWarning,
                    stacklevel=2,
                )
        return robot

    @classmethod
    def builtin(
        cls,
        name: str,
        joints: Sequence[str] | None = None,
        velocity_limits: Mapping[str, float] | None = None,
        home: Mapping[str, float] | Sequence[float] | Array | None = None,
    ) -> Robot:
        """One of the packaged models: ``panda``, ``iiwa14``, ``ur5e``, ``planar3r``."""
        robot = cls.load(builtin_model_path(name), joints, home=home, velocity_limits=velocity_limits)
        robot.name = name
        return robot

    _notes: tuple[str, ...] = ()

    def subset(
        self,
        joints: Sequence[str],
        home: Mapping[str, float] | Sequence[float] | Array | None = None,
    ) -> Robot:
        """A robot on the same (read-only) MuJoCo model controlling ``joints``.

        The limits the file gives and the ``velocity_limits`` this robot was given (for the
        joints kept) carry over; nothing is read or compiled again. Its own MjData.
        """
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ModelWarning)  # said once, when the file was loaded
            robot = type(self)(
                self.model,
                joints,
                {j: v for j, v in self._given_v.items() if j in joints},
                self.default_v_max,
                name=self.name,
                home=home,
                home_margin=self.home_margin,
                model_velocity_limits=self._file_v,
                unspecified_velocity=self._unspecified_v,
            )
        robot.source_path, robot.package_dirs = self.source_path, self.package_dirs
        robot.dropped_meshes, robot._notes = self.dropped_meshes, self._notes
        for j in robot.joint_names:
            if self._range_source.get(j, "").startswith("unlimited ("):
                robot._range_source[j] = self._range_source[j]
        return robot

    def _ranges(self, ids: Sequence[int]) -> tuple[Array, Array]:
        """[q_min, q_max] of the controlled joints, narrowed so linear followers stay in range.

        A linear follower q_F = c + a1 q_L with range [l_F, u_F] confines its leader to
        [(l_F − c)/a1, (u_F − c)/a1] (bounds swapped when a1 < 0).
        """
        model = self.model
        lo = np.full(self.n, -np.inf)
        hi = np.full(self.n, np.inf)
        for k, i in enumerate(ids):
            name = self.joint_names[k]
            if model.jnt_limited[i]:
                lo[k], hi[k] = model.jnt_range[i]
                self._range_source[name] = "model"
            else:
                self._range_source[name] = "unlimited"
        index = {j: k for k, j in enumerate(self.joint_names)}
        for c in self._couplings.couplings:
            k = index.get(c.leader or "", -1)
            f = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c.follower)
            if k < 0 or not c.linear or c.polycoef[1] == 0 or not model.jnt_limited[f]:
                continue
            ends = [
                c.leader_ref + (b - c.follower_ref - c.polycoef[0]) / c.polycoef[1]
                for b in model.jnt_range[f]
            ]
            f_lo, f_hi = min(ends), max(ends)
            new_lo, new_hi = max(lo[k], f_lo), min(hi[k], f_hi)
            leader = self.joint_names[k]
            if new_hi - new_lo <= 0.0 < hi[k] - lo[k]:
                self._range_notes.append(
                    f"the range of follower {c.follower} [{model.jnt_range[f][0]:.6g}, "
                    f"{model.jnt_range[f][1]:.6g}] contradicts its coupling to {leader} (it would "
                    f"leave {leader} no range): not applied, {c.follower} may leave its range"
                )
            elif new_lo > lo[k] or new_hi < hi[k]:
                lo[k], hi[k] = new_lo, new_hi
                self._range_source[leader] += f", narrowed by follower {c.follower}"
        if self._range_notes:
            warnings.warn("; ".join(self._range_notes), ModelWarning, stacklevel=4)
        return lo, hi

    def _velocity_limits(
        self,
        given: Mapping[str, float],
        from_file: Mapping[str, float],
        unspecified: Sequence[str],
        default: float,
    ) -> Array:
        names = set(self.joint_names)
        for j in given:
            if j not in names:
                raise UnknownFrame(j, self.joint_names, kind="joint")
        self.default_v_max = float(default)
        if not (np.isfinite(default) and default > 0):
            raise InvalidInput("default_v_max", f"must be finite and > 0, got {default!r}")
        v = np.full(self.n, float(default))
        zero: list[str] = []
        for k, j in enumerate(self.joint_names):
            self._v_source[j] = "default_v_max"
            key = V_MAX_NUMERIC_PREFIX + j
            nid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_NUMERIC, key)
            if nid >= 0:
                v[k] = float(self.model.numeric_data[self.model.numeric_adr[nid]])
                self._v_source[j] = f"MJCF numeric {key}"
            if j in from_file:
                v[k] = float(from_file[j])
                self._v_source[j] = "URDF <limit velocity>"
            elif j in unspecified:
                zero.append(j)
                self._v_source[j] = 'default_v_max (URDF velocity="0": not given)'
            if j in given:
                v[k] = float(given[j])
                self._v_source[j] = "velocity_limits"
        bad = [j for k, j in enumerate(self.joint_names) if not (np.isfinite(v[k]) and v[k] > 0)]
        if bad:
            raise InvalidInput(
                "velocity_limits",
                f"every joint velocity limit must be finite and > 0; not so for {', '.join(bad)}",
            )
        pending = [j for j in zero if self._v_source[j].startswith("default_v_max")]
        if pending:
            warnings.warn(
                f'{", ".join(pending)}: URDF <limit velocity="0"> means "not given"; using '
                f"default_v_max = {default:g} (set velocity_limits to choose)",
                ModelWarning,
                stacklevel=4,
            )
        return v

    def _home(self, home: Mapping[str, float] | Sequence[float] | Array | None) -> Array:
        """:attr:`q_home` (see the class docstring)."""
        lo, hi = self.q_min, self.q_max
        kid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "home")
        keyframe = kid >= 0 and self.model.key_qpos.shape[0] > kid
        qpos = self.model.key_qpos[kid] if keyframe else self.model.qpos0
        q = np.array(qpos[self._qpos_adr], dtype=np.float64)
        if not (keyframe and np.all((q >= lo) & (q <= hi))):
            width = hi - lo
            m = np.where(np.isfinite(width), np.minimum(self.home_margin, HOME_RANGE_FRACTION * width), 0.0)
            q = np.clip(q, lo + m, hi - m)  # ±inf bounds leave q as it is
        if home is None:
            return q
        if isinstance(home, Mapping):
            index = {j: k for k, j in enumerate(self.joint_names)}
            for j, value in home.items():
                if j not in index:
                    raise UnknownFrame(j, self.joint_names, kind="joint")
                q[index[j]] = float(value)
            q = vector(q, self.n, "home")
        else:
            q = vector(home, self.n, "home").copy()
        out = [j for k, j in enumerate(self.joint_names) if not lo[k] <= q[k] <= hi[k]]
        if out:
            raise InvalidInput(
                "home",
                "outside the joint range: "
                + ", ".join(f"{j} = {q[self.joint_names.index(j)]:.6g} not in "
                            f"[{lo[self.joint_names.index(j)]:.6g}, {hi[self.joint_names.index(j)]:.6g}]"
                            for j in out),
            )  # fmt: skip
        return q

    # ------------------------------------------------------------------ couplings, geometry
    @property
    def couplings(self) -> tuple[Coupling, ...]:
        """The model's couplings (followers and their leaders), in topological order."""
        return self._couplings.couplings

    def joint_positions(self, q: object) -> dict[str, float]:
        """Every 1-DoF joint of the model → its position (rad, m) at controlled positions q.

        Controlled joints take q, followers follow their leader (:mod:`qpkin.couplings`), the
        other joints sit at their reference position: the full configuration a driver sends.
        """
        self.update(self.check_q(q))
        m = self.model
        return {
            m.joint(j).name: float(self._qpos[m.jnt_qposadr[j]])
            for j in range(m.njnt)
            if int(m.jnt_type[j]) in _ONE_DOF_JOINTS
        }

    def joint_velocities(self, q: object, qdot: object) -> dict[str, float]:
        """Every 1-DoF joint → its velocity (rad/s, m/s) for controlled velocities qdot at q.

        A follower moves at (dq_F/dq_L) q̇_L; joints that are not controlled are at rest.
        """
        self.update(self.check_q(q))
        v = np.zeros(self.model.nv)
        v[self._dof_adr] = vector(qdot, self.n, "qdot")
        for k, c in enumerate(self._couplings.couplings):
            if c.leader_dof >= 0:
                v[c.follower_dof] = self._couplings.slopes[k] * v[c.leader_dof]
        m = self.model
        return {
            m.joint(j).name: float(v[m.jnt_dofadr[j]])
            for j in range(m.njnt)
            if int(m.jnt_type[j]) in _ONE_DOF_JOINTS
        }

    @property
    def collision_geoms(self) -> dict[str, tuple[int, ...]]:
        """Body name → MuJoCo ids of its collision geoms (nonzero ``contype`` or ``conaffinity``).

        The MuJoCo convention: visual-only geoms have contype = conaffinity = 0. URDF
        ``<collision>`` elements become such geoms (visuals are not loaded).
        """
        m = self.model
        out: dict[str, list[int]] = {}
        for g in range(m.ngeom):
            if int(m.geom_contype[g]) or int(m.geom_conaffinity[g]):
                out.setdefault(m.body(int(m.geom_bodyid[g])).name, []).append(g)
        return {k: tuple(v) for k, v in out.items()}

    def summary(self) -> ModelSummary:
        """What qpkin understood of the model (``qpkin robots --inspect`` prints it)."""
        m = self.model
        index = {j: k for k, j in enumerate(self.joint_names)}
        followers = {c.follower for c in self.couplings}
        positions = self.joint_positions(self.q_home)
        joints: list[JointInfo] = []
        held_multi: list[str] = []
        for j in range(m.njnt):
            name = m.joint(j).name
            jtype = int(m.jnt_type[j])
            if jtype not in _ONE_DOF_JOINTS:
                kind = mujoco.mjtJoint(jtype).name.removeprefix("mjJNT_").lower()
                held_multi.append(f"{name or '(unnamed)'} ({kind})")
                continue
            kind = "hinge" if jtype == int(mujoco.mjtJoint.mjJNT_HINGE) else "slide"
            if name in index:
                k = index[name]
                info = JointInfo(
                    name, kind, "controlled", float(self.q_min[k]), float(self.q_max[k]),
                    self._range_source[name], float(self.v_max[k]), self._v_source[name], positions[name],
                )  # fmt: skip
            else:
                lim = bool(m.jnt_limited[j])
                lo, hi = (float(m.jnt_range[j][0]), float(m.jnt_range[j][1])) if lim else (-np.inf, np.inf)
                role = "follower" if name in followers else "held"
                info = JointInfo(
                    name,
                    kind,
                    role,
                    lo,
                    hi,
                    "model" if lim else "unlimited",
                    float("nan"),
                    "—",
                    positions[name],
                )
            joints.append(info)
        geoms = {body: tuple(_geom_label(m, g) for g in ids) for body, ids in self.collision_geoms.items()}
        return ModelSummary(
            name=self.name,
            source=str(self.source_path) if self.source_path else "(MjModel)",
            joints=tuple(joints),
            couplings=self.couplings,
            held_multi_dof=tuple(held_multi),
            frames=self.frames,
            collision_geoms=geoms,
            dropped_meshes=self.dropped_meshes,
            notes=(*self._notes, *self._range_notes),
        )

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
        if type(q) is np.ndarray and q.dtype == _F64 and q.shape == self._q_shape and linalg.all_finite(q):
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
        view = self._qpos_slice
        if view is not None:
            view[:] = q
        else:
            self._qpos[self._qpos_adr] = q
        if self._coupled:
            self._couplings.apply(self._qpos)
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
        :attr:`dof_index` are :meth:`jac_world_aligned`. For the compiled kernels. A leader's
        column already includes its followers' (J_L + (dq_F/dq_L) J_F, :mod:`qpkin.couplings`).
        """
        kind, i = fid
        if kind == _FRAME_SITE:
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, i)
        else:
            mujoco.mj_jacBody(self.model, self.data, self._jacp, self._jacr, i)
        if self._coupled:
            self._couplings.fold(self._jac)
        return self._jac

    def jac_world_aligned(self, fid: tuple[int, int]) -> Array:
        """6×n world-aligned Jacobian (ṗ, ω) of a frame at the last :meth:`update`.

        Followers are folded into their leaders' columns (:meth:`jac_world_aligned_model`).
        """
        self.jac_world_aligned_model(fid)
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

    def chain(self, frame: str) -> tuple[str, ...]:
        """The controlled joints between the base and ``frame``, base first.

        E.g. ``robot.subset(robot.chain("left_hand"))`` controls one arm of a humanoid.
        """
        kind, i = self.frame_id(frame)
        body = int(self.model.site_bodyid[i]) if kind == _FRAME_SITE else i
        names = set(self.joint_names)
        path: list[str] = []
        while body > 0:
            first, count = int(self.model.body_jntadr[body]), int(self.model.body_jntnum[body])
            path += [self.model.joint(j).name for j in range(first + count - 1, first - 1, -1)]
            body = int(self.model.body_parentid[body])
        return tuple(j for j in reversed(path) if j in names)

    def space_jacobian_derivative(self, fid: tuple[int, int]) -> Array:
        """dS (n, 6, n): dS[k, :, j] = ∂S_j/∂θ_k of the space Jacobian S at the last :meth:`update`.

        For model dofs a, b of a chain, ∂S_b/∂q_a = ad_{S_a} S_b when a lies between the base
        and b (else 0), ad_{(v,ω)} = [[ω̂, v̂], [0, ω̂]]. A controlled joint k drives the dofs
        G(k) = {k and its followers}, dof a at rate s_a = dq_a/dθ_k (curvature c_a), so the
        folded column S_j = Σ_{b∈G(j)} s_b S_b has
        ∂S_j/∂θ_k = Σ_{a∈G(k)} Σ_{b∈G(j), a≺b} s_a s_b ad_{S_a} S_b + [k = j] Σ_{b∈G(j)} c_b S_b.
        """
        kind, i = fid
        if kind == _FRAME_SITE:
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, i)
        else:
            mujoco.mj_jacBody(self.model, self.data, self._jacp, self._jacr, i)
        S = space_from_world_aligned(self.pose(fid)[:3, 3], self._jac.copy())  # raw, not folded
        if self._coupled:
            entries = [
                (k, dof, s, c)
                for k, g in enumerate(self._couplings.groups(self._qpos, self._dof_adr.tolist()))
                for dof, s, c in g
            ]
            owner = np.array([e[0] for e in entries], dtype=np.intp)
            dofs = np.array([e[1] for e in entries], dtype=np.intp)
            rate = np.array([e[2] for e in entries])
            curv = np.array([e[3] for e in entries])
        else:
            owner, dofs = np.arange(self.n), self._dof_adr
            rate, curv = np.ones(self.n), np.zeros(self.n)
        Se = S[:, dofs]  # (6, m): the screw of each driven dof
        ad = _ad_stack(Se)
        weight = self._dof_ancestors()[np.ix_(dofs, dofs)] * np.outer(rate, rate)  # [a ≺ b] s_a s_b
        pair: Array = np.einsum("eab,bf->eaf", ad, Se) * weight[:, None, :]  # (m, 6, m)
        if not self._coupled:
            return pair
        member = np.zeros((self.n, len(owner)))
        member[owner, np.arange(len(owner))] = 1.0
        out: Array = np.einsum("ke,eaf,jf->kaj", member, pair, member, optimize=True)
        for e in np.flatnonzero(curv):
            out[owner[e], :, owner[e]] += curv[e] * Se[:, e]
        return out

    def _dof_ancestors(self) -> NDArray[np.bool_]:
        """(nv, nv) mask: [a, b] is True when model dof a lies between the base and dof b (cached)."""
        if self._ancestors is None:
            mask = np.zeros((self.model.nv, self.model.nv), dtype=bool)
            for d in range(self.model.nv):
                parent = int(self.model.dof_parentid[d])
                while parent >= 0:
                    mask[parent, d] = True
                    parent = int(self.model.dof_parentid[parent])
            self._ancestors = mask
        return self._ancestors

    def dof_precedes(self) -> NDArray[np.bool_]:
        """(n, n) mask: entry [k, j] is True when joint k lies between the base and joint j.

        Couplings are not in it: :meth:`space_jacobian_derivative` is the derivative that
        includes them.
        """
        return self._dof_ancestors()[np.ix_(self._dof_adr, self._dof_adr)].copy()

    def clip_to_limits(self, q: Array) -> Array:
        """q clipped into [q_min, q_max]."""
        return np.clip(q, self.q_min, self.q_max)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n={self.n}, joints={list(self.joint_names)})"
