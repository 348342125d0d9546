"""``python -m simfc ARGS``: the same as the ``simfc`` command."""

import sys

from simfc.cli import main

sys.exit(main())
