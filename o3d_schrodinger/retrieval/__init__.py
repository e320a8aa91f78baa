"""Stage 5, retrieval: many shapes, their signatures, rankings and scores, by concern, each
layer importing only those below it (an import-linter contract):

* ``measuring``: ``metrics`` (each kind's distance, rankings, scores), ``baselines``,
  ``datasets`` (embedded), ``fairsets``, ``evaluation`` (Table 1) and ``realbench`` (real scans
  against the baselines);
* ``running``: the ``executor`` (serial, process pool, Dask), the ``collection`` of labelled
  folders and their signature tasks, ``indexing`` (a folder into an index);
* ``storing``: the SQLite ``index``, the signature ``cache`` and their ``keys``.
"""
