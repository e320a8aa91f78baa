"""Messages that say what happened (issue 31, item 12): each names the real cause."""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest
import scipy.sparse as sp

import o3d_schrodinger as o3s
from conftest import icosphere, striped_colors
from o3d_schrodinger.errors import SpectrumError
from o3d_schrodinger.retrieval.measuring import metrics
from o3d_schrodinger.retrieval.measuring.metrics import ParameterMismatchError
from o3d_schrodinger.retrieval.storing.index import SignatureIndex
from o3d_schrodinger.signature.parts import WEIGHTS

FAST = dict(k=20, samples=10, backend="numpy")


@pytest.fixture(scope="module")
def sphere_input():
    v, f = icosphere(2)
    return v, f, striped_colors(v)


def test_one_kind_with_another_k_names_k_not_other_kinds(sphere_input):
    a = o3s.describe(sphere_input, **FAST)
    b = o3s.describe(sphere_input, **dict(FAST, k=21))
    with pytest.raises(ParameterMismatchError, match=r"\bk: 20 against 21") as exc:
        o3s.compare(a, b)
    assert "other kinds" not in str(exc.value)
    with pytest.raises(ValueError, match=r"two 'spectrum' signatures of 20 and 21 values .*k 20 and 21"):
        o3s.compare(a, b, allow_mismatch=True)
    h = o3s.describe(sphere_input, **dict(FAST, signature="histogram"))
    with pytest.raises(ValueError, match="other kinds"):              # still said when true
        o3s.compare(a, h)


def test_an_input_of_no_accepted_type_lists_clouds_too():
    for call in (o3s.describe, o3s.laplacian):
        with pytest.raises(TypeError) as exc:
            call(42)
        text = str(exc.value)
        assert "PointCloud" in text and "point-cloud file" in text and "got int" in text


def test_a_sparse_mass_is_taken_or_refused_by_name(sphere_input):
    v, f, _ = sphere_input
    K, M = o3s.laplacian(v, f, backend="numpy")
    ref = o3s.eigenpairs(K, 8, mass=M.diagonal())[0]
    np.testing.assert_array_equal(o3s.eigenpairs(K, 8, mass=M)[0], ref)     # diagonal: taken
    consistent = M + sp.eye(M.shape[0], k=1, format="csr") * 1e-4
    with pytest.raises(SpectrumError, match="lumped .diagonal. mass") as exc:
        o3s.eigenpairs(K, 8, mass=consistent)
    assert "sequence" not in str(exc.value)
    with pytest.raises(SpectrumError, match="diagonal"):
        o3s.eigenpairs(K, 8, mass=sp.eye(3, format="csr"))


def test_a_path_is_not_called_a_bare_array(tmp_path, sphere_input):
    params = dict(FAST, signature="histogram")
    with SignatureIndex(tmp_path / "i.sqlite", params) as idx:
        d = o3s.describe(sphere_input, **params)
        idx.add({"file": "s.ply", "digest": "x", "signature": d.signature})
        with pytest.raises(FileNotFoundError) as exc:
            idx.query(str(tmp_path / "missing.ply"))
    assert "bare array" not in str(exc.value) and "neither a mesh file" in str(exc.value)


def _weights_doc(func) -> str:
    doc = inspect.getdoc(func) or ""
    m = re.search(r"^weights : .*?\n(.*?)(?=^\S|\Z)", doc, re.MULTILINE | re.DOTALL)
    return m.group(0) if m else ""


@pytest.mark.parametrize("func", [metrics.compare, metrics.signature_distance_matrix,
                                  metrics.signature_distances_to, SignatureIndex.query])
def test_the_weights_docs_name_only_tasks_that_exist(func):
    text = _weights_doc(func)
    assert text, f"{func.__qualname__} documents no weights"
    named = set(re.findall(r'"(\w+)"', text)) - {"parts"}
    assert named <= set(WEIGHTS), f"{func.__qualname__}: unknown tasks {named - set(WEIGHTS)}"
