"""qpkin.batch.reach against independent truths.

- planar 3R with links 0.5, 0.2, 0.1 m and joint ranges of ±4 rad (wider than a turn, so every
  angle is available): the reachable set of the tcp (free orientation) is the annulus
  0.2 m ≤ r ≤ 0.8 m (r_max = Σl, r_min = l1 − l2 − l3); every
  cell farther than one grid pitch from either circle must be classified as the annulus says.
- panda, fixed orientation: 200 random cells of the map checked by a brute-force, bound-
  constrained least-squares IK (scipy's trust-region-reflective ``least_squares`` with the joint
  ranges as bounds, many seeds): a different algorithm that never leaves the joint ranges.

Ray runs locally with 2 CPUs, shut down after the module.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("ray")
pytest.importorskip("pyarrow")

import qpkin.batch
from qpkin import config as cfgmod
from qpkin.batch.reachability import parse_grid, wrap_into_range
from qpkin.errors import InvalidInput
from qpkin.laws import se3_error

ROOT = Path(__file__).resolve().parents[1]

PLANAR = """<mujoco model="annulus3r">
  <compiler angle="radian"/>
  <worldbody>
    <body name="link1">
      <joint name="joint1" type="hinge" axis="0 0 1" limited="true" range="-4 4"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="1"/>
      <body name="link2" pos="0.5 0 0">
        <joint name="joint2" type="hinge" axis="0 0 1" limited="true" range="-4 4"/>
        <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.02" mass="1"/>
        <body name="link3" pos="0.2 0 0">
          <joint name="joint3" type="hinge" axis="0 0 1" limited="true" range="-4 4"/>
          <geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.02" mass="1"/>
          <site name="tcp" pos="0.1 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def ray_session() -> Any:
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def planar_config(tmp: Path) -> Path:
    (tmp / "annulus3r.xml").write_text(PLANAR)
    doc = {
        "robot": {"model": "annulus3r.xml", "q0": [0.3, 0.6, 0.6]},
        "tasks": [{"name": "tcp", "kind": "position", "frame": "tcp", "mask": ["x", "y"]}],
    }
    p = tmp / "annulus3r.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def test_planar_reachable_set_is_the_analytic_annulus_within_one_cell(
    tmp_path: Path, ray_session: Any
) -> None:
    cfg = planar_config(tmp_path)
    n, half = 17, 0.96
    pitch = 2 * half / (n - 1)
    res = qpkin.batch.reach(
        cfg,
        "tcp",
        [f"x={-half}:{half}:{n}", f"y={-half}:{half}:{n}", "z=0"],
        tmp_path / "out",
        orientation="free",
        seeds=6,
        workers=2,
    )
    t = res.table
    x, y = t["x_m"].to_numpy(), t["y_m"].to_numpy()
    reach = t["reachable"].to_numpy(zero_copy_only=False)
    r = np.hypot(x, y)
    r_min, r_max = 0.5 - 0.2 - 0.1, 0.5 + 0.2 + 0.1
    inside = (r > r_min + pitch) & (r < r_max - pitch)
    outside = (r < r_min - pitch) | (r > r_max + pitch)
    assert inside.sum() > 60 and outside.sum() > 50
    assert reach[inside].all(), np.c_[x, y][inside & ~reach]
    assert not reach[outside].any(), np.c_[x, y][outside & reach]
    # and the solution a cell keeps does put the tcp there
    robot = cfgmod.load(cfg).build_robot()
    names = robot.joint_names
    for k in np.flatnonzero(reach)[::7]:
        q = np.array([t[f"q_{j}_rad"][int(k)].as_py() for j in names])
        assert np.allclose(robot.fk(q, "tcp")[:2, 3], (x[k], y[k]), atol=1e-6)
    assert (tmp_path / "out" / "reach.png").stat().st_size > 10_000


