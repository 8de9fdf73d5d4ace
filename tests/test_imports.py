"""The package's layers import one way: no cycle between rip_torchrl's modules, nor between its subpackages
(`plant` below `task` below `envs` below `rl` / `evaluation` below `export` below `hil`, with `interface`,
`config` and `resources` at the bottom). Imports inside functions count: a lazy import is still a dependency."""

from __future__ import annotations

import ast
from pathlib import Path

import rip_torchrl

PACKAGE = Path(rip_torchrl.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Module -> the rip_torchrl modules it imports (a `from package import name` counts the submodule
    `name` if there is one, else the package)."""
    modules = {_module_name(path): path for path in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "") in modules:
                for alias in node.names:
                    graph[name].add(f"{node.module}.{alias.name}" if f"{node.module}.{alias.name}" in modules
                                    else node.module)  # fmt: skip
            elif isinstance(node, ast.Import):
                graph[name].update(alias.name for alias in node.names if alias.name in modules)
        graph[name].discard(name)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for target in graph[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while (member := stack.pop()) != node:
                component.append(member)
            if component:
                found.append(sorted([node, *component]))

    for node in graph:
        if node not in index:
            visit(node)
    return found


def _layer(module: str) -> str:
    return ".".join(module.split(".")[:2])


def test_no_module_imports_itself_through_others():
    assert cycles(import_graph()) == []


def test_no_subpackage_imports_itself_through_others():
    layers: dict[str, set[str]] = {}
    for module, targets in import_graph().items():
        layers.setdefault(_layer(module), set()).update(_layer(target) for target in targets)
    for layer, targets in layers.items():
        targets.discard(layer)
    assert cycles(layers) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
