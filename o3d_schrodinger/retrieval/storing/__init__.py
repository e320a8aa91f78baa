"""Retrieval, storing: what outlives a run.

``index`` (the SQLite index of signatures, labels and their parameter set, queried by the
signature's distance), ``cache`` (signatures cached per file digest and parameter set) and
``keys`` (the key both are filed under).
"""
