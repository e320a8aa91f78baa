"""Stage 3, spectrum and diffusion: eigenpairs of ``(K + M diag V) phi = lambda M phi``.

``spectrum`` (the entry point, checks and solver choice), ``krylov`` (the block Krylov-Schur
solver), ``factorization`` (QDLDL and CHOLMOD factorisations and their choice), ``factor_cache``
(the orderings one description shares), ``smoothing`` (the texture length and the heat step that
denoises the intensity) and ``diffusion`` (heat kernels, diffusion distances, farthest points).
"""
