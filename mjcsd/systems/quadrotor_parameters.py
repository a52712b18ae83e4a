"""Moved to `mjcsd.parameters.quadrotor`; this re-export keeps the old import path (`mjcsd.flight` uses it) working until its importers are updated."""
from mjcsd.parameters.quadrotor import *  # noqa: F401,F403
