"""What runs in a worker process: one spec through the run function, its result as a payload that
never raises (`_execute`), and the worker's start-up (Ctrl-C ignored, ends with its parent, one BLAS thread)."""

from __future__ import annotations

import contextlib
import io as _bytes_io
import json
import multiprocessing
import os
import signal
import socket
import sys
import time
import traceback
from typing import Any, Callable, Iterator, Mapping

from mjcsd.io import to_json_text
from mjcsd.sweep.specs import RunResult, RunSpec

# Thread pools of the numerical libraries a worker may load.  Each worker is one job; with
# these unset, 2 jobs on 2 cores would each start a 2-thread BLAS pool and oversubscribe.
WORKER_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                           "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")

def _unpack(result: Any, keep_timeseries: bool) -> tuple[Mapping[str, Any], Any]:
    if isinstance(result, RunResult):
        return result.summary, (result.timeseries if keep_timeseries else None)
    if isinstance(result, Mapping):
        return result, None
    if callable(getattr(result, "summary", None)):  # an EpisodeRecord
        timeseries = result.frame() if keep_timeseries and callable(getattr(result, "frame", None)) else None
        return result.summary(), timeseries
    raise TypeError(f"the run function returned {type(result).__name__}; "
                    "expected a dict, a RunResult or an EpisodeRecord")


def _execute(run_fn: Callable[[RunSpec], Any], spec: RunSpec, keep_timeseries: bool) -> dict[str, Any]:
    """Run one spec; never raises for an error of the run (it is returned, with its traceback)."""
    started = time.perf_counter()
    payload: dict[str, Any] = {"status": "done", "summary": None, "error": None, "timeseries": None,
                               "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        summary, timeseries = _unpack(run_fn(spec), keep_timeseries)
        if not isinstance(summary, Mapping) or not all(isinstance(name, str) for name in summary):
            raise TypeError("the run's summary must be a mapping with string keys")
        # Normalised here, so a summary that cannot be stored is this run's error, found in the worker.
        payload["summary"] = json.loads(to_json_text(dict(summary), indent=None))
        if timeseries is not None:
            buffer = _bytes_io.BytesIO()
            timeseries.to_parquet(buffer)
            payload["timeseries"] = buffer.getvalue()
    except (Exception, SystemExit) as error:  # noqa: BLE001 - one bad run must not end the sweep
        payload.update(status="error", summary=None, timeseries=None, error={
            "type": type(error).__name__,
            "message": _one_line(error),
            "traceback": traceback.format_exc(),
        })
    payload["wall_time_s"] = time.perf_counter() - started
    return payload


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _worker_alive() -> int:
    return os.getpid()


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold Ctrl-C back in this process while the body starts worker processes; raise it after.

    A worker inherits the signal mask of the thread that starts it: with SIGINT blocked there, a
    Ctrl-C never reaches the worker, not even while it is still importing (no traceback of
    its), and its initializer then ignores SIGINT for good.  In this process a Ctrl-C pressed
    meanwhile is only noted (other threads may take the signal; Python's handler then runs here,
    in the main thread, and must not raise inside the executor's start-up) and raised as
    KeyboardInterrupt once the body is done: not lost (seen lost under load when the body ignored
    SIGINT instead: spawning took long enough for a Ctrl-C to land in it).  Only in the main
    thread, where SIGINT is not ignored already; elsewhere a no-op.
    """
    import threading

    if (threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask")
            or signal.getsignal(signal.SIGINT) is signal.SIG_IGN):
        yield
        return
    pressed: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(signum))
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a pending Ctrl-C arrives now, and is noted
        signal.signal(signal.SIGINT, previous)
    if pressed:
        raise KeyboardInterrupt


def _initialize_process_worker() -> None:
    # Ctrl-C reaches the whole process group; only the parent decides what it means.  (SIGINT is
    # blocked in a worker from its start, `_sigint_held`; ignoring it also drops one pending.)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()


# prctl(2) option: the signal the kernel sends this process when its parent dies.
_PR_SET_PDEATHSIG = 1


def _exit_with_parent() -> None:
    """Make this worker end when the sweep's process dies, however it dies.

    A parent that exits normally or on Ctrl-C shuts its pool down; one killed outright (SIGKILL,
    the OOM killer) cannot, and its idle workers would sleep forever on their call queue (seen
    after a ``kill -9`` of a long sweep).  On Linux the kernel can send a signal when the
    parent dies (prctl PR_SET_PDEATHSIG); SIGTERM ends a worker at once, as `_Pool.kill` does.
    The parent may already be gone by the time this runs: then the worker exits now.  Elsewhere
    this does nothing (the pool's own shutdown still applies).
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):  # no prctl in this libc: keep the pool's own shutdown
        return
    parent = multiprocessing.parent_process()
    if parent is not None and os.getppid() != parent.pid:
        os._exit(1)


@contextlib.contextmanager
def _one_thread_per_worker() -> Iterator[None]:
    """Set the BLAS/OpenMP thread variables to 1 (unless already set) while workers are started.

    Workers are new interpreters (spawn), which read these when numpy loads; the parent's own
    libraries are already loaded and are not affected.
    """
    added = [name for name in WORKER_THREAD_VARIABLES if name not in os.environ]
    for name in added:
        os.environ[name] = "1"
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)
