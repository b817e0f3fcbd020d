"""The shared task law: an error e, a Jacobian A and a feedforward ẋ_ff become rows A θ̇ ≈ b.

Every task contributes, per controlled axis i,

    b_i = ẋ_ff,i + K_i e_i            (K in 1/s, continuous time: ė + K e = 0)

and the cost ½ Σ_i (w_i (A_i θ̇ − b_i))² to its priority level. The axis mask selects which
axes are controlled; the error is always reported on every axis. A subclass only supplies
``error_jacobian_feedforward``; the law above is written once, here.

Each concrete task class declares its kind (``kind``, ``target_keys``, ``target_wire``,
``error_parts``) and joins the registry :data:`KINDS` with :func:`register`; the YAML schema,
the builder, the service and the client derive everything from that (:mod:`qpkin.kinds`).

**Residual damping** (docs/derivations.md §9). A task whose map q ↦ x is curved (every
Cartesian task) adds to its level's damping λ

    λ_task = 2 Δt κ ‖r‖,     r = w ⊙ (A θ̇ − b) of the previous tick (m/s for position rows)

with κ (m) a bound on the task map's curvature ‖∂²x/∂q²[v, v]‖, ‖v‖ = 1. r is zero when the
previous command met the rows (a reachable target, no limit in the way), so then λ_task = 0 and
the rows are solved exactly as the closed-form laws; it is the unachieved task velocity when the
target is out of reach or a limit holds the task, and then it makes the discrete-time loop
converge without oscillating (at rest r = −K w ⊙ e, and λ_task ≥ 2 K Δt κ‖w ⊙ e‖ bounds the
second-order term of the tick map). ``residual_damping=0`` turns it off (the plain law).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

import numpy as np
from annotated_types import Ge
from numpy.typing import NDArray

from ..errors import InvalidInput
from ..kinds import Registry
from ..robot import Robot
from ..validation import per_axis
from . import kernels

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class TaskRows:
    """The rows one task adds to its level: minimise ½‖diag(w)(A θ̇ − b)‖².

    ``A`` (m×n) and ``b`` (m,) hold only the masked axes; ``error`` holds every axis.
    """

    name: str
    priority: int
    A: Array
    b: Array
    w: Array
    error: Array


@dataclass(frozen=True)
class ErrorPart:
    """A part of a task's error that runs report: rows ``start:stop`` (``stop=None``: to the end)
    of the error vector, a quantity name (``"position"``, ``"orientation"``, ``"joint"``, ...)
    and its SI unit (``"m"`` or ``"rad"``; reports show mm and mrad)."""

    quantity: str
    unit: str
    start: int = 0
    stop: int | None = None


class Task(ABC):
    """Base of every task kind.

    Args:
        name: Unique task name (used by set_target and in reports).
        gain: K in 1/s, a scalar or one value per axis (≥ 0).
        weight: w per axis (≥ 0), a scalar or one value per axis; cost ½(w(Aθ̇ − b))².
        priority: level, 0 is the highest. A lower level acts only in the null space of the
            levels above it.
        mask: which axes are controlled (default all). Masked-out axes add no rows.
        residual_damping: κ in m (≥ 0), the curvature bound of the residual damping (module
            docstring); ``None`` takes the kind's ``RESIDUAL_DAMPING`` (1 m for Cartesian tasks,
            0 for joint-space tasks, whose map is linear); 0 disables it.
    """

    #: Default κ (m) of the residual damping: 0 for a linear task map (joint-space tasks).
    RESIDUAL_DAMPING: float = 0.0

    #: Names of the axes, e.g. ("x", "y", "z", "rx", "ry", "rz"); set by subclasses/bind.
    axes: tuple[str, ...] = ()
    #: The kind's name in YAML and in the service (declared by each registered class).
    kind: ClassVar[str] = ""
    #: The keyword arguments ``set_target`` takes.
    target_keys: ClassVar[tuple[str, ...]] = ()
    #: How targets travel on the wire: "frame", "position", "orientation", "posture", "values"
    #: (each key a list of numbers), or "" for a task without a target.
    target_wire: ClassVar[str] = ""
    #: The parts of the error that run reports show (empty: an objective, not reported).
    error_parts: ClassVar[tuple[ErrorPart, ...]] = ()

    def __init__(
        self,
        name: str,
        *,
        gain: float | Sequence[float] = 1.0,
        weight: float | Sequence[float] = 1.0,
        priority: int = 0,
        mask: Sequence[bool] | None = None,
        residual_damping: Annotated[float, Ge(0)] | None = None,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise InvalidInput("name", "a task needs a non-empty name")
        if not isinstance(priority, (int, np.integer)) or isinstance(priority, bool) or priority < 0:
            raise InvalidInput(f"{name}.priority", f"must be an integer ≥ 0, got {priority!r}")
        self.name = name
        self.priority = int(priority)
        kappa = self.RESIDUAL_DAMPING if residual_damping is None else residual_damping
        if isinstance(kappa, bool) or not isinstance(kappa, (int, float)) or not (
            math.isfinite(kappa) and kappa >= 0.0
        ):
            raise InvalidInput(f"{name}.residual_damping", f"must be a number ≥ 0 (m), got {kappa!r}")
        #: κ (m) of the residual damping; 0: off.
        self.residual_damping = float(kappa)
        self._gain_spec = gain
        self._weight_spec = weight
        self._mask_spec = mask
        self.gain: Array = np.zeros(0)
        self.weight: Array = np.zeros(0)
        self.mask: BoolArray = np.zeros(0, dtype=bool)
        self._rows_idx: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self.n = 0

    # ------------------------------------------------------------------ binding
    @property
    def dim(self) -> int:
        """Number of task axes (before masking)."""
        return len(self.axes)

    def bind(self, robot: Robot) -> None:
        """Resolve frames/joints against ``robot`` and size the per-axis parameters."""
        self.n = robot.n
        self._bind(robot)
        d = self.dim
        self.gain = per_axis(self._gain_spec, d, f"{self.name}.gain")
        self.weight = per_axis(self._weight_spec, d, f"{self.name}.weight")
        if self._mask_spec is None:
            self.mask = np.ones(d, dtype=bool)
        else:
            m = np.asarray(self._mask_spec)
            if m.dtype.kind == "U" and m.ndim == 1:  # axis names: the controlled axes
                for k, a in enumerate(m.tolist()):
                    if a not in self.axes:
                        raise InvalidInput(
                            f"{self.name}.mask[{k}]", f"unknown axis {a!r}; axes: {', '.join(self.axes)}"
                        )
                m = np.array([a in set(m.tolist()) for a in self.axes], dtype=bool)
            if m.shape != (d,) or m.dtype != np.bool_:
                raise InvalidInput(
                    f"{self.name}.mask",
                    f"expected {d} booleans ({', '.join(self.axes)}), got {len(m) if m.ndim else m!r}",
                )
            if not m.any():
                raise InvalidInput(f"{self.name}.mask", "masks out every axis")
            self.mask = m.copy()
        self._rows_idx = np.flatnonzero(self.mask)

    def _bind(self, robot: Robot) -> None:  # noqa: B027 - optional hook
        """Subclass hook: resolve names, set ``axes``."""

    # ------------------------------------------------------------------ the law
    @abstractmethod
    def error_jacobian_feedforward(self, robot: Robot, q: Array) -> tuple[Array, Array, Array]:
        """(e, J, ẋ_ff) on every axis at q; ``robot.update(q)`` has been called."""

    def rows(self, robot: Robot, q: Array) -> TaskRows:
        """The rows A θ̇ ≈ ẋ_ff + K e of this task, masked (:func:`qpkin.tasks.kernels.task_law`)."""
        e, J, ff = self.error_jacobian_feedforward(robot, q)
        idx = self._rows_idx
        m, n = len(idx), J.shape[1]
        A, b = np.empty((m, n)), np.empty(m)
        kernels.task_law(e, J, ff, self.gain, self.weight, idx, A, b, np.empty((m, n)), np.empty(m))
        w = self.weight if m == len(e) else self.weight[idx]
        return TaskRows(self.name, self.priority, A, b, w, e)

    @property
    def n_rows(self) -> int:
        """Number of rows the task adds to its level (controlled axes)."""
        return len(self._rows_idx)

    def write_rows(self, robot: Robot, q: Array, A: Array, b: Array, Aw: Array, bw: Array) -> Array:
        """Write the rows of :meth:`rows` into A, b (m×n, m) and the weighted rows w A, w b into
        Aw, bw (slices of a level's stacked buffers); return the error e on every axis.

        The controller's tick calls this instead of :meth:`rows`: the same law
        (:func:`qpkin.tasks.kernels.task_law`), no value type, the weighting done once. A subclass may
        override it with a kernel that also computes e, J and ẋ_ff (FrameTask does).
        """
        e, J, ff = self.error_jacobian_feedforward(robot, q)
        kernels.task_law(e, J, ff, self.gain, self.weight, self._rows_idx, A, b, Aw, bw)
        return e

    def damping_from_residual(self, residual_norm: float, dt: float) -> float:
        """λ_task = 2 Δt κ ‖r‖ (module docstring): the damping this task adds to its level, from
        the norm ‖r‖ of its weighted residual w ⊙ (A θ̇ − b) at the previous tick (task units/s;
        :func:`qpkin.tasks.kernels.residual_damping`, which the controller's tick runs compiled)."""
        return float(kernels.residual_damping(self.residual_damping, float(dt), float(residual_norm)))

    # ------------------------------------------------------------------ targets
    def set_target(self, **target: Any) -> None:
        """Validate and store a new target; keys depend on the task kind."""
        raise InvalidInput(f"{self.name}", f"{type(self).__name__} takes no target")

    def init_target(self, robot: Robot, q: Array) -> None:  # noqa: B027 - optional hook
        """Called at the first tick: a task without a target holds the current state."""

    def _unknown_keys(self, target: dict[str, Any], allowed: Sequence[str] | None = None) -> None:
        """InvalidInput naming the first key of ``target`` not in ``allowed`` (default:
        :attr:`target_keys`)."""
        allowed = self.target_keys if allowed is None else allowed
        extra = [k for k in target if k not in allowed]
        if extra:
            raise InvalidInput(
                f"{self.name}.{extra[0]}",
                f"unknown target field; {type(self).__name__} takes {', '.join(allowed)}",
            )

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, priority={self.priority})"


class JointSpaceTask(Task):
    """A task on joint coordinates: A is a selection of rows of the identity (n columns).

    Args:
        joints: The task's joints (default: every controlled joint).
    """

    def __init__(self, name: str, *, joints: Sequence[str] | None = None, **kw: Any) -> None:
        super().__init__(name, **kw)
        self._joint_spec = list(joints) if joints is not None else None
        self.joint_index: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._selection: Array = np.zeros((0, 0))

    def _bind(self, robot: Robot) -> None:
        from ..errors import UnknownFrame

        names = self._joint_spec if self._joint_spec is not None else list(robot.joint_names)
        dup = sorted({j for j in names if names.count(j) > 1})
        if dup:
            raise InvalidInput(f"{self.name}.joints", f"joint listed twice: {', '.join(dup)}")
        idx = []
        for j in names:
            if j not in robot.joint_names:
                raise UnknownFrame(j, robot.joint_names, kind="joint")
            idx.append(robot.joint_names.index(j))
        self.joint_index = np.array(idx, dtype=np.intp)
        self.axes = tuple(names)
        self._selection = np.eye(robot.n)[self.joint_index]


#: Every task kind: YAML name → class (see :mod:`qpkin.kinds`).
KINDS: Registry[type[Task]] = Registry("task", Task)
#: Class decorator that adds a task class to :data:`KINDS` under its ``kind``.
register = KINDS.register


class PoseReferenced(ABC):
    """A task a Cartesian trajectory can drive in ``qpkin run``: it reads one pose.

    The trajectory starts at :meth:`reference_pose` and each of its samples, a pose T_d and
    the twist (ṗ_d, ω_d) in the coordinates of the pose's reference frame, becomes a target
    through :meth:`target_from_sample`.
    """

    @abstractmethod
    def reference_pose(self, robot: Robot) -> Array:
        """The 4×4 pose the task controls, at the last ``robot.update``."""

    @classmethod
    @abstractmethod
    def target_from_sample(cls, pose: Array, twist: Array) -> dict[str, Any]:
        """``set_target`` keys for a sampled pose (4×4) and twist (6, (ṗ_d, ω_d), m/s, rad/s)."""


class JointReferenced(ABC):
    """A task a joint trajectory (``joint_sine``) can drive: targets θ_d, θ̇_d on its axes."""

    @classmethod
    @abstractmethod
    def target_from_joints(cls, q: Array, qdot: Array) -> dict[str, Any]:
        """``set_target`` keys for θ_d (rad) and θ̇_d (rad/s) on the task's joints."""
