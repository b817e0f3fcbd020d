"""YAML text → Python data, with the line of every key and list item.

The text is composed into PyYAML nodes once; the data is constructed from those nodes and a map
``path → line`` is built by walking them, so an error found later (by pydantic or by the
semantic checks) can name the line where the offending value was written. Paths are tuples of
mapping keys and list indexes, e.g. ``("tasks", 0, "gain")``.

Two deliberate departures from plain ``yaml.safe_load``:

- a key repeated in one mapping is an error (PyYAML silently keeps the last one);
- ``1e-6`` (exponent without a dot) is a float, as in YAML 1.2 and JSON (PyYAML's YAML 1.1
  resolver would make it the string ``"1e-6"``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import yaml

Path_ = tuple[str | int, ...]


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-6`` as a float."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


@dataclass
class Parsed:
    """The data of one YAML document, the line of each path, and the problems found parsing."""

    data: Any
    lines: dict[Path_, int] = field(default_factory=dict)
    problems: list[tuple[Path_, int | None, str]] = field(default_factory=list)

    def line_of(self, path: Path_) -> int | None:
        """The line of ``path`` or of its longest known prefix (1-based), None if unknown."""
        p = tuple(path)
        while p:
            if p in self.lines:
                return self.lines[p]
            p = p[:-1]
        return self.lines.get((), None)


def _hashable(key: Any) -> Any:
    try:
        hash(key)
    except TypeError:
        return repr(key)
    return key


def _walk(loader: _Loader, node: yaml.Node, path: Path_, out: Parsed) -> None:
    if isinstance(node, yaml.MappingNode):
        seen: dict[Any, int] = {}
        for k_node, v_node in node.value:
            if k_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = _hashable(loader.construct_object(k_node, deep=True))
            line = k_node.start_mark.line + 1
            if key in seen:
                out.problems.append(((*path, key), line, f"duplicate key (first given on line {seen[key]})"))
                continue
            seen[key] = line
            out.lines[(*path, key)] = line
            _walk(loader, v_node, (*path, key), out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            out.lines[(*path, i)] = item.start_mark.line + 1
            _walk(loader, item, (*path, i), out)


class YamlSyntaxError(Exception):
    """The text is not valid YAML; ``line`` is 1-based (None if unknown)."""

    def __init__(self, line: int | None, message: str) -> None:
        self.line = line
        self.message = message
        super().__init__(message)


def parse(text: str) -> Parsed:
    """Parse one YAML document; raises :class:`YamlSyntaxError` for malformed YAML."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return Parsed(None, {(): 1})
        data = loader.construct_document(node)
        out = Parsed(data, {(): node.start_mark.line + 1})
        _walk(loader, node, (), out)
        return out
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else None
        what = " ".join(s for s in (exc.context, exc.problem) if s)
        raise YamlSyntaxError(line, f"invalid YAML: {what or exc}") from None
    except yaml.YAMLError as exc:
        raise YamlSyntaxError(None, f"invalid YAML: {exc}") from None
    finally:
        loader.dispose()


def format_path(path: Path_) -> str:
    """``("tasks", 0, "gain")`` → ``"tasks[0].gain"``; the empty path is ``"config"``."""
    out = ""
    for el in path:
        if isinstance(el, int):
            out += f"[{el}]"
        else:
            out += ("." if out else "") + str(el)
    return out or "config"
