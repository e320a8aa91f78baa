"""The module's old path: :mod:`~o3d_schrodinger.retrieval.measuring.datasets` (kept for existing imports)."""

from o3d_schrodinger.retrieval.measuring.datasets import *  # noqa: F401,F403
from o3d_schrodinger.retrieval.measuring.datasets import __all__ as _names

__all__ = list(_names)
