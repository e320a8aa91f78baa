"""Stage 3, spectrum and diffusion: eigenpairs of ``(K + M diag V) phi = lambda M phi``.

``spectrum`` (the entry point, checks and solver choice), ``krylov`` (block Krylov-Schur and
the sparse factorisations), ``diffusion`` (heat kernels, diffusion distances, farthest points).
"""
