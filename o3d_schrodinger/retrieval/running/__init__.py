"""Retrieval, running: describing many files, here or on a cluster.

``executor`` (serial, a process pool, Dask: one interface, a failure costs only its own file),
``collection`` (labelled folders, the signature tasks and their cache) and ``indexing`` (a
folder into an index).
"""
