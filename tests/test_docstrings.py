"""Every public top-level function of the package (the command line aside) that takes
arguments documents them in a numpydoc ``Parameters`` section and, unless it returns None,
what it returns in a ``Returns`` or ``Yields`` section."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import o3d_schrodinger

PACKAGE = Path(o3d_schrodinger.__file__).resolve().parent
_NESTED = (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)


def _section(doc: str, name: str) -> bool:
    """True when ``doc`` has the numpydoc section ``name`` (title, then a dashed underline)."""
    return re.search(rf"^\s*{name}\s*\n\s*-{{3,}}\s*$", doc, re.MULTILINE) is not None


def _own_nodes(func):
    """The nodes of ``func``'s body, not descending into nested functions or classes."""
    todo = list(func.body)
    while todo:
        node = todo.pop()
        yield node
        todo.extend(child for child in ast.iter_child_nodes(node)
                    if not isinstance(child, _NESTED))


def _returns_something(func) -> bool:
    """A ``return <value>`` or ``yield <value>`` (other than None) in ``func`` itself."""
    for node in _own_nodes(func):
        if isinstance(node, (ast.Return, ast.Yield, ast.YieldFrom)) and node.value is not None \
                and not (isinstance(node.value, ast.Constant) and node.value.value is None):
            return True
    return False


def _public_functions():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if "cli" in rel.parts:
            continue
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if not isinstance(node, ast.FunctionDef) or node.name.startswith("_"):
                continue
            args = [a.arg for a in node.args.args if a.arg not in ("self", "cls")]
            args += [a.arg for a in node.args.kwonlyargs]
            if args:
                yield f"{rel.as_posix()}:{node.name}", node


FUNCTIONS = dict(_public_functions())


def test_the_scan_finds_functions():
    assert len(FUNCTIONS) > 50


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_public_function_is_documented(name):
    node = FUNCTIONS[name]
    doc = ast.get_docstring(node) or ""
    missing = []
    if not _section(doc, "Parameters"):
        missing.append("Parameters")
    if _returns_something(node) and not (_section(doc, "Returns") or _section(doc, "Yields")):
        missing.append("Returns or Yields")
    assert not missing, f"{name}: the docstring has no {' and no '.join(missing)} section"


def test_each_package_docstring_names_its_modules():
    """A package's docstring lists its modules as ``name``: a module added, moved or renamed
    without it fails here (the docs cannot drift)."""
    import ast
    import re

    root = Path(o3d_schrodinger.__file__).parent
    for init in sorted(root.rglob("__init__.py")):
        folder = init.parent
        modules = {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}
        modules |= {p.name for p in folder.iterdir() if (p / "__init__.py").is_file()}
        if folder == root or not modules:
            continue
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) or ""
        named = set(re.findall(r"``([a-z_0-9]+)/?``", doc))
        assert modules <= named, (str(folder), sorted(modules - named))
