"""Sphinx configuration: the Markdown pages of docs/ (MyST) and an API reference built from the
numpydoc docstrings of the package.

Build (what ``tests/test_docs.py`` runs, warnings as errors and every cross-reference
checked)::

    python -m sphinx -W --keep-going -n -b html docs docs/_build/html

then open ``docs/_build/html/index.html``.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import os
import pkgutil
import re
import sys
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the checkout's package, as the tests import it

import o3d_schrodinger  # noqa: E402

project = "o3d-schrodinger"
author = "the o3d-schrodinger authors"
release = version = o3d_schrodinger.__version__
copyright = "the o3d-schrodinger authors, MIT licence"

extensions = ["myst_parser", "sphinx.ext.autodoc", "numpydoc", "sphinx.ext.mathjax"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build"]
myst_heading_anchors = 3
# every reference must resolve: a broken one fails the build (-n -W)
nitpicky = True
# types in prose ("(n, 3) float64", "array_like") are not cross-references
numpydoc_xref_param_type = False
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
autodoc_member_order = "bysource"
# every public function and class of a module (not only its __all__), so that the docstrings'
# references to them resolve
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False,
                           "ignore-module-all": True}
autodoc_typehints = "none"  # the numpydoc sections say the types
add_module_names = False
html_theme = "alabaster"
html_static_path: list = []
html_title = f"o3d-schrodinger {release}"

#: Names documented in the docstrings that are not objects of the package (Python's and the
#: libraries' own, which this build does not link to).
nitpick_ignore_regex = [
    ("py:.*", r"(numpy|np|scipy|sp|open3d|o3d|argparse|sqlite3|pathlib|os|warnings|logging|"
              r"concurrent|dask|distributed|pyopencl|cl|threadpoolctl|contextvars|json|"
              r"multiprocessing|typing|collections|dataclasses|matplotlib)(\..*)?"),
    ("py:.*", r"(int|float|str|bool|dict|list|tuple|bytes|object|None|Exception|ValueError|"
              r"TypeError|OSError|RuntimeError|MemoryError|ImportError|KeyError|IndexError|"
              r"FileNotFoundError|NotADirectoryError|UserWarning|RuntimeWarning|"
              r"DeprecationWarning|BaseException|callable|Path|ndarray)"),
]


def _own_code(path: Path) -> bool:
    """A module with functions or classes of its own (not one that only re-exports names)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return any(isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))
               for node in tree.body)


def package_modules() -> list[str]:
    """The modules of the package documented in the reference: every module with code of its
    own, the command line's internals and ``__main__`` aside."""
    names = []
    for info in pkgutil.walk_packages(o3d_schrodinger.__path__, "o3d_schrodinger."):
        name = info.name
        if ".cli" in name or name.endswith("__main__") or info.ispkg:
            continue
        path = ROOT / (name.replace(".", os.sep) + ".py")
        if path.is_file() and _own_code(path):
            names.append(name)
    return sorted(names)


class PackageModules(SphinxDirective):
    """``{package-modules}``: one section per module of :func:`package_modules`, with its
    docstring and its public members (found anew at every build: nothing to keep in step)."""

    def run(self):
        lines = []  # MyST, the syntax of the page the directive sits in
        for name in package_modules():
            lines += [f"## {name}", "", "```{eval-rst}", f".. automodule:: {name}", "```", ""]
        container = nodes.section()
        container.document = self.state.document
        nested_parse_with_titles(self.state, StringList(lines, source="package-modules"),
                                 container)
        return container.children


_UNDERLINE = re.compile(r"^([-=~^\"'`#*+])\1{2,}\s*$")


def module_headings_as_rubrics(app, what, name, obj, options, lines):
    """The section titles of a module docstring (``Title`` over ``-----``) become rubrics:
    every module is on one page, where two modules' ``References`` would be one name twice."""
    if what != "module":
        return
    out, i = [], 0
    while i < len(lines):
        if i + 1 < len(lines) and lines[i].strip() and _UNDERLINE.match(lines[i + 1]) \
                and len(lines[i + 1].strip()) >= len(lines[i].strip()):
            out += [f".. rubric:: {lines[i].strip()}", ""]
            i += 2
            continue
        out.append(lines[i])
        i += 1
    lines[:] = out


def _find(dotted: str):
    """The object a dotted name stands for (a module, or an attribute of one), or None."""
    parts = dotted.split(".")
    if not all(parts):
        return None
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except (ImportError, ValueError):
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _canonical(obj, fallback: str) -> str:
    if inspect.ismodule(obj):
        return obj.__name__
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    return f"{module}.{qualname}" if module and qualname else fallback


def resolve_by_import(app, env, node, contnode):
    """A reference the documented names do not resolve (a short name a module imports, a name
    re-exported by another module, a private helper) is looked up as Python does it from the
    docstring's module: found, it links to the object's own entry, or stays plain text when the
    object is not in the reference (private, undocumented constants); not found, nothing is
    returned and the build fails (``-n -W``): a reference to nothing is broken."""
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    module, cls = node.get("py:module"), node.get("py:class")
    candidates = []
    if module and cls:
        candidates.append(f"{module}.{cls}.{target}")
    if module:
        candidates.append(f"{module}.{target}")
    # the module whose docstring holds the reference ("...: docstring of pkg.mod.func"), also
    # when the object is documented under another name (o3s.emd for signature.emd.emd)
    owner = _find(str(node.source or "").rpartition("docstring of ")[2].strip())
    own = owner.__name__ if inspect.ismodule(owner) else getattr(owner, "__module__", None)
    if own:
        candidates.append(f"{own}.{target}")
    # short names of the top-level API (":func:`describe`" anywhere means o3s.describe)
    candidates += [target, f"o3d_schrodinger.{target}"]
    domain = env.get_domain("py")
    for name in candidates:
        obj = _find(name)
        if obj is None:
            if cls and module and node["reftype"] == "attr":
                owner = _find(f"{module}.{cls}")
                if owner is not None and target in (inspect.getdoc(owner) or ""):
                    return contnode  # an instance attribute of the class's Attributes
            continue
        canonical = _canonical(obj, name)
        if canonical in domain.objects:
            return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"],
                                       canonical, node, contnode) or contnode
        return contnode
    return None


def setup(app):
    app.add_directive("package-modules", PackageModules)
    app.connect("missing-reference", resolve_by_import)
    app.connect("autodoc-process-docstring", module_headings_as_rubrics, priority=100)
