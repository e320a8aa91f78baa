"""The module's old path: :mod:`~o3d_schrodinger.retrieval.measuring.realbench` (kept for existing imports)."""

from o3d_schrodinger.retrieval.measuring.realbench import *  # noqa: F401,F403
from o3d_schrodinger.retrieval.measuring.realbench import __all__ as _names

__all__ = list(_names)
