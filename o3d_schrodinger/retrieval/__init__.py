"""Stage 5, retrieval: many shapes, their signatures, rankings and scores.

``metrics`` (distance matrices, rankings, nearest/tier/DCG scores), ``collection`` (labelled
folders, cached signatures), ``executor`` (serial, process pool, Dask), ``cache``, ``index``
(SQLite), ``evaluation`` (Table 1), and the data sets: ``datasets`` (embedded), ``fairsets``
(benchmarks that break shared triangulations and paint), ``baselines`` (D2, colour histograms).
"""
