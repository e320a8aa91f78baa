"""The module's old path: :mod:`~o3d_schrodinger.retrieval.storing.index` and :mod:`~o3d_schrodinger.retrieval.running.indexing` (kept for existing imports)."""

from o3d_schrodinger.retrieval.storing.index import *  # noqa: F401,F403
from o3d_schrodinger.retrieval.running.indexing import *  # noqa: F401,F403
from o3d_schrodinger.retrieval.storing.index import __all__ as _names
from o3d_schrodinger.retrieval.running.indexing import __all__ as _folder

__all__ = list(_names) + list(_folder)
