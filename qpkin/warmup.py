"""Compile (or load from numba's cache) the tick's kernels up front: ``python -m qpkin.warmup``.

The kernels compile lazily on first use (:mod:`qpkin.jit`), i.e. during the first
``set_target``/``step`` of a process. :func:`warmup` runs a few ticks of the common task stacks
(one weighted level; two strict levels; body and space errors; world and body feedforward; the
joint position, velocity, acceleration and frame-speed limits; a bound active, so the compiled
active-set solve runs too) so that every kernel they use is ready. Call it off the control loop
(a service does it in a thread once it answers its health check), and at image build time so the
cache ships warm.
"""

from __future__ import annotations

import time

import numpy as np

from . import jit, se3
from .controller import Controller
from .limits import FrameSpeedLimit, JointAccelerationLimit, JointPositionLimit, JointVelocityLimit
from .robot import Robot
from .tasks import FrameTask, PostureTask


def warmup() -> float:
    """Compile every kernel of the common tick paths (module docstring); seconds taken."""
    t0 = time.perf_counter()
    jit.compiled()
    robot = Robot.builtin("panda")
    T = robot.fk(robot.q_home, "tcp")
    for error in ("body", "space"):
        for levels in (1, 2):
            ctrl = Controller(
                robot,
                tasks=[
                    FrameTask("tcp", frame="tcp", gain=1.0, error=error),
                    PostureTask("posture", weight=1e-2, priority=levels - 1),
                ],
                limits=[
                    JointPositionLimit(),
                    JointVelocityLimit(),
                    JointAccelerationLimit(20.0),
                    FrameSpeedLimit("tcp", 1.0),
                ],
            )
            ctrl.set_target("tcp", pose=T, twist=np.ones(6) * 1e-3)
            ctrl.step(robot.q_home)
            ctrl.set_target("tcp", pose=T, twist=np.zeros(6), twist_frame="body")
            ctrl.step(robot.q_home)
            ctrl.set_target("tcp", pose=T, twist=np.ones(6))  # beyond the acceleration bound
            ctrl.step(robot.q_home)
    se3.log(np.eye(4))
    se3.so3_log(np.eye(3))
    se3.adjoint_apply(np.eye(4), np.zeros(6))
    return time.perf_counter() - t0


if __name__ == "__main__":  # pragma: no cover - `python -m qpkin.warmup` warms the cache
    print(f"qpkin kernels ready in {warmup():.2f} s (compiled: {jit.compiled()})")
