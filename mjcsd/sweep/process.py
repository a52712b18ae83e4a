"""The local backends: serially in this process, or a pool of spawned, Ctrl-C-immune worker processes
whose crashes are isolated to the run that caused them."""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
from collections import deque
from typing import Any, Callable, Mapping, Sequence

from mjcsd.sweep.specs import RunSpec
from mjcsd.sweep.worker import (_execute, _initialize_process_worker, _one_line, _one_thread_per_worker,
                                _sigint_held, _worker_alive)

def default_jobs() -> int:
    """The number of CPU cores this process may use (its affinity set where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)

Finish = Callable[[RunSpec, Mapping[str, Any]], None]
Keep = Callable[[RunSpec], bool]


def _run_serial(run_fn: Callable[[RunSpec], Any], todo: Sequence[RunSpec], keep: Keep, finish: Finish) -> None:
    for spec in todo:
        finish(spec, _execute(run_fn, spec, keep(spec)))


def _failure_payload(message: str, error_type: str) -> dict[str, Any]:
    return {"status": "error", "summary": None, "timeseries": None, "worker": None, "wall_time_s": None,
            "error": {"type": error_type, "message": message, "traceback": None}}


class _Pool:
    """A `ProcessPoolExecutor` of spawned, Ctrl-C-immune workers that can be killed outright."""

    def __init__(self, workers: int, start_method: str):
        self.executor = concurrent.futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context(start_method),
            initializer=_initialize_process_worker)

    def check_workers_start(self) -> None:
        """Raise if a worker dies before it runs anything (then every run would, for the same reason)."""
        try:
            with _sigint_held():
                future = self.executor.submit(_worker_alive)
            future.result()
        except concurrent.futures.process.BrokenProcessPool:
            self.kill()
            raise RuntimeError(
                "the sweep's worker processes die at start-up (their error is printed above); a script "
                "that starts a sweep must guard its entry point with `if __name__ == \"__main__\":`") from None

    def submit(self, run_fn, spec: RunSpec, keep_timeseries: bool) -> concurrent.futures.Future:
        # A submit may start a worker (spawn: fork + exec).  The worker inherits SIGINT blocked
        # (`_sigint_held`), so a Ctrl-C while it is still importing cannot print its traceback;
        # one pressed during the start is raised here once the submit is done.
        with _sigint_held():
            return self.executor.submit(_execute, run_fn, spec, keep_timeseries)

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)

    def kill(self) -> None:
        # ProcessPoolExecutor has no public way to stop a running task; its workers are ours.
        processes = list((getattr(self.executor, "_processes", None) or {}).values())
        for process in processes:
            with contextlib.suppress(Exception):
                process.terminate()
        self.executor.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            with contextlib.suppress(Exception):
                process.join(timeout=5)


def _run_processes(run_fn, todo: Sequence[RunSpec], keep: Keep, finish: Finish, jobs: int,
                   start_method: str, say: Callable[[str], None]) -> None:
    pending = deque(todo)
    window = 2 * jobs  # enough queued work to keep every worker busy; the rest is not yet submitted
    with _one_thread_per_worker():
        pool = _Pool(jobs, start_method)
        in_flight: dict[concurrent.futures.Future, RunSpec] = {}
        try:
            pool.check_workers_start()
            while pending or in_flight:
                broken = False
                while pending and len(in_flight) < window:
                    try:
                        future = pool.submit(run_fn, pending[0], keep(pending[0]))
                    except concurrent.futures.process.BrokenProcessPool:
                        broken = True
                        break
                    in_flight[future] = pending.popleft()
                if not broken:
                    done, _ = concurrent.futures.wait(in_flight, return_when=concurrent.futures.FIRST_COMPLETED)
                    for future in done:
                        try:
                            payload = future.result()
                        except concurrent.futures.process.BrokenProcessPool:
                            broken = True  # the run stays in flight: a suspect
                            continue
                        except Exception as error:  # noqa: BLE001 - e.g. a result that would not unpickle
                            payload = _failure_payload(_one_line(error), type(error).__name__)
                        finish(in_flight.pop(future), payload)
                if broken:
                    pool.kill()
                    suspects = []
                    for future, spec in in_flight.items():
                        if future.done() and not future.cancelled() and future.exception() is None:
                            finish(spec, future.result())  # finished before the pool broke
                        else:
                            suspects.append(spec)
                    in_flight.clear()
                    say(f"a worker process died; rerunning the {len(suspects)} runs in flight one at a time")
                    _isolate(run_fn, suspects, keep, finish, start_method)
                    pool = _Pool(jobs, start_method)
        except KeyboardInterrupt:
            _drain(pool, in_flight, finish, say)
            raise
        except BaseException:
            pool.kill()
            raise
        pool.close()


def _drain(pool: _Pool, in_flight: dict[concurrent.futures.Future, RunSpec], finish: Finish,
           say: Callable[[str], None]) -> None:
    """After a Ctrl-C: drop what has not started, store what finishes; a second Ctrl-C kills the rest."""
    for future in list(in_flight):
        if future.cancel():
            del in_flight[future]
    if not in_flight:
        pool.kill()
        return
    say(f"stopping: waiting for the {len(in_flight)} runs in flight (Ctrl-C again to abandon them)")
    try:
        for future in concurrent.futures.as_completed(list(in_flight)):
            spec = in_flight.pop(future)
            with contextlib.suppress(Exception):
                finish(spec, future.result())
    except KeyboardInterrupt:
        pass
    pool.kill()


def _isolate(run_fn, suspects: Sequence[RunSpec], keep: Keep, finish: Finish, start_method: str) -> None:
    """Run each suspect of a pool crash alone, so that only the run that kills its worker is an error."""
    pool = _Pool(1, start_method)
    try:
        for spec in suspects:
            future = pool.submit(run_fn, spec, keep(spec))
            try:
                payload = future.result()
            except concurrent.futures.process.BrokenProcessPool:
                payload = _failure_payload("the worker process running this run died (a crash in native code, "
                                           "or killed, e.g. by the out-of-memory killer)", "WorkerDied")
                pool.kill()
                pool = _Pool(1, start_method)
            except Exception as error:  # noqa: BLE001
                payload = _failure_payload(_one_line(error), type(error).__name__)
            finish(spec, payload)
    except KeyboardInterrupt:
        pool.kill()
        raise
    pool.close()
