"""``python -m mjcsd.indicators``: the indicator command on a logged signal (see `main`)."""

import sys

from mjcsd.indicators import main

sys.exit(main())
