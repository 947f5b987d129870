"""No import cycle between the packages of ``icon/``.

Every ``import`` / ``from ... import`` of every module, at the top or inside a function,
is an edge from the module's package to the imported one (``ast``, nothing is imported).
A package is the first level below ``icon``: ``icon.post``, ``icon.implicit``; a top-level
module (``icon/io.py``) is its own node and ``icon/__init__.py`` is ``icon``. Imports
inside one package are allowed; a cycle between packages (a strongly connected component
with more than one node) fails, naming the packages and the imports that close it.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "icon"
#: cycles left on purpose: frozenset of packages -> one-line reason (none today)
ALLOWED_CYCLES: dict[frozenset[str], str] = {}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _node(module: str) -> str:
    return ".".join(module.split(".")[:2])


def _is_module(name: str) -> bool:
    base = ROOT.parent.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def _imports(path: Path) -> list[tuple[str, int]]:
    """(imported icon module, line) for every import statement of ``path``."""
    module = _module_name(path)
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((target, node.lineno))
            # "from icon import io" imports the module icon.io
            out += [(f"{target}.{a.name}", node.lineno) for a in node.names
                    if _is_module(f"{target}.{a.name}")]
    return [(t, line) for t, line in out if t.startswith("icon.")]


def import_graph() -> dict[str, dict[str, list[str]]]:
    """package -> imported package -> ``"module:line -> target"`` for each import."""
    graph: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for path in sorted(ROOT.rglob("*.py")):
        module = _module_name(path)
        for target, line in _imports(path):
            a, b = _node(module), _node(target)
            if a != b:
                graph[a][b].append(f"{module}:{line} -> {target}")
    return graph


def strongly_connected(graph: dict[str, dict[str, list[str]]]) -> list[set[str]]:
    """Tarjan's strongly connected components of ``graph`` (iterative)."""
    nodes = sorted(set(graph) | {b for a in graph for b in graph[a]})
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []
    for start in nodes:
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, {}))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, {})))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.add(w)
                    if w == v:
                        break
                components.append(component)
    return components


def test_the_cycle_finder_finds_a_cycle() -> None:
    graph = {"a": {"b": ["a -> b"]}, "b": {"c": ["b -> c"]}, "c": {"a": ["c -> a"]},
             "d": {"a": ["d -> a"]}}
    assert [c for c in strongly_connected(graph) if len(c) > 1] == [{"a", "b", "c"}]


def test_no_import_cycle_between_packages() -> None:
    graph = import_graph()
    assert "icon.post" in graph and "icon.stages" in graph  # the walk saw the packages
    cycles = [c for c in strongly_connected(graph)
              if len(c) > 1 and frozenset(c) not in ALLOWED_CYCLES]
    message = []
    for cycle in cycles:
        message.append(f"import cycle between {', '.join(sorted(cycle))}:")
        message += [f"    {edge}" for a in sorted(cycle) for b in sorted(graph[a])
                    if b in cycle for edge in graph[a][b]]
    assert not cycles, ("\n".join(message) + "\nmove the shared piece into a package below "
                        "both (e.g. icon.geometry, icon.image) instead of importing upwards")


def test_the_allowed_cycles_still_exist() -> None:
    found = {frozenset(c) for c in strongly_connected(import_graph()) if len(c) > 1}
    stale = [sorted(c) for c in ALLOWED_CYCLES if c not in found]
    assert not stale, f"allowed cycles that are gone (drop them from ALLOWED_CYCLES): {stale}"
