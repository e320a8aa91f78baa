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
    """pyproject.toml's import-linter contracts: each stage imports only the layers below it,
    retrieval's measuring -> running -> storing too (imports inside functions included)."""
    code, out = _lint_imports(ROOT / "pyproject.toml")
    assert code == 0 and "3 kept, 0 broken" in out, out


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


def test_the_retrieval_layers_contract_can_fail(tmp_path):
    """Retrieval's layers upside down (storing above measuring) must be reported broken."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    contract = next(c for c in config["tool"]["importlinter"]["contracts"]
                    if c.get("containers") == [NAME + ".retrieval"])
    layers = "".join(f'  "{layer}",\n' for layer in reversed(contract["layers"]))
    path = tmp_path / "retrieval.toml"
    path.write_text('[tool.importlinter]\nroot_package = "o3d_schrodinger"\n\n'
                    '[[tool.importlinter.contracts]]\nname = "upside down"\ntype = "layers"\n'
                    f'containers = ["{NAME}.retrieval"]\nlayers = [\n{layers}]\n', encoding="utf-8")
    code, out = _lint_imports(path)
    assert code != 0 and "BROKEN" in out and "running" in out, out


def test_no_private_names_imported_across_modules():
    crossing = [f"{importer}:{line} imports {name} from {imported}"
                for importer, imported, name, line in _imports(_modules())
                if name is not None and name.startswith("_") and not name.startswith("__")]
    assert crossing == []




def test_the_door_contract_can_fail(tmp_path):
    """The forbidden-readers contract, with the record's own module added to the forbidden
    list, must be broken (the stages below do import the record)."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    contract = next(c for c in config["tool"]["importlinter"]["contracts"]
                    if c["type"] == "forbidden")
    sources = "".join(f'  "{m}",\n' for m in contract["source_modules"])
    forbidden = "".join(f'  "{m}",\n' for m in contract["forbidden_modules"] + ["o3d_schrodinger.io.mesh"])
    path = tmp_path / "door.toml"
    path.write_text('[tool.importlinter]\nroot_package = "o3d_schrodinger"\n\n'
                    '[[tool.importlinter.contracts]]\nname = "door"\ntype = "forbidden"\n'
                    f'source_modules = [\n{sources}]\nforbidden_modules = [\n{forbidden}]\n'
                    'allow_indirect_imports = true\n', encoding="utf-8")
    code, out = _lint_imports(path)
    assert code != 0 and "BROKEN" in out and "io.mesh" in out, out


# --------------------------------------------------------------------------- the walk of describe
STAGES = {"io": 1, "discretization": 2, "spectral": 3, "signature": 4, "retrieval": 5}
_RECORDS = ("InputRecord", "Discretization", "Points")


def walk_of_describe(given, **options):
    """The modules ``describe(given)`` passes its input through, in order.

    A step is a call from one package module into another whose arguments hold the input, a
    record made from it (:class:`InputRecord`, :class:`Discretization`) or an array of such a
    record (vertices, stiffness, mass, ...); property reads of a record are not steps.
    Consecutive steps in one module are one stay. Returns ``(stays, climbs)``: the module of
    each stay, and how often a stay goes back to a lower-numbered stage than the last one."""
    from o3d_schrodinger import describe

    seen, alive = set(), []

    def tracked(value):
        if value is given or id(value) in seen:
            return True
        kind = type(value)
        if kind.__module__.startswith(NAME + ".") and kind.__name__ in _RECORDS:
            for field in getattr(value, "__dataclass_fields__", {}):
                x = getattr(value, field, None)
                if hasattr(x, "shape"):
                    seen.add(id(x))
                    alive.append(x)          # ids stay unique while the walk runs
            return True
        return False

    steps = []

    def profile(frame, event, arg):
        if event != "call":
            return
        module = frame.f_globals.get("__name__", "")
        code = frame.f_code
        if not module.startswith(NAME) or code.co_name.startswith("__"):
            return
        caller = frame.f_back.f_globals.get("__name__", "") if frame.f_back else ""
        if caller == module:
            return
        this = frame.f_locals.get("self")
        if this is not None and isinstance(getattr(type(this), code.co_name, None), property):
            return
        names = code.co_varnames[:code.co_argcount + code.co_kwonlyargcount]
        if any(tracked(frame.f_locals.get(n)) for n in names):
            steps.append(module)

    sys.setprofile(profile)
    try:
        describe(given, **options)
    finally:
        sys.setprofile(None)
    stays = [m for i, m in enumerate(steps) if i == 0 or steps[i - 1] != m]
    climbs, last = 0, None
    for m in stays:
        parts = m.split(".")
        stage = STAGES.get(parts[1]) if len(parts) > 2 else None
        if stage is not None:
            climbs += last is not None and stage < last
            last = stage
    return stays, climbs


