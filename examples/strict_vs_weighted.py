"""Strict priorities against weights: two tasks that cannot both be met.

The planar 3R arm's tcp (2-D position, 2 of its 3 joints' worth) is asked to reach a point,
and a posture task asks every joint to stay where it is: they conflict. With strict priorities
(tcp at level 0, posture at level 1) the tcp gets exactly what it asks for and the posture
only what is left (the 1-D null space). With both tasks in one level the QP minimises
w_tcp² ‖tcp error‖² + w_posture² ‖posture error‖²: a compromise that leaves a tcp error,
smaller the larger the weight ratio, but never zero.

Run:  python examples/strict_vs_weighted.py
"""

from __future__ import annotations

import numpy as np

import qpkin
from qpkin import tasks

DT = 0.002  # s
GOAL = np.array([0.45, 0.55, 0.0])  # m


def settle(posture_priority: int, posture_weight: float) -> tuple[float, float]:
    robot = qpkin.Robot.builtin("planar3r")
    ctrl = qpkin.Controller(
        robot,
        tasks=[
            tasks.PositionTask("tcp", frame="tcp", gain=10.0, priority=0, mask=[True, True, False]),
            tasks.PostureTask("posture", gain=10.0, weight=posture_weight, priority=posture_priority),
        ],
        dt=DT,
    )
    q = robot.q_home.copy()
    ctrl.set_target("tcp", position=GOAL)
    for _ in range(2000):  # 4 s: long enough to settle
        cmd = ctrl.step(q)
        q = cmd.q_next
    return 1e3 * float(np.linalg.norm(cmd.errors["tcp"][:2])), float(np.linalg.norm(cmd.errors["posture"]))


print("tcp asked to move 0.13 m; posture asked to stay: settled errors after 4 s")
e_tcp, e_post = settle(posture_priority=1, posture_weight=1.0)
print(f"strict (tcp level 0, posture level 1): tcp {e_tcp:10.6f} mm   posture {e_post:.3f} rad")
for w in (1.0, 0.1, 0.01):
    e_tcp, e_post = settle(posture_priority=0, posture_weight=w)
    print(f"weighted, one level, posture weight {w:<5g}: tcp {e_tcp:10.6f} mm   posture {e_post:.3f} rad")
