"""At the edge of the workspace and at joint limits the arm comes to rest (docs/derivations.md §9-§10).

The default stack of the README and ``panda_circle``: FrameTask(gain 25/s) at priority 0,
PostureTask(gain 1/s) at priority 1, JointPositionLimit(margin 0.05 rad), JointVelocityLimit(),
JointAccelerationLimit(20 rad/s²), Δt = 2 ms, an ideal integrator plant (q ← q_next).

- Unreachable targets (1.5 m further out, 2 m up, 1.5 m behind the base, and a reachable
  position near the edge of the workspace with the tool's approach axis pointing back at the
  base, which the wrist cannot reach there: checked apart from the controller by many-start
  least squares and Newton–Raphson IK) on every builtin robot: max |θ̇| < 1e-2 rad/s over the last 2 s of
  10 s, no sign change there (of a joint velocity above the 1e-6 rad/s noise floor), and the
  final pose is the closest reachable one: the law's first-order condition Aᵀ W² e = 0 holds on
  the joints off their limits, and ‖e‖ is within 3 % of a local minimum of ‖log(T⁻¹T_d)‖ found
  by scipy (L-BFGS-B over the joint box, started at the final pose). The controller's
  ``stalled`` flag names the task.
- Out through the boundary and back, with and without the acceleration bound: at most a handful
  of sign changes per joint while the target is out of reach, error back below 0.1 mm.
- Joint limits: a joint driven into each of its limits (posture target beyond it) settles at
  |θ̇| < 1e-3 rad/s with no sign change; a seeded hypothesis property test over random joints,
  gains, targets, accelerations, margins and damper gains.
- The round-1 behaviour (``residual_damping=0``, ``braking_damper=False``,
  ``null_space_fade=False``) still swings at the velocity limit: the options restore it.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

import qpkin
from qpkin import limits, se3, tasks

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from benchmarks.unreachable import targets  # noqa: E402  the same targets as the benchmark

DT = 0.002
#: Residual joint speed allowed over the last 2 s of 10 s (rad/s), the issue's bar.
REST_SPEED = 1e-2
#: |θ̇| below this (rad/s) is round-off: a sign change between two such values is not counted.
NOISE_FLOOR = 1e-6
#: ‖e‖ at rest may exceed scipy's local minimum of ‖e‖ over the joint box shrunk by the margin
#: by this fraction (measured: ≤ 1.4 %).
CLOSEST_RTOL = 0.03
#: |Aᵀe| on the free joints at the end, relative to max(1, ‖e‖) (measured ≤ 4e-6: a slow joint
#: still settling along a damper gives the largest).
FIRST_ORDER_TOL = 1e-4
#: A joint closer than margin + this (rad) to a limit counts as held by it.
AT_LIMIT = 1e-3
#: Joint-limit tests: settled speed (rad/s), the issue's bar.
LIMIT_REST = 1e-3


def default_stack(robot: qpkin.Robot, acceleration: bool = True, legacy: bool = False
                  ) -> qpkin.Controller:
    """The README's stack; ``legacy``: the round-1 options (no residual damping, linear damper,
    plain null space)."""
    kw = {"residual_damping": 0.0} if legacy else {}
    lims: list[limits.Limit] = [limits.JointPositionLimit(margin=0.05, braking_damper=not legacy),
                                limits.JointVelocityLimit()]
    if acceleration:
        lims.append(limits.JointAccelerationLimit(20.0))
    return qpkin.Controller(
        robot,
        [tasks.FrameTask("tcp", frame="tcp", gain=25.0, **kw),
         tasks.PostureTask("posture", gain=1.0, priority=1)],
        lims, dt=DT, null_space_fade=not legacy,
    )


def unreachable_targets(robot: qpkin.Robot) -> dict[str, np.ndarray]:
    """The four targets of the issue, from the tcp pose at home (the benchmark's own)."""
    return targets(robot)


def sign_changes(qdot: np.ndarray, floor: float = NOISE_FLOOR) -> np.ndarray:
    """Per joint, how often θ̇ changes sign, ignoring values with |θ̇| ≤ floor."""
    out = np.zeros(qdot.shape[1], dtype=int)
    for j in range(qdot.shape[1]):
        s = np.sign(qdot[np.abs(qdot[:, j]) > floor, j])
        out[j] = int(np.sum(s[1:] != s[:-1]))
    return out


def body_error(robot: qpkin.Robot, q: np.ndarray, T: np.ndarray) -> np.ndarray:
    return se3.log(se3.inv(robot.fk(q, "tcp")) @ T)


def settle(ctrl: qpkin.Controller, T: np.ndarray, seconds: float = 10.0
           ) -> tuple[np.ndarray, np.ndarray, qpkin.Command]:
    robot = ctrl.robot
    q = robot.q_home.copy()
    ctrl.set_target("tcp", pose=T)
    n = round(seconds / DT)
    Q, QD = np.empty((n, robot.n)), np.empty((n, robot.n))
    cmd = None
    for k in range(n):
        cmd = ctrl.step(q)
        q = cmd.q_next
        Q[k], QD[k] = q, cmd.qdot
    assert cmd is not None
    return Q, QD, cmd


@pytest.mark.parametrize("target", ["out", "up", "behind", "wrist"])
@pytest.mark.parametrize("name", qpkin.robot.BUILTINS)
def test_unreachable_target_comes_to_rest_at_the_closest_pose(name: str, target: str) -> None:
    robot = qpkin.Robot.builtin(name)
    ctrl = default_stack(robot)
    T = unreachable_targets(robot)[target]
    Q, QD, cmd = settle(ctrl, T)
    window = QD[-round(2.0 / DT):]
    speed, flips = float(np.abs(window).max()), sign_changes(window)
    q = Q[-1]
    e = body_error(robot, q, T)
    f = lambda x: float(np.sum(body_error(robot, x, T) ** 2))  # noqa: E731
    box = list(zip(robot.q_min + 0.05, robot.q_max - 0.05, strict=True))  # inside the margin
    best = minimize(f, q, bounds=box, method="L-BFGS-B",
                    options={"ftol": 1e-15, "gtol": 1e-12})
    free = (q - robot.q_min > 0.05 + AT_LIMIT) & (robot.q_max - q > 0.05 + AT_LIMIT)
    first_order = robot.jacobian(q, "tcp", "body").T @ e
    msg = (f"{name} {target}: max|θ̇| last 2 s {speed:.2e} rad/s, sign changes {flips.tolist()}, "
           f"‖e‖ {np.linalg.norm(e):.5f} vs local min {np.sqrt(best.fun):.5f}, "
           f"max|Aᵀe| on free joints {np.abs(first_order[free]).max(initial=0.0):.1e}, "
           f"stalled {cmd.stalled}")
    print(msg)
    assert speed < REST_SPEED, msg
    assert not flips.any(), msg
    assert np.linalg.norm(e) <= (1 + CLOSEST_RTOL) * np.sqrt(best.fun) + 1e-6, msg
    scale = max(1.0, float(np.linalg.norm(e)))
    assert np.abs(first_order[free]).max(initial=0.0) <= FIRST_ORDER_TOL * scale, msg
    if np.linalg.norm(e) > 1e-3:  # out of reach: the flag says so
        assert "tcp" in cmd.stalled, msg
        assert cmd.stalled["tcp"] == "unreachable" or cmd.stalled["tcp"].startswith("held by"), msg
        assert "no progress: tcp" in cmd.message, msg
    else:
        assert "tcp" not in cmd.stalled, msg


#: The wrist target's pose must stay at least this far (‖log(T⁻¹T_d)‖, m and rad mixed) from
#: every pose the joint box reaches, from any seed (measured min over 48 seeds: panda 0.32,
#: iiwa14 0.32, ur5e 0.11, planar3r 0.32) ...
WRIST_UNREACHABLE = 0.05
#: ... while its position alone is reached exactly (m), inside the 0.05 rad margins.
WRIST_POSITION_REACHED = 1e-8


@pytest.mark.parametrize("name", qpkin.robot.BUILTINS)
def test_the_wrist_target_has_a_reachable_position_and_an_unreachable_orientation(name: str) -> None:
    """Independent of the controller: scipy least squares over the joint box from seeded random
    starts reaches the position of the ``wrist`` target exactly, but not its pose (over the full
    joint range, margins ignored), and Newton–Raphson IK (qpkin.laws, no limits) converges from
    none of the same number of starts to a pose inside the joint range."""
    from scipy.optimize import least_squares

    from qpkin import laws

    robot = qpkin.Robot.builtin(name)
    T = unreachable_targets(robot)["wrist"]
    rng = np.random.default_rng(16)
    lo, hi = robot.q_min + 0.05, robot.q_max - 0.05
    position = min(
        float(np.linalg.norm(least_squares(lambda q: robot.fk(q, "tcp")[:3, 3] - T[:3, 3],
                                           rng.uniform(lo, hi), bounds=(lo, hi)).fun))
        for _ in range(8)
    )
    pose = [float(np.linalg.norm(least_squares(lambda q: body_error(robot, q, T),
                                               rng.uniform(robot.q_min, robot.q_max),
                                               bounds=(robot.q_min, robot.q_max)).fun))
            for _ in range(48)]
    inside = 0
    for _ in range(48):
        q, ok = laws.newton_raphson_ik(lambda q: robot.fk(q, "tcp"),
                                       lambda q: robot.jacobian(q, "tcp", "body"), T,
                                       rng.uniform(robot.q_min, robot.q_max))
        inside += ok and bool(np.all((robot.q_min <= q) & (q <= robot.q_max)))
    msg = (f"{name} wrist: position residual {position:.1e} m, pose ‖e‖ min over 48 starts "
           f"{min(pose):.4f}, Newton-Raphson solutions inside the range {inside}")
    print(msg)
    assert position < WRIST_POSITION_REACHED, msg
    assert min(pose) > WRIST_UNREACHABLE, msg
    assert inside == 0, msg


def curvature(robot: qpkin.Robot, q: np.ndarray, ref: str, rows: slice,
              rng: np.random.Generator, samples: int = 2000, h: float = 1e-6) -> float:
    """max over unit v of ‖∂A/∂q[v, v]‖ at q, A = rows of the tcp Jacobian in ``ref``: central
    differences of A along each joint, the largest of ``samples`` random unit v, then ascent on
    the sphere from the best one."""
    n = robot.n
    H = np.empty((6, n, n))  # H[:, j, k] = ∂A[:, j]/∂q_k
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = h
        H[:, :, k] = (robot.jacobian(q + dq, "tcp", ref) - robot.jacobian(q - dq, "tcp", ref)) / (2 * h)
    H = H[rows]
    V = rng.normal(size=(samples, n))
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    vals = np.linalg.norm(np.einsum("ijk,sj,sk->si", H, V, V), axis=1)
    v = V[int(np.argmax(vals))]
    for _ in range(100):
        a = np.einsum("ijk,j,k->i", H, v, v)
        g = np.einsum("i,ijk,k->j", a, H + H.transpose(0, 2, 1), v) / max(float(np.linalg.norm(a)), 1e-12)
        v = v + 0.05 * (g - (g @ v) * v)
        v /= np.linalg.norm(v)
    return max(float(vals.max()), float(np.linalg.norm(np.einsum("ijk,j,k->i", H, v, v))))


#: The curvature of the frame task's rows, max over 40 seeded random configurations per arm, must
#: stay below 2κ: docs/derivations.md §9 (μ = 1 − KΔt c/λ ≥ 1 − κ_true/(2κ) > 0 at rest).
#: Measured: body pose rows ≤ 1.50, space pose rows ≤ 1.62, world-aligned position rows ≤ 1.46.
@pytest.mark.parametrize("name", qpkin.robot.BUILTINS)
def test_the_curvature_bound_holds(name: str) -> None:
    robot = qpkin.Robot.builtin(name)
    kappa = tasks.FrameTask.RESIDUAL_DAMPING
    rng = np.random.default_rng(16)
    Q = rng.uniform(robot.q_min, robot.q_max, size=(40, robot.n))
    got = {(ref, label): max(curvature(robot, q, ref, rows, rng) for q in Q)
           for ref, label, rows in (("body", "pose", slice(0, 6)), ("space", "pose", slice(0, 6)),
                                    ("world_aligned", "position", slice(0, 3)))}
    print(name, {f"{r} {lab}": round(v, 3) for (r, lab), v in got.items()})
    assert max(got.values()) < 2 * kappa, got
    assert max(got.values()) > 0.3  # the check sees curvature at all (an arm, not a line)


def test_the_legacy_options_restore_the_swinging() -> None:
    """The round-1 behaviour is one set of options away (and it is what the issue measured)."""
    robot = qpkin.Robot.builtin("panda")
    _, QD, _ = settle(default_stack(robot, legacy=True), unreachable_targets(robot)["out"])
    speed = float(np.abs(QD[-1000:]).max())
    print(f"panda out, legacy options: max|θ̇| last 2 s {speed:.2f} rad/s")
    assert speed > 1.0


def out_and_back(robot: qpkin.Robot, acceleration: bool
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The target moves radially out at 0.2 m/s for 4 s, back for 4 s, then holds 4 s (with
    feedforward). Returns θ̇ per tick, the tcp position error after the tick (m: against the
    target at the next tick, p_d + ṗ_d Δt), the mask of the ticks at which the target lies
    beyond the reach (more than 1 mm further out along the ray than the tcp ever gets in the
    run) and the stalled flags."""
    ctrl = default_stack(robot, acceleration)
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp")
    p = T0[:3, 3]
    d = np.r_[p[:2] / np.linalg.norm(p[:2]), 0.0]
    n = 6000
    QD, err, stalled = np.empty((n, robot.n)), np.empty(n), np.zeros(n, dtype=bool)
    s_target, s_tcp = np.empty(n), np.empty(n)
    for k in range(n):
        t = k * DT
        s = 0.2 * min(t, 4.0) - 0.2 * min(max(t - 4.0, 0.0), 4.0)
        T = T0.copy()
        T[:3, 3] = p + s * d
        V = np.zeros(6)
        V[:3] = (0.2 if t < 4.0 else -0.2 if t < 8.0 else 0.0) * d
        ctrl.set_target("tcp", pose=T, twist=V)
        cmd = ctrl.step(q)
        q = cmd.q_next
        QD[k], stalled[k] = cmd.qdot, "tcp" in cmd.stalled
        p_tcp = robot.fk(q, "tcp")[:3, 3]
        err[k] = np.linalg.norm(T[:3, 3] + V[:3] * DT - p_tcp)
        s_target[k], s_tcp[k] = d @ (T[:3, 3] + V[:3] * DT - p), d @ (p_tcp - p)
    beyond = s_target > s_tcp.max() + 1e-3
    return QD, err, beyond, stalled


def runs_of(mask: np.ndarray) -> list[slice]:
    """The maximal runs of consecutive True in a 1-D mask, as slices."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [slice(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


#: At most this many sign changes per joint while the target is out of reach ("a handful").
#: Measured: 5 on panda joint 4 with the acceleration bound (two zero crossings below 1e-5
#: rad/s, the reversal the target's own reversal asks for, and two within 40 ms after it, while
#: the acceleration bound holds joints 2 and 6), ≤ 3 in the other cases (docs/derivations.md §9).
OUT_AND_BACK_FLIPS = 5
#: Within one stretch of ticks where the tcp lags its target by more than 1 mm (the target
#: starting, stopping, or reaching the boundary faster than the velocity limits allow, and the
#: way out of the stretched pose on the way back), at most this many (measured ≤ 7).
LAGGING_FLIPS = 8


@pytest.mark.parametrize("acceleration", [True, False])
@pytest.mark.parametrize("name", ["panda", "iiwa14", "ur5e"])
def test_out_through_the_boundary_and_back(name: str, acceleration: bool) -> None:
    robot = qpkin.Robot.builtin(name)
    QD, err, beyond, stalled = out_and_back(robot, acceleration)
    assert beyond.sum() > 500, "the target never left the workspace"
    (out,) = runs_of(beyond)  # one stretch: out, then back
    flips = sign_changes(QD[out])
    lagging = [sign_changes(QD[r]) for r in runs_of(err > 1e-3)]
    per_stretch = np.max(lagging, axis=0)
    back = err[-1000:]  # the last 2 s, target at rest inside the workspace
    msg = (f"{name} acc={acceleration}: target beyond the reach {out.start * DT:.3f}-"
           f"{out.stop * DT:.3f} s, sign changes per joint there {flips.tolist()}; "
           f"{len(lagging)} stretches with the tcp > 1 mm behind, most sign changes per joint in "
           f"one {per_stretch.tolist()}; max error last 2 s {back.max() * 1e3:.5f} mm")
    print(msg)
    assert flips.max() <= OUT_AND_BACK_FLIPS, msg
    assert per_stretch.max() <= LAGGING_FLIPS, msg
    assert back.max() < 1e-4, msg
    assert stalled[out].all() and not stalled[-1000:].any(), msg


def drive_into_limit(joint: int, upper: bool, gain: float, overshoot: float, a_max: float,
                     margin: float, damper_gain: float, seconds: float = 4.0,
                     braking_damper: bool = True, name: str = "panda") -> np.ndarray:
    """A posture task pulls one joint toward a target ``overshoot`` rad beyond a limit (the other
    joints hold); returns θ̇ of that joint per tick."""
    robot = qpkin.Robot.builtin(name)
    ctrl = qpkin.Controller(
        robot, [tasks.PostureTask("posture", gain=gain)],
        [limits.JointPositionLimit(margin=margin, gain=damper_gain, braking_damper=braking_damper),
         limits.JointVelocityLimit(),
         limits.JointAccelerationLimit(a_max)], dt=DT,
    )
    q = robot.q_home.copy()
    target = q.copy()
    target[joint] = robot.q_max[joint] + overshoot if upper else robot.q_min[joint] - overshoot
    ctrl.set_target("posture", q=target)
    out = np.empty(round(seconds / DT))
    for k in range(out.size):
        cmd = ctrl.step(q)
        q = cmd.q_next
        out[k] = cmd.qdot[joint]
    assert robot.q_min[joint] <= q[joint] <= robot.q_max[joint]
    return out


@pytest.mark.parametrize("upper", [True, False])
@pytest.mark.parametrize(("name", "joint"), [(r, j) for r, n in (("panda", 7), ("iiwa14", 7),
                                                                  ("ur5e", 6), ("planar3r", 3))
                                             for j in range(n)])
def test_joint_driven_into_each_limit_settles(name: str, joint: int, upper: bool) -> None:
    seconds = 8.0 if name == "ur5e" else 4.0  # ur5e: 2π ranges, a longer way to the limit
    qd = drive_into_limit(joint, upper, gain=25.0, overshoot=0.5, a_max=20.0, margin=0.05,
                          damper_gain=0.5, seconds=seconds, name=name)
    last = qd[-500:]  # the last second
    side = "upper" if upper else "lower"
    msg = f"{name} joint {joint + 1} {side}: max|θ̇| last 1 s {np.abs(last).max():.1e}"
    assert np.abs(last).max() < LIMIT_REST, msg
    assert sign_changes(last[:, None]).sum() == 0, msg


@pytest.mark.parametrize("damper_gain", [1.0, 0.5])
def test_the_plain_damper_cycles_where_the_capped_one_rests(damper_gain: float) -> None:
    """θ̈_max = 5 rad/s²: the plain γx/Δt damper and the acceleration bound take turns (measured
    0.55 / 0.40 rad/s at γ = 1 / 0.5), the braking-capped damper is at rest (docs §10)."""
    kw = {"joint": 3, "upper": True, "gain": 25.0, "overshoot": 0.5, "a_max": 5.0, "margin": 0.05,
          "damper_gain": damper_gain}
    plain = drive_into_limit(**kw, braking_damper=False)[-500:]
    capped = drive_into_limit(**kw)[-500:]
    assert np.abs(plain).max() > 0.1 and sign_changes(plain[:, None]).sum() > 2
    assert np.abs(capped).max() < LIMIT_REST and sign_changes(capped[:, None]).sum() == 0


@seed(16)
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    joint=st.integers(0, 6), upper=st.booleans(), gain=st.floats(5.0, 200.0),
    overshoot=st.floats(0.05, 2.0), a_max=st.floats(2.0, 200.0), margin=st.floats(0.0, 0.2),
    damper_gain=st.floats(0.05, 1.0),
)
def test_joint_limit_convergence_property(joint: int, upper: bool, gain: float, overshoot: float,
                                          a_max: float, margin: float, damper_gain: float) -> None:
    """Whatever the gains and bounds: at rest within 1e-3 rad/s, no sign change, over the last
    second of 6 s. The target lies beyond the limit (overshoot ≥ 0.05 rad) and K ≥ 5/s, so that
    the task itself has settled by then (a target at the limit with K = 1/s would still be
    approaching it exponentially: slow, not oscillating)."""
    qd = drive_into_limit(joint, upper, gain, overshoot, a_max, margin, damper_gain, seconds=6.0)
    last = qd[-500:]
    assert np.abs(last).max() < LIMIT_REST, f"max|θ̇| last 1 s {np.abs(last).max():.2e}"
    assert sign_changes(last[:, None]).sum() == 0


UNREACHABLE_YAML = """
name: unreachable
robot: {builtin: panda}
tasks:
  - {name: tcp, kind: frame, frame: tcp, gain: 25.0, target: {position: [2.0, 0.0, 0.5]}}
  - {name: posture, kind: posture, gain: 1.0, priority: 1}
limits:
  - {kind: joint_position, margin: 0.05}
  - {kind: joint_velocity}
  - {kind: joint_acceleration, a_max: 20.0}
run: {duration: 3.0}
"""


def test_the_run_summary_counts_the_ticks_without_progress(tmp_path: Path) -> None:
    """YAML → runner → metrics.json, the console table and the report's title: the unreachable
    tcp is reported."""
    import json

    from qpkin import config
    from qpkin.cli import summary_tables
    from qpkin.run import report, runner

    result = runner.run(config.loads(UNREACHABLE_YAML))
    stalled = result.metrics["stalled"]
    assert set(stalled) == {"tcp"}
    assert stalled["tcp"].get("unreachable", 0) > 500  # at rest on the boundary from ≈ 1 s on
    report.write_outputs(result, tmp_path)
    assert json.loads((tmp_path / "metrics.json").read_text())["stalled"] == stalled
    rows = [str(cell) for table in summary_tables(result.metrics) for col in table.columns
            for cell in col._cells]
    assert any(r.startswith("no progress: tcp unreachable") for r in rows)
    assert f"no progress: tcp {sum(stalled['tcp'].values())}" in report.report_title(result)


def test_qpkin_run_tells_which_task_makes_no_progress(tmp_path: Path) -> None:
    """The command line end to end: `qpkin run` of the unreachable YAML prints the stalled task
    in its summary and writes it to metrics.json; the packaged panda_circle (reachable, its
    start held by the acceleration bound for a few ticks) reports none."""
    import json

    from typer.testing import CliRunner

    from qpkin import cli

    path = tmp_path / "unreachable.yaml"
    path.write_text(UNREACHABLE_YAML)
    runner = CliRunner()
    res = runner.invoke(cli.app, ["run", str(path), "--out", str(tmp_path / "u"), "--quiet"])
    assert res.exit_code == 0, res.output
    assert "no progress: tcp unreachable" in res.output
    metrics = json.loads((tmp_path / "u" / "metrics.json").read_text())
    assert metrics["stalled"]["tcp"]["unreachable"] > 500
    assert (tmp_path / "u" / "report.png").is_file()
    res = runner.invoke(cli.app, ["run", "panda_circle", "--duration", "2", "--out",
                                  str(tmp_path / "c"), "--quiet"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "c" / "metrics.json").read_text())["stalled"] == {}
    assert "no progress" not in res.output


def test_yaml_restores_the_round_1_behaviour() -> None:
    from qpkin import config

    text = UNREACHABLE_YAML.replace("gain: 25.0, target", "gain: 25.0, residual_damping: 0, target")
    text = text.replace("margin: 0.05}", "margin: 0.05, braking_damper: false}")
    text += "controller: {null_space_fade: false}\n"
    ctrl = config.loads(text).build_controller()
    assert ctrl.tasks["tcp"].residual_damping == 0.0 and not ctrl.null_space_fade
    assert not [lim for lim in ctrl.limits if getattr(lim, "braking_damper", False)]


def test_the_service_reply_says_which_task_makes_no_progress() -> None:
    """A session of the packaged panda_circle stack, a tcp target 1.5 m out of reach: the wire
    reply's message names the task (the session passes Command.message through)."""
    from qpkin.proto.qpkin.v1 import controller_pb2 as pb
    from qpkin.service import convert
    from qpkin.service.configs import load_session_config
    from qpkin.service.session import Registry, Role

    cfg = load_session_config(name="panda_circle")
    ctrl = cfg.build()
    robot = ctrl.robot
    now = 100.0
    session = Registry().create(cfg, ctrl, now)
    stream = session.open_stream(session.attach("driver", Role.WRITER, now).client_id, now)
    T = unreachable_targets(robot)["out"]
    target = convert.target_to_proto("tcp", "frame", {"pose": T, "twist": [0.0] * 6,
                                                      "twist_frame": "world"})
    q = robot.q_home.copy()
    reply = None
    for seq in range(1, 1501):  # 3 s
        now += DT
        req = pb.ControlRequest(seq=seq, q=q.tolist(), targets=[target])  # a fresh target each tick
        r = session.tick(stream, convert.parse_control(req, ctrl), now)
        q = r.q_next
        reply = convert.control_reply(r)
    assert reply is not None
    assert reply.message == "no progress: tcp (unreachable)", reply.message
    assert max(abs(v) for v in reply.qdot) < REST_SPEED


def test_a_served_session_tells_which_task_makes_no_progress() -> None:
    """A real server process, a gRPC client driving the packaged panda_circle stack toward a tcp
    target 1.5 m out of reach for 2 s, and an observer: the reply, the telemetry and GetStatus all
    carry "no progress: tcp (unreachable)" once the arm rests on the boundary, and not at the
    start (the flag needs stall_after = 50 ms of ticks without progress)."""
    import threading
    from typing import Any

    from qpkin.client import Client
    from qpkin.service.process import ServerProcess
    from qpkin.view.session import frame_from_telemetry

    robot = qpkin.Robot.builtin("panda")
    T = unreachable_targets(robot)["out"]
    with ServerProcess() as srv, Client(srv.address, config_name="panda_circle", name="driver") as w:
        frames: list[Any] = []
        subscribed = threading.Event()

        def observe() -> None:  # its own client, on its own thread (a Client is per thread)
            with Client(srv.address, session_id=w.session_id, role="observer", name="viewer") as obs:
                stream = obs.telemetry(decimation=50, max_frames=20)
                subscribed.set()
                frames.extend(stream)

        th = threading.Thread(target=observe, daemon=True)
        th.start()
        assert subscribed.wait(30)
        time.sleep(0.5)  # the WatchTelemetry stream opens on the first read
        q = robot.q_home.copy()
        replies = []
        for _ in range(1001):
            cmd = w.tick(q, targets={"tcp": {"pose": T}})
            q = cmd.q_next
            replies.append(cmd)
        th.join(30)
        status = w.status()
    early = [r.message for r in replies[1:20]]  # the first reply is the stream's first-tick note
    assert not any("no progress" in m for m in early), early
    assert replies[-1].message == "no progress: tcp (unreachable)", replies[-1].message
    assert max(abs(v) for v in replies[-1].qdot) < REST_SPEED
    assert status.last_message == "no progress: tcp (unreachable)", status.last_message
    late = [f for f in frames if f.tick >= 750]
    assert late and all(f.message == "no progress: tcp (unreachable)" for f in late), \
        [(f.tick, f.message) for f in frames]
    # the live view of the session reads the same back into its status panel
    assert all(frame_from_telemetry(f, DT).stalled == {"tcp": "unreachable"} for f in late)


def test_the_stall_flag_needs_stall_after_seconds_without_progress() -> None:
    """stall_after = 50 ms at Δt = 2 ms: an unreachable tcp is flagged from its 25th tick in a row
    without progress on; the start of the feedforward circle (held by the acceleration bound for
    8 ticks) never. stall_after = 0 flags those ticks too (the immediate rule)."""
    robot = qpkin.Robot.builtin("panda")
    T_out = unreachable_targets(robot)["out"]
    T0 = robot.fk(robot.q_home, "tcp")

    def circle(k: int) -> dict[str, np.ndarray]:
        t, r, w = k * DT, 0.1, 3.1
        T = T0.copy()
        T[:2, 3] += r * np.array([np.cos(w * t) - 1.0, np.sin(w * t)])
        V = np.zeros(6)
        V[:2] = r * w * np.array([-np.sin(w * t), np.cos(w * t)])
        return {"pose": T, "twist": V}

    def flags(ctrl: qpkin.Controller, moving: bool, ticks: int) -> np.ndarray:
        q = robot.q_home.copy()
        out = np.zeros(ticks, dtype=bool)
        for k in range(ticks):
            ctrl.set_target("tcp", **(circle(k) if moving else {"pose": T_out}))
            cmd = ctrl.step(q)
            q = cmd.q_next
            out[k] = "tcp" in cmd.stalled
        return out

    def stack(stall_after: float) -> qpkin.Controller:
        return qpkin.Controller(
            robot, [tasks.FrameTask("tcp", frame="tcp", gain=25.0),
                    tasks.PostureTask("posture", gain=1.0, priority=1)],
            [limits.JointPositionLimit(margin=0.05), limits.JointVelocityLimit(),
             limits.JointAccelerationLimit(20.0)], dt=DT, stall_after=stall_after)

    start = flags(stack(0.0), True, 200)
    assert start.any() and np.flatnonzero(start).max() < 25, np.flatnonzero(start)
    assert not flags(stack(0.05), True, 200).any()
    at_once, held = flags(stack(0.0), False, 300), flags(stack(0.05), False, 300)
    # from the first tick without progress on, the target stays out of reach
    first = int(np.argmax(at_once))
    assert at_once[first:].all(), np.flatnonzero(~at_once[first:])
    assert held[first + 24:].all() and not held[:first + 24].any()
    with pytest.raises(qpkin.InvalidInput, match="stall_after"):
        stack(-1.0)


#: The feedforward circle's RMS position error with the default stack must stay below this (m);
#: 0.0395 mm measured before and after the residual damping (the first 0.2 s, five time
#: constants 1/K of the start-up transient under the acceleration bound, left out).
CIRCLE_RMS = 0.06e-3


def test_feedforward_circle_keeps_its_precision() -> None:
    robot = qpkin.Robot.builtin("panda")
    ctrl = default_stack(robot)
    q = robot.q_home.copy()
    T0 = robot.fk(q, "tcp")
    r, w = 0.1, 3.1  # m, rad/s: 0.31 m/s
    err, stalled = [], 0
    for k in range(2000):
        t = k * DT
        T = T0.copy()
        T[0, 3] += r * (np.cos(w * t) - 1.0)
        T[1, 3] += r * np.sin(w * t)
        V = np.zeros(6)
        V[:2] = r * w * np.array([-np.sin(w * t), np.cos(w * t)])
        ctrl.set_target("tcp", pose=T, twist=V)
        cmd = ctrl.step(q)
        q = cmd.q_next
        p_next = T[:3, 3] + np.r_[r * w * np.array([-np.sin(w * t), np.cos(w * t)]), 0.0] * DT
        err.append(np.linalg.norm(robot.fk(q, "tcp")[:3, 3] - p_next))
        stalled += "tcp" in cmd.stalled  # the start, held by the acceleration bound, included
    rms = float(np.sqrt(np.mean(np.square(err[100:]))))
    print(f"panda feedforward circle, default stack: {rms * 1e3:.4f} mm RMS")
    assert rms <= CIRCLE_RMS
    assert stalled == 0
