"""Imports flow one way: balance -> sim -> codegen -> derive. Read from every module's source,
function-level imports included, so a cycle cannot hide inside a function."""

import ast

import pytest

from .conftest import REPO

LAYERS = ("derive", "codegen", "sim", "balance")  # each may import only those before it
ALLOWED = {layer: set(LAYERS[: i + 1]) for i, layer in enumerate(LAYERS)}


def _modules() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for layer in LAYERS:
        for path in sorted((REPO / layer).glob("*.py")):
            name = f"{layer}.{path.stem}"
            imported: set[str] = set()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    imported.add(node.module)
                    imported.update(f"{node.module}.{a.name}" for a in node.names)
                elif isinstance(node, ast.Import):
                    imported.update(a.name for a in node.names)
            graph[name] = {m for m in imported if m.split(".")[0] in LAYERS}
    known = set(graph)
    return {name: {m for m in deps if m in known and m != name} for name, deps in graph.items()}


GRAPH = _modules()


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_no_upstream_import(module):
    layer = module.split(".")[0]
    upstream = {m for m in GRAPH[module] if m.split(".")[0] not in ALLOWED[layer]}
    assert not upstream, f"{module} imports {sorted(upstream)} from a layer above {layer}"


def test_no_import_cycle():
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in sorted(GRAPH[node]):
            if state.get(dep) == 1:
                raise AssertionError(" -> ".join([*path, node, dep]))
            if dep not in state:
                visit(dep, [*path, node])
        state[node] = 2

    for module in sorted(GRAPH):
        if module not in state:
            visit(module, [])


def test_the_graph_is_read():
    assert "derive.params" in GRAPH["codegen.generate"] and "sim.simulate" in GRAPH["balance.sim_commands"]
