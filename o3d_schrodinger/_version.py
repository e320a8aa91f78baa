"""The package version, in one place that imports nothing.

Read by ``o3d_schrodinger.__version__``, ``o3d-schrodinger --version``, the signature cache key
(:func:`~o3d_schrodinger.retrieval.running.collection.params_key`) and the build (``[tool.hatch.version]`` in
``pyproject.toml``).
"""

__version__ = "0.1.0"
