"""Closed loop with an ideal integrator plant (q ← cmd.q_next): the chapter's claims, measured.

- a static target: the error decays as e^{−Kt}, fitted rate within 5 % of K (and dt does not
  change it: K is continuous-time);
- a moving target (circle r = 0.1 m at 0.3 m/s): feedforward makes the RMS error ≥ 20× smaller
  than the same gain without it;
- open-loop RRMC (K = 0, twist only) drifts, the closed loop does not;
- a posture task in the null space moves the elbow while the tcp stays on its target.

The measured numbers are printed (visible with ``pytest -s``) and repeated in the assertion
messages.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import random_pose_offset

import qpkin
from qpkin import limits, tasks

#: The fitted decay rate must be within this fraction of K (the issue's requirement). Explicit
#: Euler gives e_{k+1} = (1 − KΔt) e_k, i.e. a rate −ln(1 − KΔt)/Δt = K(1 + KΔt/2 + …): 1 % at
#: KΔt = 0.02, the largest used here.
RATE_RTOL = 0.05
#: The fitted rate must also match the exact discrete rate −ln(1 − KΔt)/Δt this closely (the
#: only deviation left is the log's nonlinearity for a 0.1 rad / 5 cm error: observed < 0.3 %).
DISCRETE_RTOL = 0.01
#: Required RMS-error ratio without / with feedforward (the issue's requirement).
FF_RATIO = 20.0
#: Open-loop RRMC must end ≥ this many times farther from the target than the closed loop.
DRIFT_RATIO = 10.0
#: Elbow displacement the null-space posture must produce (m), and the tcp tolerance (m).
ELBOW_MIN = 0.01
TCP_TOL = 1e-6


def _fit_rate(t: np.ndarray, e: np.ndarray) -> float:
    """−slope of the least-squares line through log ‖e‖ (1/s)."""
    return float(-np.polyfit(t, np.log(e), 1)[0])


@pytest.mark.parametrize(
    ("name", "K", "dt", "error"),
    [
        ("panda", 5.0, 0.002, "body"),
        ("panda", 5.0, 0.004, "body"),  # same K, other dt: same rate
        ("iiwa14", 10.0, 0.002, "space"),
        ("ur5e", 2.0, 0.01, "body"),
    ],
)
def test_static_target_error_decays_at_rate_k(name: str, K: float, dt: float, error: str) -> None:
    robot = qpkin.Robot.builtin(name)
    q = robot.q_home.copy()
    rng = np.random.default_rng(4)
    T_d = robot.fk(q, "tcp") @ random_pose_offset(rng, 0.05, 0.1)
    ctrl = qpkin.Controller(
        robot, [tasks.FrameTask("tcp", frame="tcp", gain=K, error=error)], [], dt=dt,
        damping=1e-9,
    )
    ctrl.set_target("tcp", pose=T_d)
    n = round(2.0 / (K * dt))  # two time constants
    norms = []
    for _ in range(n):
        cmd = ctrl.step(q)
        norms.append(np.linalg.norm(cmd.errors["tcp"]))
        q = cmd.q_next
    t = np.arange(n) * dt
    e = np.array(norms)
    window = slice(n // 10, n)  # fit log‖e‖ over the last 90 % of two time constants
    rate = _fit_rate(t[window], e[window])
    discrete = -np.log(1.0 - K * dt) / dt
    msg = (f"{name} {error} K={K}/s dt={dt}s: fitted rate {rate:.4f}/s "
           f"({100 * (rate / K - 1):+.2f} % of K; exact discrete {discrete:.4f}/s)")
    print(msg)
    assert abs(rate - K) <= RATE_RTOL * K, msg
    assert abs(rate - discrete) <= DISCRETE_RTOL * discrete, msg
    assert e[-1] < e[0] * np.exp(-1.5), msg  # it really decayed over the window


def _circle(T0: np.ndarray, radius: float, omega: float):
    """A target moving on a horizontal circle through T0's position, constant orientation."""
    center = T0[:3, 3] - np.array([radius, 0.0, 0.0])

    def at(t: float) -> tuple[np.ndarray, np.ndarray]:
        T = T0.copy()
        T[:3, 3] = center + radius * np.array([np.cos(omega * t), np.sin(omega * t), 0.0])
        V = np.zeros(6)  # world-aligned (ṗ_d, ω_d)
        V[:3] = radius * omega * np.array([-np.sin(omega * t), np.cos(omega * t), 0.0])
        return T, V

    return at


