"""The Dask backend: a cluster at an address, a given client, or a local cluster; a scheduler that cannot
be reached or is lost ends the sweep with `SweepBackendError`, every finished run stored.  Dask is an
extra (``mjcsd[dask]``): imported only when this backend runs.

The sweep's thread keeps twice the cluster's threads of runs in flight and stores each result as it
arrives; each result is fetched on the client's event loop as soon as its run is done, all of them
concurrently, so a worker slow to hand one over (its GIL held by its next run's compiled kernel: it
answers only when that run ends) holds back no other worker's results, and the sweep's thread never
waits on one fetch."""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import importlib.util
import queue
import re
import socket
import sys
import time
from collections import deque
from typing import Any, Callable, Sequence

from mjcsd.sweep.errors import SweepBackendError
from mjcsd.sweep.process import Finish, Keep, _failure_payload
from mjcsd.sweep.specs import RunSpec
from mjcsd.sweep.worker import _execute, _one_line, _one_thread_per_worker

DASK_CONNECT_TIMEOUT_S = 10.0  # to reach a scheduler, for it to answer, and to reconnect to one that went away
DASK_LOST_TIMEOUT_S = 45.0  # a client not connected for this long ends the sweep (Dask's own reconnect gives up sooner)
DASK_POLL_S = 1.0  # how often the sweep looks at its connection while it waits for runs
DASK_HEARTBEAT_S = 5.0  # how often the sweep asks the scheduler who it is (alive and answering) and its workers
DASK_WAIT_WORKERS_S = 120.0  # a scheduler without a worker for this long ends the sweep
DASK_WAITING_NOTE_S = 15.0  # how often a sweep waiting for workers says so


