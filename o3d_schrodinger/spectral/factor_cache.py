"""Factorisations kept for the life of one ``describe`` (no process-wide pool)."""

from __future__ import annotations

import numpy as np

__all__ = ["FactorCache"]


class FactorCache:
    """Orderings and symbolic factorisations kept for the life of one ``describe``.

    ``describe`` factorises its smoothing step ``M + tau K`` and then its shift-inverted operator
    ``M^-1/2 (K + M diag V) M^-1/2 - sigma I``: two matrices of one sparsity pattern, so the
    second factorisation reuses the first one's ordering and symbolic analysis (QDLDL:
    ``Solver.update``, 0.075 s against 0.25 s for a fresh factorisation at 52k rows, the same
    factor bit for bit; cvxopt's CHOLMOD: ``cholmod.numeric`` on the kept symbolic factor). The
    pipeline makes one cache, passes it to :func:`~o3d_schrodinger.spectral.smoothing.heat_smooth`
    and :func:`~o3d_schrodinger.spectral.spectrum.eigenpairs` (``factors=``) and closes it when
    it returns, so nothing outlives the call. It holds at most one entry per factorisation kind;
    without a cache every factorisation starts afresh.

    Examples
    --------
    >>> with FactorCache() as cache:
    ...     len(cache)
    0
    """

    def __init__(self):
        self._entries = {}

    def __len__(self):
        return len(self._entries)

    def put(self, kind: str, pattern, value) -> None:
        """Keep ``value`` for the next factorisation of ``pattern``, replacing the one held for
        ``kind``.

        Parameters
        ----------
        kind : str
            The factorisation (``"qdldl"``, ``"cvxopt"``).
        pattern : (indptr, indices)
            The sparsity pattern the value was made for.
        value
            The factor object.
        """
        self._entries[kind] = (pattern[0], pattern[1], value)

    def take(self, kind: str, pattern):
        """The value kept for ``kind`` when its pattern is ``pattern``; the entry is removed
        either way (its owner overwrites it).

        Parameters
        ----------
        kind : str
        pattern : (indptr, indices)

        Returns
        -------
        object or None
        """
        entry = self._entries.pop(kind, None)
        if entry is None:
            return None
        indptr, indices, value = entry
        if np.array_equal(indptr, pattern[0]) and np.array_equal(indices, pattern[1]):
            return value
        return None

    def close(self) -> None:
        """Drop everything held."""
        self._entries.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
