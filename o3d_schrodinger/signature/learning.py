"""Part weights learned from labels: the task is what the user calls a class.

A kind whose distance is a weighted sum of part distances (``d = sum_p w_p D_p``, the ``parts``
kind: :meth:`~o3d_schrodinger.signature.base.Kind.part_matrices`) can take its weights from a
labelled collection instead of a preset. :func:`fit_weights` fits non-negative weights to the
labels by the soft nearest-neighbour likelihood of neighbourhood components analysis
(Goldberger et al., 2004), on the distances ``d(u) = sum_p u_p D_p`` of the weights
``u = w / s(w)``, ``s(w)`` the mean distance between two shapes of the collection (so the loss
does not change with the scale of ``w``; a ranking does not either):

``L(w) = -sum_i log sum_{j in class(i), j != i} p_ij + lambda Q |u - u0|^2 / |u0|^2``,
``p_ij = exp(-d_ij(u) / T) / sum_{k != i} exp(-d_ik(u) / T)``,

over the ``Q`` shapes whose class has another member; ``u0`` is the prior (the kind's default
task, ``category`` for ``parts``) on the same scale, ``T`` is :data:`SHARPNESS` (in mean
distances) and ``lambda`` :data:`STRENGTH`. The smooth surrogate of "the nearest other shape is
in my class" is minimised by L-BFGS-B with the bounds ``w >= 0``, from the prior and from each
of the kind's other tasks (the lowest loss wins), on precomputed part distance matrices: no
signature is recomputed, and a fit on a hundred shapes takes a fraction of a second. The
weights come back on the prior's scale (the same mean distance), so they read like a preset.
A part whose distances are all zero (the texture parts with ``potential="none"``) has no say
and keeps its prior weight. ``T`` and ``lambda`` were chosen on a grid (``T`` 0.02-0.3,
``lambda`` 0.01-0.2) over the development sets (docs/retrieval.md, "Weights learned from
labels").

:func:`loo_distance_matrix` is how an honest score is made: row ``i`` of its matrix ranks the
others for the query ``i`` with the weights fitted on every shape but ``i`` (leave-one-out),
so a query's own label never chose the weights that rank it. Scores of the weights fitted on
all labels (in-sample) are never reported as results: on a small collection they can be
perfect when the labels are noise (tests/signature/test_learned_weights.py plants one).

The fitting reads only the matrices the kind gives, whatever parts it has: a kind with other
parts fits the same way.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.optimize import minimize

from o3d_schrodinger.spectral.spectrum import blas_threads

__all__ = ["LEARN", "SHARPNESS", "STRENGTH", "fit_weights", "loo_weights",
           "loo_distance_matrix", "learnable", "learning_prior", "weighted_matrix"]

#: The ``weights`` value that asks for weights learned from labels.
LEARN = "learn"
#: ``T`` of the soft neighbour, in mean distances between two shapes of the collection.
SHARPNESS = 0.05
#: ``lambda`` of the pull toward the prior weights (per query).
STRENGTH = 0.03


def _one_blas_thread(fn):
    """Run ``fn`` with one BLAS thread: L-BFGS-B's small BLAS calls are about a hundred times
    slower when a threaded BLAS wakes its threads for each (measured on a busy 2-core
    machine: 9 ms against 0.1 ms a step)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with blas_threads(1):
            return fn(*args, **kwargs)
    return wrapper


def learnable(kind) -> bool:
    """Whether ``kind``'s distance is a weighted sum of part distances whose weights can be
    learned (:attr:`~o3d_schrodinger.signature.base.Kind.learnable`).

    Parameters
    ----------
    kind : Kind

    Returns
    -------
    bool
    """
    return bool(getattr(kind, "learnable", False))


def learning_prior(kind) -> tuple:
    """``(prior, starts)`` of a fit for ``kind``: its default task's weights (the pull) and its
    other tasks' (more starting points).

    Parameters
    ----------
    kind : Kind
        A kind with tasks.

    Returns
    -------
    prior : dict
    starts : list of dict
    """
    prior = dict(kind.tasks[kind.default_task])
    return prior, [dict(w) for t, w in kind.tasks.items() if t != kind.default_task]


