"""The ``nftsmc-pin`` command line: one module per command over shared option parsers.

:func:`main` is the entry point; :func:`build_parser` the argument parser.
"""

from .app import build_parser, main

__all__ = ["build_parser", "main"]