def _walk_inputs(tmp_path):
    import numpy as np
    import open3d as o3d

    from conftest import icosphere, striped_colors

    v, t = icosphere(3)
    c = striped_colors(v)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(t))
    mesh.vertex_colors = o3d.utility.Vector3dVector(c)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(v))
    cloud.colors = o3d.utility.Vector3dVector(c)
    o3d.io.write_triangle_mesh(str(tmp_path / "mesh.ply"), mesh)
    o3d.io.write_point_cloud(str(tmp_path / "cloud.ply"), cloud)
    return {"mesh file": str(tmp_path / "mesh.ply"), "cloud file": str(tmp_path / "cloud.ply"),
            "Open3D mesh": mesh, "Open3D cloud": cloud, "arrays": (v, t, np.asarray(c))}


def test_describe_walks_one_way_down(tmp_path):
    """From every kind of input, describe's walk goes back up a stage at most twice, and enters
    no module more than twice (the input is read once, at the door)."""
    import warnings
    from collections import Counter

    for what, given in _walk_inputs(tmp_path).items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            stays, climbs = walk_of_describe(given, k=12, samples=10, bins=16, backend="numpy")
        counts = Counter(stays)
        assert stays[0] == NAME + ".pipeline" and any(m.startswith(NAME + ".io.") for m in stays)
        assert climbs <= 2, (what, climbs, stays)
        assert max(counts.values()) <= 2, (what, {m: n for m, n in counts.items() if n > 2})
        # the stages are all visited: the walk is not vacuous
        assert {m.split(".")[1] for m in stays} >= {"io", "discretization", "spectral"}, stays


def test_the_walk_sees_a_climb(tmp_path, monkeypatch):
    """The tracer sees what the contract forbids: with the door bypassed and the mesh builder
    reading its input itself (the old flow), the walk goes from discretization back to io."""
    import warnings

    import o3d_schrodinger.discretization.triangle_mesh as triangle_mesh
    import o3d_schrodinger.pipeline as pipeline
    from o3d_schrodinger.io.mesh import as_mesh

    monkeypatch.setattr(pipeline, "read_input", lambda source, **_: source)
    monkeypatch.setattr(pipeline, "mesh_discretization", triangle_mesh.mesh_discretization)
    monkeypatch.setattr(triangle_mesh, "require_record", lambda record, *_: as_mesh(record))

    class Raw(str):                  # a path without .kind: the patched door hands it on
        kind = "mesh"

    path = _walk_inputs(tmp_path)["mesh file"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        stays, climbs = walk_of_describe(Raw(path), k=12, samples=10, bins=16, backend="numpy")
    assert climbs >= 1, stays
    assert stays.index(NAME + ".io.mesh") > stays.index(NAME + ".discretization.triangle_mesh")



# --------------------------------------------------------------------------- named steps
#: The longest function body allowed, in lines (not blank, not the docstring).
MAX_BODY_LINES = 80
#: Bodies allowed to be longer, and why.
LONG_BODIES = {
    "o3d_schrodinger.spectral.krylov._krylov_schur": "the Krylov-Schur kernel, one loop",
    "o3d_schrodinger.spectral.spectrum.eigenpairs": "the eigen-solver's, shortened with its "
                                                    "memory work",
}


def _body_lines(node, lines) -> int:
    body = node.body
    first = body[0]
    skip = set()
    if isinstance(first, ast.Expr) and isinstance(getattr(first, "value", None), ast.Constant) \
            and isinstance(first.value.value, str):
        skip = set(range(first.lineno, first.end_lineno + 1))
    return sum(1 for n in range(node.lineno, node.end_lineno + 1)
               if n not in skip and lines[n - 1].strip())


def test_no_function_body_is_longer_than_its_named_steps():
    """No function over MAX_BODY_LINES lines (its signature and body, not blank lines or the
    docstring), but the kernels named in LONG_BODIES: a long block becomes named steps."""
    long = {}
    for name, path in _modules().items():
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                count = _body_lines(node, lines)
                if count > MAX_BODY_LINES and f"{name}.{node.name}" not in LONG_BODIES:
                    long[f"{name}.{node.name}"] = count
    assert long == {}
    assert _body_lines(ast.parse("def f():\n    '''doc'''\n\n    return 1\n").body[0],
                       ["def f():", "    '''doc'''", "", "    return 1"]) == 2
