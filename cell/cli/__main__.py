"""`python -m cell.cli`: the same dispatcher as the `wicket-cell` command."""

import sys

from cell.cli import main

sys.exit(main())
