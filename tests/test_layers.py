"""Imports flow one way: balance -> sim -> codegen -> generated -> derive. Read from every
module's source, function-level imports included, and dynamic loads too
(importlib.import_module of a literal, an f-string's literal prefix or a module constant),
so a cycle cannot hide inside a function or behind a loader."""

import ast
from pathlib import Path

import pytest

from codegen.paths import shipped_folders
from derive.designs import DESIGNS

from .conftest import REPO

LAYERS = ("derive", "generated", "codegen", "sim", "balance")  # each may import only those before it
ALLOWED = {layer: set(LAYERS[: i + 1]) for i, layer in enumerate(LAYERS)}


def _module_name(path) -> str:  # noqa: ANN001
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _constants(tree: ast.Module) -> dict[str, str]:
    return {t.id: node.value.value for node in tree.body if isinstance(node, ast.Assign)
            and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)
            for t in node.targets if isinstance(t, ast.Name)}


def _dynamic(node: ast.Call, constants: dict[str, str], own: str) -> str | None:
    """The module (or package prefix) an importlib.import_module call loads, if it can be read."""
    func = node.func
    if not (isinstance(func, ast.Attribute) and func.attr == "import_module") or not node.args:
        return None
    arg = node.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    if isinstance(arg, ast.Name):
        return constants.get(arg.id)
    if isinstance(arg, ast.JoinedStr) and arg.values:
        first = arg.values[0]
        if isinstance(first, ast.Constant):
            return first.value.rstrip(".") + ".*"
        if isinstance(first, ast.FormattedValue) and isinstance(first.value, ast.Name):
            name = first.value.id
            prefix = own if name == "__name__" else constants.get(name)
            return f"{prefix}.*" if prefix else None
    return None


def _imports(path, own: str | None = None) -> set[str]:  # noqa: ANN001
    tree = ast.parse(path.read_text())
    constants, own = _constants(tree), own or _module_name(path)
    imported: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            imported.add(node.module)
            imported.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            imported.update(a.name for a in node.names)
        elif isinstance(node, ast.Call) and (target := _dynamic(node, constants, own)):
            imported.add(target)
    return imported


SHIPPED = set(shipped_folders())


def _users_own(path: Path) -> bool:
    """A module of generated/<design>/<robot>/ that no shipped parameter file makes."""
    parts = path.relative_to(REPO).parts
    return (parts[0] == "generated" and parts[1] in DESIGNS and len(parts) > 3
            and REPO.joinpath(*parts[:3]) not in SHIPPED)


def _modules() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for layer in LAYERS:
        for path in sorted(p for p in (REPO / layer).rglob("*.py") if not _users_own(p)):
            graph[_module_name(path)] = {m for m in _imports(path) if m.split(".")[0] in LAYERS}
    known = set(graph)

    def resolved(m: str) -> set[str]:  # a dynamic load's prefix: every module under it
        if m.endswith(".*"):
            return {k for k in known if k.startswith(m[:-1])}
        return {m} if m in known else set()

    return {name: {r for m in deps for r in resolved(m) if r != name and not name.startswith(r + ".")}
            for name, deps in graph.items()}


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
    assert "derive.params" in GRAPH["codegen.generate"]
    assert "sim.loop.simulate" in GRAPH["balance.sim_commands"]
    assert "derive.designs.spec" in GRAPH["derive.designs.paper"]


def test_dynamic_loads_are_read():
    """The program loader's importlib load of generated.program is an edge of the graph,
    and so is the registry's discovery of its own design files."""
    assert "generated.program.design_paper" in GRAPH["codegen.programs"]
    assert "derive.designs.paper" in GRAPH["derive.designs"]


def test_a_loader_in_derive_would_be_caught(tmp_path):
    source = 'import importlib\nPACKAGE = "generated.program"\n\ndef load(n):\n' \
             '    return importlib.import_module(f"{PACKAGE}.{n}")\n'
    path = tmp_path / "loader.py"
    path.write_text(source)
    assert "generated.program.*" in _imports(path, own="derive.loader")


PLUG_INS = "derive.designs.loops."


def test_loop_plug_ins_import_the_spec_never_the_reverse():
    plug_ins = [m for m in GRAPH if m.startswith(PLUG_INS)]
    assert {"derive.designs.loops.ankle", "derive.designs.loops.cart_tilt"} <= set(plug_ins)
    assert all("derive.designs.spec" in GRAPH[m] for m in plug_ins)
    for module in ("derive.designs.spec", "derive.design", "derive.controller", "derive.program"):
        assert not {m for m in GRAPH[module] if m.startswith(PLUG_INS)}, module


def _kind_comparisons(path: Path) -> list[str]:
    """Comparisons with a loop kind's name or with `<...>.loop.kind`: a branch on the kind."""
    from derive.designs.loops import LOOPS

    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Compare):
            for side in (node.left, *node.comparators):
                owner = side.value if isinstance(side, ast.Attribute) else None
                if (isinstance(side, ast.Constant) and side.value in LOOPS) or (
                        owner is not None and side.attr == "kind"
                        and (getattr(owner, "attr", None) == "loop"
                                                 or getattr(owner, "id", None) == "loop")):
                    found.append(f"{path.relative_to(REPO)}:{node.lineno}")
    return found


def test_nothing_outside_the_plug_ins_branches_on_a_loop_kind():
    outside = [p for layer in ("derive", "codegen", "sim", "balance", "bench")
               for p in sorted((REPO / layer).rglob("*.py"))
               if "loops" not in p.relative_to(REPO).parts and not _users_own(p)]
    assert [hit for p in outside for hit in _kind_comparisons(p)] == []


WINGS = ("loop", "study", "ident", "board")  # sim/'s wings; each may import only those before it


def _wing(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "sim" and len(parts) > 2 and parts[1] in WINGS else None


def test_sim_is_in_wings_and_they_import_one_way():
    loose = sorted(p.name for p in (REPO / "sim").glob("*.py") if p.name != "__init__.py")
    assert loose == [], f"sim/ modules outside a wing: {loose}"
    for module, deps in GRAPH.items():
        wing = _wing(module)
        if wing is None:
            continue
        allowed = set(WINGS[: WINGS.index(wing) + 1])
        later = sorted(d for d in deps if _wing(d) is not None and _wing(d) not in allowed)
        assert not later, f"{module} ({wing}) imports {later} from a later wing"
