"""Every URDF of example-robot-data 6.0 through qpkin (see benchmarks/robot_models.py).

- each file loads, or is refused with the documented reason (``REFUSED``);
- every arm chain (≥ 4 controlled joints from the base to a leaf link; 228 of them): FK and
  the body Jacobian of the end link equal Pinocchio's to 1e-12 at 20 seeded configurations;
- the same chains run a 2 s closed loop from the default home (position task on a moving
  target + null-space posture, position and velocity limits): no FALLBACK tick, every command
  finite and inside the limits.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import qpkin

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import robot_models as rm  # noqa: E402

FILES = rm.urdf_files()  # empty when example-robot-data (a test extra) is missing: then the
# first test fails, it does not skip

#: Agreement with Pinocchio (m for positions; entrywise for rotations and Jacobians).
PIN_TOL = 1e-12


def test_the_package_ships_69_urdfs_and_every_refusal_is_documented() -> None:
    assert len(FILES) == 69
    assert set(rm.REFUSED) <= set(FILES)


@pytest.mark.parametrize("rel", FILES)
def test_every_urdf_loads_or_is_refused_with_its_reason(rel: str) -> None:
    if rel in rm.REFUSED:
        with pytest.raises(qpkin.InvalidInput) as info:
            rm.load(rel)
        assert info.value.field == "path"
        assert rm.REFUSED[rel] in str(info.value)
        return
    robot = rm.load(rel)
    assert robot.n >= 1
    assert len(robot.joint_names) == robot.n
    # what loaded is usable: finite kinematics at home, home inside the ranges
    assert ((robot.q_min <= robot.q_home) & (robot.q_home <= robot.q_max)).all()
    for frame in robot.frames[:3]:
        T = robot.fk(robot.q_home, frame)
        assert T.shape == (4, 4) and bool((abs(T) < 1e6).all())


LOADED = [f for f in FILES if f not in rm.REFUSED]
WITH_CHAINS = [f for f in LOADED if rm.arm_chains(rm.load(f))]  # each file compiled once, cached


def test_at_least_30_arm_chains() -> None:
    n = sum(len(rm.arm_chains(rm.load(f))) for f in LOADED)
    assert n >= 30, n


@pytest.mark.parametrize("rel", WITH_CHAINS)
def test_chains_match_pinocchio(rel: str) -> None:
    for chain in rm.arm_chains(rm.load(rel)):
        fk, jac = rm.pinocchio_errors(rel, chain)
        assert fk <= PIN_TOL, (chain.link, fk)
        assert jac <= PIN_TOL, (chain.link, jac)


@pytest.mark.parametrize("rel", WITH_CHAINS)
def test_chains_closed_loop_has_no_fallback_and_stays_in_limits(rel: str) -> None:
    for chain in rm.arm_chains(rm.load(rel)):
        r = rm.closed_loop(rel, chain)
        assert r.fallback_ticks == 0, r
        assert r.bad_commands == 0, r
        # the loop tracked something: the error stays below the circle's diameter
        assert r.max_m < 2 * rm.RADIUS, r
