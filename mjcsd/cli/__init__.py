"""The command line of the experiment scripts.

`mjcsd.cli.common` holds the flags and checks every script shares (``from mjcsd import cli``
gives its names, e.g. ``cli.positive_int``, ``cli.add_common_arguments``); one module per
script family turns its flags into the typed options of its study: `cartpole`, `quadrotor`
(single flights and the LOE sweep), `vibration`, `real_craft`; `indicators` is the
``mjcsd-indicators`` command, `render` the video flags and ``python -m mjcsd.cli.render``,
`replay` a real log's video (``experiments/replay_log.py``) and `side_by_side` two flights in one
video (``experiments/quad_side_by_side.py``).  The code below takes those options, never an
``args`` namespace or a parser.  This package is the only one that imports argparse.
"""

from mjcsd.cli.common import *  # noqa: F401,F403 - the shared flags, as `cli.<name>`
from mjcsd.cli.common import __all__ as _common_names
from mjcsd.cli.common import (  # noqa: F401 - type functions and limits the scripts use as cli.<name>
    MAX_DURATION_S,
    MAX_JOBS,
    MAX_JOBS_PER_CORE,
    MAX_REPEATS,
    MAX_SAMPLES,
    MAX_SEED,
    MAX_SEEDS,
    loss_percent,
    rotor_number,
)

__all__ = [*_common_names, "MAX_DURATION_S", "MAX_JOBS", "MAX_JOBS_PER_CORE", "MAX_REPEATS", "MAX_SAMPLES", "MAX_SEED", "MAX_SEEDS",
           "loss_percent", "rotor_number"]
