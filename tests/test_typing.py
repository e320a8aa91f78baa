"""The package is typed: mypy finds no error in it, the installed package says so (``py.typed``),
a user's script is checked against the option names, and each ``Literal`` of
:mod:`o3d_schrodinger.types` spells the table the code reads.

mypy (the test extra) runs in CI; elsewhere, without it, these tests skip and say why."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import typing
from pathlib import Path

import pytest

from conftest import IN_CI, ROOT, require_module

from o3d_schrodinger import types as T
from o3d_schrodinger.discretization.belkin import BANDWIDTH_RULES
from o3d_schrodinger.discretization.opencl import BACKENDS
from o3d_schrodinger.discretization.operators import OPERATORS
from o3d_schrodinger.discretization.potentials import POTENTIALS
from o3d_schrodinger.export import FIELDS, MARKERS
from o3d_schrodinger.io.sampling import SAMPLING_METHODS
from o3d_schrodinger.pipeline import ERRORS
from o3d_schrodinger.retrieval.measuring.metrics import EMD_METHODS
from o3d_schrodinger.retrieval.running.executor import MODES
from o3d_schrodinger.signature.histogram import HISTOGRAM_RULES
from o3d_schrodinger.signature.kinds import SIGNATURES
from o3d_schrodinger.signature.parts import WEIGHTS
from o3d_schrodinger.spectral.factorization import FACTORS
from o3d_schrodinger.spectral.spectrum import METHODS

#: Each Literal of o3d_schrodinger.types and the table whose names it spells.
TABLES = {
    "PotentialName": POTENTIALS, "OperatorName": OPERATORS, "SignatureName": SIGNATURES,
    "BackendName": BACKENDS, "HistogramRule": HISTOGRAM_RULES, "BandwidthRule": BANDWIDTH_RULES,
    "WeightsTask": tuple(WEIGHTS), "EmdMethod": EMD_METHODS, "Field": FIELDS, "Markers": MARKERS,
    "SolverMethod": METHODS, "FactorName": FACTORS, "SamplingMethod": SAMPLING_METHODS,
    "ExecutorMode": MODES, "Errors": ERRORS,
}


def _mypy(args: list[str], cwd: Path, cache: Path) -> subprocess.CompletedProcess:
    require_module("mypy", "the type check needs mypy (the test extra: pip install '.[test]')")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MYPYPATH")}
    return subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(cache),
                           "--no-error-summary", "--hide-error-context", *args],
                          cwd=str(cwd), capture_output=True, text=True, env=env, timeout=900)


@pytest.fixture(scope="module")
def mypy_cache(tmp_path_factory) -> Path:
    """One cache for this module's runs: NumPy's and SciPy's stubs are analysed once."""
    return tmp_path_factory.mktemp("mypy-cache")


@pytest.mark.slow
def test_mypy_finds_no_error_in_the_package(mypy_cache):
    """``mypy -p o3d_schrodinger`` with pyproject.toml's [tool.mypy]: exit 0, no error line."""
    r = _mypy(["-p", "o3d_schrodinger"], ROOT, mypy_cache)
    errors = [line for line in r.stdout.splitlines() if ": error:" in line]
    assert r.returncode == 0 and not errors, (f"{len(errors)} mypy error(s):\n" + r.stdout
                                              + r.stderr)


def test_every_literal_spells_its_table():
    """A name added to a table (a potential, a signature kind, a task's weights...) must be
    added to its Literal, and the other way round: the types cannot drift from the code."""
    drift = {}
    for name, table in TABLES.items():
        spelled = typing.get_args(getattr(T, name))
        if sorted(spelled) != sorted(table) or len(set(spelled)) != len(spelled):
            drift[name] = (spelled, tuple(table))
    assert drift == {}
    literals = {name for name in T.__all__ if typing.get_origin(getattr(T, name)) is typing.Literal}
    assert literals == set(TABLES), "a Literal of o3d_schrodinger.types without its table here"


def _installed_package(tmp_path) -> Path:
    """The directory of the package a script outside the checkout imports."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-c", "import pathlib, o3d_schrodinger as p; "
                        "print(pathlib.Path(p.__file__).resolve().parent)"],
                       cwd=tmp_path, capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    where = Path(r.stdout.strip().splitlines()[-1])
    if where == ROOT / "o3d_schrodinger":
        message = "an editable install: the installed package is the checkout itself"
        if IN_CI:
            pytest.fail(message + " (CI must test a regular install, as scripts/setup makes)")
        pytest.skip(message)
    return where


def test_the_installed_package_is_marked_typed(tmp_path):
    """PEP 561: the wheel carries ``py.typed``, so a type checker reads the package's own
    annotations instead of treating it as untyped."""
    assert (ROOT / "o3d_schrodinger" / "py.typed").is_file()
    assert (_installed_package(tmp_path) / "py.typed").is_file()


#: A user's script: the lines marked ``# error: CODE`` must be reported with that code, and no
#: other line may be.
USER_SCRIPT = '''\
import numpy as np
import o3d_schrodinger as o3s

d = o3s.describe("scan.ply", potential="log-gradient", signature="parts", operator="belkin")
e = o3s.describe("scan.ply", potential="log_gradient")  # error: arg-type
f = o3s.describe("scan.ply", signature="histogramm")  # error: arg-type
g = o3s.describe("scan.ply", backend="cuda")  # error: arg-type
K, M = o3s.laplacian("scan.ply", operator="cotan")  # error: arg-type
x: float = o3s.compare(d, d, weights="texture")
y = o3s.compare(d, d, weights="textures")  # error: arg-type
rows: int = d.eigenvectors.shape[0]  # error: union-attr
if d.eigenvectors is not None:
    cols: int = d.eigenvectors.shape[1]
values: np.ndarray = d.eigenvalues
'''


@pytest.mark.slow
def test_a_users_script_is_checked_against_the_option_names(tmp_path, mypy_cache):
    """mypy on a script outside the checkout reads the installed package's types: a misspelt
    option string is an error before anything runs, and ``eigenvectors`` may be None."""
    _installed_package(tmp_path)
    script = tmp_path / "user.py"
    script.write_text(USER_SCRIPT, encoding="utf-8")
    r = _mypy(["--python-version", "3.11", "--show-error-codes", str(script.name)], tmp_path,
              mypy_cache)
    expected = {i: line.rsplit("# error: ", 1)[1].strip()
                for i, line in enumerate(USER_SCRIPT.splitlines(), 1) if "# error: " in line}
    found: dict[int, set] = {}
    for line in r.stdout.splitlines():
        head, _, rest = line.partition(": error: ")
        if rest:
            number = int(head.rsplit(":", 1)[1])
            found.setdefault(number, set()).add(rest.rsplit("[", 1)[-1].rstrip("]"))
    assert "import-untyped" not in r.stdout, r.stdout
    assert {i: {code} for i, code in expected.items()} == found, textwrap.indent(r.stdout, "  ")
