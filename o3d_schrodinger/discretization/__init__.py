"""Stage 2, discretisation: a surface becomes stiffness K, mass M and a gradient operator.

``base`` defines the one interface (:class:`~o3d_schrodinger.discretization.base.Discretization`)
every input becomes; ``triangle_mesh`` and ``pointcloud`` build it; ``cotangent`` (stiffness and
lumped mass) and ``belkin`` (the paper's Gaussian one-ring operator and its bandwidth rule) are
the operators, ``gradient`` the texture gradient, ``potentials`` the table of potentials,
``measures`` areas, edges and the diffusivity; ``assembly`` and ``topology`` assemble the
matrices (the NumPy twin), ``opencl`` runs the kernels of ``kernels/``, and ``operators`` is
their public surface.
"""
