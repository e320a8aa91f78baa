"""The option strings of the public API as :data:`typing.Literal` types, defined once.

A type checker then refuses ``describe(m, potential="log_gradient")`` before it runs, and an
editor completes the names. Each type spells out the names of one table (the table is what the
code reads; tests/test_typing.py holds every type here equal to its table, so they cannot
drift):

=====================  ====================================================================
type                   table
=====================  ====================================================================
:data:`PotentialName`  :data:`~o3d_schrodinger.discretization.potentials.POTENTIALS`
:data:`OperatorName`   :data:`~o3d_schrodinger.discretization.operators.OPERATORS`
:data:`SignatureName`  :data:`~o3d_schrodinger.signature.kinds.SIGNATURES`
:data:`BackendName`    :data:`~o3d_schrodinger.discretization.opencl.BACKENDS`
:data:`HistogramRule`  :data:`~o3d_schrodinger.signature.histogram.HISTOGRAM_RULES`
:data:`BandwidthRule`  :data:`~o3d_schrodinger.discretization.belkin.BANDWIDTH_RULES`
:data:`WeightsTask`    :data:`~o3d_schrodinger.signature.parts.WEIGHTS`
:data:`EmdMethod`      :data:`~o3d_schrodinger.retrieval.measuring.metrics.EMD_METHODS`
:data:`Field`          :data:`~o3d_schrodinger.export.FIELDS`
:data:`Markers`        :data:`~o3d_schrodinger.export.MARKERS`
:data:`SolverMethod`   :data:`~o3d_schrodinger.spectral.spectrum.METHODS`
:data:`FactorName`     :data:`~o3d_schrodinger.spectral.factorization.FACTORS`
:data:`SamplingMethod` :data:`~o3d_schrodinger.io.sampling.SAMPLING_METHODS`
:data:`ExecutorMode`   :data:`~o3d_schrodinger.retrieval.running.executor.MODES`
:data:`Errors`         :data:`~o3d_schrodinger.pipeline.ERRORS`
=====================  ====================================================================

This module imports nothing of the package, so that every layer can use it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal, TypeAlias

if TYPE_CHECKING:
    from scipy.sparse._base import _spbase

__all__ = ["PotentialName", "OperatorName", "SignatureName", "BackendName", "HistogramRule",
           "BandwidthRule", "Bandwidth", "WeightsTask", "Weights", "Threads", "EmdMethod",
           "Field", "Markers", "SolverMethod", "FactorName", "SamplingMethod", "ExecutorMode",
           "Errors", "SparseMatrix"]

#: The texture potential ``V`` (``describe(potential=...)``).
PotentialName: TypeAlias = Literal["none", "log-gradient", "gradient", "intensity", "log-intensity"]
#: The surface Laplacian (``operator=``).
OperatorName: TypeAlias = Literal["cotangent", "belkin"]
#: The signature kind (``signature=``).
SignatureName: TypeAlias = Literal["histogram", "spectrum", "both", "parts", "local"]
#: The implementation of the operator and gradient stages (``backend=``).
BackendName: TypeAlias = Literal["auto", "opencl", "numpy"]
#: The binning rule of the distance histogram (``histogram=``).
HistogramRule: TypeAlias = Literal["rms", "max"]
#: A named rule for the Gaussian bandwidth of the Belkin operator.
BandwidthRule: TypeAlias = Literal["robust", "paper"]
#: ``bandwidth=``: a rule, or the squared length itself.
Bandwidth: TypeAlias = BandwidthRule | float
#: A task whose part weights a ``parts`` distance uses (``weights=``).
WeightsTask: TypeAlias = Literal["category", "articulated", "texture"]
#: ``weights=``: a task, ``{part: weight}``, or None for the default task.
Weights: TypeAlias = WeightsTask | dict[str, float] | None
#: ``threads=``: ``"auto"``, a count, or None (the libraries' own choice).
Threads: TypeAlias = int | Literal["auto"] | None
#: How histogram signatures' EMD is computed (``method=``).
EmdMethod: TypeAlias = Literal["closed-form", "pyemd"]
#: The per-vertex field a description is coloured by (``to_open3d(field=...)``).
Field: TypeAlias = Literal["texture", "potential", "kernel", "distance", "sources"]
#: Which marker spheres ``to_open3d`` adds.
Markers: TypeAlias = Literal["auto", "none", "source", "samples"]
#: The eigen-solver (``eigenpairs(method=...)``).
SolverMethod: TypeAlias = Literal["auto", "block", "scipy", "dense"]
#: The sparse factorisation of the eigen-solver's shift-invert (``factor=``).
FactorName: TypeAlias = Literal["auto", "cholmod", "cholespy", "qdldl", "cvxopt", "superlu"]
#: How points are drawn on a mesh (``sample_points(method=...)``).
SamplingMethod: TypeAlias = Literal["uniform", "poisson"]
#: Where the signatures of many files are computed (``executor=``).
ExecutorMode: TypeAlias = Literal["serial", "processes", "dask-local", "dask"]
#: What ``describe_each`` does with a set that fails (``errors=``).
Errors: TypeAlias = Literal["raise", "return"]

#: Any SciPy sparse matrix or array (``csr_matrix``, ``csc_array``, ...): their common base
#: class, which SciPy does not name in public (``scipy.sparse.spmatrix`` is a mixin there).
SparseMatrix: TypeAlias = "_spbase"
