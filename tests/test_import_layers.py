"""The import graph of qpkin, read from the source with ``ast``: no cycles, and the core never
imports an adapter.

Every ``import`` counts, wherever it is written (module level, inside a function, under
``if TYPE_CHECKING:``): a cycle hidden in a function or a type-checking block is still a cycle
of the design. An import of a package counts as an edge to its ``__init__``; importing a
submodule does not add an edge to its parent package.

The layers (docs/extending.md): robot (with urdf, couplings, obstacles), se3 → tasks, limits → qp,
hierarchy → solvers → controller → adapters (config, qpkin.run: sim, runner, report; service,
wire, client, cli, ...). The core may import only the core and the shared bottom modules
(errors, status, validation, kinds).
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "qpkin"

#: The core and what it may import (the core's own modules and the shared bottom layer).
CORE_PREFIXES = (
    "qpkin.robot",
    "qpkin.obstacles",
    "qpkin.urdf",
    "qpkin.couplings",
    "qpkin.se3",
    "qpkin.laws",
    "qpkin.tasks",
    "qpkin.limits",
    "qpkin.qp",
    "qpkin.hierarchy",
    "qpkin.solvers",
    "qpkin.controller",
    "qpkin.jit",
    "qpkin.linalg",
    "qpkin.se3_kernels",
)
BOTTOM = ("qpkin.errors", "qpkin.status", "qpkin.validation", "qpkin.kinds")


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The qpkin module that ``name`` (a dotted import target) is, or lives in."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """Module → the qpkin modules it imports (anywhere in its source)."""
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        package = mod if _is_package(path) else mod.rpartition(".")[0]
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    head = ".".join(base + ([node.module] if node.module else []))
                else:
                    head = node.module or ""
                # `from pkg import sub` imports the submodule when there is one
                targets = [f"{head}.{a.name}" if f"{head}.{a.name}" in modules else head for a in node.names]
            for t in targets:
                if not t.startswith("qpkin"):
                    continue
                dst = _resolve(t, modules)
                if dst is not None and dst != mod:
                    graph[mod].add(dst)
    return graph


def _in(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_the_graph_sees_the_imports_it_should() -> None:
    graph = import_graph()
    assert "qpkin.tasks.base" in graph["qpkin.tasks.frame"]
    assert "qpkin.controller" in graph["qpkin.config.build"]
    assert "qpkin.proto.qpkin.v1.controller_pb2" in graph["qpkin.client"]
    assert len(graph) > 50


def test_no_import_cycle_among_qpkin_modules() -> None:
    graph = import_graph()
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as exc:
        raise AssertionError(f"import cycle: {' -> '.join(exc.args[1])}") from None


def test_the_core_imports_no_adapter() -> None:
    graph = import_graph()
    bad = sorted(
        f"{src} imports {dst}"
        for src, dsts in graph.items()
        if _in(src, CORE_PREFIXES)
        for dst in dsts
        if not (_in(dst, CORE_PREFIXES) or _in(dst, BOTTOM))
    )
    assert bad == []


def test_the_client_imports_neither_mujoco_nor_the_controller() -> None:
    graph = import_graph()
    seen: set[str] = set()
    todo = ["qpkin.client"]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += sorted(graph[m])
    heavy = ("qpkin.controller", "qpkin.robot", "qpkin.run")
    assert not any(_in(m, heavy) for m in seen), seen
    for m in seen:
        tree = ast.parse(_modules()[m].read_text(encoding="utf-8"))
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not any(x == "mujoco" or x.startswith("mujoco.") for x in names), m


def test_importing_the_client_loads_neither_mujoco_nor_the_controller() -> None:
    import os
    import subprocess
    import sys

    code = (
        "import sys, qpkin.client\n"
        "bad = [m for m in ('mujoco', 'qpkin.controller', 'qpkin.robot', 'numba')"
        " if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ""
