"""``python -m mjcsd.indicators``: the indicator command on a logged signal (`mjcsd.cli.indicators`).

An entry point, like the ``mjcsd-indicators`` script: it sits on top of the command line, so the
numpy-only package itself never imports it (running the folder as a module is the only way in).
"""

import sys

from mjcsd.cli.indicators import main

sys.exit(main())
