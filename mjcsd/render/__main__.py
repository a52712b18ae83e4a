"""``python -m mjcsd.render``: say how this machine renders (the command is `mjcsd.cli.render`)."""

import sys

from mjcsd.cli.render import main

if __name__ == "__main__":
    sys.exit(main())
