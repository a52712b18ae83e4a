"""Ctrl-C while a script is still importing: one line and exit 130, never an import traceback.

The experiment scripts import for up to ~2 s (MuJoCo, numba, pandas, matplotlib, the studies)
before their ``main`` runs; Python's own SIGINT handler turns a Ctrl-C in that time into a
KeyboardInterrupt raised inside whichever import is running, and its 10-40-line traceback.
`install` (the first statement of every script run as ``__main__``) replaces that handler with
one that writes ``interrupted`` to stderr and ends the process at once with 130: during imports
nothing has been written yet, so there is nothing to close.  `mjcsd.cli.exit_on_interrupt` puts
Python's handler back when ``main`` starts, so that from then on a Ctrl-C is a KeyboardInterrupt
the sweep handles (it stores what finishes and says how many runs are stored), and this one again
when ``main`` has returned (a Ctrl-C during the interpreter's shut-down).

This module imports only `os`, `signal` and `sys` and lives beside the scripts (found as the script's
own folder is first on ``sys.path``), so installing it costs well under a millisecond and pulls
in no package ``__init__``: the one window left is the interpreter's own start (~30 ms), where
a Ctrl-C ends the process by the signal itself (exit status 130 in a shell), silently.  A
process started with SIGINT ignored (a sweep's worker re-importing the script) keeps ignoring it.
"""

import os
import signal
import sys  # built in: importing it costs nothing

EXIT_STATUS = 130  # 128 + SIGINT, what a shell reports for a process ended by Ctrl-C


def _exit_now(signum, frame):  # noqa: ARG001 - the signal handler's signature
    for stream in (sys.stdout, sys.stderr):  # what a finished main printed (only then is there any)
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a flush interrupted inside another: what is lost is lost
            pass
    os.write(2, b"interrupted\n")
    os._exit(EXIT_STATUS)


def install() -> None:
    """End the process with one line and `EXIT_STATUS` on Ctrl-C (until ``main`` takes it over)."""
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _exit_now)
