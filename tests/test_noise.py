"""Colour noise: the paper's first-derivative potential is less sensitive than a second-derivative one."""

import numpy as np
import pytest

from o3d_schrodinger import describe
from o3d_schrodinger.discretization.operators import (bandwidth, diffusivity, edge_lengths,
                                                      laplacian, vertex_gradient_norm)

from conftest import icosphere


def striped_sphere(seed=0, sharp=True):
    rng = np.random.default_rng(seed)
    v, f = icosphere(4)
    v = v * (1 + 0.02 * rng.standard_normal((len(v), 1)))
    z = v[:, 2] / np.abs(v[:, 2]).max()
    wave = np.sin(np.pi * 2.5 * z)                     # stripes ~8 edges wide
    intensity = 0.5 + 0.4 * (np.sign(wave) if sharp else wave)
    return v, f, intensity


def relative_change(clean, noisy):
    return np.linalg.norm(noisy - clean) / np.linalg.norm(clean)


def test_gradient_potential_beats_second_derivative_under_noise():
    """Noise of one edge's scale grows like sigma / h in a first derivative and sigma / h^2 in a
    second: on a smoothly varying texture the paper's potential keeps far more of its signal."""
    v, f, clean = striped_sphere(sharp=False)
    rng = np.random.default_rng(1)
    noisy = np.clip(clean + rng.normal(0, 0.08, clean.size), 0, 1)
    h = float(np.median(edge_lengths(v, f)))
    L = laplacian(v, f, bandwidth(v, f), backend="numpy")
    kappa = diffusivity(L, v)

    def first(i):   # the paper's potential: log(1 + beta |grad I|), beta = h
        return np.log1p(h * vertex_gradient_norm(v, f, i, backend="numpy"))

    def second(i):  # a second-derivative potential: log(1 + h^2 |Laplace-Beltrami I|)
        return np.log1p(h * h * np.abs(L @ i) / kappa)

    e1, e2 = relative_change(first(clean), first(noisy)), relative_change(second(clean), second(noisy))
    assert e1 < 0.5 * e2, (e1, e2)


def test_default_smoothing_reduces_the_potentials_noise():
    v, f, clean = striped_sphere(2)
    rng = np.random.default_rng(3)
    colors = np.repeat(clean[:, None], 3, axis=1)
    noisy = np.clip(colors + rng.normal(0, 0.08, colors.shape), 0, 1)
    kw = dict(k=10, samples=5, backend="numpy")
    errors = {}
    for smoothing in (0.0, None):
        opts = dict(kw) if smoothing is None else dict(kw, smoothing=smoothing)
        a = describe((v, f, colors), **opts).potential
        b = describe((v, f, noisy), **opts).potential
        errors[smoothing] = relative_change(a, b)
    assert errors[None] < 0.75 * errors[0.0], errors


@pytest.mark.slow
def test_noisy_embedded_retrieval_stays_at_least_as_good_as_heat_diffusion():
    """Issue contract: sigma = 0.08 colour noise on the embedded set, the same defaults as for
    clean data, and the texture potential still retrieves at least as well as V = 0."""
    from o3d_schrodinger.retrieval.measuring.datasets import embedded_dataset
    from o3d_schrodinger.retrieval.measuring.metrics import retrieval_metrics, signature_distance_matrix

    shapes = embedded_dataset()
    labels = [s.label for s in shapes]
    rng = np.random.default_rng(8)

    def scores(potential, noisy):
        descs = []
        for s in shapes:
            c = np.clip(s.colors + rng.normal(0, 0.08, s.colors.shape), 0, 1) if noisy else s.colors
            descs.append(describe((s.vertices, s.triangles, c), potential=potential))
        # the distance of the signatures' own kind (Euclidean for the default spectra)
        return retrieval_metrics(signature_distance_matrix(descs), labels)

    heat = scores("none", noisy=False)          # V = 0 ignores the colours
    texture = scores("log-gradient", noisy=True)
    assert texture["nearest_correct"] >= heat["nearest_correct"]
    assert texture["second_nearest_correct"] >= heat["second_nearest_correct"]
    assert texture["map"] >= heat["map"]