def _scheduler_host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a TCP scheduler address (``tcp://``, ``tls://`` or bare ``HOST:PORT``), else None."""
    match = re.fullmatch(r"(?:(tcp|tls)://)?\[?([^\s\[\]/]+?)\]?:(\d+)/?", address.strip())
    if match is None or ("://" in address and match.group(1) is None):
        return None
    return match.group(2), int(match.group(3))


def check_scheduler_reachable(address: str, timeout_s: float | None = None) -> dict[str, Any]:
    """Refuse, within `timeout_s`, an address that is not an answering Dask scheduler; return its identity.

    First a plain TCP connection (refused at once where nothing listens; Dask would retry for its
    whole timeout), then Dask's own handshake and its ``identity`` request, bounded as a whole by
    `timeout_s` (default `DASK_CONNECT_TIMEOUT_S`): a server that is not a Dask scheduler (an HTTP
    server keeps the connection open and never answers Dask's handshake; ``Client()`` waited
    there for minutes despite its timeout) and a scheduler that is alive but hung both end in
    `SweepBackendError` (exit code 2) after `timeout_s`.  Needs dask[distributed] for the
    second step; without it only the first is made.
    """
    timeout_s = DASK_CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    host_port = _scheduler_host_port(address)
    if host_port is not None:
        try:
            with socket.create_connection(host_port, timeout=timeout_s):
                pass
        except OSError as error:
            reason = error.strerror or type(error).__name__
            raise SweepBackendError(f"no Dask scheduler reachable at {address}: {reason}", exit_code=2) from None
    if not dask_available():
        return {}
    return _identity(address, timeout_s, exit_code=2)


def _identity(address: str, timeout_s: float, *, exit_code: int) -> dict[str, Any]:
    """The scheduler's answer to ``identity`` through a connection of its own, within `timeout_s`."""
    import asyncio

    from distributed.comm import connect

    async def ask() -> Any:
        comm = await connect(address, timeout=timeout_s)
        try:
            await comm.write({"op": "identity", "n_workers": 0, "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    def run() -> Any:
        return asyncio.run(asyncio.wait_for(ask(), timeout_s))

    try:
        try:
            asyncio.get_running_loop()
        except RuntimeError:  # no event loop in this thread (a script): run one here
            reply = run()
        else:  # called from inside a running loop (a notebook): asyncio.run needs a thread of its own
            with concurrent.futures.ThreadPoolExecutor(1) as pool:
                reply = pool.submit(run).result()
    except (TimeoutError, asyncio.TimeoutError):
        raise SweepBackendError(f"no answer from a Dask scheduler at {address} within {timeout_s:g} s: not a Dask "
                                "scheduler, or a hung one", exit_code=exit_code) from None
    except Exception as error:  # noqa: BLE001 - a comm closed by a server that is not a scheduler, a bad address
        raise SweepBackendError(f"{address} is not an answering Dask scheduler: {_one_line(error)}",
                                exit_code=exit_code) from None
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        kind = reply.get("type") if isinstance(reply, dict) else type(reply).__name__
        raise SweepBackendError(f"{address} is not a Dask scheduler (it answers as {kind!r})", exit_code=exit_code)
    return reply


DASK_MISSING = "backend 'dask' needs dask[distributed], which is not installed: pip install 'mjcsd[dask]'"


def dask_available() -> bool:
    """Whether dask and distributed are installed: looked up, not imported.

    Dask is an extra (``pip install 'mjcsd[dask]'``); the process and serial backends never
    import it, and only `_run_dask` does, when the dask backend runs.
    """
    return all(importlib.util.find_spec(name) is not None for name in ("dask", "distributed"))


def _connect_dask(address: str, timeout_s: float):
    from dask.distributed import Client

    check_scheduler_reachable(address, timeout_s)
    try:
        return Client(address, timeout=timeout_s)
    except (OSError, TimeoutError) as error:
        raise SweepBackendError(f"cannot connect to the Dask scheduler at {address}: {_one_line(error)}",
                                exit_code=2) from None


class _SchedulerWatch:
    """Asks the scheduler every `DASK_HEARTBEAT_S` who it is and how many workers it has.

    No answer within `timeout_s` (a scheduler alive but hung: its connection stays open, so the
    client's status never changes) ends the sweep; so does a scheduler without a single worker
    for `wait_workers_s`, after saying every `DASK_WAITING_NOTE_S` that it is waiting (always
    shown, progress or not: a wait is never silent).
    """

    def __init__(self, client: Any, where: str, timeout_s: float, wait_workers_s: float):
        self.client, self.where = client, where
        self.timeout_s, self.wait_workers_s = timeout_s, wait_workers_s
        self.asked_at: float | None = None
        self.without_workers_since: float | None = None
        self.noted_at: float | None = None
        self.threads = 0  # the workers' threads at the last answer
        self.hung = False

    def check(self, left: int, *, force: bool = False) -> None:
        now = time.monotonic()
        every = DASK_HEARTBEAT_S if self.without_workers_since is None else DASK_POLL_S  # waiting: look often
        if not force and self.asked_at is not None and now - self.asked_at < every:
            return
        self.asked_at = now
        workers = self._workers(left)
        if workers is None or workers > 0:
            if self.noted_at is not None and workers:
                _note(f"{workers} Dask workers connected at {self.where}; the sweep goes on")
            self.without_workers_since = self.noted_at = None
            return
        self.without_workers_since = self.without_workers_since or now
        waited = now - self.without_workers_since
        if waited >= self.wait_workers_s:
            raise SweepBackendError(
                f"no Dask worker connected to the scheduler at {self.where} in {self.wait_workers_s:g} s; every "
                f"finished run is stored, {left} were not run: start workers (dask worker ADDRESS) and run the "
                "same sweep again to resume", exit_code=1)
        if self.noted_at is None or now - self.noted_at >= DASK_WAITING_NOTE_S:
            self.noted_at = now
            _note(f"waiting for Dask workers at {self.where}: 0 connected, {left} runs waiting; giving up in "
                  f"{self.wait_workers_s - waited:.0f} s (--dask-wait-workers)")

    def _workers(self, left: int) -> int | None:
        """The scheduler's worker count; None when the connection is down (the status check's business)."""
        if getattr(self.client, "status", "running") != "running":
            return None
        try:  # n_workers=0: the counts without every worker's description (a large cluster's is large)
            info = self.client.sync(self.client.scheduler.identity, n_workers=0, callback_timeout=self.timeout_s)
        except (TimeoutError, concurrent.futures.TimeoutError):
            self.hung = True
            raise SweepBackendError(
                f"the Dask scheduler at {self.where} did not answer within {self.timeout_s:g} s (hung, or "
                f"overloaded); every finished run is stored, {left} were not run: run the same sweep again to "
                "resume", exit_code=1) from None
        except Exception:  # noqa: BLE001 - a connection closing now: the status check decides
            return None
        if not isinstance(info, dict) or not isinstance(info.get("n_workers"), int):
            return None
        self.threads = int(info.get("total_threads") or 0)
        return info["n_workers"]


def _note(text: str) -> None:
    from tqdm import tqdm

    tqdm.write(text, file=sys.stderr)


def _close_quickly(client: Any, timeout_s: float) -> None:
    """Close a client without waiting on a scheduler that does not answer (close() would, twice its timeout)."""
    with contextlib.suppress(Exception):
        client.close(timeout=timeout_s)


def _run_dask(run_fn, todo: Sequence[RunSpec], keep: Keep, finish: Finish, jobs: int,
              address: str | None, client: Any, say: Callable[[str], None], *, timeout_s: float | None = None,
              wait_workers_s: float | None = None) -> None:
    timeout_s = DASK_CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    wait_workers_s = DASK_WAIT_WORKERS_S if wait_workers_s is None else wait_workers_s

    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ValueError(DASK_MISSING) from None
    where = address if address is not None else ("the given client" if client is not None else "the local cluster")
    with contextlib.ExitStack() as stack:
        stack.enter_context(_one_thread_per_worker())
        if client is None:
            client = _open_client(stack, address, jobs, timeout_s, Client, LocalCluster)
        watch = _SchedulerWatch(client, where, timeout_s, wait_workers_s)
        pending = deque(todo)
        in_flight: dict[Any, RunSpec] = {}
        disconnected_since: float | None = None

        def check_connection() -> None:
            nonlocal disconnected_since
            status = getattr(client, "status", "running")
            if status == "running":
                disconnected_since = None
                return
            now = time.monotonic()
            disconnected_since = disconnected_since or now
            if status in ("closed", "closing", "failed") or now - disconnected_since > DASK_LOST_TIMEOUT_S:
                raise SweepBackendError(
                    f"lost the Dask scheduler at {where} (client {status}); every finished "
                    f"run is stored, {len(pending) + len(in_flight)} were not run: run the same sweep again to resume",
                    exit_code=1)

        arrivals: queue.SimpleQueue = queue.SimpleQueue()
        try:
            while pending or in_flight:
                check_connection()
                watch.check(len(pending) + len(in_flight))
                window = max(2 * watch.threads, 2 * jobs)  # enough queued work to keep every worker busy
                while pending and len(in_flight) < window and disconnected_since is None:
                    spec = pending.popleft()
                    future = client.submit(_execute, run_fn, spec, keep(spec), pure=False)
                    in_flight[future] = spec
                    _fetch_into(arrivals, client, future)
                arrived = _arrived(arrivals, DASK_POLL_S)
                cancelled = False
                for future, fetched in arrived:
                    spec = in_flight.pop(future)
                    if future.status == "cancelled":
                        # Cancelled by Dask, not by this sweep (a lost scheduler cancels every
                        # future): not a result of the run; submitted again once connected.
                        pending.appendleft(spec)
                        cancelled = True
                        continue
                    try:
                        payload = fetched.result()[0]
                    except Exception as error:  # noqa: BLE001 - a run that kills its workers (KilledWorker)
                        payload = _failure_payload(_one_line(error), type(error).__name__)
                    finish(spec, payload)
                if disconnected_since is None and cancelled:
                    time.sleep(0.1)  # give the client a moment to notice a lost connection
        except BaseException:  # Ctrl-C, a lost or hung scheduler, a store that cannot be written
            # The runs in flight are cancelled (their fetches, which hold them, then end).
            if not watch.hung:  # a hung scheduler would not answer the cancel either
                _cancel_quickly(client, list(in_flight), timeout_s)
            raise


def _open_client(stack: contextlib.ExitStack, address: str | None, jobs: int, timeout_s: float, client_type: Any,
                 cluster_type: Any) -> Any:
    """A client of the scheduler at `address`, else of a local cluster of `jobs` single-threaded
    worker processes; closed when `stack` closes."""
    if address is not None:
        client = _connect_dask(address, timeout_s)
        stack.callback(_close_quickly, client, timeout_s)
        return client
    cluster = stack.enter_context(cluster_type(n_workers=jobs, threads_per_worker=1, processes=True,
                                               dashboard_address=None))
    return stack.enter_context(client_type(cluster))


def _fetch_into(arrivals: queue.SimpleQueue, client: Any, future: Any) -> None:
    """Fetch `future`'s result on the client's event loop, as soon as it is done; then put
    (future, the fetch's concurrent future) into `arrivals`."""
    fetched = asyncio.run_coroutine_threadsafe(client.gather([future], asynchronous=True), client.loop.asyncio_loop)
    fetched.add_done_callback(lambda done: arrivals.put((future, done)))


def _arrived(arrivals: queue.SimpleQueue, timeout_s: float) -> list:
    """Every (future, fetch) in `arrivals`, waiting at most `timeout_s` for the first (none: [])."""
    try:
        arrived = [arrivals.get(timeout=timeout_s)]
    except queue.Empty:
        return []
    while not arrivals.empty():
        arrived.append(arrivals.get())
    return arrived


def _cancel_quickly(client: Any, futures: list[Any], timeout_s: float) -> None:
    """Cancel `futures`, waiting at most `timeout_s` for the scheduler (``Client.cancel`` has no timeout)."""
    import threading

    def cancel() -> None:
        with contextlib.suppress(Exception):
            client.cancel(futures)

    thread = threading.Thread(target=cancel, name="mjcsd-dask-cancel", daemon=True)
    thread.start()
    thread.join(timeout_s)
