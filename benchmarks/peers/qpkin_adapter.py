"""qpkin behind the benchmark interface.

Tasks: one ``FrameTask`` per frame target (``error="body"``, gain K in 1/s, weight
(position, orientation) per axis), a ``PostureTask`` (priority 0 when weighted, priority 1 when
the scenario asks for a null-space posture), ``JointPositionLimit(margin=0, gain=γ)`` and
``JointVelocityLimit()`` (the model's v_max). ``split_frame=True`` states the frame task as a
``PositionTask`` + ``OrientationTask`` instead (world-frame position and rotation errors:
placo's formulation), for the one-tick equivalence test.

The tick is what a qpkin user writes: ``set_target`` on each moving frame task (pose, and the
world-aligned twist when ``feedforward``), ``step(q)``, and q ← ``cmd.q_next`` (the Euler
integral from the measured q).

``controller_options`` go to ``qpkin.Controller`` as keywords (e.g. ``{"shortcut": False}`` to
send every level to the backend, for the per-backend split); options the installed
Controller does not take are dropped and listed in ``describe()["ignored_options"]``.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np

from benchmarks.common import Array, RobotFiles, Scenario


class QpkinAdapter:
    library = "qpkin"

    def __init__(self, label: str = "qpkin", *, solver: str = "daqp", feedforward: bool = True,
                 split_frame: bool = False, controller_options: dict[str, Any] | None = None
                 ) -> None:
        self.label = label
        self.solver = solver
        self.feedforward = feedforward
        self.split_frame = split_frame
        self.controller_options = dict(controller_options or {})
        self.ignored_options: list[str] = []
        self._moving: list[tuple[str, Array, Array]] = []

    def setup(self, robot: RobotFiles, scenario: Scenario) -> None:
        import qpkin
        from qpkin import limits, tasks

        self.robot = qpkin.Robot.load(robot.mjcf)
        if tuple(self.robot.joint_names) != robot.joints:
            raise RuntimeError(f"qpkin joints {self.robot.joint_names} != {robot.joints}")
        wp, wo = scenario.frame_weight
        weight = [wp, wp, wp, wo, wo, wo]
        task_list: list[Any] = []
        for f in scenario.frames:
            if self.split_frame:
                task_list.append(tasks.PositionTask(f"{f.frame}/p", frame=f.frame,
                                                    gain=scenario.gain, weight=wp))
                task_list.append(tasks.OrientationTask(f"{f.frame}/r", frame=f.frame,
                                                       gain=scenario.gain, weight=wo))
            else:
                task_list.append(tasks.FrameTask(f.frame, frame=f.frame, gain=scenario.gain,
                                                 weight=weight, error="body",
                                                 twist_frame="world"))
        post = scenario.posture
        if post is not None:
            task_list.append(tasks.PostureTask("posture", gain=post.gain, weight=post.weight,
                                               priority=1 if post.null_space else 0))
        lims: list[Any] = [limits.JointPositionLimit(margin=0.0, gain=scenario.position_limit_gain)]
        if scenario.velocity_limits:
            lims.append(limits.JointVelocityLimit())
        accepted = inspect.signature(qpkin.Controller).parameters
        options = {k: v for k, v in self.controller_options.items() if k in accepted}
        self.ignored_options = sorted(set(self.controller_options) - set(options))
        self.ctrl = qpkin.Controller(self.robot, tasks=task_list, limits=lims, dt=scenario.dt,
                                     solver=self.solver, damping=scenario.damping, **options)
        if post is not None:
            self.ctrl.set_target("posture", q=post.q)
        self._moving = []
        for f in scenario.frames:
            if self.split_frame:
                self.ctrl.set_target(f"{f.frame}/p", position=f.poses[0][:3, 3])
                self.ctrl.set_target(f"{f.frame}/r", rotation=f.poses[0][:3, :3])
                if f.moving:
                    raise ValueError("split_frame is for one-tick checks with static targets")
            else:
                self.ctrl.set_target(f.frame, pose=f.poses[0])
                if f.moving:
                    self._moving.append((f.frame, f.poses, f.twists))
        self._q = scenario.q0.astype(np.float64).copy()

    def tick(self, k: int) -> Array:
        ctrl = self.ctrl
        if self.feedforward:
            for name, poses, twists in self._moving:
                ctrl.set_target(name, pose=poses[k], twist=twists[k], twist_frame="world")
        else:
            for name, poses, _ in self._moving:
                ctrl.set_target(name, pose=poses[k])
        cmd = ctrl.step(self._q)
        self._q = cmd.q_next
        return cmd.qdot

    def q(self) -> Array:
        return self._q

    def tcp_pose(self, frame: str | None = None) -> Array:
        return self.robot.fk(self._q, frame or "tcp")

    def split(self) -> dict[str, float] | None:
        return self.ctrl.last_timing or None

    def describe(self) -> dict[str, Any]:
        return {"solver": self.solver, "feedforward": self.feedforward,
                "hierarchy": "strict levels (null-space basis)",
                "split_frame": self.split_frame,
                "controller_options": self.controller_options,
                "ignored_options": self.ignored_options}
