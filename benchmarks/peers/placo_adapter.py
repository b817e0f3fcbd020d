"""placo 0.10 (C++, eiquadprog) behind the benchmark interface.

placo's kinematic tasks are dead-beat: each solve asks J Δq = e for the *whole* error
(position task e = p_d − p, orientation task e = log3(R_d Rᵀ), both in world coordinates,
joints task e = q_d − q), with a soft weight w that multiplies ‖J Δq − e‖² (so w_placo =
w_qpkin²), and has no gain parameter. Two variants:

- ``gain="matched"`` (default): the closed loop of the others, K in 1/s, α = K·Δt per tick.
  * frame tasks: the adapter moves the commanded target a fraction α of the way each tick,
    p_c = p + α (p_d − p) and R_c = exp(α log(R_d Rᵀ)) R, so placo's error is exactly α·e
    (Python work in the tick, included in its time: a placo user has to write it);
  * posture: w²α ‖Δq − (q_d − q)‖² + w²(1−α) ‖Δq‖² = w² ‖Δq − α (q_d − q)‖² + const, i.e. a
    joints task of weight w²α plus a regularization task of weight w²(1−α): exact, no
    per-tick Python.
- ``gain="native"``: placo as shipped, α = 1 (K = 1/Δt = 500/s), targets set directly. This is
  the fastest placo tick (the ≈ 8 µs figure) but a different closed loop.

Limits: ``enable_joint_limits`` (q + Δq inside the range, i.e. γ = 1: placo has no damper
gain) and ``enable_velocity_limits`` with ``solver.dt`` (|Δq| ≤ v_max Δt, v_max from the URDF).
The floating base placo always adds is masked (``mask_fbase``). Regularization = the
scenario's damping λ. A null-space posture is written placo's way: frame tasks ``hard``
(equality constraints, eliminated by QR), posture soft.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmarks.common import Array, RobotFiles, Scenario


class PlacoAdapter:
    library = "placo"

    def __init__(self, label: str = "placo", *, gain: str = "matched") -> None:
        if gain not in ("matched", "native"):
            raise ValueError("gain must be 'matched' or 'native'")
        self.label = label
        self.gain = gain

    def setup(self, robot: RobotFiles, scenario: Scenario) -> None:
        import pinocchio as pin
        import placo

        self._pin = pin
        rw = placo.RobotWrapper(str(robot.urdf), placo.Flags.ignore_collisions)
        self.rw = rw
        self._qidx = np.array([rw.get_joint_offset(j) for j in robot.joints])
        self._vidx = np.array([rw.get_joint_v_offset(j) for j in robot.joints])
        q = rw.state.q.copy()
        q[self._qidx] = scenario.q0
        rw.state.q = q
        rw.update_kinematics()
        solver = placo.KinematicsSolver(rw)
        solver.mask_fbase(True)
        solver.enable_joint_limits(True)
        solver.enable_velocity_limits(scenario.velocity_limits)
        solver.dt = scenario.dt
        solver.problem.regularization = scenario.damping
        self.solver = solver
        self.dt = scenario.dt
        self.alpha = scenario.alpha if self.gain == "matched" else 1.0
        wp, wo = scenario.frame_weight
        post = scenario.posture
        hard = post is not None and post.null_space
        self._frames: list[tuple[str, Any, Array]] = []
        self._moving: list[tuple[Any, Array]] = []
        for f in scenario.frames:
            task = solver.add_frame_task(f.frame, f.poses[0])
            task.configure(f.frame, "hard" if hard else "soft", wp**2, wo**2)
            self._frames.append((f.frame, task, f.poses))
            if f.moving:
                self._moving.append((task, f.poses))
        if post is not None:
            joints = solver.add_joints_task()
            joints.set_joints(dict(zip(robot.joints, post.q.tolist(), strict=True)))
            w2 = post.weight**2
            a_post = post.gain * scenario.dt if self.gain == "matched" else 1.0
            joints.configure("posture", "soft", w2 * a_post)
            if a_post < 1.0:
                solver.add_regularization_task(w2 * (1.0 - a_post))
            self._posture = joints

    def tick(self, k: int) -> Array:
        if self.gain == "native":
            for task, poses in self._moving:
                task.T_world_frame = poses[k]
        else:
            pin, a, rw = self._pin, self.alpha, self.rw
            for frame, task, poses in self._frames:
                Td = poses[k]
                T = rw.get_T_world_frame(frame)
                R = T[:3, :3]
                Tc = np.empty((4, 4))
                Tc[:3, :3] = pin.exp3(a * pin.log3(Td[:3, :3] @ R.T)) @ R
                Tc[:3, 3] = T[:3, 3] + a * (Td[:3, 3] - T[:3, 3])
                Tc[3] = (0.0, 0.0, 0.0, 1.0)
                task.T_world_frame = Tc
        dq = self.solver.solve(True)
        self.rw.update_kinematics()
        return np.asarray(dq[self._vidx]) / self.dt

    def q(self) -> Array:
        return np.asarray(self.rw.state.q[self._qidx], dtype=np.float64).copy()

    def tcp_pose(self, frame: str | None = None) -> Array:
        return np.asarray(self.rw.get_T_world_frame(frame or "tcp"))

    def split(self) -> dict[str, float] | None:
        return None

    def describe(self) -> dict[str, Any]:
        return {"solver": "eiquadprog", "feedforward": False,
                "hierarchy": "hard/soft tasks",
                "gain": "alpha = K*dt by target shaping" if self.gain == "matched"
                else "native dead-beat (alpha = 1, K = 1/dt)"}
