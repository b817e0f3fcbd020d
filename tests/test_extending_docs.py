"""docs/extending.md shows the worked examples of tests/test_user_kinds.py as they are.

Every Python block of the guide that defines something (``def``, ``class`` or a decorator) must
appear verbatim in the test file, so the documented examples are the tested ones.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "extending.md"
EXAMPLES = Path(__file__).with_name("test_user_kinds.py")


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_every_definition_in_the_guide_is_the_tested_code() -> None:
    source = EXAMPLES.read_text(encoding="utf-8")
    definitions = [b for b in _python_blocks(GUIDE.read_text(encoding="utf-8"))
                   if b.lstrip().startswith(("def ", "class ", "@"))]
    names = sorted(re.findall(r"^class (\w+)", "".join(definitions), flags=re.M))
    assert names == ["CheckedSolver", "HalfSpaceLimit", "HeightTask"]
    for block in definitions:
        assert block in source, block.splitlines()[0]


def test_the_guide_is_linked_from_the_readme() -> None:
    assert "docs/extending.md" in (ROOT / "README.md").read_text(encoding="utf-8")
