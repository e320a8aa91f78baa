"""o3d-schrodinger: Schrodinger diffusion signatures and retrieval for textured Open3D meshes.

Pipeline (one module per stage, data flowing one way)::

    mesh -> operators -> spectrum -> diffusion -> signatures -> emd -> retrieval

Reference: R. Iglesias, R. Kimmel, "Schrodinger Diffusion for Shape Analysis with Texture".
"""

from ._version import __version__
from .collection import compute_signatures
from .datasets import embedded_dataset, write_dataset
from .diffusion import diffusion_distances, farthest_point_sampling, heat_kernel
from .emd import emd, emd_closed_form, emd_pyemd, pairwise_emd
from .errors import (BackendFallbackWarning, DisconnectedOperatorWarning, InvalidHistogramError,
                     InvalidMeshError, InvalidTextureError, KernelBuildError, MeshFileError,
                     OpenCLUnavailableError, RepairWarning, SpectrumError)
from .mesh import MeshData, as_mesh, intensity_from_colors
from .operators import (bandwidth, laplacian, potential, schrodinger_operator,
                        vertex_gradient_norm)
from .pipeline import DEFAULTS, Description, describe
from .retrieval import (compare, distance_matrix, ranking, retrieval_metrics,
                        signature_distance_matrix)
from .signatures import distance_histogram
from .spectrum import eigenpairs


__all__ = [
    "__version__", "describe", "Description", "DEFAULTS", "as_mesh", "MeshData",
    "embedded_dataset", "write_dataset", "compute_signatures", "distance_matrix", "ranking",
    "compare", "signature_distance_matrix",
    "retrieval_metrics",
    "intensity_from_colors", "bandwidth", "laplacian", "schrodinger_operator",
    "vertex_gradient_norm", "potential", "eigenpairs", "heat_kernel", "diffusion_distances",
    "farthest_point_sampling", "distance_histogram", "emd", "emd_closed_form", "emd_pyemd",
    "pairwise_emd", "InvalidMeshError", "InvalidTextureError", "InvalidHistogramError",
    "MeshFileError", "SpectrumError", "OpenCLUnavailableError", "KernelBuildError",
    "RepairWarning", "BackendFallbackWarning", "DisconnectedOperatorWarning",
]
