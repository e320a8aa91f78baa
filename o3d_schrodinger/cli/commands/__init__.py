"""One module per CLI command (``describe``, ``evaluate``, ``demo``, ``render``, ``index``,
``query``, ``cache``, ``info``): ``add_parser(subparsers)`` and ``run(args) -> int``."""
