"""input -> discretisation -> intensity -> potential -> spectrum -> distances -> signature.

:func:`describe` is the one entry point, for meshes and point clouds alike: it checks the
options (:func:`resolve_options`), builds the input's
:class:`~o3d_schrodinger.discretization.base.Discretization` (:func:`discretize`: a triangle mesh by
:func:`~o3d_schrodinger.discretization.triangle_mesh.mesh_discretization`, a point cloud by
:func:`~o3d_schrodinger.discretization.pointcloud.point_discretization`) and runs the stages every
discretisation shares (:func:`describe_discretization`): the intensity, denoised by a short heat
diffusion, its gradient, the potential, the eigenpairs, the diffusion distances and the
signature, with one ``params`` record.

Defaults, chosen once for every data set and invariant to uniform scaling
-------------------------------------------------------------------------
All free constants of the method are fixed *dimensionless* numbers times a unit the surface
itself provides, so scaling a mesh (say by 1000), remeshing it or sampling it as a point cloud
changes no signature beyond discretisation error:

* the eigenvalue unit ``lambda_u = kappa / area``. For the cotangent operator ``kappa = 1``
  exactly (the eigenvalues are in 1 / length^2) and ``lambda_j / lambda_u = lambda_j area``
  follows Weyl's law ``~ 4 pi j`` (on the unit sphere exactly ``4 pi l(l+1)``); for Belkin's
  operator ``kappa`` is its measured diffusivity (:func:`~o3d_schrodinger.discretization.operators.diffusivity`);
* time ``t = T0 / lambda_u`` with ``T0 = 0.01``: the expansion with k = 100 terms has converged
  (``lambda_100`` is about 1250 units, so the last mode's weight ``exp(-2 lambda_100 t)`` is
  about ``e^-25``) while the first modes keep weights above 0.6;
* ``alpha = ALPHA0 * lambda_u`` with ``ALPHA0 = 1 / T0 = 100``: over the time ``t`` a walk that
  stays where ``log(1 + beta |grad I|) = 1`` is attenuated by ``exp(-V t) = e^-1``. The texture
  then reshapes the diffusion without drowning the geometry (a stronger potential lets a fresh
  paint instance of one pattern kind move a signature more than a change of class does: the
  fair benchmarks, docs/benchmarks.md);
* ``beta = BETA0 * ell`` with ``BETA0 = 1`` and ``ell`` the texture length
  (:func:`~o3d_schrodinger.spectral.smoothing.texture_length`, ``max(0.05 sqrt(area), median edge)``):
  ``beta |grad I|`` is the intensity change over ``ell``, whatever the resolution;
* smoothing ``SMOOTHING0 = 2``: before its gradient the intensity is diffused over ``2 ell``
  (``0.1 sqrt(area)``), a length every mesh of 2k vertices or more resolves, so a mesh, its
  decimation and a point cloud drawn from it read the same texture.

``ALPHA0``, ``TEXTURE_SCALE`` and ``SMOOTHING0`` were chosen on the procedural fair benchmarks
(fresh pattern instances and pattern twins, TOSCA at 5k vertices: ``alpha0`` in
{30, 100, 300, 1000}, texture length and smoothing in {(0.025, 0.5), (0.05, 2)}); one set of
values serves every data set.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import warnings
from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp

from o3d_schrodinger import parameters as _parameters
from o3d_schrodinger.parameters import Options, resolve_options
from o3d_schrodinger.spectral.diffusion import farthest_point_sampling
from o3d_schrodinger.discretization.base import BuildOptions, Discretizable, Discretization
from o3d_schrodinger.discretization.potentials import TextureState, potential_entry
from o3d_schrodinger.errors import (DisconnectedOperatorWarning, InvalidMeshError,
                                    InvalidTextureError, user_stacklevel)
from o3d_schrodinger.io.cloud import Points
from o3d_schrodinger.description import Description
from o3d_schrodinger.io.read import read_input
from o3d_schrodinger.discretization.operators import potential as potential_of
from o3d_schrodinger.discretization.pointcloud import cloud_options, point_discretization
from o3d_schrodinger.signature.base import SignatureContext
from o3d_schrodinger.signature.kinds import kind_of, record_keys
from o3d_schrodinger.spectral.smoothing import (heat_smooth, smoothing_time,
                                                      texture_length)
from o3d_schrodinger import memory, progress
from o3d_schrodinger import progress as _progress  # describe's keyword ``progress`` hides the name
from o3d_schrodinger.spectral.factorization import factor_choice
from o3d_schrodinger.spectral.factor_cache import FactorCache
from o3d_schrodinger.spectral.spectrum import eigenpairs
from o3d_schrodinger.timing import StageClock
from o3d_schrodinger.types import (Bandwidth, BackendName, Errors, HistogramRule, OperatorName,
                                   PotentialName, SignatureName, Threads)
from o3d_schrodinger.discretization.triangle_mesh import given_mesh_operator, mesh_discretization
from o3d_schrodinger.discretization.mass import mass_matrix
from o3d_schrodinger.errors import InputWarning
from o3d_schrodinger.io.checks import validate_arrays
from o3d_schrodinger.io.cloud import is_point_cloud
from o3d_schrodinger.io.mesh import (MIN_COMPONENT, SCALE_LIMITS, InputRecord,
                                     count_duplicate_points, given_arrays)

__all__ = ["describe", "describe_each", "Described", "DescribedList", "NOT_OPTIONS",
           "describe_points", "describe_discretization",
           "discretize", "Description", "DEFAULTS", "Options", "resolve_options", "laplacian",
           "schrodinger_operator", "texture_potential", "TextureState"]

log = logging.getLogger(__name__)

#: Dimensionless defaults (module docstring): time, potential strength, gradient scale, and the
#: smoothing, in squared texture lengths. They live in :mod:`~o3d_schrodinger.parameters`, the
#: one definition of describe's options.
T0, ALPHA0, BETA0, SMOOTHING0 = _parameters.T0, _parameters.ALPHA0, _parameters.BETA0, _parameters.SMOOTHING0
#: Eigenvalues (above the smallest) below this many units count as "near zero".
NEAR_ZERO = 1e-2

#: ``{option: default}`` of :func:`describe`: :data:`o3d_schrodinger.parameters.DEFAULTS`
#: itself (read-only).
DEFAULTS = _parameters.DEFAULTS
_D = DEFAULTS


#: ``params["intensity_rule"]``: how colours become the intensity (:mod:`~o3d_schrodinger.io.mesh`).
INTENSITY_RULE = "BT.601 luma 0.299 r + 0.587 g + 0.114 b"


def describe(mesh: Any, *, potential: PotentialName = _D["potential"], k: int = _D["k"],
             samples: int = _D["samples"], bins: int = _D["bins"],
             backend: BackendName = _D["backend"], operator: OperatorName = _D["operator"],
             signature: SignatureName = _D["signature"], bandwidth: Bandwidth = _D["bandwidth"],
             t0: float = _D["t0"], alpha0: float = _D["alpha0"], beta0: float = _D["beta0"],
             histogram: HistogramRule = _D["histogram"],
             histogram_upper: float = _D["histogram_upper"],
             keep_largest: bool = _D["keep_largest"], min_component: float = _D["min_component"],
             threads: Threads = _D["threads"],
             keep_eigenvectors: bool = _D["keep_eigenvectors"], smoothing: float = _D["smoothing"],
             texture_scale: float = _D["texture_scale"],
             progress: bool | None = None) -> Description:
    """Schrodinger diffusion signature of a textured mesh or a coloured point cloud.

    Parameters
    ----------
    mesh : open3d.geometry.TriangleMesh or PointCloud (legacy or tensor API), path, tuple, InputRecord, Points, Discretizable or Discretization
        A triangle mesh (object, file, ``(vertices, triangles[, colors])`` or
        :class:`~o3d_schrodinger.io.record.InputRecord`), a point cloud (object, a file that holds
        points and no faces, or :class:`~o3d_schrodinger.io.cloud.Points` to choose its
        neighbour count), any other input with a ``discretize(options, clock)`` method, or a
        ready :class:`~o3d_schrodinger.discretization.base.Discretization` (used as it is: its
        operator, bandwidth and repairs are its own). Vertex colours in ``[0, 1]`` are needed
        for every potential except ``"none"``.
    potential : {"none", "log-gradient", "gradient", "intensity", "log-intensity"}
    k : int
        Number of eigenpairs (the mesh needs ``k + 2`` vertices).
    samples : int
        Farthest-point sources whose distance maps make the histogram.
    bins : int
    backend : {"auto", "opencl", "numpy"}
        Implementation of the operator and gradient stages.
    operator : {"cotangent", "belkin"}
        ``"cotangent"`` (default): cotangent stiffness with lumped mass, the generalised problem
        ``(K + M diag(V)) phi = lambda M phi``. ``"belkin"``: the paper's Gaussian one-ring
        operator (standard problem), to reproduce it; see :mod:`~o3d_schrodinger.discretization.operators`.
    signature : {"spectrum", "histogram", "both", "parts"}
        ``"spectrum"`` (default): the area-normalised, reweighted eigenvalues of the
        Schrodinger operator (:func:`~o3d_schrodinger.signature.spectrum.spectrum_signature`), compared
        by Euclidean distance; ``"histogram"``: the paper's histogram of diffusion distances,
        compared by EMD; ``"both"``: the two concatenated (histogram first). The spectrum
        retrieved at least as well as the histogram on every fair benchmark (README).
        ``"parts"``: geometry and texture kept apart (:mod:`~o3d_schrodinger.signature.parts`:
        the spectrum and the coordinates' moments without potential, the colours and the
        survival diffused by the Schrodinger resolvent, the potential's shift of the spectrum),
        compared by a distance weighted per task (:mod:`~o3d_schrodinger.signature.kinds`);
        the best on real scans (README). Its ``eigenvalues`` and ``eigenvectors`` are those of
        the operator without potential.
    bandwidth : {"robust", "paper"} or float
        Gaussian bandwidth of ``operator="belkin"``, see
        :func:`~o3d_schrodinger.discretization.belkin.gaussian_bandwidth`; ignored by the cotangent
        operator.
    t0, alpha0, beta0 : float
        Dimensionless time (of the distances, in ``1 / lambda_u``), potential strength (in
        ``lambda_u``) and gradient scale (in texture lengths); see the module docstring. None
        means the default.
    histogram : {"rms", "max"}
        Binning rule, see :mod:`~o3d_schrodinger.signature.histogram`.
    histogram_upper : float
        The histogram covers ``[0, histogram_upper]`` in units of its scale.
    keep_largest : bool
        Keep only the largest connected component.
    min_component : float
        Drop connected components smaller than this fraction of the total area (floating
        fragments of a scan), with one repair warning; 0 keeps every component.
    threads : "auto", int or None
        Threads of the eigen-solve only (never set process-wide): the block solver's own threads
        for its basis products, with BLAS at one thread around it (see
        :func:`~o3d_schrodinger.spectral.spectrum.eigenpairs`); the eigenpairs are the same bit
        for bit for any count. ``"auto"`` is ``O3DS_THREADS`` when set, else the CPUs this
        process may use, at most :data:`~o3d_schrodinger.spectral.spectrum.AUTO_THREADS_MAX`
        (our worker pools give each task its share, and a child process of ``multiprocessing``
        takes 1); None leaves BLAS as it is. Recorded in ``params["threads"]``.
    keep_eigenvectors : bool
        Keep ``Description.eigenvectors`` (``(n, k)``). False saves memory: with the default
        ``spectrum`` signature the eigen-solve then computes the eigenvalues only, from 1M
        vertices in a Krylov window of 64 vectors and float32 copies of the converged ones
        (what the CLI's ``describe`` does; 6.4 against 9.6 GiB at 2.1M vertices, see
        ``docs/benchmarks.md``).
    smoothing : float
        Dimensionless heat-diffusion time, in squared texture lengths, that denoises the
        intensity before its gradient, see :mod:`~o3d_schrodinger.spectral.smoothing`; 0 turns it off.
    texture_scale : float
        The texture length ``ell = max(texture_scale * sqrt(area), median edge)`` over which
        colours are smoothed and with which ``beta = beta0 * ell``
        (:func:`~o3d_schrodinger.spectral.smoothing.texture_length`); 0 gives the median edge.
    progress : bool, optional
        True: report the long stages on stderr as the command line does (each stage's time
        when it took :data:`~o3d_schrodinger.progress.MIN_SECONDS` or more, the eigen-solve's
        pairs converged with an ETA: :mod:`~o3d_schrodinger.progress`); False: silent; None
        (default): silent unless inside ``with o3d_schrodinger.progress.reporting():``. Changes
        no result and is not an option of the signature.

    Returns
    -------
    Description
        For ``n`` kept vertices: ``signature`` ``(d,)``, ``eigenvalues`` ``(k,)``,
        ``eigenvectors`` ``(n, k)`` (or None), ``samples`` ``(samples,)``, ``potential``,
        ``intensity`` and ``gradient`` ``(n,)``, ``params``, ``timings`` and ``mesh``.

    Notes
    -----
    The options, their defaults, units and checks are defined once in
    :mod:`o3d_schrodinger.parameters`; every option is checked before any work, used or not
    (:func:`resolve_options`), and ``params["options"]`` records them. The input becomes a
    :class:`~o3d_schrodinger.discretization.base.Discretization` (:func:`discretize`) and
    :func:`describe_discretization` runs the stages after the operator.
    """
    options = resolve_options(
        potential=potential, k=k, samples=samples, bins=bins, backend=backend, operator=operator,
        signature=signature, bandwidth=bandwidth, t0=t0, alpha0=alpha0, beta0=beta0,
        histogram=histogram, histogram_upper=histogram_upper, keep_largest=keep_largest,
        min_component=min_component, threads=threads, keep_eigenvectors=keep_eigenvectors,
        smoothing=smoothing, texture_scale=texture_scale)
    with _reporting(progress):
        clock = StageClock()
        with _progress.stage("mesh", "reading and checking the input"):
            disc = discretize(mesh, options.build_options(), clock=clock)
        if isinstance(mesh, Discretization):  # the caller's: its tables stay
            return describe_discretization(disc, options, clock=clock)
        with FactorCache() as own:
            return _stages(disc, options, clock, own, release=True)


def _reporting(on: bool | None) -> contextlib.AbstractContextManager:
    """``progress.reporting(on)``, or no change for None (the caller's setting holds)."""
    if on is None:
        return contextlib.nullcontext()
    if not isinstance(on, bool):
        raise TypeError(f"progress must be True, False or None, got {type(on).__name__}")
    return _progress.reporting(on)


#: Keywords of :func:`describe` that are not options of the signature (how it reports, not what
#: it computes): not in :data:`DEFAULTS`, ``params`` or any key.
NOT_OPTIONS = ("progress",)
#: What :func:`describe_each` does with an option set that fails: raise, or return the error.
ERRORS = ("raise", "return")


class Described(NamedTuple):
    """One option set's outcome in :func:`describe_each`: ``(description, warnings)``.

    Attributes
    ----------
    description : Description or None
        None only for a set that failed with ``errors="return"`` (its error is in
        :attr:`DescribedList.errors`).
    warnings : list of warnings.WarningMessage
        The warnings of this set, those of the shared stages included.
    """

    description: Description | None
    warnings: list


class DescribedList(list):
    """What :func:`describe_each` returns: a list of :class:`Described` pairs, one per option
    set in order, with the errors of the sets that failed (``errors="return"``).

    Attributes
    ----------
    errors : dict of int to Exception
        ``{index of the option set: its error}``; empty with ``errors="raise"``.
    """

    def __init__(self, items: Iterable[Described] = (), errors: dict | None = None):
        super().__init__(items)
        self.errors: dict[int, Exception] = dict(errors or {})

    @property
    def descriptions(self) -> list[Description | None]:
        """The descriptions alone, in order (None where a set failed)."""
        return [d.description for d in self]


def describe_each(mesh: Any, option_sets: Sequence[dict], *, errors: Errors = "raise",
                  progress: bool | None = None) -> DescribedList:
    """``describe(mesh, **options)`` for each dict of ``option_sets``, with the input read,
    checked and discretised once for every set that builds it alike.

    Sets that differ only in the stages after the operator (``potential``, ``t0``, ``alpha0``,
    ``beta0``, ``smoothing``, ``signature``, ...) share one
    :class:`~o3d_schrodinger.discretization.base.Discretization`. Each description equals
    ``describe(mesh, **options)`` bit for bit. Two sets on one pattern also share the
    factorisation's ordering: the eigen-solve of the first hands its ordering to the next
    through one :class:`~o3d_schrodinger.spectral.factor_cache.FactorCache`, dropped when this
    returns.

    Parameters
    ----------
    mesh
        Any input of :func:`describe`.
    option_sets : sequence of dict
        :func:`describe` keywords, one dict per description.
    errors : {"raise", "return"}
        ``"raise"`` (default): the first set that fails raises its error (with a note naming the
        set), so every pair returned holds a description. ``"return"``: a set that fails costs
        no other set; its pair holds None and its error is in the result's ``errors``
        (``{set index: exception}``), a texture potential on an input without colours, say.
    progress : bool, optional
        As for :func:`describe`.

    Returns
    -------
    DescribedList
        A list of :class:`Described` ``(description, warnings)`` pairs, in the order of
        ``option_sets`` (so ``(plain, _), (textured, _) = describe_each(mesh, [a, b])``), with
        ``.errors`` and ``.descriptions``. The ``timings`` of a description hold the shared
        stages (``mesh``, ``topology``, ``operator``) only for the first set that built them.

    Raises
    ------
    Exception
        With ``errors="raise"``: the error of the first set that fails, as :func:`describe`
        raises it.

    Warnings
    --------
    Every warning is issued as :func:`describe` issues it, attributed to the caller's line:
    those of a shared stage (a repair of the input, say) once, not once per set. Each pair's
    ``warnings`` also lists the warnings of its set, those of the shared stages included.
    """
    if errors not in ERRORS:
        raise ValueError(f"errors must be 'raise' or 'return', got {errors!r}")
    defaults = DEFAULTS
    built: dict = {}  # build options -> (discretisation or error, its warnings)
    out = DescribedList()
    shown: set[tuple] = set()  # the warnings already issued (a shared stage's are issued once)
    level = user_stacklevel()
    with _reporting(progress), FactorCache() as factors:  # nothing outlives the call
        for i, opts in enumerate(option_sets):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    unknown = sorted(set(opts) - set(defaults))
                    if unknown:
                        raise TypeError(f"describe() got unexpected keyword argument(s) {unknown}")
                    options = resolve_options(**{**defaults, **opts})
                    key = dataclasses.replace(options.build_options(), need_colors=False)
                    clock = StageClock()
                    if key not in built:
                        disc: Discretization | Exception
                        with warnings.catch_warnings(record=True) as shared:
                            warnings.simplefilter("always")
                            try:
                                disc = discretize(mesh, key, clock=clock)
                            except Exception as exc:  # noqa: BLE001 - this set's error
                                disc = exc
                        built[key] = (disc, list(shared))
                    disc, shared = built[key]
                    for w in shared:  # this set's record gets them too, in the order they came
                        caught.append(w)
                    if isinstance(disc, Exception):
                        raise disc
                    result, error = describe_discretization(disc, options, clock=clock,
                                                            factors=factors), None
                except Exception as exc:  # noqa: BLE001 - one set's error
                    result, error = None, exc
            record = list(caught)
            for w in record:  # issued here, at the caller's line, each once
                tag = (id(w.message), w.category, str(w.message))
                if tag not in shown:
                    shown.add(tag)
                    warnings.warn(w.message, w.category, stacklevel=level)
            if error is not None:
                if errors == "raise":
                    error.add_note(f"(describe_each: option set {i}, {opts!r})")
                    raise error
                out.errors[i] = error
            out.append(Described(result, record))
    return out


def describe_points(cloud, *, neighbors: int | None = None, **options) -> Description:
    """:func:`describe` of a point cloud with ``neighbors`` (``K``) neighbours.

    Parameters
    ----------
    cloud : open3d.geometry.PointCloud, open3d.t.geometry.PointCloud, path or (points[, colors])
        ``points`` ``(n, 3)``, ``colors`` ``(n, 3)`` in ``[0, 1]``.
    neighbors : int, optional
        Default :data:`~o3d_schrodinger.discretization.pointcloud.NEIGHBORS` for the cotangent operator,
        :data:`~o3d_schrodinger.discretization.pointcloud.BELKIN_NEIGHBORS` for Belkin's.
    **options
        Those of :func:`describe`.

    Returns
    -------
    Description
        Its ``mesh`` has no triangles.
    """
    return describe(Points(cloud, neighbors=neighbors), **options)


def discretize(obj, options: BuildOptions | None = None, *, clock=None) -> Discretization:
    """The :class:`~o3d_schrodinger.discretization.base.Discretization` of an input of :func:`describe`.

    The input is read, checked and repaired once, at the door
    (:func:`~o3d_schrodinger.io.read.read_input`: one
    :class:`~o3d_schrodinger.io.record.InputRecord` record), and the record goes to the builder of
    its kind: :func:`~o3d_schrodinger.discretization.triangle_mesh.mesh_discretization` or
    :func:`~o3d_schrodinger.discretization.pointcloud.point_discretization`.

    Parameters
    ----------
    obj
        A :class:`~o3d_schrodinger.discretization.base.Discretization` (returned as it is), an input
        with a ``discretize(options, clock)`` method
        (:class:`~o3d_schrodinger.discretization.base.Discretizable`), a
        :class:`~o3d_schrodinger.io.cloud.Points`, or anything
        :func:`~o3d_schrodinger.io.read.read_input` takes (a mesh or a point cloud).
    options : BuildOptions, optional
    clock : StageClock, optional
        Lapped ``"mesh"`` after the door, then by the builder.

    Returns
    -------
    Discretization
    """
    options = BuildOptions() if options is None else options
    if isinstance(obj, Discretization):
        return obj
    if isinstance(obj, Discretizable):
        return obj.discretize(options, clock)
    source, neighbors, normals, kind = obj, None, "auto", None
    if isinstance(obj, Points):
        source, neighbors, normals, kind = obj.cloud, obj.neighbors, obj.normals, "cloud"
    neighbors, normals = cloud_options(options.operator, neighbors, normals)
    record = read_input(source, neighbors=neighbors, kind=kind, **options.reading())
    if clock is not None:
        clock.lap("mesh")
    if record.kind == "cloud":
        return point_discretization(record, neighbors=neighbors, normals=normals, clock=clock,
                                    min_vertices=options.min_vertices,
                                    keep_largest=options.keep_largest,
                                    min_component=options.min_component, **options.building())
    return mesh_discretization(record, min_component=options.min_component, clock=clock,
                               **options.building())


def texture_potential(disc: Discretization, options: Options, *, lap=None,
                      factors: FactorCache | None = None) -> TextureState:
    """The gradient stage and the potential of :func:`describe`: the intensity, smoothed by one
    implicit heat step over ``smoothing`` squared texture lengths, its gradient norm (for a
    potential that reads it, :attr:`~o3d_schrodinger.discretization.potentials.Potential.reads`),
    and ``V`` with ``alpha = alpha0 kappa / area`` and ``beta = beta0 ell``.

    Parameters
    ----------
    disc : Discretization
    options : Options
    lap : callable, optional
        ``lap("gradient")`` is called when the gradient stage ends (a :class:`StageClock`'s).
    factors : FactorCache, optional
        Where the smoothing step leaves its factorisation's ordering for the eigen-solve.

    Returns
    -------
    TextureState
    """
    md, n, potential = disc.data, disc.n, options.potential
    kappa = disc.diffusivity
    intensity = md.intensity  # None without colours
    if intensity is None:
        intensity = np.zeros(n)
    ell = texture_length(disc.area, disc.spacing, options.texture_scale)
    tau = smoothing_time(options.smoothing, kappa=kappa, length=ell)
    if potential_entry(potential).reads_gradient:
        with progress.stage("gradient", f"smoothing the texture ({n} vertices) and its gradient"):
            grad = disc.gradient_norm(heat_smooth(disc.stiffness, intensity, tau, mass=disc.mass,
                                                  factors=factors))
    else:
        grad = np.zeros(n)
    if lap is not None:
        lap("gradient")
    alpha = options.alpha0 * kappa / disc.area
    beta = options.beta0 * ell
    V = potential_of(potential, gradient=grad, intensity=intensity, alpha=alpha, beta=beta)
    return TextureState(intensity=intensity, gradient=grad, potential=V, texture_length=ell,
                        smoothing_tau=tau, alpha=alpha, beta=beta)


# --------------------------------------------------------------------------- operators
def _operator_input(mesh, triangles, colors, extra):
    """The input of :func:`laplacian` / :func:`schrodinger_operator`: arrays as a mesh tuple, an
    ``(n, 3)`` array alone as a point cloud (as robust-laplacian's ``point_cloud_laplacian``)."""
    if extra:
        raise TypeError("o3d_schrodinger.laplacian and schrodinger_operator take a mesh (or "
                        "vertices, triangles[, colors]) and describe's options, no bandwidth: "
                        "they build describe's cotangent operator. Belkin's one-ring operator "
                        "is o3d_schrodinger.belkin_laplacian(vertices, triangles, s) / "
                        "belkin_operator(vertices, triangles, s, V)")
    if triangles is None:
        if _point_array(mesh):
            return Points((mesh,) if colors is None else (mesh, colors))
        return mesh
    return (mesh, triangles) if colors is None else (mesh, triangles, colors)


def _point_array(obj) -> bool:
    """An ``(n, 3)`` array of numbers (a list of points included)."""
    if not isinstance(obj, (np.ndarray, list)):
        return False
    try:
        a = np.asarray(obj)
    except ValueError:   # ragged: a list of arrays, a mesh tuple written as a list
        return False
    return a.ndim == 2 and a.shape[1] == 3 and np.issubdtype(a.dtype, np.number) and \
        a.dtype != bool


def _check_repair_options(repair, keep_largest, min_component) -> None:
    if not isinstance(repair, bool):
        raise TypeError(f"repair must be True or False, got {type(repair).__name__} {repair!r}")
    if not repair and keep_largest:
        raise ValueError("keep_largest drops vertices: it is a repair, pass repair=True (the "
                         "operator of the repaired input is then returned with its vertex map)")
    if not repair and min_component not in (MIN_COMPONENT, 0, 0.0):
        raise ValueError(f"min_component={min_component!r} drops vertices: it is a repair, pass "
                         "repair=True (the operator of the repaired input is then returned "
                         "with its vertex map)")


@dataclasses.dataclass(frozen=True)
class _Operator:
    """An operator over some vertices: ``S``, the mass's diagonal (None: pointwise), and, when
    a repair made them, the input vertex of each (``vertex_map``) and the discretisation."""

    S: sp.csr_matrix
    mass: np.ndarray | None
    n: int
    vertex_map: np.ndarray | None = None
    disc: Discretization | None = None


def _matrices(op: _Operator, V=None):
    """``(S, M)`` of an operator, ``M diag(V)`` added when ``V`` is given."""
    mass = op.mass if op.mass is not None else np.ones(op.n)
    S = sp.csr_matrix(op.S)
    if V is not None and np.any(V):
        S = (S + mass_matrix(mass * V)).tocsr()
    return S, mass_matrix(mass)


def _repaired_operator(given, build: BuildOptions) -> _Operator:
    """describe's operator: the input read, checked and repaired at the door."""
    disc = discretize(given, build)
    vmap = np.asarray(disc.data.vertex_map, dtype=np.int64)
    return _Operator(disc.stiffness, disc.mass, disc.n, vmap, disc)


def _given_operator(given, build: BuildOptions, V=None) -> _Operator:
    """The operator over the vertices given (:func:`laplacian`, ``repair=False``)."""
    if isinstance(given, Discretization) or (isinstance(given, Discretizable)
                                             and not isinstance(given, Points)):
        disc = discretize(given, build)
        S, _ = _matrices(_Operator(disc.stiffness, disc.mass, disc.n), V)
        return _Operator(S, disc.mass, disc.n)
    if isinstance(given, Points) or _is_cloud(given):
        return _given_cloud(given, build, V)
    try:
        g = given_arrays(given, colors=False)
    except TypeError:   # what the operators take is describe's list, point clouds included
        from o3d_schrodinger.io.o3d_tensor import class_path
        from o3d_schrodinger.io.read import ACCEPTED

        raise TypeError(f"expected {ACCEPTED}; got {class_path(given)}") from None
    v, t = validate_arrays(g.vertices, g.triangles, source=g.source, copy=False,
                           index_dtype=np.int32)
    tag = "" if g.source == "<array>" else f"{g.source}: "
    _check_extent(v, tag)
    if V is not None:
        V = _user_potential(V, v.shape[0])
    op = given_mesh_operator(v, t, V, operator=build.operator, bandwidth=build.bandwidth,
                             backend=build.backend)
    if op.degenerate == len(t):
        raise InvalidMeshError(f"{tag}no triangle has three distinct vertices")
    if op.repeated:
        raise InvalidMeshError(f"{tag}{op.repeated} triangles repeat the vertices of another: each "
                               "would count twice in the operator; pass repair=True to drop them "
                               "(as describe does: the operator of the repaired mesh and its "
                               "vertex map come back)")
    # a cut (a texture seam) is two rims of vertices at the same positions, on the boundary
    dups = count_duplicate_points(v[op.boundary])
    if dups:
        warnings.warn(f"{tag}{dups} boundary vertices repeat the position of another: the surface "
                      "is cut there (a texture seam?) and the operator keeps the two sides "
                      "apart, as the triangles give them (as igl.cotmatrix does); repair=True "
                      "merges them as describe does", InputWarning,
                      stacklevel=user_stacklevel())
    return _Operator(op.S, op.mass, v.shape[0])


def _check_extent(v, tag) -> None:
    """Refuse coordinates whose squared lengths would under- or overflow (the repairs rescale
    them)."""
    lo, hi = SCALE_LIMITS
    flat = v.reshape(-1)          # one strided pass per axis (an axis-0 reduction is slower)
    size = max(float(flat[j::3].max() / 2 - flat[j::3].min() / 2) * 2 for j in range(3))
    if size != 0 and not lo <= size <= hi:
        raise InvalidMeshError(f"{tag}the mesh's extent {size:.3g} lies outside [{lo:g}, {hi:g}]: "
                               "its areas and squared lengths do not fit a float64; rescale it, "
                               "or pass repair=True (which rescales it, as describe does)")


def _is_cloud(obj) -> bool:
    return (isinstance(obj, InputRecord) and obj.kind == "cloud") or \
        (not isinstance(obj, InputRecord) and is_point_cloud(obj))


def _given_cloud(given, build: BuildOptions, V=None) -> _Operator:
    """A point cloud's operator over every point given: repeated points have no operator of
    their own, so they are refused (``repair=True`` merges them)."""
    source, neighbors, normals = given, None, "auto"
    if isinstance(given, Points):
        source, neighbors, normals = given.cloud, given.neighbors, given.normals
    neighbors, normals = cloud_options(build.operator, neighbors, normals)
    record = read_input(source, neighbors=neighbors, kind="cloud", warn=False,
                        min_vertices=build.min_vertices)
    if record.n != record.n_input_vertices:
        raise InvalidMeshError(f"{record.source}: {record.n_input_vertices - record.n} points "
                               "repeat another point: a cloud's operator needs distinct points; "
                               "pass repair=True to merge them (the operator and the vertex map "
                               "come back)")
    disc = point_discretization(record, neighbors=neighbors, normals=normals,
                                min_vertices=build.min_vertices, keep_largest=False,
                                min_component=0.0, **build.building())
    if V is not None:
        V = _user_potential(V, disc.n)
    S, _ = _matrices(_Operator(disc.stiffness, disc.mass, disc.n), V)
    return _Operator(S, disc.mass, disc.n)


def _user_potential(V, n: int) -> np.ndarray:
    """The caller's ``V``: ``n`` finite numbers."""
    try:
        V = np.asarray(V, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"V must be an (n,) array of float, got {type(V).__name__}") from None
    if V.shape != (n,):
        raise ValueError(f"V must hold one value per input vertex, {n}, got shape {V.shape}")
    if not np.all(np.isfinite(V)):
        raise ValueError(f"V has {int(np.sum(~np.isfinite(V)))} NaN or infinite values")
    return V


def laplacian(mesh, triangles=None, *extra, repair: bool = False,
              backend: BackendName = _D["backend"], operator: OperatorName = _D["operator"],
              keep_largest: bool = _D["keep_largest"], min_component: float = _D["min_component"]):
    """``(K, M)``: the cotangent stiffness and lumped mass over the vertices given (as
    ``igl.cotmatrix`` / ``robust_laplacian.mesh_laplacian``), or, with ``repair=True``, those
    :func:`describe` builds on the repaired input, with its vertex map.

    ``K phi = lambda M phi`` has the Laplace-Beltrami eigenvalues, in ``1 / length^2``.

    Parameters
    ----------
    mesh : open3d.geometry.TriangleMesh or PointCloud (legacy or tensor), path, InputRecord, (n, 3) vertices or (n, 3) points
        Any input of :func:`describe`; with ``triangles``, the vertices; an ``(n, 3)`` array
        without ``triangles`` is a point cloud (as robust-laplacian's
        ``point_cloud_laplacian``: describe's cloud operator).
    triangles : (m, 3) array_like of int, optional
        With vertices as ``mesh``.
    repair : bool
        False (default): the operator of the input as given, ``n x n`` for its ``n`` vertices
        (``K @ vertices`` works). The input is checked, not repaired: indices outside
        ``[0, n)``, NaN or infinite coordinates and a repeated triangle are errors (a repeated
        triangle would count twice); a vertex of no triangle gets a zero row, column and mass
        (as igl gives; drop it before an eigen-solve, e.g. with ``repair=True``); a triangle
        with a repeated index or zero area adds nothing; vertices at one position stay apart
        (the surface is cut there) with an :class:`~o3d_schrodinger.errors.InputWarning`. A
        point cloud with repeated points is an error. True: :func:`describe`'s repairs
        (:func:`~o3d_schrodinger.io.mesh.check_mesh`: duplicates merged, degenerate and repeated
        triangles and unreferenced vertices dropped, fragments under ``min_component`` of the
        area dropped), and ``(K, M, vertex_map)`` comes back.
    backend, operator
        As for :func:`describe` (``operator="belkin"`` gives Belkin's pointwise operator and
        ``M`` the identity).
    keep_largest, min_component
        Repairs, with ``repair=True``: as for :func:`describe` (``min_component`` defaults to
        :data:`~o3d_schrodinger.io.mesh.MIN_COMPONENT`, 5 % of the area, as in
        :func:`describe` and :func:`~o3d_schrodinger.as_mesh`). Without a repair
        ``keep_largest=True`` or another ``min_component`` is an error.

    Returns
    -------
    K : (n, n) scipy.sparse.csr_matrix
        Symmetric positive semi-definite, rows summing to zero.
    M : (n, n) scipy.sparse.csr_matrix
        Diagonal, the lumped mass (``M.diagonal()``: each vertex's area).
    vertex_map : (n,) int64
        With ``repair=True`` only: the input index of each of the ``n`` kept vertices (the
        first of merged duplicates), as ``describe(...).mesh.vertex_map``; ``K @
        vertices[vertex_map]`` works.

    Raises
    ------
    InvalidMeshError
        Bad indices, NaN/inf coordinates, repeated triangles (without ``repair``), ...
    TypeError
        A bandwidth passed as a third argument (Belkin's operator is :func:`belkin_laplacian`).

    Examples
    --------
    >>> import numpy as np
    >>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    >>> K, M = laplacian(v, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], backend="numpy")
    >>> bool(abs(K.sum()) < 1e-12), round(float(M.diagonal().sum()), 6)   # zero row sums; area
    (True, 2.366025)
    >>> (K @ v).shape
    (4, 3)
    """
    options = resolve_options(backend=backend, operator=operator, keep_largest=keep_largest,
                              min_component=min_component, potential="none")
    _check_repair_options(repair, keep_largest, min_component)
    build = dataclasses.replace(options.build_options(), min_vertices=3)
    given = _operator_input(mesh, triangles, None, extra)
    if repair:
        op = _repaired_operator(given, build)
        return (*_matrices(op), op.vertex_map)
    return _matrices(_given_operator(given, build))


def schrodinger_operator(mesh, triangles=None, colors=None, *extra, V=None, repair: bool = False,
                         potential: PotentialName = _D["potential"], alpha0: float = _D["alpha0"],
                         beta0: float = _D["beta0"], smoothing: float = _D["smoothing"],
                         texture_scale: float = _D["texture_scale"],
                         backend: BackendName = _D["backend"],
                         operator: OperatorName = _D["operator"], keep_largest: bool = _D["keep_largest"],
                         min_component: float = _D["min_component"]):
    """``(S, M)`` with ``S = K + M diag(V)``: the operator whose lowest eigenpairs
    :func:`describe` computes (``S phi = lambda M phi``), over the vertices given (or, with
    ``repair=True``, over the repaired input's, with its vertex map), with the caller's ``V``
    or the texture potential as :func:`describe` makes it.

    Parameters
    ----------
    mesh, triangles
        As for :func:`laplacian`.
    colors : (n, 3) array_like of float in [0, 1], optional
        With vertices (and triangles): the vertex colours.
    V : (n,) array_like of float, optional
        The potential, one value per input vertex (``S = K + M diag(V)``; the texture options
        are then not used). Omitted: the texture potential of ``potential``, ``alpha0``,
        ``beta0``, ``smoothing`` and ``texture_scale``, computed as :func:`describe` does on
        the repaired input and, without ``repair``, given to each input vertex from its kept
        vertex (0 on vertices a repair would drop).
    repair : bool
        As for :func:`laplacian`. With ``repair=True`` a given ``V`` is averaged over the input
        vertices merged into one.
    potential, alpha0, beta0, smoothing, texture_scale, backend, operator, keep_largest, min_component
        As for :func:`describe` (the repairs as for :func:`laplacian`).

    Returns
    -------
    S : (n, n) scipy.sparse.csr_matrix
    M : (n, n) scipy.sparse.csr_matrix
        Diagonal lumped mass (the identity for ``operator="belkin"``).
    vertex_map : (n,) int64
        With ``repair=True`` only, as for :func:`laplacian`.

    Raises
    ------
    TypeError
        A bandwidth passed as a further argument (Belkin's operator is :func:`belkin_operator`).
    """
    options = resolve_options(potential=potential, alpha0=alpha0, beta0=beta0,
                              smoothing=smoothing, texture_scale=texture_scale, backend=backend,
                              operator=operator, keep_largest=keep_largest,
                              min_component=min_component)
    _check_repair_options(repair, keep_largest, min_component)
    given = _operator_input(mesh, triangles, colors, extra)
    build = dataclasses.replace(options.build_options(), min_vertices=3,
                                need_colors=options.build_options().need_colors and V is None)
    if repair:
        op = _repaired_operator(given, build)
        disc = op.disc
        if disc is None:  # _repaired_operator always keeps it
            raise RuntimeError("the repaired operator lost its discretisation")
        if V is None:
            V = texture_potential(disc, options).potential
        else:
            V = disc.data.to_kept(_user_potential(V, disc.data.n_input_vertices))
        return (*_matrices(op, V), op.vertex_map)
    if V is None and potential_entry(options.potential).needs_colors:
        repaired = discretize(given, build)
        V = repaired.data.to_input(texture_potential(repaired, options).potential, fill=0.0)
    return _matrices(_given_operator(given, build, V))


#: Block-column solves an eigen-solve takes per wanted pair, for its ETA (the largest count
#: measured, docs/benchmarks.md, "Progress").
SOLVES_PER_PAIR = 3.7


def eigen_fraction(done: int, total: int, solves: int, k: int) -> float | None:
    """The share of an eigen-solve done, for its ETA: the block solves so far over the
    :data:`SOLVES_PER_PAIR` ``k`` a solve takes, while well within that; past 90 % of it (a
    slower solve than foreseen) None, so that the ETA follows the pairs converged (unknown while
    none has) instead of staying at 0 s.

    Parameters
    ----------
    done, total : int
        Pairs converged and wanted.
    solves : int
        Block solves so far.
    k : int

    Returns
    -------
    float or None

    Examples
    --------
    >>> eigen_fraction(0, 100, 37, 100), eigen_fraction(0, 100, 400, 100)
    (0.1, None)
    """
    if done >= total:
        return 1.0
    expected = SOLVES_PER_PAIR * k
    return solves / expected if solves < 0.9 * expected else None


#: Shift of the shift-invert solve below ``min(V)``, in eigenvalue units (``lambda_2`` of a
#: closed surface is 0.2-30 units): far enough to keep the factorisation regular, near enough
#: to separate the lowest modes well.
SHIFT_UNITS = 0.1


def _wants_eigenvectors(options: Options) -> bool:
    """Whether the eigen-solve computes eigenvectors: the signature kind reads them
    (:attr:`~o3d_schrodinger.signature.base.Kind.needs_eigenvectors`) or ``keep_eigenvectors``
    asks for them; else the eigenvalues only (the eigen-solve's memory: see
    :mod:`~o3d_schrodinger.memory`)."""
    return bool(options.keep_eigenvectors or kind_of(options.signature).needs_eigenvectors)


def describe_discretization(disc: Discretization, options: Options, *, clock=None,
                            factors: FactorCache | None = None) -> Description:
    """The stages every discretisation shares, and the one ``params`` record.

    intensity -> heat smoothing -> ``|grad I|`` -> potential ``V`` -> the lowest ``k`` eigenpairs
    of ``K + M diag(V)`` (``M``-orthonormal; ``K + diag(V)`` without a mass) -> diffusion
    distances from farthest-point sources -> signature. Only the common fields of ``disc`` are
    read, so every discretisation gets the same stages and the same ``params`` keys (plus its
    own ``disc.record``).

    Parameters
    ----------
    disc : Discretization
        ``n`` vertices; at least ``options.k + 2``, with colours unless the potential is
        ``"none"``.
    options : Options
        From :func:`resolve_options`.
    clock : StageClock, optional
        Continues the laps of the builder (``timings``).
    factors : FactorCache, optional
        Orderings shared with other calls on the same discretisation (``describe_each``);
        default: one for this call only, so the smoothing step hands its ordering to the
        eigen-solve and nothing outlives the call.

    Returns
    -------
    Description

    Raises
    ------
    InsufficientMemoryError
        The estimated memory of the solve (:func:`~o3d_schrodinger.memory.check`) exceeds what
        the machine has available: refused before the heavy stages.
    """
    if factors is None:
        with FactorCache() as own:
            return _stages(disc, options, clock, own)
    return _stages(disc, options, clock, factors)


def _stages(disc: Discretization, options: Options, clock, factors: FactorCache, *,
            release: bool = False) -> Description:
    """:func:`describe_discretization`'s stages; ``release``: ``disc`` is this describe's own,
    and the scratch tables of its gradient (a mesh's topology, 300 bytes a vertex) are dropped
    after the gradient stage, before the eigen-solve."""
    clock = StageClock() if clock is None else clock
    kind = kind_of(options.signature)
    fit = _check_input(disc, options)
    unit = disc.diffusivity / disc.area
    clock.lap("operator")
    tex = texture_potential(disc, options, lap=clock.lap, factors=factors)
    if release and hasattr(disc.gradient_norm, "release"):
        disc.gradient_norm.release()
    memory.release_freed()  # the smoothing step's and the gradient's temporaries
    # the parts signature solves the operator without potential (its geometry parts) and reads
    # the texture through the Schrodinger resolvent (signature/parts.py)
    kind.check(disc)
    V_eigen = tex.potential if kind.eigen_potential == "texture" else np.zeros(disc.n)
    vals, vecs = _eigen_stage(disc, V_eigen, options, factors=factors, lap=clock.lap,
                              window=fit.get("window"))
    near_zero = _near_zero_eigenvalues(disc, vals, V_eigen)
    t = options.t0 / unit
    src = farthest_point_sampling(disc.points, options.samples)
    ctx = SignatureContext(disc=disc, options=options, eigenvalues=vals, eigenvectors=vecs,
                           texture=tex, samples=src, t=t, factors=factors, lap=clock.lap)
    signature, record = kind.compute(ctx)
    params = _params_record(disc, options, kind, tex, src, t=t, near_zero=near_zero,
                            record=record)
    return Description(signature=signature, eigenvalues=vals,
                       eigenvectors=vecs if options.keep_eigenvectors else None,
                       samples=src, potential=tex.potential,
                       intensity=np.asarray(tex.intensity, dtype=np.float64),
                       gradient=np.asarray(tex.gradient, dtype=np.float64), params=params,
                       timings=clock.timings, mesh=disc.data)


def _check_input(disc: Discretization, options: Options) -> dict:
    """Refuse, before the heavy stages, an input too small for ``k``, without the colours the
    potential reads, or larger than the memory of the solve
    (:func:`~o3d_schrodinger.memory.check`); return the estimate of the configuration that
    fits (its ``window``: the eigenvalues-only solve's, where the default does not fit)."""
    n, k = disc.n, options.k
    if n < k + 2:
        raise InvalidMeshError(f"{disc.source}: {n} vertices, at least {k + 2} are needed (k "
                               "eigenpairs need k + 2 vertices)")
    if potential_entry(options.potential).needs_colors and disc.data.colors is None:
        raise InvalidTextureError(f"{disc.source}: no colours; the texture potential needs them "
                                  "(use potential='none' for geometry only)")
    return memory.check(n, k, source=disc.source, vectors=_wants_eigenvectors(options),
                        signature=options.signature)


def _eigen_stage(disc: Discretization, V, options: Options, *, factors, lap, window=None):
    """The lowest ``options.k`` eigenpairs of ``K + M diag(V)`` (``K + diag(V)`` without a mass),
    with the progress of the solve; lapped ``"potential"`` (the operator built) and ``"eigen"``.
    ``window``: the eigenvalues-only solve's (:func:`~o3d_schrodinger.memory.plan`), None for
    the default."""
    L, mass, n, k = disc.stiffness, disc.mass, disc.n, options.k
    if mass is None:
        S = (sp.csr_matrix(L) + sp.diags(V, format="csr")).tocsr() if np.any(V) else sp.csr_matrix(L)
        shift = None
    else:
        mass = np.asarray(mass, dtype=np.float64)
        S = (sp.csr_matrix(L) + sp.diags(mass * V, format="csr")).tocsr() if np.any(V) else sp.csr_matrix(L)
        shift = float(V.min()) - SHIFT_UNITS * disc.eigenvalue_unit
    lap("potential")
    if window is not None:
        log.info("%s: the default eigen-solve does not fit the available memory: the "
                 "eigenvalues only, in a window of %d columns", disc.source, window)
    task = progress.Task("eigen-solve", k, unit="pairs converged")

    def report(done, total, solves):  # the ETA from the solves: about SOLVES_PER_PAIR k in all
        task.update(done, f"{solves} solves", fraction=eigen_fraction(done, total, solves, k))

    with progress.stage("eigen", f"the {k} lowest eigenpairs of {n} rows "
                        f"({factor_choice('auto', n)} factorisation)"):
        operator = [S]  # the solve's standard form replaces it: no reference kept here
        del S
        vals, vecs = eigenpairs(operator.pop(), k, mass, shift=shift,
                                threads=options.threads, factors=factors, progress=report,
                                vectors=_wants_eigenvectors(options), window=window)
        task.close()
    lap("eigen")
    return vals, vecs


def _near_zero_eigenvalues(disc: Discretization, vals, V) -> int:
    """How many eigenvalues lie within :data:`NEAR_ZERO` units of the smallest, with a
    :class:`~o3d_schrodinger.errors.DisconnectedOperatorWarning` when the operator falls into
    more pieces than the input has components.

    With a potential, a symmetric shape may have a repeated lowest eigenvalue, so there the
    graph of the weights (``operator_components``) is the evidence, not the count."""
    unit = disc.eigenvalue_unit
    near_zero = int(np.sum((vals - vals[0]) / unit < NEAR_ZERO))
    op_components, components = int(disc.operator_components), int(disc.components)
    pieces = max(op_components, near_zero if not np.any(V) else 0)
    if pieces > components:
        warnings.warn(f"{disc.source}: the operator falls apart "
                      f"({near_zero} near-zero eigenvalues, {op_components} numerical components) "
                      f"but the input has {components} connected component(s): the Gaussian "
                      "weights of long edges vanish with this bandwidth; use bandwidth='robust'",
                      DisconnectedOperatorWarning, stacklevel=user_stacklevel())
    return near_zero


def _params_record(disc: Discretization, options: Options, kind, tex: TextureState, src, *,
                   t: float, near_zero: int, record: dict) -> dict:
    """``Description.params``: the same keys for every discretisation (plus its own
    ``disc.record``) and every kind (the kinds' entries are None where another kind made the
    signature)."""
    md, n, kappa = disc.data, disc.n, disc.diffusivity
    return {
        "operator": disc.operator, "bandwidth": disc.bandwidth,
        "bandwidth_rule": disc.bandwidth_rule, "diffusivity": kappa, "area": disc.area,
        "median_edge": disc.spacing, "n_vertices": n, "n_triangles": int(disc.n_triangles),
        "n_input_vertices": md.n_input_vertices, "mesh_components": int(disc.components),
        "operator_components": int(disc.operator_components), "repairs": list(md.repairs),
        "source": md.source, "intensity_rule": INTENSITY_RULE, "backend": disc.backend,
        "smoothing": float(options.smoothing), "smoothing_tau": tex.smoothing_tau,
        "texture_scale": float(options.texture_scale), "texture_length": tex.texture_length,
        **disc.record,
        "potential": options.potential, "k": int(options.k), "samples": int(len(src)),
        "bins": int(options.bins), "signature": options.signature,
        "alpha": tex.alpha, "beta": tex.beta, "t": t, "alpha0": options.alpha0,
        "beta0": options.beta0, "t0": options.t0, "eigenvalue_unit": disc.eigenvalue_unit,
        "near_zero_eigenvalues": near_zero, "generalized": disc.mass is not None,
        "eigen_potential": kind.eigen_potential_of(options.potential),
        **dict.fromkeys(record_keys()), **record,
        "threads": options.threads, "factorisation": factor_choice("auto", n),
        "options": dict(options.values),
    }
