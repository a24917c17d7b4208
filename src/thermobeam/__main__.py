"""``python -m thermobeam ...``: the command line (the same as the ``thermobeam`` command)."""

import sys

from thermobeam.cli.main import main

sys.exit(main())