def brute_force_reachable(robot: Any, T_d: Any, seeds: int, rng: Any) -> bool:
    """Bound-constrained least squares on the SE(3) error e = log(T⁻¹T_d) (de/dθ ≈ −J_b) from
    ``seeds`` random starts inside the joint ranges."""
    from scipy.optimize import least_squares

    lo, hi = robot.q_min, robot.q_max
    for _ in range(seeds):
        sol = least_squares(
            lambda q: se3_error(robot.fk(q, "tcp"), T_d),
            rng.uniform(lo, hi),
            jac=lambda q: -robot.jacobian(q, "tcp", "body"),
            bounds=(lo, hi),
            max_nfev=100,
        )
        if np.linalg.norm(se3_error(robot.fk(sol.x, "tcp"), T_d)) < 1e-5:
            return True
    return False


def test_panda_map_agrees_with_brute_force_ik_at_200_random_cells(tmp_path: Path, ray_session: Any) -> None:
    config = ROOT / "configs" / "panda_circle.yaml"
    res = qpkin.batch.reach(
        config, "tcp", ["x=-0.3:0.9:9", "y=-0.6:0.6:9", "z=0.0:0.9:4"], tmp_path / "out", seeds=16, workers=2
    )
    t = res.table
    assert res.cells == 324
    cfg = cfgmod.load(config)
    robot = cfg.build_robot()
    R0 = robot.fk(cfg.initial_q(robot), "tcp")[:3, :3]
    rng = np.random.default_rng(2024)
    picks = rng.choice(res.cells, size=200, replace=False)
    agree = 0
    disagreements = []
    for k in picks:
        k = int(k)
        T_d = np.eye(4)
        T_d[:3, :3] = R0
        T_d[:3, 3] = (t["x_m"][k].as_py(), t["y_m"][k].as_py(), t["z_m"][k].as_py())
        mine = bool(t["reachable"][k].as_py())
        if mine:  # the map's own solution must be a certificate: inside the ranges, on target
            q = np.array([t[f"q_{j}_rad"][k].as_py() for j in robot.joint_names])
            assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)
            assert np.linalg.norm(se3_error(robot.fk(q, "tcp"), T_d)) < 1e-5
        truth = brute_force_reachable(robot, T_d, 8, rng)
        if mine == truth:
            agree += 1
        else:
            disagreements.append((T_d[:3, 3].round(3).tolist(), mine, truth))
    reachable = int(np.sum(t["reachable"].to_numpy(zero_copy_only=False)[picks]))
    assert 30 < reachable < 190  # the sample straddles the workspace boundary
    print(f"panda map vs brute force: {agree}/200 cells agree; disagreements {disagreements}")
    assert agree >= 190, disagreements  # ≥ 95 %: NR from 16 seeds vs bounded least squares from 8


def test_grid_and_orientation_errors_name_the_field(tmp_path: Path) -> None:
    for bad in (["w=1"], ["x=1:0:5"], ["x=0:1:1"], ["x=0:1"], ["x=nan"], ["x=1", "x=2"], []):
        with pytest.raises(InvalidInput) as exc:
            parse_grid(bad)
        assert exc.value.field == "--grid"
    with pytest.raises(InvalidInput, match="frames:"):
        qpkin.batch.reach(ROOT / "configs" / "planar3r.yaml", "wrist", ["x=0:1:3"], tmp_path)
    with pytest.raises(InvalidInput, match="fixed or free"):
        qpkin.batch.reach(
            ROOT / "configs" / "planar3r.yaml", "tcp", ["x=0:1:3"], tmp_path, orientation="loose"
        )


def test_wrap_into_range_moves_hinge_angles_by_whole_turns_only() -> None:
    lo = np.array([-2.8, -2.8, -1.0])
    hi = np.array([2.8, 2.8, 1.0])
    q = np.array([3.5, -3.0, 1.5])
    out = wrap_into_range(q, lo, hi, np.array([True, True, True]))
    assert out[0] == pytest.approx(3.5 - 2 * math.pi)
    assert out[1] == -3.0
    assert out[2] == 1.5  # no whole turn brings 1.5 into [-1, 1]
    assert wrap_into_range(q, lo, hi, np.array([False, True, True]))[0] == 3.5  # a slide joint
