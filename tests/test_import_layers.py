"""The package's layers hold: no upward import, no cycle, no private name imported.

The layers are the table in ``docs/architecture.md`` ("## Layers"); the graph is built
from the source with :mod:`ast`, imports inside functions included, and a string
that names a servocell module (a lazy ``importlib.import_module``) counts as an
import of it.
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "servocell"
ARCHITECTURE = ROOT / "docs" / "architecture.md"


def layers() -> dict[str, int]:
    """Top-level unit (module or package under servocell) -> its layer number."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    section = text.split("## Layers", 1)[1].split("\n## ", 1)[0]
    table: dict[str, int] = {}
    for row in re.findall(r"^\| (\d+) [^|]*\| ([^|]*) \|", section, flags=re.M):
        for name in re.findall(r"`([\w.]+)`", row[1]):
            assert name not in table, f"{name} placed twice in the layer table"
            table[name] = int(row[0])
    return table


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def unit(module: str) -> str | None:
    """The top-level unit of ``servocell.a.b`` (``a``); None for the root package."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def imports(module: str, path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) for every import of servocell."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            names = [a.name for a in node.names]
            subs = [n for n in names if f"{base}.{n}" in MODULES]
            found += [(f"{base}.{n}", [], node.lineno) for n in subs]
            rest = [n for n in names if n not in subs]
            if rest or not subs:
                found.append((base, rest, node.lineno))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if node.value in MODULES and node.value != module:
                found.append((node.value, [], node.lineno))
    return [f for f in found if f[0] == "servocell" or f[0].startswith("servocell.")]


EDGES = [
    (module, target, names, line)
    for module, path in MODULES.items()
    for target, names, line in imports(module, path)
]


def test_every_top_level_module_has_a_layer():
    table = layers()
    units = {unit(m) for m in MODULES} - {None}
    assert units - set(table) == set(), "modules the layer table does not place"
    assert set(table) - units == set(), "the layer table names modules that do not exist"


def test_the_root_package_imports_nothing_of_its_own():
    assert [e for e in EDGES if e[0] == "servocell"] == []


def test_no_module_imports_from_a_higher_layer():
    table = layers()
    upward = [
        f"{m}:{line} imports {t} (layer {table[unit(t)]} above {table[unit(m)]})"
        for m, t, _names, line in EDGES
        if unit(t) is not None and table[unit(t)] > table[unit(m)]
    ]
    assert upward == []


def test_the_packages_import_each_other_without_a_cycle():
    graph: dict[str, set[str]] = defaultdict(set)
    for m, t, _names, _line in EDGES:
        a, b = unit(m), unit(t)
        if b is not None and a != b:
            graph[a].add(b)
    cycles, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = "open"
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append([*stack[stack.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt, [*stack, nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert cycles == []


def test_no_private_name_is_imported_from_another_module():
    private = [
        f"{m}:{line} imports {n} from {t}"
        for m, t, names, line in EDGES
        for n in names
        if n.startswith("_") and not n.startswith("__")
    ]
    assert private == []


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from servocell.sim import block\n", ["servocell.sim.block"]),
        ("def f():\n    from ..pipeline import scene\n", ["servocell.pipeline.scene"]),
        ("x = 'servocell.report.page'\n", ["servocell.report.page"]),
    ],
)
def test_the_graph_sees_submodules_relative_imports_and_module_strings(tmp_path, source, expected):
    # read as if it were servocell/loops/probe.py
    (tmp_path / "probe.py").write_text(source)
    got = imports("servocell.loops.probe", tmp_path / "probe.py")
    assert [target for target, _names, _line in got] == expected