def weighted_matrix(mats: dict, weights: dict) -> np.ndarray:
    """``sum_p weights[p] mats[p]`` (a part missing from ``weights`` weighs 0).

    Parameters
    ----------
    mats : dict
        ``{part: (N, M) matrix}``.
    weights : dict
        ``{part: weight}``.

    Returns
    -------
    (N, M) float64
    """
    names = list(mats)
    out = np.zeros_like(np.asarray(mats[names[0]], dtype=np.float64))
    for name in names:
        w = float(weights.get(name, 0.0))
        if w:
            out = out + w * np.asarray(mats[name], dtype=np.float64)
    return out


def _classes(labels) -> np.ndarray:
    _, lab = np.unique(np.asarray([str(x) for x in labels]), return_inverse=True)
    return lab.reshape(-1)


def _check(mats, labels, prior):
    if not isinstance(mats, dict) or not mats:
        raise ValueError("part matrices must be a non-empty dict {part: (N, N) matrix}")
    names = list(mats)
    C = np.stack([np.asarray(mats[p], dtype=np.float64) for p in names])
    N = C.shape[1]
    if C.ndim != 3 or C.shape[2] != N:
        raise ValueError(f"part matrices must be (N, N), got {C.shape[1:]}")
    if not np.all(np.isfinite(C)) or np.any(C < 0):
        raise ValueError("part matrices must hold finite distances >= 0")
    labels = list(labels)
    if len(labels) != N:
        raise ValueError(f"labels must have one entry per shape ({N}), got {len(labels)}")
    if any(x is None for x in labels):
        raise ValueError("every shape needs a class to learn weights from (a label is None)")
    unknown = sorted(set(prior) - set(names))
    if unknown:
        raise ValueError(f"prior weights of unknown part(s) {unknown}; the parts are {names}")
    w0 = np.array([float(prior.get(p, 0.0)) for p in names])
    if not np.all(np.isfinite(w0)) or np.any(w0 < 0) or not w0.any():
        raise ValueError(f"prior weights must be finite, >= 0 and not all 0, got {prior!r}")
    return names, C, _classes(labels), w0


def _queries(lab) -> np.ndarray:
    """Indices of the shapes whose class has another member (the ones with a neighbour to
    find)."""
    counts = np.bincount(lab)
    return np.flatnonzero(counts[lab] > 1)


def _objective(C, lab, w0, strength, sharpness):
    """``(f(w), grad)`` of the module's loss on the stack ``C`` ``(P, N, N)``: a function of
    ``u = w / s(w)`` only, ``s(w)`` the mean off-diagonal distance (linear in ``w``)."""
    P, N, _ = C.shape
    same = lab[:, None] == lab[None, :]
    off = ~np.eye(N, dtype=bool)
    pos = same & off
    keep = _queries(lab)
    m = C[:, off].mean(axis=1) if N > 1 else np.zeros(P)        # s(w) = m @ w
    Ck = C[:, keep, :]
    offk, posk = off[keep], pos[keep]
    s0 = float(m @ w0)
    u0 = w0 / s0 if s0 > 0 else w0
    lam = strength * max(len(keep), 1) / float(u0 @ u0)

    def f(w):
        s = float(m @ w)
        if not s > 0:   # every part at 0 distance: nothing ranks, the prior's value
            return float("inf"), np.zeros_like(w)
        u = w / s
        D = np.tensordot(u, Ck, axes=1) / sharpness                # (Q, N)
        D = np.where(offk, D, np.inf)
        E = np.exp(-(D - D.min(axis=1, keepdims=True)))           # 0 on the diagonal
        Z = E.sum(axis=1, keepdims=True)
        Ep = np.where(posk, E, 0.0)
        Zp = Ep.sum(axis=1, keepdims=True)
        r = u - u0
        loss = float(np.sum(np.log(Z) - np.log(Zp))) + lam * float(r @ r)
        g = np.tensordot(Ck, (Ep / Zp - E / Z) / sharpness, axes=([1, 2], [0, 1])) + 2 * lam * r
        return loss, (g - m * float(u @ g)) / s                   # through u = w / s(w)

    return f, m


