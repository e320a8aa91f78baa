"""The package's import graph: no cycles, no private names imported across modules.

Function-level imports count: a cycle hidden behind an import inside a function is still a
cycle a reader has to follow.
"""

from __future__ import annotations

import ast
from pathlib import Path

import o3d_schrodinger

PACKAGE = Path(o3d_schrodinger.__file__).resolve().parent
NAME = "o3d_schrodinger"


def _modules() -> dict:
    """``{dotted module name: path}`` of every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = (NAME,) + path.relative_to(PACKAGE).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(modules: dict):
    """Yield ``(importer, imported module, imported name or None, line)`` for every import of
    a package module, at any depth of the importer's code."""
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name in modules:
                        yield name, alias.name, None, node.lineno
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                for alias in node.names:
                    submodule = f"{target}.{alias.name}"
                    if submodule in modules:          # "from . import pipeline"
                        yield name, submodule, None, node.lineno
                    elif target in modules:
                        yield name, target, alias.name, node.lineno


def _graph(modules: dict) -> dict:
    graph = {name: set() for name in modules}
    for importer, imported, _, _ in _imports(modules):
        if imported != importer:
            graph[importer].add(imported)
    return graph


def _cycles(graph: dict) -> list:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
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
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_checker_sees_a_cycle_behind_a_function_level_import(tmp_path):
    (tmp_path / "a.py").write_text("from . import b\n")
    (tmp_path / "b.py").write_text("def f():\n    from .a import g\n")
    modules = {f"{NAME}.a": tmp_path / "a.py", f"{NAME}.b": tmp_path / "b.py"}
    assert _cycles(_graph(modules)) == [[f"{NAME}.a", f"{NAME}.b"]]


def test_no_import_cycles():
    modules = _modules()
    assert f"{NAME}.pipeline" in modules and f"{NAME}.discretization.base" in modules
    assert _cycles(_graph(modules)) == []


def test_no_private_names_imported_across_modules():
    crossing = [f"{importer}:{line} imports {name} from {imported}"
                for importer, imported, name, line in _imports(_modules())
                if name is not None and name.startswith("_") and not name.startswith("__")]
    assert crossing == []


def test_discretisations_do_not_import_the_orchestrator():
    """A discretisation is built without the pipeline: pipeline imports them, never back."""
    graph = _graph(_modules())
    for module in ("discretization.base", "discretization.triangle_mesh",
                   "discretization.pointcloud", "io.mesh"):
        assert f"{NAME}.pipeline" not in graph[f"{NAME}.{module}"], module
