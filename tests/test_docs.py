"""The documentation builds (Sphinx: the Markdown pages of docs/ and the API reference from the
numpydoc docstrings) with warnings as errors and every cross-reference checked, and a broken
reference, in a page or in a docstring, fails the build."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import pytest

import o3d_schrodinger
from conftest import ROOT, require_module

DOCS = ROOT / "docs"
#: A build reads every module of the package: generous against a busy 2-core machine.
TIMEOUT = 900


def sphinx(src, out, *, builder="html", cwd=None):
    """``python -m sphinx -W --keep-going -n``: warnings are errors, references are checked."""
    require_module("sphinx", "the documentation build needs the test extra (Sphinx)")
    require_module("myst_parser", "the documentation build needs the test extra (myst-parser)")
    require_module("numpydoc", "the documentation build needs the test extra (numpydoc)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # conf.py finds the package
    return subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-q",
                           "-b", builder, str(src), str(out)], cwd=cwd or src.parent, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT)


@pytest.mark.slow
def test_the_docs_build_without_a_warning(tmp_path):
    out = tmp_path / "html"
    r = sphinx(DOCS, out)
    assert r.returncode == 0, r.stderr[-5000:]
    assert r.stderr.strip() == ""
    for page in ("index", "usage", "install", "method", "retrieval", "inputs", "benchmarks",
                 "development", "api", "modules"):
        assert (out / f"{page}.html").is_file(), page
    api = (out / "api.html").read_text(encoding="utf-8")
    assert 'id="o3d_schrodinger.describe"' in api and 'id="o3d_schrodinger.Description"' in api
    modules = (out / "modules.html").read_text(encoding="utf-8")
    assert 'id="module-o3d_schrodinger.spectral.diffusion"' in modules
    assert 'id="o3d_schrodinger.retrieval.storing.index.SignatureIndex.query"' in modules


def test_every_top_level_name_is_in_the_api_reference():
    text = (DOCS / "api.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"\.\. auto\w+:: o3d_schrodinger\.(\w+)", text))
    named = {n for n in o3d_schrodinger.__all__ if not n.startswith("__")}
    assert named - documented <= {"progress", "DEFAULTS"}       # a module and a dict: in prose
    assert documented <= named


@pytest.mark.slow
def test_a_broken_reference_fails_the_build(tmp_path):
    """Three references to nothing: a role in a page, a link to a missing page and a role in
    a docstring. Each is named, and the build fails."""
    shutil.copytree(DOCS, tmp_path / "docs", ignore=shutil.ignore_patterns("_build"))
    shutil.copytree(ROOT / "o3d_schrodinger", tmp_path / "o3d_schrodinger",
                    ignore=shutil.ignore_patterns("__pycache__"))
    page = tmp_path / "docs" / "usage.md"
    page.write_text(page.read_text(encoding="utf-8") + "\n\nSee {py:func}`o3d_schrodinger."
                    "no_such_function` and [the missing page](no-such-page.md).\n",
                    encoding="utf-8")
    module = tmp_path / "o3d_schrodinger" / "export.py"
    text = module.read_text(encoding="utf-8")
    text = text.replace('"""Write the ``.npz`` of', '"""Uses :func:`no_such_helper`. Write the '
                        '``.npz`` of', 1)
    assert "no_such_helper" in text
    module.write_text(text, encoding="utf-8")
    r = sphinx(tmp_path / "docs", tmp_path / "out", builder="dummy", cwd=tmp_path)
    assert r.returncode != 0
    for name in ("o3d_schrodinger.no_such_function", "no-such-page", "no_such_helper"):
        assert name in r.stderr, (name, r.stderr[-3000:])
