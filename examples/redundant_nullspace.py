"""Redundancy: a 7-joint arm holds its tcp while a lower-priority posture task moves it.

The Panda has 7 joints for a 6-D tcp pose, so one joint velocity direction (the null space
of the tcp Jacobian) moves the arm without moving the tcp. At priority 0 a FrameTask holds the
tcp; at priority 1 a PostureTask asks joint 1 to turn by 0.4 rad. The QP solves the levels
strictly (θ̇ = J⁺(K e) + (I − J⁺J) θ̇₀ when no limit is active), so the posture only gets
the null-space part of what it asks for: the whole arm re-arranges itself while the tcp stays.

Run:  python examples/redundant_nullspace.py
"""

from __future__ import annotations

import numpy as np

import qpkin
from qpkin import laws, limits, tasks

robot = qpkin.Robot.builtin("panda")
dt = 0.002  # s
ctrl = qpkin.Controller(
    robot,
    tasks=[
        tasks.FrameTask("tcp", frame="tcp", gain=25.0, priority=0),  # hold the start pose
        tasks.PostureTask("posture", gain=2.0, priority=1),  # what it can get in the null space
    ],
    limits=[limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit()],
    dt=dt,
)

q = robot.q_home.copy()
T0 = robot.fk(q, "tcp")
q_goal = q.copy()
q_goal[0] += 0.4  # rad: turn the base joint; the other joints must compensate
ctrl.set_target("posture", q=q_goal)

# Check one tick against the chapter's closed form: θ̇ = J⁺(K e) + (I − J⁺J)(K_p (θ_d − θ)).
cmd = ctrl.step(q)
J = robot.jacobian(q, "tcp", "body")
qdot_law = laws.task_motion_control(J, np.zeros(6), cmd.errors["tcp"], 25.0, 2.0 * (q_goal - q))
gap = float(np.max(np.abs(cmd.qdot - qdot_law)))
print(f"first tick: |QP − closed form| = {gap:.1e} rad/s (the QP adds λ = 1e-6 damping)")
q = cmd.q_next

for _ in range(1500):  # 3 s
    cmd = ctrl.step(q)
    q = cmd.q_next

T = robot.fk(q, "tcp")
drift_um = 1e6 * float(np.linalg.norm(T[:3, 3] - T0[:3, 3]))
moved = q - robot.q_home
print(f"joint motion after 3 s (rad): {np.array2string(moved, precision=3, suppress_small=True)}")
print(f"joint 1 moved {moved[0]:.3f} rad of the 0.4 rad asked (the rest is what the null space allows)")
print(f"tcp drift: {drift_um:.3g} µm")
