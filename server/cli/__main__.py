"""`python -m tribo.server.cli ...`: the `tribo` command, for a process that has the
interpreter but not the console script (the tests and benchmarks start `tribo plant` so)."""

import sys

from tribo.server.cli.command import main

sys.exit(main())
