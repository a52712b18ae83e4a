"""The sweep's exceptions: what a command line turns into one line and an exit code (`mjcsd.cli.common.sweep_errors`)."""

from __future__ import annotations

from pathlib import Path

class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during `run_sweep`; every finished run is in the store.  `str()` says how many."""

    def __init__(self, message: str, *, stored: int, requested: int, store: Path):
        super().__init__(message)
        self.stored, self.requested, self.store = stored, requested, store


class StoreConflict(ValueError):
    """The store holds runs that contradict the requested specs (same condition and seed, other parameters)."""


class StoreBusy(RuntimeError):
    """Another sweep holds the store's lock (two writers would race on the same runs)."""


class StoreUnusable(ValueError):
    """The store's folder cannot be used as one (it is a file; its lock cannot be opened): use another."""


class StoreWriteError(RuntimeError):
    """A finished run could not be written to the store (a full disk, a quota); the runs stored before it are kept."""


class RunsRaised(RuntimeError):
    """Some runs of a sweep raised (a bug or a broken install, not an outcome); see `raise_for_errors`."""


def raise_for_errors(frame) -> None:
    """Raise `RunsRaised` (one line: how many, and the first) when a `run_sweep` table holds errors.

    A study calls this before its tables: a table over runs that raised would count them as
    missing.  The runs stay in the store as errors and are run again by the next sweep.
    """
    if "error" not in frame.columns or not frame["error"].notna().any():
        return
    failed = frame[frame["error"].notna()]
    raise RunsRaised(f"{len(failed)} of {len(frame)} runs raised (kept as errors in the store and run again "
                     f"next time); the first, {failed['key'].iloc[0]}: {failed['error'].iloc[0]}")


class SweepBackendError(RuntimeError):
    """Where the runs execute went away or cannot be reached (a Dask scheduler); every stored run is kept.

    `exit_code` is what a command line should end with: 2 for an address that cannot be
    reached (an input to fix), 1 for a scheduler lost during the sweep.
    """

    def __init__(self, message: str, *, exit_code: int = 1):
        super().__init__(message)
        self.exit_code = exit_code