def _track(robot: qpkin.Robot, K: float, dt: float, feedforward: bool, revolutions: float,
           gain_zero: bool = False) -> np.ndarray:
    """‖p_d(t_k) − p(θ_k)‖ per tick, for a frame task + null-space posture with limits."""
    q = robot.q_home.copy()
    target = _circle(robot.fk(q, "tcp"), 0.1, 3.0)  # 0.1 m at 3 rad/s: 0.3 m/s
    ctrl = qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=0.0 if gain_zero else K),
         tasks.PostureTask("posture", gain=1.0, weight=1e-2, priority=1)],
        [limits.JointPositionLimit(), limits.JointVelocityLimit()],
        dt=dt,
    )
    n = round(revolutions * 2 * np.pi / 3.0 / dt)
    err = np.empty(n)
    for k in range(n):
        T, V = target(k * dt)
        ctrl.set_target("tcp", pose=T, twist=V if feedforward else np.zeros(6))
        err[k] = np.linalg.norm(T[:3, 3] - robot.fk(q, "tcp")[:3, 3])
        cmd = ctrl.step(q)
        assert cmd.status in (qpkin.Status.OK, qpkin.Status.CONSTRAINED), cmd.message
        q = cmd.q_next
    return err


def test_feedforward_tracks_a_moving_target_20x_better() -> None:
    robot = qpkin.Robot.builtin("panda")
    K, dt = 25.0, 0.002
    skip = round(5.0 / K / dt)  # drop five time constants of transient
    with_ff = _track(robot, K, dt, feedforward=True, revolutions=1.5)[skip:]
    without = _track(robot, K, dt, feedforward=False, revolutions=1.5)[skip:]
    rms_ff = float(np.sqrt(np.mean(with_ff**2)))
    rms_no = float(np.sqrt(np.mean(without**2)))
    msg = (f"circle r=0.1 m, 0.3 m/s, K={K}/s, dt={dt}s: RMS error with feedforward "
           f"{rms_ff * 1e3:.4f} mm, without {rms_no * 1e3:.3f} mm, ratio {rms_no / rms_ff:.0f}")
    print(msg)
    assert rms_no >= FF_RATIO * rms_ff, msg
    # Without feedforward the lag is the chapter's v/K (0.3/25 = 12 mm), within 10 %.
    assert rms_no == pytest.approx(0.3 / K, rel=0.1), msg


def test_open_loop_rrmc_drifts_and_closed_loop_does_not() -> None:
    """K = 0 with the twist only (the chapter's RRMC, integrated) vs the same with K = 10/s."""
    robot = qpkin.Robot.builtin("panda")
    dt, revolutions = 0.01, 3
    open_loop = _track(robot, 10.0, dt, feedforward=True, revolutions=revolutions, gain_zero=True)
    closed = _track(robot, 10.0, dt, feedforward=True, revolutions=revolutions)
    per_rev = len(open_loop) // revolutions
    ol = [float(open_loop[(i + 1) * per_rev - 1]) for i in range(revolutions)]
    cl = [float(closed[(i + 1) * per_rev - 1]) for i in range(revolutions)]
    msg = (f"RRMC dt={dt}s, error after each revolution: open loop "
           f"{', '.join(f'{x * 1e3:.3f}' for x in ol)} mm; closed loop (K=10/s) "
           f"{', '.join(f'{x * 1e3:.3f}' for x in cl)} mm")
    print(msg)
    assert all(b > 1.5 * a for a, b in itertools.pairwise(ol)), "open loop: the drift accumulates. " + msg
    assert ol[-1] >= DRIFT_RATIO * cl[-1], msg
    assert cl[-1] <= 1.2 * cl[0], "closed loop: bounded error. " + msg


