"""Plants: exact integration (IdealPlant), MuJoCo joint servos (MujocoPlant), the factory.

Numbers asserted here are the ones the MujocoPlant docstring states (default gains: bandwidth
ω_n = 200 rad/s, ζ = 1, timestep 0.5 ms, control period 2 ms).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from numpy.typing import NDArray

from qpkin.errors import InvalidInput
from qpkin.robot import Robot, builtin_model_path
from qpkin.run import sim

Array = NDArray[np.float64]
DT = 0.002  # s, control period


@pytest.fixture(scope="module")
def panda() -> Robot:
    return Robot.builtin("panda")


def model_bytes(m: mujoco.MjModel) -> bytes:
    buf = np.zeros(mujoco.mj_sizeModel(m), dtype=np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return buf.tobytes()


# ------------------------------------------------------------------------------ ideal


def test_ideal_plant_is_exact_integration(panda: Robot) -> None:
    rng = np.random.default_rng(7)
    plant = sim.IdealPlant(panda, panda.q_home)
    q = panda.q_home.copy()
    t = 0.0
    for _ in range(200):
        v = rng.uniform(-0.2, 0.2, panda.n)
        dt = float(rng.uniform(0.001, 0.004))
        plant.apply(v, np.full(panda.n, 1e3), dt)  # q_cmd is ignored
        q = q + v * dt
        t += dt
        np.testing.assert_array_equal(plant.qdot, v)
    np.testing.assert_allclose(plant.q, q, rtol=0.0, atol=1e-14)
    assert plant.time == pytest.approx(t, abs=1e-15)
    assert isinstance(plant, sim.Plant)


def test_ideal_plant_clips_to_the_joint_range(panda: Robot) -> None:
    plant = sim.IdealPlant(panda, panda.q_home)
    v = np.zeros(panda.n)
    v[0], v[1] = 10.0, 0.1
    plant.apply(v, panda.q_home, 1.0)
    assert plant.q[0] == panda.q_max[0]
    assert plant.qdot[0] == 0.0 and plant.qdot[1] == 0.1
    plant.reset(panda.q_home)
    assert plant.time == 0.0
    np.testing.assert_array_equal(plant.q, panda.q_home)


@pytest.mark.parametrize("kind", ["ideal", "mujoco"])
def test_plants_reject_non_finite_commands(panda: Robot, kind: str) -> None:
    plant = sim.make_plant(kind, panda, panda.q_home)
    plant.apply(np.zeros(panda.n), panda.q_home, DT)
    q, t = plant.q, plant.time
    bad = np.zeros(panda.n)
    bad[3] = math.nan
    with pytest.raises(InvalidInput, match="qdot_cmd"):
        plant.apply(bad, panda.q_home, DT)
    with pytest.raises(InvalidInput, match="q_cmd"):
        plant.apply(np.zeros(panda.n), panda.q_home + np.inf, DT)
    with pytest.raises(InvalidInput, match="q_cmd"):
        plant.apply(np.zeros(panda.n), np.zeros(panda.n - 1), DT)
    for dt in (0.0, -DT, math.nan, math.inf):
        with pytest.raises(InvalidInput, match="dt"):
            plant.apply(np.zeros(panda.n), panda.q_home, dt)
    np.testing.assert_array_equal(plant.q, q)
    assert plant.time == t
    with pytest.raises(InvalidInput, match="q0"):
        sim.make_plant(kind, panda, np.full(panda.n, math.nan))


# ------------------------------------------------------------------------------ mujoco


def test_mujoco_plant_does_not_mutate_the_robot_model(panda: Robot) -> None:
    before = model_bytes(panda.model)
    nu = panda.model.nu
    fk = panda.fk(panda.q_home, "tcp")
    plants = [
        sim.MujocoPlant(panda, panda.q_home),
        sim.MujocoPlant(panda, panda.q_home, servo="velocity", gravity_compensation=False),
    ]
    for p in plants:
        p.apply(np.full(panda.n, 0.1), panda.q_home + 0.01, 0.0021)  # also changes timestep
        assert p.model.nu == panda.n and p.model.nu != nu
    assert panda.model.nu == nu == 0
    assert model_bytes(panda.model) == before
    np.testing.assert_array_equal(panda.fk(panda.q_home, "tcp"), fk)


def test_position_servo_converges_to_a_constant_command(panda: Robot) -> None:
    plant = sim.MujocoPlant(panda, panda.q_home)
    q_cmd = panda.q_home + np.array([0.1, -0.1, 0.2, 0.15, -0.2, 0.1, 0.3])
    for _ in range(round(1.0 / DT)):
        plant.apply(np.zeros(panda.n), q_cmd, DT)
    assert plant.time == pytest.approx(1.0, abs=1e-12)
    assert float(np.max(np.abs(plant.q - q_cmd))) < 1e-3  # required; measured ~1e-14
    assert float(np.max(np.abs(plant.q - q_cmd))) < 1e-9
    assert float(np.max(np.abs(plant.qdot))) < 1e-8


def test_without_gravity_compensation_the_static_error_is_tau_g_over_kp(panda: Robot) -> None:
    """θ_cmd − θ = kp⁻¹ τ_g(θ) at rest (MuJoCo's qfrc_bias is τ_g when θ̇ = 0)."""
    plant = sim.MujocoPlant(panda, panda.q_home, gravity_compensation=False)
    for _ in range(round(2.0 / DT)):
        plant.apply(np.zeros(panda.n), panda.q_home, DT)
    err = panda.q_home - plant.q
    tau_g = plant.data.qfrc_bias[panda._dof_adr]
    np.testing.assert_allclose(err, tau_g / plant.kp, rtol=1e-6, atol=1e-12)
    assert 1e-4 < float(np.max(np.abs(err))) < 0.54e-3 * 1.01


def test_velocity_servo_follows_a_constant_velocity(panda: Robot) -> None:
    plant = sim.MujocoPlant(panda, panda.q_home, servo="velocity")
    v = np.array([0.2, -0.1, 0.3, 0.2, -0.3, 0.25, 0.4])
    for _ in range(round(0.5 / DT)):
        plant.apply(v, np.full(panda.n, 9.0), DT)  # q_cmd unused by a velocity servo
    # first-order servo, time constant 1/ω_n = 5 ms: θ ≈ θ0 + v (t − 1/ω_n)
    assert float(np.max(np.abs(plant.qdot - v))) < 0.01 * float(np.max(np.abs(v)))
    expected = panda.q_home + v * (plant.time - 1.0 / sim.DEFAULT_BANDWIDTH)
    assert float(np.max(np.abs(plant.q - expected))) < 5e-3


@pytest.mark.parametrize(
    ("dt", "timestep", "steps"),
    [(0.002, 0.0005, 4), (0.0021, 0.0005, 4), (0.0023, 0.0005, 5), (0.0001, 0.0005, 1),
     (0.01, 0.001, 10)],
)  # fmt: skip
def test_substeps(panda: Robot, dt: float, timestep: float, steps: int) -> None:
    plant = sim.MujocoPlant(panda, panda.q_home, timestep=timestep)
    for k in range(1, 6):
        plant.apply(np.zeros(panda.n), panda.q_home, dt)
        assert plant.last_substeps == steps == max(1, round(dt / timestep))
        assert plant.model.opt.timestep == pytest.approx(dt / steps, rel=1e-15)
        assert plant.time == pytest.approx(k * dt, rel=1e-12)


def test_default_gains_follow_the_documented_formula(panda: Robot) -> None:
    """position: kp = ω_n² M_ii, kv = 2ζ√(kp M_ii) = 2ζω_n M_ii; velocity: kv = ω_n M_ii."""
    w, z = 150.0, 0.8
    pos = sim.MujocoPlant(panda, panda.q_home, bandwidth=w, damping_ratio=z)
    vel = sim.MujocoPlant(panda, panda.q_home, servo="velocity", bandwidth=w)
    m, d = panda.model, mujoco.MjData(panda.model)
    d.qpos[panda._qpos_adr] = panda.q_home
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    Mii = np.diag(M)[panda._dof_adr]
    np.testing.assert_allclose(pos.kp, w**2 * Mii, rtol=1e-12)
    np.testing.assert_allclose(pos.kv, 2 * z * w * Mii, rtol=1e-12)
    np.testing.assert_allclose(vel.kv, w * Mii, rtol=1e-12)
    np.testing.assert_allclose(pos.model.actuator_gainprm[:, 0], pos.kp)
    np.testing.assert_allclose(pos.model.actuator_biasprm[:, :3], np.c_[0 * Mii, -pos.kp, -pos.kv])
    np.testing.assert_allclose(vel.model.actuator_biasprm[:, :3], np.c_[0 * Mii, 0 * Mii, -vel.kv])
    assert pos.model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert np.all(pos.model.body_gravcomp == 1.0)
    # the panda numbers in the docstring (ω_n = 200 rad/s)
    default = sim.MujocoPlant(panda, panda.q_home)
    np.testing.assert_allclose(
        default.kp, [19201, 57634, 33911, 29084, 4536, 4762, 4032], rtol=0, atol=1.0
    )
    only_kp = sim.MujocoPlant(panda, panda.q_home, kp=900.0, damping_ratio=z)
    np.testing.assert_allclose(only_kp.kv, 2 * z * np.sqrt(900.0 * Mii), rtol=1e-12)
    custom = sim.MujocoPlant(panda, panda.q_home, kp=500.0, kv=list(range(1, 8)))
    np.testing.assert_array_equal(custom.kp, np.full(7, 500.0))
    np.testing.assert_array_equal(custom.kv, np.arange(1.0, 8.0))


def test_gain_and_option_errors(panda: Robot) -> None:
    with pytest.raises(InvalidInput, match="velocity servo has no position gain"):
        sim.MujocoPlant(panda, panda.q_home, servo="velocity", kp=100.0)
    with pytest.raises(InvalidInput, match="unknown servo"):
        sim.MujocoPlant(panda, panda.q_home, servo="torque")  # type: ignore[arg-type]
    with pytest.raises(InvalidInput, match="kp"):
        sim.MujocoPlant(panda, panda.q_home, kp=[1.0, 2.0])
    with pytest.raises(InvalidInput, match="kp"):
        sim.MujocoPlant(panda, panda.q_home, kp=0.0)
    with pytest.raises(InvalidInput, match="timestep"):
        sim.MujocoPlant(panda, panda.q_home, timestep=0.0)


def test_unstable_simulation_raises(panda: Robot) -> None:
    plant = sim.MujocoPlant(panda, panda.q_home, kp=1e9, kv=0.0, timestep=0.005)
    with pytest.raises(sim.SimulationError, match="unstable"):
        for _ in range(100):
            plant.apply(np.zeros(panda.n), panda.q_home + 0.3, 0.01)


def test_model_file_resolution() -> None:
    urdf = builtin_model_path("panda", "urdf")
    robot = Robot.load(urdf)
    assert robot.source_path == urdf.resolve()
    with pytest.raises(InvalidInput, match=r"does not match robot\.model"):
        # a model file of another chain than the robot's: refused
        sim.MujocoPlant(robot, robot.q_home, model_path=builtin_model_path("iiwa14"))
    for plant in (
        sim.MujocoPlant(robot, robot.q_home),  # the file the robot was loaded from
        sim.MujocoPlant(robot, robot.q_home, model_path=urdf),
    ):
        q_cmd = robot.q_home + 0.05
        for _ in range(250):
            plant.apply(np.zeros(robot.n), q_cmd, DT)
        assert float(np.max(np.abs(plant.q - q_cmd))) < 1e-6
    other = Robot(Robot.builtin("planar3r").model, name="custom")
    with pytest.raises(InvalidInput, match="pass its model file"):
        sim.MujocoPlant(other, other.q_home)
    with pytest.raises(InvalidInput, match="no such model file"):
        sim.MujocoPlant(other, other.q_home, model_path="/nonexistent.xml")


def test_uncontrolled_joints_are_held_at_qpos0() -> None:
    robot = Robot.builtin("panda", joints=["joint1", "joint2", "joint4"])
    plant = sim.MujocoPlant(robot, robot.q_home, gravity_compensation=False)
    q_cmd = robot.q_home + 0.1
    for _ in range(500):
        plant.apply(np.zeros(robot.n), q_cmd, DT)
    assert plant.model.nu == 7
    others = [adr for adr in range(7) if adr not in set(robot._qpos_adr.tolist())]
    np.testing.assert_allclose(plant.data.qpos[others], robot.model.qpos0[others], atol=2e-3)
    assert float(np.max(np.abs(plant.q - q_cmd))) < 2e-3


def sine_response(
    robot: Robot, f: float, feedforward: bool, amplitude: float = 0.1
) -> tuple[Array, Array]:
    """(time lag in s, peak |error| in rad) per joint of the position servo for
    θ_d = q_home + a sin(2πft), fitted over periods 2..5; the command of tick k is θ_d(t_{k+1})."""
    plant = sim.MujocoPlant(robot, robot.q_home, velocity_feedforward=feedforward)
    w = 2 * math.pi * f
    ts, qs = [], []
    for k in range(round(5 / f / DT)):
        t1 = (k + 1) * DT
        plant.apply(
            np.full(robot.n, amplitude * w * math.cos(w * t1)),
            robot.q_home + amplitude * math.sin(w * t1),
            DT,
        )
        ts.append(plant.time)
        qs.append(plant.q - robot.q_home)
    t, q = np.array(ts), np.array(qs)
    sel = t > 1 / f
    X = np.column_stack((np.sin(w * t[sel]), np.cos(w * t[sel])))
    (a, b), *_ = np.linalg.lstsq(X, q[sel], rcond=None)  # q ≈ A sin(wt − φ)
    phase = np.arctan2(-b, a)
    err = q[sel] - amplitude * np.sin(w * t[sel])[:, None]
    return phase / w, np.max(np.abs(err), axis=0)


@pytest.mark.parametrize("f", [0.5, 2.0])
def test_position_servo_tracking_lag(panda: Robot, f: float) -> None:
    """Pure position servo: lag ≈ kv/kp − Δt/2 = 2ζ/ω_n − 1 ms = 9 ms; feedforward: ≈ −Δt/2."""
    lag, peak = sine_response(panda, f, feedforward=False)
    lag_ff, peak_ff = sine_response(panda, f, feedforward=True)
    print(
        f"\n{f} Hz: lag {1e3 * lag.mean():.2f} ms, peak error {1e3 * peak.max():.2f} mrad; "
        f"with velocity feedforward: lag {1e3 * lag_ff.mean():.2f} ms, "
        f"peak error {1e3 * peak_ff.max():.2f} mrad"
    )
    np.testing.assert_allclose(lag, 2.0 / sim.DEFAULT_BANDWIDTH - DT / 2, atol=0.5e-3)
    np.testing.assert_allclose(lag_ff, -DT / 2, atol=0.5e-3)
    assert float(peak_ff.max()) < 0.2 * float(peak.max())


# ------------------------------------------------------------------------------ factory


def test_make_plant(panda: Robot) -> None:
    assert isinstance(sim.make_plant("ideal", panda, panda.q_home), sim.IdealPlant)
    p = sim.make_plant("mujoco", panda, panda.q_home, servo="velocity", timestep=0.001)
    assert isinstance(p, sim.MujocoPlant) and p.servo == "velocity"
    assert isinstance(p, sim.Plant)
    with pytest.raises(InvalidInput, match="plants: ideal, mujoco"):
        sim.make_plant("gazebo", panda, panda.q_home)
    with pytest.raises(InvalidInput, match=r"plant\.kpp: unknown parameter .* valid: servo, kp"):
        sim.make_plant("mujoco", panda, panda.q_home, kpp=1.0)
    with pytest.raises(InvalidInput, match="takes no parameters"):
        sim.make_plant("ideal", panda, panda.q_home, kp=1.0)


def test_mujoco_reset(panda: Robot) -> None:
    plant = sim.MujocoPlant(panda, panda.q_home)
    for _ in range(50):
        plant.apply(np.full(panda.n, 0.1), panda.q_home + 0.1, DT)
    plant.reset(panda.q_home)
    assert plant.time == 0.0
    np.testing.assert_array_equal(plant.q, panda.q_home)
    np.testing.assert_array_equal(plant.qdot, np.zeros(panda.n))
    plant.apply(np.zeros(panda.n), panda.q_home, DT)
    assert float(np.max(np.abs(plant.q - panda.q_home))) < 1e-12
