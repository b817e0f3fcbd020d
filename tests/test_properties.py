"""Property tests (hypothesis, derandomized by the ``ci`` profile of conftest.py).

Closed loop with an ideal plant (q ← cmd.q_next), so every state comes from the controller's own
commands. Random: robot, start state inside the limits (anywhere, including the margin band),
targets (reachable: the pose at another random q; unreachable: 2-3 m away; singular: the fully
stretched arm's pose, or a point just beyond its reach), dt, gains, weights, limit parameters,
posture at the same or a lower level with its target inside the range or beyond the limits
(driving joints into them at speed), and a target change half-way. Every tick:

- every command is finite;
- |θ̇| ≤ v_max (+ :data:`TOL`);
- |θ̇ − θ̇_prev| ≤ a_max Δt (+ :data:`TOL`), θ̇_prev the previous command (0 at the start);
- q_next ∈ [q_min, q_max], and q_next = q + θ̇Δt (the command itself stays in range, it is not
  clipped into it afterwards).

Budget: :data:`EXAMPLES` × :data:`TICKS` ≥ 10⁴ ticks in total.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpkin
from qpkin import limits, tasks

#: Slack on every bound (rad/s, rad): the box is enforced exactly by clipping, so only the
#: round-off of q + θ̇Δt and of the bound arithmetic remains (the issue's +1e-9).
TOL = 1e-9
#: |q_next − (q + θ̇Δt)| (rad): the integral is the command's own, up to round-off.
INTEGRAL_TOL = 1e-12
EXAMPLES = 100
TICKS = 110

#: Fully stretched, singular configurations inside the limits (the tcp at the boundary of the
#: workspace): iiwa14 and planar3r straight up / out, ur5e with the elbow straight.
STRETCHED = {
    "iiwa14": np.zeros(7),
    "planar3r": np.zeros(3),
    "ur5e": np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0]),
    "panda": np.array([0.0, 0.0, 0.0, -0.0698, 0.0, 3.0, 0.0]),  # joint4 at its stop
}


@st.composite
def scenarios(draw: st.DrawFn) -> dict:
    name = draw(st.sampled_from(["panda", "iiwa14", "ur5e", "planar3r"]))
    seed = draw(st.integers(0, 2**32 - 1))
    return {
        "name": name,
        "seed": seed,
        "dt": draw(st.sampled_from([0.001, 0.002, 0.005, 0.01, 0.02])),
        "target": draw(st.sampled_from(["reachable", "unreachable", "singular", "beyond"])),
        "error": draw(st.sampled_from(["body", "space"])),
        "posture_level": draw(st.sampled_from([0, 1])),
        "posture_target": draw(st.sampled_from(["inside", "beyond-limits"])),
        "frame_speed": draw(st.booleans()),
        "damper": draw(st.booleans()),
        "switch": draw(st.booleans()),
    }


def _target(robot: qpkin.Robot, kind: str, rng: np.random.Generator) -> np.ndarray:
    if kind == "reachable":
        T = robot.fk(rng.uniform(robot.q_min, robot.q_max), "tcp")
    else:
        T = robot.fk(STRETCHED[robot.name], "tcp")
        p = T[:3, 3]
        if kind == "unreachable":
            T[:3, 3] = p + rng.normal(size=3) / np.sqrt(3) * rng.uniform(2.0, 3.0)
        elif kind == "beyond":  # just past the stretched tcp, along the arm
            T[:3, 3] = p * (1.0 + rng.uniform(0.01, 0.2))
    if robot.name == "planar3r":
        T[2, 3] = 0.0
    return T


@settings(max_examples=EXAMPLES, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_commands_are_finite_and_within_every_bound(sc: dict) -> None:
    rng = np.random.default_rng(sc["seed"])
    robot = qpkin.Robot.builtin(sc["name"])
    n, dt = robot.n, sc["dt"]
    v_max = robot.v_max * rng.uniform(0.2, 1.0)
    a_max = rng.uniform(0.5, 50.0, n)
    width = robot.q_max - robot.q_min
    margin = float(rng.uniform(0.0, 0.2) * width.min()) if sc["damper"] else 0.0
    gamma = float(rng.uniform(0.05, 1.0)) if sc["damper"] else 1.0  # γ = 1, m = 0: no damper
    mask = (True, True, False, False, False, True) if sc["name"] == "planar3r" else None
    posture_boost = 10.0 if sc["posture_target"] == "beyond-limits" else 1.0
    ts: list[tasks.Task] = [
        tasks.FrameTask("tcp", frame="tcp", error=sc["error"], mask=mask,
                        gain=float(rng.uniform(0.0, 1.0 / dt)),
                        weight=rng.uniform(0.1, 1.0, 6)),
        tasks.PostureTask("posture", gain=float(rng.uniform(0.0, 10.0)),
                          weight=float(rng.uniform(1e-3, 1.0)) * posture_boost,
                          priority=sc["posture_level"]),
    ]
    lims: list[limits.Limit] = [
        limits.JointPositionLimit(margin=margin, gain=gamma),
        limits.JointVelocityLimit(v_max),
        limits.JointAccelerationLimit(a_max),
    ]
    if sc["frame_speed"]:
        lims.append(limits.FrameSpeedLimit("tcp", float(rng.uniform(0.05, 1.0))))
    ctrl = qpkin.Controller(robot, ts, lims, dt=dt, damping=float(10 ** rng.uniform(-9, -2)))
    if sc["target"] == "singular":
        q = STRETCHED[sc["name"]] + rng.normal(size=n) * 1e-3
        q = np.clip(q, robot.q_min, robot.q_max)
    else:
        q = rng.uniform(robot.q_min, robot.q_max)
    ctrl.set_target("tcp", pose=_target(robot, sc["target"], rng),
                    twist=rng.normal(size=6) * rng.choice([0.0, 0.3]))
    if sc["posture_target"] == "inside":
        ctrl.set_target("posture", q=rng.uniform(robot.q_min, robot.q_max))
    else:  # drives joints into their limits at speed: braking and the range box must hold
        side = rng.choice([-1.0, 1.0], n)
        ctrl.set_target("posture", q=np.where(side > 0, robot.q_max, robot.q_min) + side)
    prev = np.zeros(n)
    for k in range(TICKS):
        if sc["switch"] and k == TICKS // 2:
            ctrl.set_target("tcp", pose=_target(robot, "reachable", rng), twist=np.zeros(6))
        cmd = ctrl.step(q)
        ctx = f"tick {k}, {cmd.status.value}: {cmd.message}"
        assert np.all(np.isfinite(cmd.qdot)) and np.all(np.isfinite(cmd.q_next)), ctx
        assert np.all(np.abs(cmd.qdot) <= v_max + TOL), f"velocity bound, {ctx}"
        assert np.all(np.abs(cmd.qdot - prev) <= a_max * dt + TOL), (
            f"acceleration bound, {ctx}: excess {np.max(np.abs(cmd.qdot - prev) - a_max * dt):.2e}, "
            f"relaxed {cmd.relaxed_limits}"
        )
        assert np.all(cmd.q_next >= robot.q_min - TOL) and np.all(cmd.q_next <= robot.q_max + TOL), ctx
        np.testing.assert_allclose(cmd.q_next, q + cmd.qdot * dt, rtol=0, atol=INTEGRAL_TOL,
                                   err_msg=ctx)
        prev, q = cmd.qdot, cmd.q_next
