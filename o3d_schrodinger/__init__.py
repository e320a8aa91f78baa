"""o3d-schrodinger: Schrodinger diffusion signatures and retrieval for textured Open3D meshes.

One pipeline (``pipeline.describe``), data flowing one way, a subpackage per stage::

    io -> discretization -> spectral -> signature -> retrieval
    (files, checks)  (K, M, gradient)  (eigenpairs, diffusion)  (histograms, EMD)  (rankings)

``viz`` draws, ``cli`` parses arguments and prints. Reference: R. Iglesias, R. Kimmel,
"Schrodinger Diffusion for Shape Analysis with Texture".
"""

from o3d_schrodinger._version import __version__
from o3d_schrodinger.retrieval.running.collection import compute_signature_sets, compute_signatures
from o3d_schrodinger.retrieval.measuring.datasets import embedded_dataset, write_dataset
from o3d_schrodinger.spectral.diffusion import (diffusion_distances, farthest_point_sampling,
                                                heat_kernel)
from o3d_schrodinger.signature.emd import emd, emd_closed_form, emd_pyemd, pairwise_emd
from o3d_schrodinger.errors import (BackendFallbackWarning, DisconnectedOperatorWarning,
                                    InvalidHistogramError, InvalidMeshError, InvalidTextureError,
                                    KernelBuildError, MeshFileError, OpenCLUnavailableError,
                                    RepairWarning, SpectrumError)
from o3d_schrodinger.io.mesh import InputRecord, as_mesh, intensity_from_colors
from o3d_schrodinger.io.sampling import sample_points, vertex_colors
from o3d_schrodinger.discretization.operators import (bandwidth, potential, vertex_gradient_norm)
from o3d_schrodinger.discretization.operators import bandwidth as belkin_bandwidth
from o3d_schrodinger.discretization.operators import laplacian as belkin_laplacian
from o3d_schrodinger.discretization.operators import schrodinger_operator as belkin_operator
from o3d_schrodinger.pipeline import (DEFAULTS, Described, DescribedList, Description, Points,
                                      describe, describe_each, describe_points, laplacian,
                                      schrodinger_operator)
from o3d_schrodinger.description import load
from o3d_schrodinger import progress
from o3d_schrodinger.retrieval.running.indexing import IndexSummary, index_folder
from o3d_schrodinger.retrieval.storing.index import SignatureIndex, open_index
from o3d_schrodinger.retrieval.measuring.metrics import (compare, distance_matrix, ranking,
                                               retrieval_metrics, signature_distance_matrix)
from o3d_schrodinger.signature.histogram import distance_histogram
from o3d_schrodinger.spectral.spectrum import eigenpairs


__all__ = [
    "__version__", "describe", "describe_each", "describe_points", "Points", "Description",
    "Described", "DescribedList", "load", "progress", "DEFAULTS", "as_mesh", "InputRecord",
    "index_folder", "open_index", "IndexSummary", "SignatureIndex", "vertex_colors",
    "sample_points",
    "embedded_dataset", "write_dataset", "compute_signatures", "compute_signature_sets",
    "distance_matrix", "ranking",
    "compare", "signature_distance_matrix",
    "retrieval_metrics",
    "intensity_from_colors", "laplacian", "schrodinger_operator", "bandwidth", "belkin_bandwidth",
    "belkin_laplacian", "belkin_operator",
    "vertex_gradient_norm", "potential", "eigenpairs", "heat_kernel", "diffusion_distances",
    "farthest_point_sampling", "distance_histogram", "emd", "emd_closed_form", "emd_pyemd",
    "pairwise_emd", "InvalidMeshError", "InvalidTextureError", "InvalidHistogramError",
    "MeshFileError", "SpectrumError", "OpenCLUnavailableError", "KernelBuildError",
    "RepairWarning", "BackendFallbackWarning", "DisconnectedOperatorWarning",
]


def __getattr__(name):
    """``MeshData``, the record's old name, announces its move (it holds point clouds too)."""
    if name == "MeshData":
        from o3d_schrodinger.io.record import moved_record

        return moved_record()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
