"""mink 1.3 (MuJoCo, QP through qpsolvers) behind the benchmark interface.

Mapping from the scenario (read from mink's installed source, ``mink/tasks/task.py`` and
``mink/solve_ik.py``): mink minimises Σ‖cost ⊙ (J Δq + α e)‖² + λ‖Δq‖² over the displacement
Δq = v·Δt, with e = log(T_bt) (the body error, the same as qpkin's e_b) and J = −Jlog(T_tb)·J_b.
Substituting Δq = θ̇ Δt gives Δt²·Σ‖cost ⊙ (J θ̇ + (α/Δt) e)‖² + Δt²·λ‖θ̇‖², so with

    α = K·Δt (per call),  cost = qpkin weight,  λ = qpkin damping

both solve the same QP in θ̇ at zero error (and to first order in e elsewhere: Jlog ≈ I).
No feedforward exists in mink, so the moving target only enters through e. Limits:
``ConfigurationLimit(gain=γ)`` (Δq ≤ γ(q_max − q), as qpkin's damper with margin 0) and
``VelocityLimit`` with the model's v_max. The null-space posture has no equivalent: it stays a
weighted task, which is how a mink user writes it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmarks.common import Array, RobotFiles, Scenario


class MinkAdapter:
    library = "mink"

    def __init__(self, label: str = "mink", *, solver: str = "daqp") -> None:
        self.label = label
        self.solver = solver

    def setup(self, robot: RobotFiles, scenario: Scenario) -> None:
        import mink
        import mujoco

        self._mink = mink
        model = mujoco.MjModel.from_xml_path(str(robot.mjcf))
        self.model = model
        self._qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in robot.joints])
        q_full = model.qpos0.copy()
        q_full[self._qadr] = scenario.q0
        self.configuration = mink.Configuration(model, q=q_full)
        alpha = scenario.alpha
        wp, wo = scenario.frame_weight
        self._frame_tasks = {}
        self._moving: list[tuple[Any, Array]] = []
        task_list: list[Any] = []
        for f in scenario.frames:
            task = mink.FrameTask(frame_name=f.frame, frame_type="site", position_cost=wp,
                                  orientation_cost=wo, gain=alpha)
            task.set_target(mink.SE3.from_matrix(f.poses[0]))
            task_list.append(task)
            self._frame_tasks[f.frame] = task
            if f.moving:
                self._moving.append((task, f.poses))
        post = scenario.posture
        if post is not None:
            posture = mink.PostureTask(model, cost=post.weight, gain=post.gain * scenario.dt)
            q_post = model.qpos0.copy()
            q_post[self._qadr] = post.q
            posture.set_target(q_post)
            task_list.append(posture)
        self.tasks = task_list
        lims: list[Any] = [mink.ConfigurationLimit(model, gain=scenario.position_limit_gain)]
        if scenario.velocity_limits:
            lims.append(mink.VelocityLimit(model, dict(zip(robot.joints, robot.v_max.tolist(), strict=True))))
        self.limits = lims
        self.dt = scenario.dt
        self.damping = scenario.damping

    def tick(self, k: int) -> Array:
        mink = self._mink
        for task, poses in self._moving:
            task.set_target(mink.SE3.from_matrix(poses[k]))
        v = mink.solve_ik(self.configuration, self.tasks, self.dt, self.solver,
                          damping=self.damping, safety_break=False, limits=self.limits)
        self.configuration.integrate_inplace(v, self.dt)
        return np.asarray(v)

    def q(self) -> Array:
        return np.asarray(self.configuration.q[self._qadr], dtype=np.float64).copy()

    def tcp_pose(self, frame: str | None = None) -> Array:
        T = self.configuration.get_transform_frame_to_world(frame or "tcp", "site")
        return np.asarray(T.as_matrix())

    def split(self) -> dict[str, float] | None:
        return None

    def describe(self) -> dict[str, Any]:
        return {"solver": self.solver, "feedforward": False,
                "hierarchy": "one weighted level", "gain": "alpha = K*dt per call"}