@pytest.mark.parametrize("integrate_from", ["measured", "reference"])
def test_both_integration_modes_agree_with_an_ideal_plant(integrate_from: str) -> None:
    """With q ← q_next the measured θ equals the reference θ_d: both modes give the same run."""
    robot = qpkin.Robot.builtin("iiwa14")
    q = robot.q_home.copy()
    T_d = robot.fk(q, "tcp") @ random_pose_offset(np.random.default_rng(2), 0.05, 0.1)
    runs = []
    for mode in ("measured", integrate_from):
        ctrl = qpkin.Controller(robot, [tasks.FrameTask("tcp", frame="tcp", gain=5.0)], [],
                                dt=0.01, integrate_from=mode)
        ctrl.set_target("tcp", pose=T_d)
        x = q.copy()
        out = []
        for _ in range(50):
            cmd = ctrl.step(x)
            x = cmd.q_next
            out.append(x)
        runs.append(np.array(out))
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-12)


def test_reference_integration_ignores_a_lagging_measurement() -> None:
    """integrate_from="reference": q_next = θ_ref + θ̇Δt even if the robot did not move."""
    robot = qpkin.Robot.builtin("panda")
    q = robot.q_home.copy()
    ctrl = qpkin.Controller(robot, [tasks.PostureTask("p", gain=1.0)], [], dt=0.01,
                            damping=0.0, integrate_from="reference")
    ctrl.set_target("p", q=q + 0.1)
    c1 = ctrl.step(q)
    c2 = ctrl.step(q)  # the robot did not follow
    np.testing.assert_allclose(c2.q_next, c1.q_next + c2.qdot * 0.01, atol=1e-15)
    np.testing.assert_allclose(c2.qdot, 1.0 * (q + 0.1 - q), atol=1e-9)  # feedback reads θ


@pytest.mark.parametrize("name", ["panda", "iiwa14"])
def test_null_space_posture_moves_elbow_and_keeps_tcp(name: str) -> None:
    robot = qpkin.Robot.builtin(name)
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp")
    elbow0 = robot.fk(q, "elbow")[:3, 3]
    q_rest = q.copy()
    q_rest[0] += 0.6
    q_rest[2] += 0.6
    dt = 0.002
    ctrl = qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=50.0, priority=0),
         tasks.PostureTask("posture", gain=2.0, priority=1)],
        [limits.JointPositionLimit(), limits.JointVelocityLimit()],
        dt=dt,
    )
    ctrl.set_target("tcp", pose=T0)
    ctrl.set_target("posture", q=q_rest)
    tcp_dev = 0.0
    for _ in range(round(2.0 / dt)):
        cmd = ctrl.step(q)
        assert cmd.status is not qpkin.Status.FALLBACK, cmd.message
        q = cmd.q_next
        tcp_dev = max(tcp_dev, float(np.linalg.norm(robot.fk(q, "tcp")[:3, 3] - T0[:3, 3])))
    elbow = float(np.linalg.norm(robot.fk(q, "elbow")[:3, 3] - elbow0))
    rot_dev = float(np.linalg.norm(qpkin.se3.so3_log(T0[:3, :3].T @ robot.fk(q, "tcp")[:3, :3])))
    msg = (f"{name}: elbow moved {elbow * 1e3:.1f} mm, tcp deviation max {tcp_dev:.2e} m, "
           f"tcp rotation {rot_dev:.2e} rad")
    print(msg)
    assert elbow > ELBOW_MIN, msg
    assert tcp_dev < TCP_TOL, msg
    assert rot_dev < TCP_TOL, msg
