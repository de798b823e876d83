"""The ``vesselvtk`` command line: a face over the library, holding no algorithm.

``main`` parses the arguments and maps errors to exit codes (0 ok, 2 bad input, 3 no
usable OpenCL device); each command lives in its own module.

Examples
--------
>>> from vesselvtk.cli import main
>>> main(["info", "no-such-file.swc"])      # doctest: +SKIP
vesselvtk info: error: no-such-file.swc: no such file
2
"""

from .common import UsageError
from .main import build_parser, main

__all__ = ["main", "build_parser", "UsageError"]
