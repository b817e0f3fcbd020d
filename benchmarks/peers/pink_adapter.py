"""pink 4.x (Pinocchio, QP through qpsolvers) behind the benchmark interface.

pink states the same QP as mink (``pink/tasks/task.py``): ½‖W(J Δq + α e)‖² + λ‖Δq‖², e the
body error log(T_bt), J = −Jlog6(T_tb)·J_b, Δq = v·Δt. So the mapping is mink's:
α = K·Δt, cost = qpkin weight, λ = qpkin damping. The robot is the URDF twin of the MJCF
(benchmarks.fk_check). Limits: ``ConfigurationLimit(config_limit_gain=γ)`` (pink's default
γ = 0.5 is replaced by the scenario's) and ``VelocityLimit`` from the URDF
``<limit velocity>``; both passed explicitly so that no other default limit sneaks in.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmarks.common import Array, RobotFiles, Scenario


class PinkAdapter:
    library = "pink"

    def __init__(self, label: str = "pink", *, solver: str = "daqp") -> None:
        self.label = label
        self.solver = solver

    def setup(self, robot: RobotFiles, scenario: Scenario) -> None:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask, PostureTask

        self._pin = pin
        self._pink = pink
        model = pin.buildModelFromUrdf(str(robot.urdf))
        data = model.createData()
        self.model = model
        self._qidx = np.array([model.joints[model.getJointId(j)].idx_q for j in robot.joints])
        q = pin.neutral(model)
        q[self._qidx] = scenario.q0
        self.configuration = pink.Configuration(model, data, q)
        alpha = scenario.alpha
        wp, wo = scenario.frame_weight
        self._moving: list[tuple[Any, Array]] = []
        task_list: list[Any] = []
        for f in scenario.frames:
            task = FrameTask(f.frame, position_cost=wp, orientation_cost=wo, gain=alpha)
            task.set_target(pin.SE3(f.poses[0][:3, :3].copy(), f.poses[0][:3, 3].copy()))
            task_list.append(task)
            if f.moving:
                self._moving.append((task, f.poses))
        post = scenario.posture
        if post is not None:
            posture = PostureTask(cost=post.weight, gain=post.gain * scenario.dt)
            q_post = pin.neutral(model)
            q_post[self._qidx] = post.q
            posture.set_target(q_post)
            task_list.append(posture)
        self.tasks = task_list
        lims: list[Any] = [ConfigurationLimit(model, config_limit_gain=scenario.position_limit_gain)]
        if scenario.velocity_limits:
            lims.append(VelocityLimit(model))
        self.limits = lims
        self.dt = scenario.dt
        self.damping = scenario.damping

    def tick(self, k: int) -> Array:
        pin = self._pin
        for task, poses in self._moving:
            T = poses[k]
            task.set_target(pin.SE3(T[:3, :3].copy(), T[:3, 3].copy()))
        v = self._pink.solve_ik(self.configuration, self.tasks, self.dt, solver=self.solver,
                                damping=self.damping, limits=self.limits, safety_break=False)
        self.configuration.integrate_inplace(v, self.dt)
        return np.asarray(v)

    def q(self) -> Array:
        return np.asarray(self.configuration.q[self._qidx], dtype=np.float64).copy()

    def tcp_pose(self, frame: str | None = None) -> Array:
        T = self.configuration.get_transform_frame_to_world(frame or "tcp")
        return np.asarray(T.homogeneous)

    def split(self) -> dict[str, float] | None:
        return None

    def describe(self) -> dict[str, Any]:
        return {"solver": self.solver, "feedforward": False,
                "hierarchy": "one weighted level", "gain": "alpha = K*dt per call"}
