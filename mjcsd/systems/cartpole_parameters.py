"""Moved to `mjcsd.parameters.cartpole`; this re-export keeps the old import path working until the branches that still use it are merged."""
from mjcsd.parameters.cartpole import *  # noqa: F401,F403
