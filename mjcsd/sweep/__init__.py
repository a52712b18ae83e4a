"""Many runs: a grid of conditions x seeds through one run function, on a process pool or a Dask cluster.

A *run* is a `RunSpec` (a readable condition name, that condition's parameters, a seed) handed
to a picklable run function, which returns a JSON-serialisable summary (a dict, a `RunResult`
with an optional time series, or an `EpisodeRecord`).  `run_sweep` stores every run in its
own file the moment it finishes, so an interrupted or crashed sweep loses only the runs in
flight, and a rerun on the same store skips what is already there (resume).  Results never
depend on the backend or the number of jobs: a run sees only its spec.

Store layout (one folder per sweep; every file written atomically, see `mjcsd.io`)::

    store/sweep.json               the sweep's name and one entry per session (versions, counts, times, pid)
    store/runs/<key>.json          one run: its spec, status ("done" or "error"), summary or error,
                                   the SHA-256 of its time series and a SHA-256 of the record itself
    store/timeseries/<key>.parquet its time series, when asked for (keep_timeseries)
    store/damaged/                 files found damaged, moved here (never deleted)

The store heals: every record is validated when a sweep reads it (its schema: a known format
and status, a summary for a done run, an error message for a failed one, its own key; and its
checksum), and so is each time series the sweep asks for (its checksum; `load_timeseries`
checks too).  A file that fails
(truncated, empty, garbled, binary, edited) is moved to ``damaged/`` with a one-line warning
and is treated as missing: that run alone is redone.  A damaged ``sweep.json`` is moved aside
and started afresh (it only describes sessions).  A session found still marked "running" by a
later sweep (which holds the store's lock, so no other can be alive) was killed: it is marked
"stale".  Records written before checksums (format 1) are read on their schema alone.

Within one store a condition name stands for one set of parameters: asking for a spec whose
condition and seed are stored with other parameters is an error, so results of two different
experiments are never mixed silently.  Put every setting that changes a run (duration, noise,
controller options) into the condition's parameters.

The package, one module per concern (imports point down this list):
`specs` (RunSpec, grids, the studies' parameter codec), `errors`, `worker` (what runs in a worker
process), `table` (the result table), `store` (records, checksums, healing, sessions, the lock,
`load_results` / `load_timeseries`), `process` (the serial and process-pool backends),
`dask_backend`, and `run` (`run_sweep`: the session's steps and its progress).  The store's
behaviour is described in docs/sweep-store.md.
"""

from mjcsd.sweep.dask_backend import (
    DASK_CONNECT_TIMEOUT_S,
    DASK_HEARTBEAT_S,
    DASK_LOST_TIMEOUT_S,
    DASK_MISSING,
    DASK_POLL_S,
    DASK_WAIT_WORKERS_S,
    check_scheduler_reachable,
    dask_available,
)
from mjcsd.sweep.errors import (
    RunsRaised,
    StoreBusy,
    StoreConflict,
    StoreUnusable,
    StoreWriteError,
    SweepBackendError,
    SweepInterrupted,
    raise_for_errors,
)
from mjcsd.sweep.process import default_jobs
from mjcsd.sweep.run import BACKENDS, run_sweep
from mjcsd.sweep.specs import RunResult, RunSpec, conditions_product, from_spec_params, grid, spec_params
from mjcsd.sweep.store import RECORD_FORMAT, load_results, load_timeseries, store_owner
from mjcsd.sweep.worker import WORKER_THREAD_VARIABLES

__all__ = [
    "BACKENDS",
    "DASK_CONNECT_TIMEOUT_S",
    "DASK_HEARTBEAT_S",
    "DASK_LOST_TIMEOUT_S",
    "DASK_MISSING",
    "DASK_POLL_S",
    "DASK_WAIT_WORKERS_S",
    "RECORD_FORMAT",
    "WORKER_THREAD_VARIABLES",
    "RunResult",
    "RunSpec",
    "RunsRaised",
    "StoreBusy",
    "StoreConflict",
    "StoreUnusable",
    "StoreWriteError",
    "SweepBackendError",
    "SweepInterrupted",
    "check_scheduler_reachable",
    "conditions_product",
    "dask_available",
    "default_jobs",
    "from_spec_params",
    "grid",
    "load_results",
    "load_timeseries",
    "raise_for_errors",
    "run_sweep",
    "spec_params",
    "store_owner",
]
