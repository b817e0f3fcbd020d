"""The dependency split in pyproject.toml (independent truth: the files themselves).

- the core dependencies are what serving needs: no plotting stack and MuJoCo without its
  OpenGL/GLFW rendering (``mujoco-core``); the service never imports those
  (tests/test_service_startup.py runs it with them refused);
- ``report`` brings matplotlib, and the README's first command installs it before ``qpkin run``;
- ``test`` installs everything: every other extra's requirements are in it.
"""

from __future__ import annotations

import re
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def names(requirements: list[str]) -> set[str]:
    """Distribution names of PEP 508 requirement strings, normalised."""
    return {re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0].lower().replace("_", "-") for r in requirements}


def test_core_dependencies_carry_no_plotting_and_no_rendering() -> None:
    core = names(PROJECT["dependencies"])
    assert "mujoco-core" in core
    assert not core & {"matplotlib", "pillow", "fonttools", "mujoco", "pyopengl", "glfw"}


def test_report_extra_has_matplotlib_and_the_readme_installs_it_before_qpkin_run() -> None:
    assert "matplotlib" in names(PROJECT["optional-dependencies"]["report"])
    readme = (ROOT / "README.md").read_text()
    first = readme.split("## The two commands", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    lines = [line.strip() for line in first.strip().splitlines()]
    assert lines == ['python -m pip install -e ".[report]"', "qpkin run"]


def test_the_test_extra_installs_every_other_extra() -> None:
    extras = PROJECT["optional-dependencies"]
    everything = names(extras["test"])
    for extra, requirements in extras.items():
        assert names(requirements) <= everything, extra
