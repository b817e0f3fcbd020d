"""Plants for closed-loop runs: what the controller's commands do to the joints.

The chapter's premise is a robot with **low-level feedback control at the joints** that tracks
commanded joint positions θ_d or velocities θ̇_d well enough to be treated as an integrator.
Two plants make that premise explicit:

- :class:`IdealPlant`: the premise taken literally, θ ← θ + θ̇_cmd Δt (exact integration of the
  commanded velocity, clipped to the joint range).
- :class:`MujocoPlant`: the arm's rigid-body dynamics simulated by MuJoCo, with one joint servo
  per controlled joint. The error between command and motion grows with speed and acceleration,
  as the chapter warns ("satisfactory only if the desired motion is not too fast").

Both satisfy :class:`Plant`; :func:`make_plant` builds one by name. Units: rad, rad/s, s, N·m.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInput, QpkinError
from ..robot import Robot, model_spec
from ..validation import per_axis, positive, vector

Array = NDArray[np.float64]
Servo = Literal["position", "velocity"]

__all__ = [
    "DEFAULT_BANDWIDTH",
    "DEFAULT_DAMPING_RATIO",
    "DEFAULT_TIMESTEP",
    "PLANTS",
    "IdealPlant",
    "MujocoPlant",
    "Plant",
    "SimulationError",
    "make_plant",
]

#: Default closed-loop natural frequency ω_n of the joint servos (rad/s); see MujocoPlant.
DEFAULT_BANDWIDTH = 200.0
#: Default damping ratio ζ of the position servos (1 = critically damped).
DEFAULT_DAMPING_RATIO = 1.0
#: Default physics timestep (s).
DEFAULT_TIMESTEP = 0.0005
#: Names accepted by :func:`make_plant`.
PLANTS = ("ideal", "mujoco")

_ACTUATOR_PREFIX = "qpkin_servo/"
_ONE_DOF = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


class SimulationError(QpkinError, RuntimeError):
    """The MuJoCo simulation produced non-finite state or an acceleration warning."""


@runtime_checkable
class Plant(Protocol):
    """A robot under joint-level control, advanced in steps of the control period.

    ``q`` (rad) and ``qdot`` (rad/s) are the measured joint positions and velocities in
    ``robot.joint_names`` order (copies). ``apply(qdot_cmd, q_cmd, dt)`` holds the command
    for ``dt`` s and advances the plant; a plant uses the part of the command its servos track.
    """

    @property
    def q(self) -> Array: ...

    @property
    def qdot(self) -> Array: ...

    @property
    def time(self) -> float: ...

    def apply(self, qdot_cmd: Array, q_cmd: Array, dt: float) -> None: ...


def _commands(n: int, qdot_cmd: object, q_cmd: object, dt: float) -> tuple[Array, Array, float]:
    return (
        vector(qdot_cmd, n, "qdot_cmd"),
        vector(q_cmd, n, "q_cmd"),
        positive(dt, "dt"),
    )


class IdealPlant:
    """Exact integration of the commanded velocity: the chapter's "robot as an integrator".

    ``q_{k+1} = clip(q_k + θ̇_cmd Δt, q_min, q_max)`` and the measured velocity is θ̇_cmd,
    except 0 for a joint that was clipped (it rests against its limit). ``q_cmd`` is validated
    but otherwise ignored.
    """

    def __init__(self, robot: Robot, q0: object) -> None:
        self.robot = robot
        self._q = robot.clip_to_limits(robot.check_q(q0, "q0")).copy()
        self._qdot = np.zeros(robot.n)
        self._time = 0.0

    @property
    def q(self) -> Array:
        """Joint positions (rad)."""
        return self._q.copy()

    @property
    def qdot(self) -> Array:
        """Joint velocities over the last step (rad/s)."""
        return self._qdot.copy()

    @property
    def time(self) -> float:
        """Simulated time (s) since construction or :meth:`reset`."""
        return self._time

    def reset(self, q0: object) -> None:
        """Back to q0 (rad) at rest, time 0."""
        self._q = self.robot.clip_to_limits(self.robot.check_q(q0, "q0")).copy()
        self._qdot = np.zeros(self.robot.n)
        self._time = 0.0

    def apply(self, qdot_cmd: Array, q_cmd: Array, dt: float) -> None:
        """q ← clip(q + qdot_cmd·dt); non-finite commands raise InvalidInput (state unchanged)."""
        v, _, h = _commands(self.robot.n, qdot_cmd, q_cmd, dt)
        raw = self._q + v * h
        new = self.robot.clip_to_limits(raw)
        self._qdot = np.where(new == raw, v, 0.0)
        self._q = new
        self._time += h

    def __repr__(self) -> str:
        return f"IdealPlant({self.robot.name!r}, t={self._time:.4f})"


# --------------------------------------------------------------------------------------------
# MuJoCo
# --------------------------------------------------------------------------------------------


def _load_spec(path: Path, package_dirs: Sequence[str] = ()) -> mujoco.MjSpec:
    """An MjSpec of an MJCF or URDF file, parsed the way :meth:`Robot.load` parses it."""
    if not path.is_file():
        raise InvalidInput("model_path", f"no such model file: {path}")
    try:
        return model_spec(path, package_dirs)
    except ValueError as exc:
        raise InvalidInput("model_path", f"MuJoCo could not load {path}: {exc}") from None


def _same_kinematics(a: mujoco.MjModel, b: mujoco.MjModel) -> str | None:
    """None when a and b have the same bodies, joints and kinematic tree; else what differs."""
    for what in ("nq", "nv", "njnt", "nbody", "nsite"):
        if getattr(a, what) != getattr(b, what):
            return f"{what} {getattr(a, what)} != {getattr(b, what)}"
    for j in range(a.njnt):
        if a.joint(j).name != b.joint(j).name:
            return f"joint {j} is {a.joint(j).name!r}, expected {b.joint(j).name!r}"
    for name in ("body_parentid", "jnt_type", "jnt_qposadr", "jnt_dofadr"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            return name
    for name in ("body_pos", "body_quat", "jnt_pos", "jnt_axis", "site_pos", "site_quat", "qpos0"):
        if not np.allclose(getattr(a, name), getattr(b, name), rtol=0.0, atol=1e-9):
            return name
    return None


class MujocoPlant:
    """The arm simulated by MuJoCo rigid-body physics, one servo per controlled joint.

    The simulated model is compiled from an :class:`mujoco.MjSpec` of the robot's model file
    (``robot.model`` is never modified) with, per controlled joint i, a joint actuator:

    - ``servo="position"`` (MuJoCo's ``position`` shortcut with kv; gain ``[kp]``, bias
      ``[0, −kp, −kv]``), tracking ``q_cmd``:
      ``τ_i = kp_i (u_i − θ_i) − kv_i θ̇_i`` with ``u = q_cmd``, or, when
      ``velocity_feedforward`` is on, ``u = q_cmd + (kv/kp) θ̇_cmd`` so that
      ``τ_i = kp_i (θ_cmd − θ_i) + kv_i (θ̇_cmd − θ̇_i)`` (a PD servo with velocity reference);
    - ``servo="velocity"`` (gain ``[kv]``, bias ``[0, 0, −kv]``), tracking ``qdot_cmd``:
      ``τ_i = kv_i (θ̇_cmd,i − θ̇_i)``; ``q_cmd`` is validated but not used.

    Default gains give each joint about the same closed-loop bandwidth ω_n (rad/s,
    ``bandwidth``, default 200) from its diagonal inertia ``M_ii(q0)`` (links + rotor armature;
    the off-diagonal inertia and configuration changes are ignored):

        position:  kp_i = ω_n² M_ii,   kv_i = 2ζ √(kp_i M_ii) = 2ζ ω_n M_ii   (ζ = 1)
        velocity:  kv_i = ω_n M_ii                          (time constant 1/ω_n = 5 ms)

    (kp in N·m/rad, kv in N·m·s/rad; with ``kp`` given and ``kv`` not, kv_i = 2ζ√(kp_i M_ii).)

    For the builtin panda at ``q_home`` (M_ii ≈ 0.48, 1.44, 0.85, 0.73, 0.11, 0.12, 0.10 kg·m²)
    this is kp ≈ 19 200, 57 600, 33 900, 29 100, 4 500, 4 800, 4 000 N·m/rad and
    kv ≈ 192, 576, 339, 291, 45, 48, 40 N·m·s/rad. Without velocity feedforward a ramp is
    tracked with the lag kv/kp = 2ζ/ω_n = 10 ms. ``kp``/``kv`` override the defaults (a scalar
    or one value per joint). Without gravity compensation the static error is
    ``θ_cmd − θ = kp⁻¹ τ_g(θ)`` (≤ 0.54 mrad for the panda at q_home).

    Measured on the panda (defaults, dt = 2 ms, command θ_d(t_{k+1}) held over each tick):

    - sinusoid θ_d = q_home + 0.1 sin(2π f t) rad on every joint: pure position servo lags
      8.8 ms at 0.5 Hz and 2 Hz (phase 1.6° / 6.3°, amplitude ratio ≥ 0.994, peak error
      2.8 / 11 mrad); with velocity feedforward the response leads by 1.2 ms (half the
      hold), peak error 0.4 / 1.7 mrad;
    - tcp on a circle r = 0.1 m at 0.3 m/s, joint trajectory from exact IK played open loop:
      2.6 mm RMS (pure position; ≈ 0.3 m/s × 8.8 ms), 0.37 mm with velocity feedforward;
      closed through a resolved-rate loop with K = 25/s on the measured θ: 0.34 mm (pure
      position), 0.01 mm (feedforward).

    Uncontrolled 1-DoF joints of the model get a position servo (same default gains at their
    ``qpos0``) that holds them where the kinematic model assumes they are. Actuators already
    in the file are removed. ``gravity_compensation`` sets every body's ``gravcomp`` to 1
    (gravity cancelled by a passive force, as a robot's own gravity compensation does).
    Contacts are disabled unless ``contacts=True`` (the kinematic controller does not model
    them). Integrator: ``implicitfast`` (servo damping treated implicitly).

    Time stepping: :meth:`apply` runs ``N = max(1, round(dt/timestep))`` physics steps of
    ``dt/N`` s, so simulated time advances by exactly ``dt`` (``last_substeps`` is N).

    The model file: ``model_path`` if given, else the packaged file of a builtin robot
    (``robot.name`` in :data:`qpkin.robot.BUILTINS`). The compiled model must have the same
    kinematics as ``robot.model`` (bodies, joints, offsets), else :class:`InvalidInput`.
    """

    def __init__(
        self,
        robot: Robot,
        q0: object,
        servo: Servo = "position",
        kp: float | Sequence[float] | None = None,
        kv: float | Sequence[float] | None = None,
        timestep: float = DEFAULT_TIMESTEP,
        gravity_compensation: bool = True,
        *,
        velocity_feedforward: bool = False,
        bandwidth: float = DEFAULT_BANDWIDTH,
        damping_ratio: float = DEFAULT_DAMPING_RATIO,
        contacts: bool = False,
        model_path: str | Path | None = None,
    ) -> None:
        if servo not in ("position", "velocity"):
            raise InvalidInput("servo", f"unknown servo {servo!r}; use position or velocity")
        if servo == "velocity" and kp is not None:
            raise InvalidInput("kp", "a velocity servo has no position gain; give kv only")
        self.robot = robot
        self.servo: Servo = servo
        self.velocity_feedforward = bool(velocity_feedforward)
        self.timestep = positive(timestep, "timestep")
        self.gravity_compensation = bool(gravity_compensation)
        q_start = robot.check_q(q0, "q0")
        omega = positive(bandwidth, "bandwidth")
        zeta = positive(damping_ratio, "damping_ratio")

        spec = self._spec(robot, model_path)
        for act in list(spec.actuators):
            spec.delete(act)
        if gravity_compensation:
            for body in spec.bodies:
                body.gravcomp = 1.0
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.timestep = self.timestep
        if not contacts:
            spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT

        # diagonal inertia at q0 from a model without actuators (no servo inertia involved)
        probe = spec.compile()
        mismatch = _same_kinematics(probe, robot.model)
        if mismatch is not None:
            raise InvalidInput(
                "model_path",
                f"the model file does not match robot.model ({mismatch}); pass the file the "
                "robot was loaded from",
            )
        pdata = mujoco.MjData(probe)
        pdata.qpos[robot._qpos_adr] = q_start
        mujoco.mj_forward(probe, pdata)
        M = np.zeros((probe.nv, probe.nv))
        mujoco.mj_fullM(probe, pdata, M)
        m_all = np.diag(M).copy()
        m_ctl = m_all[robot._dof_adr]

        n = robot.n
        if servo == "position":
            self.kp = (
                per_axis(kp, n, "kp", allow_zero=False) if kp is not None else omega**2 * m_ctl
            )
            # 2ζ√(kp M_ii): = 2ζω_n M_ii for the default kp, critically damped for a given kp
            self.kv = (
                per_axis(kv, n, "kv") if kv is not None else 2.0 * zeta * np.sqrt(self.kp * m_ctl)
            )
        else:
            self.kp = np.zeros(n)
            self.kv = per_axis(kv, n, "kv", allow_zero=False) if kv is not None else omega * m_ctl

        for k, name in enumerate(robot.joint_names):
            act = spec.add_actuator()
            act.name = _ACTUATOR_PREFIX + name
            act.target = name
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            if servo == "position":
                act.set_to_position(kp=float(self.kp[k]), kv=float(self.kv[k]))
            else:
                act.set_to_velocity(kv=float(self.kv[k]))
        # hold the model's other 1-DoF joints at qpos0
        controlled = set(robot.joint_names)
        held: list[tuple[str, int]] = []
        for j in range(probe.njnt):
            jname = probe.joint(j).name
            # int(): a pybind enum does not compare equal to a numpy integer on its left
            if jname in controlled or int(probe.jnt_type[j]) not in _ONE_DOF:
                continue
            if not jname:
                raise InvalidInput("robot", f"uncontrolled joint {j} has no name: cannot hold it")
            mi = float(m_all[probe.jnt_dofadr[j]])
            act = spec.add_actuator()
            act.name = _ACTUATOR_PREFIX + "hold/" + jname
            act.target = jname
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.set_to_position(kp=omega**2 * mi, kv=2.0 * zeta * omega * mi)
            held.append((jname, int(probe.jnt_qposadr[j])))

        self.model: mujoco.MjModel = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._qpos_adr = robot._qpos_adr.copy()
        self._dof_adr = robot._dof_adr.copy()
        self._n_ctl = n
        self._hold_ctrl = np.array([self.model.qpos0[adr] for _, adr in held], dtype=np.float64)
        ff = servo == "position" and self.velocity_feedforward
        self._ff = self.kv / self.kp if ff else np.zeros(n)
        self.last_substeps = 0
        self.reset(q_start)

    @staticmethod
    def _spec(robot: Robot, model_path: str | Path | None) -> mujoco.MjSpec:
        if model_path is not None:
            return _load_spec(Path(model_path))
        if robot.source_path is not None:
            return _load_spec(robot.source_path, robot.package_dirs)
        raise InvalidInput(
            "model_path",
            f"robot {robot.name!r} was not loaded from a file: pass its model file as model_path",
        )

    # ------------------------------------------------------------------ state
    @property
    def q(self) -> Array:
        """Measured joint positions (rad)."""
        return np.array(self.data.qpos[self._qpos_adr], dtype=np.float64)

    @property
    def qdot(self) -> Array:
        """Measured joint velocities (rad/s)."""
        return np.array(self.data.qvel[self._dof_adr], dtype=np.float64)

    @property
    def time(self) -> float:
        """Simulated time (s) since construction or :meth:`reset`."""
        return float(self.data.time)

    def reset(self, q0: object) -> None:
        """Back to q0 (rad) at rest, time 0, servos commanded to hold q0."""
        q = self.robot.check_q(q0, "q0")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qpos_adr] = q
        n = self._n_ctl
        self.data.ctrl[:n] = q if self.servo == "position" else 0.0
        self.data.ctrl[n:] = self._hold_ctrl
        mujoco.mj_forward(self.model, self.data)

    def apply(self, qdot_cmd: Array, q_cmd: Array, dt: float) -> None:
        """Hold the command for dt s: N = max(1, round(dt/timestep)) steps of dt/N s.

        Position servo: ctrl = q_cmd (+ (kv/kp)·qdot_cmd with velocity feedforward);
        velocity servo: ctrl = qdot_cmd. Non-finite commands raise InvalidInput before the
        state changes; a simulation that goes non-finite raises SimulationError.
        """
        v, qc, h = _commands(self._n_ctl, qdot_cmd, q_cmd, dt)
        steps = max(1, round(h / self.timestep))
        sub = h / steps
        if self.model.opt.timestep != sub:
            self.model.opt.timestep = sub
        n = self._n_ctl
        self.data.ctrl[:n] = qc + self._ff * v if self.servo == "position" else v
        bad = int(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
        mujoco.mj_step(self.model, self.data, nstep=steps)
        self.last_substeps = steps
        if (
            int(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) != bad
            or not np.all(np.isfinite(self.data.qpos))
            or not np.all(np.isfinite(self.data.qvel))
        ):
            raise SimulationError(
                f"MuJoCo simulation became unstable near t = {self.data.time:.4f} s; "
                "lower the servo gains or the timestep"
            )

    def __repr__(self) -> str:
        return (
            f"MujocoPlant({self.robot.name!r}, servo={self.servo!r}, t={self.time:.4f}, "
            f"timestep={self.timestep})"
        )


# --------------------------------------------------------------------------------------------
# factory
# --------------------------------------------------------------------------------------------

_MUJOCO_PARAMS = (
    "servo",
    "kp",
    "kv",
    "timestep",
    "gravity_compensation",
    "velocity_feedforward",
    "bandwidth",
    "damping_ratio",
    "contacts",
    "model_path",
)


def make_plant(kind: str, robot: Robot, q0: object, **params: Any) -> IdealPlant | MujocoPlant:
    """Build a plant by name: ``"ideal"`` (:class:`IdealPlant`, no parameters) or ``"mujoco"``
    (:class:`MujocoPlant`; parameters servo, kp, kv, timestep, gravity_compensation,
    velocity_feedforward, bandwidth, damping_ratio, contacts, model_path).

    Unknown kinds or parameters raise :class:`~qpkin.errors.InvalidInput` listing valid ones.
    """
    if kind == "ideal":
        if params:
            raise InvalidInput(f"plant.{sorted(params)[0]}", "the ideal plant takes no parameters")
        return IdealPlant(robot, q0)
    if kind == "mujoco":
        unknown = sorted(set(params) - set(_MUJOCO_PARAMS))
        if unknown:
            raise InvalidInput(
                f"plant.{unknown[0]}",
                f"unknown parameter of the mujoco plant; valid: {', '.join(_MUJOCO_PARAMS)}",
            )
        return MujocoPlant(robot, q0, **params)
    raise InvalidInput("plant.kind", f"unknown plant {kind!r}; plants: {', '.join(PLANTS)}")
