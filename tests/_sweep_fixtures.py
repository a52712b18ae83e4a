"""Small module-level run functions for the sweep tests (worker processes import them by name)."""

from __future__ import annotations

import os

import numpy as np

from mjcsd.sweep import RunResult, RunSpec


def noisy_mean(spec: RunSpec) -> dict:
    """A deterministic stand-in for an episode: the mean of seeded noise scaled by the condition."""
    rng = np.random.default_rng(spec.seed)
    samples = spec.params["scale"] * rng.standard_normal(int(spec.params.get("samples", 200)))
    return {"outcome": "stable", "mean": float(samples.mean()), "peak": float(np.abs(samples).max()),
            "median_ac1": float("nan") if spec.params["scale"] > 2 else float(np.median(samples))}


def with_timeseries(spec: RunSpec) -> RunResult:
    rng = np.random.default_rng(spec.seed)
    import pandas as pd

    frame = pd.DataFrame({"time": np.arange(50) * 0.01, "u_act": spec.params["scale"] * rng.standard_normal(50)})
    return RunResult(summary={"outcome": "stable", "last": float(frame["u_act"].iloc[-1])}, timeseries=frame)


def fails_on_odd_seeds(spec: RunSpec) -> dict:
    if spec.seed % 2:
        raise ZeroDivisionError(f"seed {spec.seed} is odd")
    return noisy_mean(spec)


def interrupted_at_seed_3(spec: RunSpec) -> dict:
    """Stands for a person pressing Ctrl-C while the fourth run (seed 3) is in progress."""
    if spec.seed == 3:
        raise KeyboardInterrupt
    return noisy_mean(spec)


def unstorable_summary(spec: RunSpec) -> dict:
    return {"outcome": "stable", "solver": object()}


def worker_environment(spec: RunSpec) -> dict:
    return {"outcome": "stable", "omp_threads": os.environ.get("OMP_NUM_THREADS"),
            "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"), "pid": os.getpid()}


def dies_on_seed_2(spec: RunSpec) -> dict:
    """Stands for a crash in native code: the worker process ends without a word."""
    if spec.seed == 2:
        os._exit(13)
    return noisy_mean(spec)


def calls_sys_exit(spec: RunSpec) -> dict:
    """A library deep inside a run that gives up with sys.exit: an error of that run, not of the sweep."""
    raise SystemExit("solver gave up")


def sleeps_then_noisy_mean(spec: RunSpec) -> dict:
    """A run that takes a while, long enough to be interrupted in flight."""
    import time

    time.sleep(spec.params["sleep_s"])
    return noisy_mean(spec)


def holds_its_workers_gil_after_returning(spec: RunSpec) -> dict:
    """Returns after `sleep_s` (the GIL free); with `hold_s`, leaves a thread that `hold_after_s` later keeps
    the GIL for `hold_s` seconds, as the next run's compiled kernel (numba, nogil=False) does: meanwhile
    this Dask worker cannot hand a result over.  Sleeps in C through `ctypes.PyDLL`, which keeps the GIL,
    so it costs no CPU.  The files `marker`.held and `marker`.released say when the hold began and ended."""
    import ctypes
    import threading
    import time
    from pathlib import Path

    time.sleep(spec.params.get("sleep_s", 0.0))
    if spec.params.get("hold_s"):
        marker = Path(spec.params["marker"])

        def hold() -> None:
            time.sleep(spec.params["hold_after_s"])
            marker.with_suffix(".held").touch()
            ctypes.PyDLL(None).usleep(int(spec.params["hold_s"] * 1e6))
            marker.with_suffix(".released").touch()

        threading.Thread(target=hold, daemon=True).start()
    return {"outcome": "stable"}


def main_interruptible(store: str, runs: int, sleep_s: float) -> None:
    """What an experiment script does: a process-pool sweep behind `exit_on_interrupt`."""
    from mjcsd import cli
    from mjcsd.sweep import grid, run_sweep

    @cli.exit_on_interrupt
    def main() -> None:
        run_sweep(sleeps_then_noisy_mean, grid({"slow": {"scale": 1.0, "sleep_s": sleep_s}}, runs), store,
                  backend="process", jobs=2, progress=False)

    main()


if __name__ == "__main__":
    import sys

    main_interruptible(sys.argv[1], int(sys.argv[2]), float(sys.argv[3]))
