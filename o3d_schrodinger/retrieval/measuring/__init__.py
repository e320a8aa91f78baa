"""Retrieval, measuring: distances, scores and the sets they are measured on.

``metrics`` (each kind's distance, parameter checks, rankings, nearest/tier/DCG/mAP),
``baselines`` (D2 and colour histograms, ShapeDNA beside them), ``datasets`` (the embedded
procedural set), ``fairsets`` (sets that break shared triangulations and paint), ``evaluation``
(Table 1 of a labelled folder), ``realbench`` (real scans against the baselines, with
identity protocols) and ``perturb`` (the perturbed copies of its scans-as-they-come protocol).
"""
