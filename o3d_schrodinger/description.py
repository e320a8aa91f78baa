"""The result of :func:`~o3d_schrodinger.describe` for one shape: :class:`Description`.

Its arrays (signature, spectrum, sources, potential, intensity, gradient), the checked input
they refer to, every parameter and derived constant (``params``) and the stage times; it
exports itself (:mod:`~o3d_schrodinger.export`: Open3D geometry, ``.npz``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from o3d_schrodinger.io.mesh import InputRecord

__all__ = ["Description", "is_description", "described"]


@dataclass
class Description:
    """Everything :func:`describe` computed for one shape.

    Attributes
    ----------
    signature : (d,) float64
        The histogram (``bins``), the spectrum signature (``k``) or both concatenated.
    eigenvalues : (k,) float64
    eigenvectors : (n, k) float64, or None
        ``M``-orthonormal; None with ``keep_eigenvectors=False``.
    samples : (samples,) int
        Farthest-point sources, indices into ``mesh``.
    potential, intensity, gradient : (n,) float64
    params : dict
        JSON-able record of every choice and derived constant.
    timings : dict
        Seconds per stage.
    mesh : InputRecord
        The checked input the indices refer to (no triangles for a point cloud).
    """

    signature: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    samples: np.ndarray
    potential: np.ndarray
    intensity: np.ndarray
    gradient: np.ndarray
    params: dict
    timings: dict = field(default_factory=dict)
    mesh: InputRecord | None = None

    def to_open3d(self, field: str = "texture", **options):
        """An Open3D mesh or point cloud coloured by ``field`` ("texture", "potential",
        "kernel", "distance", "sources"); see :func:`o3d_schrodinger.export.to_open3d`."""
        from o3d_schrodinger.export import to_open3d

        return to_open3d(self, field, **options)

    def markers(self, field: str = "kernel", **options) -> list:
        """The marker spheres of ``field`` (the source of a kernel, the signature's sources) as
        separate Open3D meshes; see :func:`o3d_schrodinger.export.marker_geometries`."""
        from o3d_schrodinger.export import marker_geometries

        return marker_geometries(self, field, **options)

    def params_json(self) -> str:
        return json.dumps(self.params, sort_keys=True)

    def save(self, path) -> None:
        """Write the ``.npz`` the CLI writes (``signature``, ``eigenvalues``, ``samples``,
        ``potential``, ``intensity``, ``params`` and more), atomically: a full disk or an
        unwritable folder raises :class:`~o3d_schrodinger.files.OutputFileError` naming the file
        and the cause, and leaves nothing under its name (:func:`o3d_schrodinger.export.save_npz`)."""
        from o3d_schrodinger.export import save_npz

        save_npz(self, path)


def is_description(x) -> bool:
    """Whether ``x`` is a description: an object with ``signature`` and a ``params`` dict (a
    :class:`~o3d_schrodinger.pipeline.Description`), or a mapping with those two keys (what
    :func:`~o3d_schrodinger.retrieval.running.collection.signature_task` returns).

    Parameters
    ----------
    x : object

    Returns
    -------
    bool
    """
    if isinstance(x, dict):
        return "signature" in x and isinstance(x.get("params"), dict)
    return hasattr(x, "signature") and isinstance(getattr(x, "params", None), dict)


def described(x):
    """``x`` with ``.signature`` and ``.params`` (a mapping becomes a namespace).

    Parameters
    ----------
    x : Description or dict

    Returns
    -------
    object
        ``x`` itself, or a namespace of the mapping's two keys.
    """
    if isinstance(x, dict) and is_description(x):
        return SimpleNamespace(signature=x["signature"], params=x["params"])
    return x
