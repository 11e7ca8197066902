"""`python -m vospoof_companion` is the `vospoof-companion` command."""

import sys

from vospoof_companion.cli import main

sys.exit(main())
