"""Indicators of resilience (paper Section II) for any sampled signal, using numpy only."""

from mjcsd.indicators.rolling import *  # noqa: F401,F403  (interim: the split follows)
from mjcsd.indicators.rolling import __all__, main  # noqa: F401
