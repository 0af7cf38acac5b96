"""``python -m ospnn``: the ``ospnn`` command line (see :mod:`ospnn.cli`)."""

import sys

from ospnn.cli import main

sys.exit(main())
