"""The ranges of the task and limit parameters, declared once in the constructors' annotations
(``annotated_types``), reach the YAML schema and its JSON Schema; the rules the core enforces
come back from the loader at the field's path.

Independent truth: each constructor's documented range (its docstring and its own check), tried
on both sides of the bound.
"""

from __future__ import annotations

import copy
from typing import Any

import jsonschema
import pytest

import qpkin
import qpkin.config as qc
from qpkin import tasks
from qpkin.config.validate import validate_text
from qpkin.config.yamlio import parse
from qpkin.errors import ConfigError, InvalidInput

#: (limit kind, parameter, a value inside its range, a value outside it).
LIMIT_RANGES: list[tuple[str, str, Any, Any]] = [
    ("joint_position", "margin", 0.0, -0.1),  # ≥ 0 rad
    ("joint_position", "gain", 1.0, 0.0),  # (0, 1]
    ("joint_position", "gain", 0.5, 1.5),
    ("joint_velocity", "v_max", 1.0, 0.0),  # > 0 rad/s
    ("joint_acceleration", "a_max", 20.0, 0.0),  # > 0 rad/s²
]


def _panda_circle() -> dict[str, Any]:
    return parse(qc.packaged("panda_circle").read_text()).data  # type: ignore[no-any-return]


def _with_limit(data: dict[str, Any], kind: str, key: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(data)
    limit: dict[str, Any] = {"kind": kind, key: value}
    out["limits"] = [lim for lim in out.get("limits", []) if lim["kind"] != kind] + [limit]
    return out


def _yaml(data: dict[str, Any]) -> str:
    import yaml

    return str(yaml.safe_dump(data, sort_keys=False))


@pytest.mark.parametrize(("kind", "key", "good", "bad"), LIMIT_RANGES)
def test_limit_ranges_are_in_the_json_schema_and_the_loader(kind: str, key: str, good: Any,
                                                            bad: Any) -> None:
    validator = jsonschema.Draft202012Validator(qc.json_schema())
    data = _panda_circle()
    assert list(validator.iter_errors(_with_limit(data, kind, key, good))) == []
    assert list(validator.iter_errors(_with_limit(data, kind, key, bad))), (kind, key, bad)
    validate_text(_yaml(_with_limit(data, kind, key, good)))
    with pytest.raises(ConfigError) as info:
        validate_text(_yaml(_with_limit(data, kind, key, bad)))
    index = len(_with_limit(data, kind, key, bad)["limits"]) - 1
    assert f"limits[{index}].{key}" in str(info.value)


def test_residual_damping_range_is_in_the_schema() -> None:
    validator = jsonschema.Draft202012Validator(qc.json_schema())
    data = _panda_circle()
    for value, ok in ((0.0, True), (2.0, True), (-1.0, False)):
        bad = copy.deepcopy(data)
        bad["tasks"][0]["residual_damping"] = value
        assert (list(validator.iter_errors(bad)) == []) is ok, value
    with pytest.raises(InvalidInput):  # the core's own check, the same bound
        tasks.FrameTask("tcp", frame="tcp", residual_damping=-1.0)


def test_a_joint_listed_twice_is_the_cores_error_at_its_path() -> None:
    robot = qpkin.Robot.builtin("panda")
    task = tasks.PostureTask("posture", joints=["joint1", "joint2", "joint1"])
    with pytest.raises(InvalidInput) as info:
        task.bind(robot)
    assert info.value.field == "posture.joints" and "joint1" in info.value.problem
    data = _panda_circle()
    data["tasks"].append({"name": "rest", "kind": "posture", "priority": 2,
                          "joints": ["joint1", "joint1"]})
    with pytest.raises(ConfigError) as cfg_info:
        validate_text(_yaml(data))
    assert f"tasks[{len(data['tasks']) - 1}].joints" in str(cfg_info.value)
    assert "joint listed twice: joint1" in str(cfg_info.value)
