"""``python -m vesselvtk.cli``: the same as the ``vesselvtk`` command."""

import sys

from .main import main

sys.exit(main())
