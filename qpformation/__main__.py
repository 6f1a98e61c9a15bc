"""``python -m qpformation``: the ``qpformation`` command."""

import sys

from .cli import main

sys.exit(main())
