"""The collision limit's compiled body Jacobians against MuJoCo's ``mj_jacBody``."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import qpkin
from qpkin.limits import kernels


@pytest.mark.parametrize("model", ["panda", "iiwa14", "ur5e"])
def test_near_body_jacobians_equal_mj_jac_body(model: str) -> None:
    """Every body's 6×nv Jacobian from ``near_body_jacobians`` equals ``mj_jacBody`` at 20
    random poses (seeded), to 1e-12; ``done`` flags exactly the bodies of the listed pairs."""
    robot = qpkin.Robot.builtin(model)
    m, d = robot.model, robot.data
    dofnum, dofadr, parent, root, dof_parent = (
        np.ascontiguousarray(a, dtype=np.intp)
        for a in (m.body_dofnum, m.body_dofadr, m.body_parentid, m.body_rootid, m.dof_parentid)
    )
    bodies = np.arange(m.nbody, dtype=np.intp)
    rng = np.random.default_rng(11)
    expected = np.zeros((6, m.nv))
    for _ in range(20):
        robot.update(robot.q_home + rng.normal(scale=0.5, size=robot.n))
        jac = np.full((m.nbody, 6, m.nv), 7.0)  # stale values the kernel must overwrite
        done = np.ones(m.nbody, dtype=np.bool_)
        near = np.array([m.nbody - 1, 1], dtype=np.intp)  # pair k joins bodies k and k
        count = kernels.near_body_jacobians(near, bodies, bodies, bodies, dofnum, dofadr, parent,
                                            root, dof_parent, d.cdof, d.subtree_com, d.xpos, jac,
                                            done)  # fmt: skip
        assert count == 2
        assert np.flatnonzero(done).tolist() == [1, m.nbody - 1]
        for b in (1, m.nbody - 1):
            mujoco.mj_jacBody(m, d, expected[:3], expected[3:], b)
            np.testing.assert_allclose(jac[b], expected, rtol=0.0, atol=1e-12)
