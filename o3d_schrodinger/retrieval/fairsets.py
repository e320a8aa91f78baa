"""The module's old path: :mod:`~o3d_schrodinger.retrieval.measuring.fairsets` (kept for existing imports)."""

from o3d_schrodinger.retrieval.measuring.fairsets import *  # noqa: F401,F403
from o3d_schrodinger.retrieval.measuring.fairsets import __all__ as _names

__all__ = list(_names)
