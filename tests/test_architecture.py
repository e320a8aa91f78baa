"""The package's import graph: the layers of the stages (import-linter's contract in
pyproject.toml), and no private names imported across modules.

Function-level imports count: an import inside a function is still an arrow a reader follows.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import o3d_schrodinger

from conftest import ROOT, require_module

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


def _lint_imports(config: Path):
    """``lint-imports`` (import-linter, the test extra) on ``config``: (exit status, output)."""
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        require_module("importlinter", "import-linter checks the layers (pip install import-linter)")
        exe = "lint-imports"
    r = subprocess.run([str(exe), "--config", str(config)], cwd=str(ROOT), capture_output=True,
                       text=True, timeout=300)
    return r.returncode, r.stdout + r.stderr


def test_the_layers_contract_holds():
    """pyproject.toml's import-linter contract: each stage imports only the layers below it
    (imports inside functions included)."""
    code, out = _lint_imports(ROOT / "pyproject.toml")
    assert code == 0 and "1 kept, 0 broken" in out, out


def test_the_layers_contract_can_fail(tmp_path):
    """The same layers upside down must be reported broken: the check is not vacuous."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    contract = config["tool"]["importlinter"]["contracts"][0]
    layers = "".join(f'  "{layer}",\n' for layer in reversed(contract["layers"]))
    upside_down = tmp_path / "upside_down.toml"
    upside_down.write_text('[tool.importlinter]\nroot_package = "o3d_schrodinger"\n\n'
                           '[[tool.importlinter.contracts]]\nname = "upside down"\n'
                           f'type = "layers"\nlayers = [\n{layers}]\n', encoding="utf-8")
    code, out = _lint_imports(upside_down)
    assert code != 0 and "BROKEN" in out and "pipeline" in out, out


def test_no_private_names_imported_across_modules():
    crossing = [f"{importer}:{line} imports {name} from {imported}"
                for importer, imported, name, line in _imports(_modules())
                if name is not None and name.startswith("_") and not name.startswith("__")]
    assert crossing == []


