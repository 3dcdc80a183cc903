"""``python -m monohazard``."""

import sys

from monohazard.cli import main

sys.exit(main())
