"""A moving target: the error with and without the feedforward twist, at the same gain.

The tcp of a Panda follows a circle (radius 0.1 m, 0.3 m/s). The task law is
A θ̇ = ẋ_ff + K e with K = 25/s. Without the feedforward ẋ_ff (the reference's own velocity)
the controller only sees the error, and a target moving at speed v is tracked with a
steady lag of about v/K = 0.3/25 m = 12 mm. With it, what remains is the integration error of
one tick: orders of magnitude smaller. Both runs use the same controller and limits.

Run:  python examples/moving_target_feedforward.py
"""

from __future__ import annotations

import numpy as np

import qpkin
from qpkin import limits, tasks
from qpkin.trajectory import Circle

DT = 0.002  # s
K = 25.0  # 1/s
STEADY_FROM = 1.0  # s: the RMS is taken after the start transient


def track(feedforward: bool) -> tuple[float, float]:
    robot = qpkin.Robot.builtin("panda")
    ctrl = qpkin.Controller(
        robot,
        tasks=[
            tasks.FrameTask("tcp", frame="tcp", gain=K, priority=0),
            tasks.PostureTask("posture", gain=1.0, priority=1),
        ],
        limits=[
            limits.JointPositionLimit(0.05),
            limits.JointVelocityLimit(),
            limits.JointAccelerationLimit(20.0),
        ],
        dt=DT,
    )
    q = robot.q_home.copy()
    circle = Circle.through(robot.fk(q, "tcp"), radius=0.1, period=2 * np.pi * 0.1 / 0.3)
    errors = []
    for k in range(int(4.0 / DT)):
        s = circle.sample(k * DT)
        twist = s.twist if feedforward else np.zeros(6)
        ctrl.set_target("tcp", pose=s.pose, twist=twist, twist_frame="world")
        cmd = ctrl.step(q)
        if k * DT >= STEADY_FROM:
            errors.append(np.linalg.norm(cmd.errors["tcp"][:3]))
        q = cmd.q_next
    e = np.array(errors) * 1e3
    return float(np.sqrt(np.mean(e**2))), float(np.max(e))


rms_ff, max_ff = track(feedforward=True)
rms_fb, max_fb = track(feedforward=False)
print(f"K = {K:g}/s, target at 0.3 m/s; tcp position error after {STEADY_FROM:g} s:")
print(f"with feedforward:    RMS {rms_ff:8.4f} mm   max {max_ff:8.4f} mm")
print(f"without feedforward: RMS {rms_fb:8.4f} mm   max {max_fb:8.4f} mm   (v/K = {0.3 / K * 1e3:.1f} mm)")
print(f"feedforward reduces the error {rms_fb / rms_ff:.0f}x")
