"""No import cycles inside the package: the import graph of every module under
``biastar_ms_ros/`` is built statically (``ast``, so it sees module-level imports, imports
inside functions and behind ``if TYPE_CHECKING`` alike), and any strongly connected part of
it (modules that import each other, directly or through others) fails the test, named by
its modules and one cycle through them.

Edges: ``import a.b`` -> module ``a.b``; ``from X import n`` -> module ``X.n`` when that is a
module, else ``X`` itself (a package counts as its ``__init__``, whose own imports, its
re-exports, are edges too); relative imports are resolved against the importing module's
package.  Imports of anything outside the package are ignored.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "biastar_ms_ros"

#: Known cycles, each the set of modules of one strongly connected part, with the work that
#: removes it.  None today.
KNOWN_CYCLES: set[frozenset[str]] = set()


def modules(root: Path = ROOT, package: str = PACKAGE) -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, whether it is a package ``__init__``)."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        parts = list(rel.parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_pkg)
    return out


def import_graph(root: Path = ROOT, package: str = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (anywhere in its file)."""
    mods = modules(root, package)
    graph: dict[str, set[str]] = {name: set() for name in mods}
    for name, (path, is_pkg) in mods.items():
        here = name if is_pkg else name.rpartition(".")[0]  # the package of relative imports
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here.split(".")
                    base = base[:len(base) - (node.level - 1)]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                for alias in node.names:
                    sub = f"{src}.{alias.name}"
                    targets.append(sub if sub in mods else src)
            for target in targets:
                while target and target not in mods and "." in target:
                    target = target.rpartition(".")[0]  # e.g. ``import pkg.mod.attr``
                if target in mods and target != name:
                    graph[name].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[tuple[frozenset[str], list[str]]]:
    """Every strongly connected part of more than one module (Tarjan): its modules and one
    cycle through them (a closed path, the first module repeated at the end)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    parts: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                part.add(w)
                if w == v:
                    break
            if len(part) > 1:
                parts.append(part)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [(frozenset(part), _closed_path(graph, part)) for part in parts]


def describe(found: list[tuple[frozenset[str], list[str]]]) -> str:
    return "; ".join(f"{{{', '.join(sorted(part))}}}, e.g. {' -> '.join(path)}"
                     for part, path in found)


def _closed_path(graph: dict[str, set[str]], part: set[str]) -> list[str]:
    """A cycle inside ``part`` (strongly connected), found by breadth-first search from its
    first module back to itself."""
    first = min(part)
    prev: dict[str, str] = {}
    frontier = [first]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & part):
                if w == first:
                    path = [v]
                    while path[-1] != first:
                        path.append(prev[path[-1]])
                    return [first] + path[::-1][1:] + [first] if len(path) > 1 else [first, v, first]
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"not strongly connected: {sorted(part)}")


def test_the_graph_sees_the_imports_it_should():
    graph = import_graph()
    planner = "biastar_ms_ros.planning.planner"
    assert "biastar_ms_ros.planning.search" in graph[planner]  # from . import search as srch
    assert "biastar_ms_ros.planning.budget" in graph[planner]  # from .budget import ...
    assert "biastar_ms_ros.planning.search.api" in graph["biastar_ms_ros.planning.search"]
    assert "biastar_ms_ros.planning.search.options" in graph["biastar_ms_ros.planning.search.keys"]


def test_no_import_cycles():
    unexpected = [(part, path) for part, path in cycles(import_graph())
                  if part not in KNOWN_CYCLES]
    assert not unexpected, "import cycles: " + describe(unexpected)


def test_every_known_cycle_still_exists():
    """A known cycle that is gone must leave KNOWN_CYCLES too (so it cannot come back)."""
    found = {part for part, _path in cycles(import_graph())}
    assert KNOWN_CYCLES <= found, [sorted(c) for c in KNOWN_CYCLES - found]


@pytest.mark.parametrize("graph, expected", [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [({"a", "b", "c"}, ["a", "b", "c", "a"])]),
    ({"a": {"b"}, "b": set()}, []),
    ({"a": {"b"}, "b": {"a", "c"}, "c": {"c"}}, [({"a", "b"}, ["a", "b", "a"])]),
    ({"a": {"b", "d"}, "b": {"a"}, "c": {"d"}, "d": {"c"}},  # two parts
     [({"c", "d"}, ["c", "d", "c"]), ({"a", "b"}, ["a", "b", "a"])]),
    ({"a": {"b"}, "b": {"c"}, "c": {"b", "a"}}, [({"a", "b", "c"}, ["a", "b", "c", "a"])]),
])
def test_cycles_finds_each_strongly_connected_part(graph, expected):
    assert cycles(graph) == [(frozenset(part), path) for part, path in expected]
