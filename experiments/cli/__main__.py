"""`python -m experiments.cli`: the `vaf` command."""

import sys

from experiments.cli import main

sys.exit(main())
