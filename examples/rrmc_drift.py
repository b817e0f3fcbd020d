"""Resolved-rate motion control open loop (RRMC) drifts; closing the loop on the error does not.

RRMC (the chapter's θ̇ = J⁺ V_d, θ_{k+1} = θ_k + θ̇ Δt) integrates the reference's velocity
and never looks at where the tcp actually is: every tick's first-order integration error and
any disturbance accumulate. Task-space motion control adds the feedback K e. Here both follow
the same circle for 5 revolutions with a coarse Δt = 10 ms, and a small disturbance (a 1 mrad
nudge of joint 2 once per revolution, as from a servo glitch) shows what open loop cannot undo.

Run:  python examples/rrmc_drift.py
"""

from __future__ import annotations

import numpy as np

import qpkin
from qpkin import tasks
from qpkin.trajectory import Circle

DT = 0.01  # s
PERIOD = 2.0  # s per revolution
REVOLUTIONS = 5


def run(gain: float) -> list[float]:
    robot = qpkin.Robot.builtin("panda")
    ctrl = qpkin.Controller(
        robot,
        tasks=[
            tasks.FrameTask("tcp", frame="tcp", gain=gain, priority=0),
            tasks.PostureTask("posture", gain=0.5, priority=1),
        ],
        dt=DT,
    )
    q = robot.q_home.copy()
    circle = Circle.through(robot.fk(q, "tcp"), radius=0.1, period=PERIOD)
    per_rev = round(PERIOD / DT)
    out = []
    for k in range(per_rev * REVOLUTIONS + 1):
        s = circle.sample(k * DT)
        ctrl.set_target("tcp", pose=s.pose, twist=s.twist, twist_frame="world")
        cmd = ctrl.step(q)
        if k % per_rev == 0:
            out.append(1e3 * float(np.linalg.norm(cmd.errors["tcp"][:3])))
        q = cmd.q_next
        if k % per_rev == per_rev // 2:
            q[1] += 1e-3  # rad: the disturbance
    return out


open_loop = run(gain=0.0)  # K = 0: RRMC, feedforward only
closed_loop = run(gain=20.0)  # K = 20/s
print("tcp position error [mm] at the end of each revolution:")
print("revolution    " + "".join(f"{k:>9d}" for k in range(REVOLUTIONS + 1)))
print("open loop     " + "".join(f"{e:9.3f}" for e in open_loop))
print("closed loop   " + "".join(f"{e:9.3f}" for e in closed_loop))
print(
    f"open-loop drift after {REVOLUTIONS} revolutions: {open_loop[-1]:.3f} mm; "
    f"closed loop: {closed_loop[-1]:.4f} mm"
)
