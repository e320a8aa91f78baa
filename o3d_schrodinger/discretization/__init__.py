"""Stage 2, discretisation: a surface becomes stiffness K, mass M and a gradient operator.

``base`` defines the one interface (:class:`~o3d_schrodinger.discretization.base.Discretization`)
every input becomes; ``triangle_mesh`` and ``pointcloud`` build it; ``operators`` and
``topology`` assemble the matrices (NumPy twin), ``opencl`` runs the kernels of ``kernels/``;
``smoothing`` denoises the texture with the same operator.
"""
