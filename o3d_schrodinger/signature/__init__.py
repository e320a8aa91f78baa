"""Stage 4, signatures: one shape's signature of each kind, and the distance that compares it.

``base`` (what a kind is: :class:`~o3d_schrodinger.signature.base.Kind`), one module per kind
(``histogram``, ``spectrum``, ``both``, ``parts``, ``local``), ``kinds`` (the registry of kinds),
``emd`` (the earth mover's distance between histograms) and ``learning`` (part weights fitted
to labels).
"""
