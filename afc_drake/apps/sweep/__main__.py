"""``python -m afc_drake.apps.sweep``: the ``afc-sweep`` command line."""

import sys

from afc_drake.apps.sweep.cli import main

sys.exit(main())
