"""``python -m hstv_hil.cli``."""

import sys

from hstv_hil.cli import main

sys.exit(main())
