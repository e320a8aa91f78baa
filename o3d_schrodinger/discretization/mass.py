"""The lumped mass matrix ``M`` as the public API hands it over and takes it.

Every public function that returns a mass returns ``M`` itself, an ``(n, n)`` diagonal
``scipy.sparse.csr_matrix`` (as SciPy's ``eigsh(A, k, M)``, robust-laplacian and igl do), and
every one that takes a mass takes that matrix, any other diagonal sparse or dense ``(n, n)``
matrix, or its ``(n,)`` diagonal. Inside, the layers keep the diagonal (``Discretization.mass``,
:func:`~o3d_schrodinger.discretization.cotangent.cotangent_assembly`'s vertex areas):
:func:`mass_matrix` and :func:`mass_diagonal` convert at the edges.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["mass_matrix", "mass_diagonal"]


def mass_matrix(diagonal) -> sp.csr_matrix:
    """The ``(n, n)`` diagonal CSR matrix with this diagonal (canonical: sorted indices, one
    entry per row, zeros stored).

    Parameters
    ----------
    diagonal : (n,) array_like of float

    Returns
    -------
    (n, n) scipy.sparse.csr_matrix

    Examples
    --------
    >>> mass_matrix([1.0, 2.0]).toarray().tolist()
    [[1.0, 0.0], [0.0, 2.0]]
    """
    d = np.asarray(diagonal, dtype=np.float64).reshape(-1)
    n = d.size
    index = np.int32 if n < 2 ** 31 - 1 else np.int64
    return sp.csr_matrix((d, np.arange(n, dtype=index), np.arange(n + 1, dtype=index)),
                         shape=(n, n))


def mass_diagonal(mass, n: int | None = None, *, name: str = "mass") -> np.ndarray:
    """The ``(n,)`` float64 diagonal of a lumped mass given as a diagonal matrix or as its
    diagonal.

    Parameters
    ----------
    mass : (n, n) sparse or dense diagonal matrix, or (n,) array_like of float
    n : int, optional
        The size it must have.
    name : str
        Named in the messages.

    Returns
    -------
    (n,) float64
        A new array when ``mass`` is a matrix; ``mass`` itself when it is already a float64
        vector.

    Raises
    ------
    ValueError
        A matrix with off-diagonal entries (a consistent mass matrix: the
        solvers take a lumped one), a shape that is neither ``(n, n)`` nor ``(n,)``, or values
        that are not numbers.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> mass_diagonal(sp.diags([1.0, 2.0])).tolist()
    [1.0, 2.0]
    """
    if sp.issparse(mass) or np.ndim(mass) == 2:
        M = sp.csr_matrix(mass)
        if M.shape[0] != M.shape[1] or (n is not None and M.shape[0] != n):
            raise ValueError(f"{name} must be the (n, n) lumped mass matrix or its (n,) "
                                   f"diagonal{f', n = {n}' if n is not None else ''}; got a "
                                   f"matrix of shape {M.shape}")
        off = M - sp.diags(M.diagonal(), format="csr")
        if off.count_nonzero():
            raise ValueError(f"{name} must be a lumped (diagonal) mass matrix: this one has "
                                   f"{off.count_nonzero()} off-diagonal entries (a consistent mass "
                                   "matrix is not supported: lump it, its row sums are the "
                                   "diagonal)")
        return np.asarray(M.diagonal(), dtype=np.float64)
    try:
        d = np.asarray(mass, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be the (n, n) lumped mass matrix or its (n,) "
                               f"diagonal, got {type(mass).__name__} ({exc})") from None
    if d.ndim != 1 or (n is not None and d.shape != (n,)):
        raise ValueError(f"{name} must be the (n, n) lumped mass matrix or its (n,) "
                               f"diagonal{f', n = {n}' if n is not None else ''}; got shape "
                               f"{d.shape}")
    return d
