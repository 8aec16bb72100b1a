"""``python -m executive ...`` is the ``executive`` command."""

import sys

from executive.cli import main

sys.exit(main())