@_one_blas_thread
def fit_weights(mats: dict, labels, prior: dict, *, starts=(), strength: float = STRENGTH,
                sharpness: float = SHARPNESS) -> dict:
    """Non-negative part weights fitted to ``labels`` (module docstring).

    Parameters
    ----------
    mats : dict
        ``{part: (N, N) distances}`` with ``d = sum_p w_p mats[p]``
        (:meth:`~o3d_schrodinger.signature.base.Kind.part_matrices`).
    labels : sequence of N hashable
        The class of each shape.
    prior : dict
        ``{part: weight}`` the fit starts from and is pulled toward (missing parts: 0).
    starts : sequence of dict
        Other weights to start from as well (the kind's other tasks); the fit of the lowest
        loss wins.
    strength : float
        ``lambda``, the pull toward ``prior`` (``>= 0``).
    sharpness : float
        ``T`` over the prior's median distance (``> 0``).

    Returns
    -------
    dict
        ``{part: weight >= 0}`` for every part of ``mats``, in their order.

    Raises
    ------
    ValueError
        Bad matrices, labels or prior; or no class with two members (nothing to learn from).
    """
    names, C, lab, w0 = _check(mats, labels, prior)
    if not strength >= 0 or not sharpness > 0:
        raise ValueError(f"strength must be >= 0 and sharpness > 0, got {strength}, {sharpness}")
    if _queries(lab).size == 0:
        raise ValueError("no class has two members: there is nothing to learn the weights from "
                         "(label at least two shapes of one class)")
    w = _fit(C, lab, w0, _starts(names, starts), strength, sharpness)
    return {p: float(v) for p, v in zip(names, w)}


def _starts(names, starts) -> list:
    out = []
    for w in starts:
        v = np.array([float(w.get(p, 0.0)) for p in names])
        if np.all(np.isfinite(v)) and np.all(v >= 0) and v.any():
            out.append(v)
    return out


def _fit(C, lab, w0, starts, strength, sharpness) -> np.ndarray:
    if _queries(lab).size == 0:   # a fold with no class of two: the prior
        return w0.copy()
    f, m = _objective(C, lab, w0, strength, sharpness)
    if not float(m @ w0) > 0:  # the prior's parts are all 0 distance apart
        return w0.copy()
    best, best_w = np.inf, w0.copy()
    for x0 in [w0, *starts]:
        if not float(m @ x0) > 0:
            continue
        res = minimize(f, x0.copy(), jac=True, method="L-BFGS-B",
                       bounds=[(0.0, None)] * w0.size, options={"maxiter": 200})
        w = np.asarray(res.x, dtype=np.float64)  # within the bounds: >= 0
        s = float(m @ w)
        if np.all(np.isfinite(w)) and s > 0 and float(res.fun) < best:
            best, best_w = float(res.fun), w * (float(m @ w0) / s)  # in the prior's units
    return best_w


@_one_blas_thread
def loo_weights(mats: dict, labels, prior: dict, **kw) -> list:
    """The weights of each leave-one-out fold: entry ``i`` fitted on every shape but ``i``.

    Parameters
    ----------
    mats, labels, prior, **kw
        As for :func:`fit_weights`.

    Returns
    -------
    list of dict
        ``N`` weight dicts.
    """
    names, C, lab, w0 = _check(mats, labels, prior)
    strength = kw.get("strength", STRENGTH)
    sharpness = kw.get("sharpness", SHARPNESS)
    starts = _starts(names, kw.get("starts", ()))
    N = lab.size
    out = []
    for i in range(N):
        rest = np.flatnonzero(np.arange(N) != i)
        w = _fit(C[:, rest][:, :, rest], lab[rest], w0, starts, strength, sharpness)
        out.append({p: float(v) for p, v in zip(names, w)})
    return out


def loo_distance_matrix(mats: dict, labels, prior: dict, **kw) -> tuple:
    """The distances an honest score reads: row ``i`` ranks the others for the query ``i`` by
    the weights fitted without ``i`` (:func:`loo_weights`).

    Parameters
    ----------
    mats, labels, prior, **kw
        As for :func:`fit_weights`.

    Returns
    -------
    D : (N, N) float64
        Zero diagonal; not symmetric (each row has its own weights).
    folds : list of dict
        The weights of each row.
    """
    folds = loo_weights(mats, labels, prior, **kw)
    names = list(mats)
    N = len(folds)
    D = np.empty((N, N))
    for i, w in enumerate(folds):
        D[i] = sum(w[p] * np.asarray(mats[p], dtype=np.float64)[i] for p in names)
    np.fill_diagonal(D, 0.0)
    return D, folds
