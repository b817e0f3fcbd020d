"""A robot that takes joint positions only: integrate the reference, not the measurement.

Many arms accept a position setpoint per tick and close their own servo loop. The chapter's
answer is to integrate the commanded velocity into a reference, θ_d(t_{k+1}) = θ_d(t_k) + θ̇ Δt,
and send θ_d (``integrate_from="reference"``); the task feedback still reads the measured θ.
Sending θ_measured + θ̇ Δt instead (``"measured"``) asks a position servo for a setpoint only
one tick ahead of where it already is: with the servo's damping the arm moves at a fraction of
the commanded speed, and the tcp falls far behind.

This simulates the Panda in MuJoCo with PD position servos (qpkin.run.sim.MujocoPlant) tracking
the tcp on a circle at 0.3 m/s, once each way.

Run:  python examples/position_only_robot.py
"""

from __future__ import annotations

from typing import Literal

import numpy as np

import qpkin
from qpkin import limits, tasks
from qpkin.run import sim
from qpkin.trajectory import Circle

DT = 0.002  # s
DURATION = 2.0  # s


def run(integrate_from: Literal["measured", "reference"]) -> tuple[float, float]:
    robot = qpkin.Robot.builtin("panda")
    ctrl = qpkin.Controller(
        robot,
        tasks=[
            tasks.FrameTask("tcp", frame="tcp", gain=25.0, priority=0),
            tasks.PostureTask("posture", gain=1.0, priority=1),
        ],
        limits=[
            limits.JointPositionLimit(0.05),
            limits.JointVelocityLimit(),
            limits.JointAccelerationLimit(20.0),
        ],
        dt=DT,
        integrate_from=integrate_from,
    )
    q0 = robot.q_home.copy()
    plant = sim.MujocoPlant(qpkin.Robot.builtin("panda"), q0, servo="position")
    circle = Circle.through(robot.fk(q0, "tcp"), radius=0.1, period=2 * np.pi * 0.1 / 0.3)
    errors = []
    for k in range(int(DURATION / DT)):
        s = circle.sample(k * DT)
        ctrl.set_target("tcp", pose=s.pose, twist=s.twist, twist_frame="world")
        cmd = ctrl.step(plant.q)
        errors.append(1e3 * np.linalg.norm(cmd.errors["tcp"][:3]))
        plant.apply(cmd.qdot, cmd.q_next, DT)  # the position servo tracks cmd.q_next
    e = np.array(errors[len(errors) // 2 :])  # the second half: after the start
    ref_gap = float(np.max(np.abs(ctrl.q_ref - plant.q))) if ctrl.q_ref is not None else 0.0
    return float(np.sqrt(np.mean(e**2))), ref_gap


rms_ref, gap = run("reference")
rms_meas, _ = run("measured")
print("Panda in MuJoCo, PD position servos, tcp on a circle at 0.3 m/s, K = 25/s:")
print(
    f"integrate_from=reference: tcp RMS {rms_ref:7.3f} mm  (θ_ref leads θ_measured by ≤ {gap * 1e3:.1f} mrad)"
)
print(f"integrate_from=measured:  tcp RMS {rms_meas:7.3f} mm")
