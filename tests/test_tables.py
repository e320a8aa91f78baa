"""One table per rule: the options, the signature kinds and the potentials, and the rules tied to
them (what a signature reads is what its cache key and its comparability are made of; each slice
of a signature is the part it is named for). Each test loops over its table, so an entry added
there is tested here."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import o3d_schrodinger as o3s
from conftest import icosphere, striped_colors
from o3d_schrodinger.discretization.belkin import BANDWIDTH_RULES
from o3d_schrodinger.discretization.potentials import POTENTIALS, TABLE, potential
from o3d_schrodinger.parameters import DEFAULTS, PARAMETERS, mismatches, resolve, used
from o3d_schrodinger.pipeline import describe, describe_each
from o3d_schrodinger.retrieval.storing.keys import params_key
from o3d_schrodinger.signature.kinds import KINDS, record_keys

SMALL = dict(k=8, samples=8, bins=12, backend="numpy")


@pytest.fixture(scope="module")
def surface():
    v, t = icosphere(2)
    return v, t, striped_colors(v)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


# --------------------------------------------------------------------------- the tables agree
def test_every_kind_and_potential_reads_options_of_the_table():
    names = {p.name for p in PARAMETERS}
    for kind in KINDS.values():
        assert set(kind.options) <= names, kind
        assert kind.reads(dict(DEFAULTS)) <= names, kind
        assert kind.eigen_potential in ("texture", "none") and set(kind.made_of) <= set(KINDS)
    for entry in TABLE.values():
        assert set(entry.options) <= names and entry.reads <= {"gradient", "intensity"}, entry
    assert DEFAULTS["signature"] in KINDS and DEFAULTS["potential"] in TABLE
    with pytest.raises(TypeError):
        DEFAULTS["k"] = 3                          # one read-only source of the defaults


@pytest.mark.parametrize("name", POTENTIALS)
def test_every_potential_is_its_formula_through_describe(surface, name):
    """What an entry says it reads is what describe computes for it, and ``V`` is its formula of
    the description's own intensity, gradient, alpha and beta."""
    d = _quiet(describe, surface, potential=name, **SMALL)
    entry = TABLE[name]
    assert np.any(d.gradient) == entry.reads_gradient
    p = d.params
    again = potential(name, gradient=d.gradient, intensity=d.intensity, alpha=p["alpha"],
                      beta=p["beta"])
    np.testing.assert_array_equal(d.potential, again)
    assert np.any(d.potential) == bool(entry.reads)
    for option in ("alpha0", "beta0", "smoothing", "texture_scale"):
        assert used(option, {"potential": name}) == (option in entry.options)
    if entry.needs_colors:
        with pytest.raises(o3s.InvalidTextureError):
            _quiet(describe, surface[:2], potential=name, **SMALL)


@pytest.mark.parametrize("name", list(KINDS))
def test_every_kind_through_describe_and_its_distance(surface, name):
    kind = KINDS[name]
    d = _quiet(describe, surface, signature=name, **SMALL)
    options = resolve(dict(SMALL, signature=name))
    assert d.signature.shape == (kind.length(options),)
    assert d.params["eigen_potential"] == kind.eigen_potential_of(options["potential"])
    assert set(record_keys()) <= set(d.params)
    assert all(d.params[key] is not None for key in kind.record_keys)
    parts = kind.parts(options)
    if parts is not None:                          # the named slices tile the signature
        ranges = [range(d.signature.size)[sl] for sl in parts.values()]
        assert [i for r in ranges for i in r] == list(range(d.signature.size))
    other = _quiet(describe, surface[:2] + (surface[2][::-1],), signature=name, **SMALL)
    H = np.stack([d.signature, other.signature])
    D = kind.matrix(H, bins=options["bins"])
    assert D[0, 0] == D[1, 1] == 0 and D[0, 1] == D[1, 0] > 0
    assert kind.to_many(d.signature, H, bins=options["bins"])[0] == 0
    assert kind.pair(d.signature, d.signature, bins=options["bins"]) == 0
    assert o3s.compare(d, other) == pytest.approx(kind.pair(d.signature, other.signature,
                                                            bins=options["bins"]))


@pytest.mark.parametrize("name", [n for n, k in KINDS.items() if not k.needs_eigenvectors])
def test_a_kind_that_needs_no_eigenvectors_computes_without_them(surface, name):
    from dataclasses import replace

    from o3d_schrodinger.parameters import resolve_options
    from o3d_schrodinger.pipeline import discretize, texture_potential
    from o3d_schrodinger.signature.base import SignatureContext

    options = resolve_options(signature=name, **SMALL)
    disc = _quiet(discretize, surface, options.build_options())
    tex = texture_potential(disc, options)
    d = _quiet(describe, surface, signature=name, **SMALL)
    ctx = SignatureContext(disc=disc, options=options, eigenvalues=d.eigenvalues,
                           eigenvectors=d.eigenvectors, texture=tex, samples=d.samples,
                           t=d.params["t"])
    with_vectors, _ = KINDS[name].compute(ctx)
    without, _ = KINDS[name].compute(replace(ctx, eigenvectors=None))
    np.testing.assert_array_equal(with_vectors, without)
    np.testing.assert_array_equal(with_vectors, d.signature)


