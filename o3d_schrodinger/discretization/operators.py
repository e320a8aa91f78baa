"""Discrete Laplace-Beltrami operators, the texture gradient norm, potentials: the public
surface of the modules that build them, one idea each.

* ``"cotangent"`` (default, :mod:`~o3d_schrodinger.discretization.cotangent`): the linear
  finite-element stiffness ``K`` with the lumped mass ``M``, the generalised eigenproblem;
* ``"belkin"`` (:mod:`~o3d_schrodinger.discretization.belkin`): the paper's Gaussian one-ring
  operator ``Delta_s``, a standard eigenproblem;
* the texture gradient (:mod:`~o3d_schrodinger.discretization.gradient`) and the potentials
  (:mod:`~o3d_schrodinger.discretization.potentials`).

Two implementations of each heavy stage sit side by side: the OpenCL kernels in ``kernels/``
(the default) and a NumPy reference that sums the same terms in the same order
(:mod:`~o3d_schrodinger.discretization.assembly` holds what they share).
"""

from __future__ import annotations

from o3d_schrodinger.discretization.assembly import segment_sums
from o3d_schrodinger.discretization.belkin import (BANDWIDTH_RULES, MAX_EXPONENT, bandwidth,
                                                   laplacian, portable_exp, schrodinger_operator)
from o3d_schrodinger.discretization.cotangent import (DEGENERATE, cotangent_assembly,
                                                      cotangent_laplacian, cotangent_operator)
from o3d_schrodinger.discretization.mass import mass_diagonal, mass_matrix
from o3d_schrodinger.discretization.gradient import vertex_gradient_norm
from o3d_schrodinger.discretization.measures import (diffusivity, edge_lengths, natural_scale,
                                                     triangle_areas)
from o3d_schrodinger.discretization.potentials import POTENTIALS, potential

__all__ = [
    "POTENTIALS", "OPERATORS", "BANDWIDTH_RULES", "MAX_EXPONENT", "DEGENERATE", "edge_lengths",
    "bandwidth", "triangle_areas", "portable_exp", "segment_sums", "laplacian",
    "schrodinger_operator", "cotangent_assembly", "cotangent_operator", "cotangent_laplacian",
    "mass_matrix", "mass_diagonal", "vertex_gradient_norm",
    "potential", "diffusivity", "natural_scale",
]

OPERATORS = ("cotangent", "belkin")
