"""Property tests (hypothesis, derandomized by the ``ci`` profile) for Robot.load's user inputs.

- any ``home`` (mapping or vector, any values) gives a home inside the ranges or a qpkin error
  naming the field, never another exception;
- any polynomial joint coupling: the folded Jacobian equals central finite differences of FK,
  and the follower equals the polynomial, at any controlled configuration.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpkin

FINITE = st.floats(-10, 10, allow_nan=False)
ANY = st.one_of(FINITE, st.just(float("nan")), st.just(float("inf")))
JOINT = st.sampled_from(["joint1", "joint2", "joint4", "joint7", "nope"])


@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.dictionaries(JOINT, ANY, max_size=4), st.lists(ANY, min_size=0, max_size=9)))
def test_any_home_is_inside_the_ranges_or_a_named_error(home: dict[str, float] | list[float]) -> None:
    try:
        robot = qpkin.Robot.builtin("panda", home=home)
    except qpkin.UnknownFrame as exc:
        assert exc.name == "nope"
        return
    except qpkin.InvalidInput as exc:
        assert exc.field == "home"
        return
    assert bool(np.all((robot.q_min <= robot.q_home) & (robot.q_home <= robot.q_max)))
    assert bool(np.all(np.isfinite(robot.q_home)))


COEF = st.floats(-1.5, 1.5, allow_nan=False).map(lambda x: round(x, 3))


@settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(
    st.tuples(COEF, COEF, COEF, COEF),
    st.floats(-0.5, 0.5),
    st.lists(st.floats(-1, 1), min_size=2, max_size=2),
)
def test_any_polynomial_coupling_folds_exactly(
    tmp_path_factory: object, coef: tuple[float, float, float, float], ref: float, q: list[float]
) -> None:
    a0, a1, a2, a3 = coef
    path = Path(tmp_path_factory.mktemp("c")) / "c.xml"  # type: ignore[attr-defined]
    path.write_text(
        f"""<mujoco><compiler angle="radian"/><worldbody>
<body><joint name="a" axis="0 0 1"/><geom size="0.02"/>
 <body pos="0.3 0 0"><joint name="f" axis="0 1 0" ref="{ref}"/><geom size="0.02"/>
  <body pos="0.2 0 0.1"><joint name="b" axis="1 0 0"/><geom size="0.02"/><site name="tip" pos="0.1 0.05 0"/>
 </body></body></body></worldbody>
<equality><joint joint1="f" joint2="a" polycoef="{a0} {a1} {a2} {a3} 0"/></equality></mujoco>"""
    )
    robot = qpkin.Robot.load(path)
    assert robot.joint_names == ("a", "b")
    qv = np.array(q)
    x = qv[0]
    expected = ref + a0 + a1 * x + a2 * x**2 + a3 * x**3
    assert abs(robot.joint_positions(qv)["f"] - expected) <= 1e-12  # round-off of the evaluation order
    J = robot.jacobian(qv, "tip")
    h = 1e-6
    for k in range(2):
        dq = np.zeros(2)
        dq[k] = h
        Tp, Tm = robot.fk(qv + dq, "tip"), robot.fk(qv - dq, "tip")
        np.testing.assert_allclose(J[:3, k], (Tp[:3, 3] - Tm[:3, 3]) / (2 * h), atol=1e-7)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ robot.fk(qv, "tip")[:3, :3].T  # [ω]× = Ṙ Rᵀ
        np.testing.assert_allclose(J[3:, k], [dR[2, 1], dR[0, 2], dR[1, 0]], atol=1e-7)