# --------------------------------------------------------------------------- keys and what differs
def _another_value(p, value):
    """A valid value of option ``p`` other than ``value``."""
    if p.choices:
        return p.choices[(p.choices.index(value) + 1) % len(p.choices)]
    if isinstance(p.default, bool):
        return not value
    if p.name == "bandwidth":
        return next(r for r in BANDWIDTH_RULES if r != value)
    if p.name == "threads":
        return 1
    if isinstance(p.default, int):
        return value + 2
    if p.name == "min_component":
        return 0.2
    return value * 2.0


#: Where the options are varied: every kind with and without a texture potential, and the
#: Gaussian operator (whose bandwidth only it reads).
CONTEXTS = ([dict(signature=s, potential=pot) for s in KINDS for pot in ("none", "log-gradient")]
            + [dict(signature="spectrum", potential="log-gradient", operator="belkin")])


def _differs(a, b) -> bool:
    return a.shape != b.shape or not np.allclose(a, b, rtol=1e-8, atol=1e-12)


@pytest.mark.slow
def test_every_option_that_changes_a_signature_changes_its_cache_key(surface):
    """Loop over the options table: in every context, an option whose other value changes the
    signature (by the product's tolerance) changes the cache key and is a mismatch. Which
    options are read is the table's rule, so the contexts do not consult it."""
    changed = set()
    for context in CONTEXTS:
        base = dict(SMALL, **context)
        sets = [base] + [dict(base, **{p.name: _another_value(p, resolve(base)[p.name])})
                         for p in PARAMETERS]
        results = _quiet(describe_each, surface, sets, errors="return")
        first = results[0][0]
        assert first is not None, results.errors.get(0)
        for p, opts, (d, _) in zip(PARAMETERS, sets[1:], results[1:]):
            if d is None:                          # e.g. 'parts' with Belkin's operator
                continue
            if _differs(first.signature, d.signature):
                changed.add(p.name)
                assert params_key(opts) != params_key(base), (p.name, context)
                assert mismatches(base, opts), (p.name, context)
            if params_key(opts) != params_key(base):       # the key holds what can shape one
                assert p.signature, (p.name, context)
    # not vacuous: each option that shapes a signature did so somewhere (a one-component
    # sphere keeps its components whatever min_component and keep_largest say)
    assert changed == {p.name for p in PARAMETERS if p.signature} - {"min_component",
                                                                      "keep_largest"}, changed


# --------------------------------------------------------------------------- named slices
def _references(surface, options):
    """``{(kind, part): the values that part must hold}``, computed apart from the kind."""
    from o3d_schrodinger.signature.parts import (potential_part, shape_part, spectrum_part,
                                                 texture_parts)

    out = {}
    for name, kind in KINDS.items():
        for part in kind.made_of:     # a kind made of others: their own signatures
            out[(name, part)] = _quiet(describe, surface, **dict(options, signature=part)).signature
    d = _quiet(describe, surface, **dict(options, signature="parts"))
    K, M = o3s.laplacian(surface[0], surface[1], backend="numpy")
    mass = M.diagonal()
    p, vals, vecs, V = d.params, d.eigenvalues, d.eigenvectors, d.potential
    area, kappa = p["area"], p["diffusivity"]
    colour, survival = texture_parts(K, mass, V, d.mesh.colors, area, p["texture_length"])
    out.update({("parts", "spectrum"): spectrum_part(vals / kappa, area),
                ("parts", "shape"): shape_part(d.mesh.vertices, mass, vals / kappa, vecs, area),
                ("parts", "colour"): colour, ("parts", "survival"): survival,
                ("parts", "potential"): potential_part(vals, vecs, mass, V, area / kappa)})
    return out


def test_each_slice_of_a_signature_is_the_part_it_is_named_for(surface):
    options = dict(SMALL, potential="log-gradient")
    refs = _references(surface, options)
    named = {(name, part) for name, kind in KINDS.items()
             for part in (kind.parts(resolve(dict(options, signature=name))) or {})}
    assert named == set(refs)              # every named part of every kind is checked
    for name, kind in KINDS.items():
        parts = kind.parts(resolve(dict(options, signature=name)))
        if not parts:
            continue
        sig = _quiet(describe, surface, **dict(options, signature=name)).signature
        for part, sl in parts.items():
            np.testing.assert_allclose(sig[sl], refs[(name, part)], rtol=1e-9, atol=1e-12,
                                       err_msg=f"{name}: {part}")
