"""The Dask backend: a cluster at an address, a given client, or a local cluster; a scheduler that cannot
be reached or is lost ends the sweep with `SweepBackendError`, every finished run stored.  Dask is an
extra (``mjcsd[dask]``): imported only when this backend runs."""

from __future__ import annotations

import concurrent.futures
import contextlib
import importlib.util
import re
import socket
import time
from collections import deque
from typing import Any, Callable, Sequence

from mjcsd.sweep.errors import SweepBackendError
from mjcsd.sweep.process import Finish, Keep, _failure_payload
from mjcsd.sweep.specs import RunSpec
from mjcsd.sweep.worker import _execute, _one_line, _one_thread_per_worker

DASK_CONNECT_TIMEOUT_S = 10.0  # to reach a scheduler, and to reconnect to one that went away
DASK_LOST_TIMEOUT_S = 45.0  # a client not connected for this long ends the sweep (Dask's own reconnect gives up sooner)
DASK_POLL_S = 1.0  # how often the sweep looks at its connection while it waits for runs


def _scheduler_host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a TCP scheduler address (``tcp://``, ``tls://`` or bare ``HOST:PORT``), else None."""
    match = re.fullmatch(r"(?:(tcp|tls)://)?\[?([^\s\[\]/]+?)\]?:(\d+)/?", address.strip())
    if match is None or ("://" in address and match.group(1) is None):
        return None
    return match.group(2), int(match.group(3))


def check_scheduler_reachable(address: str, timeout_s: float = DASK_CONNECT_TIMEOUT_S) -> None:
    """Refuse at once an address where nothing listens (Dask would retry for its whole timeout)."""
    host_port = _scheduler_host_port(address)
    if host_port is None:
        return  # another transport (inproc://, ucx://): left to Dask
    try:
        with socket.create_connection(host_port, timeout=timeout_s):
            pass
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise SweepBackendError(f"no Dask scheduler reachable at {address}: {reason}", exit_code=2) from None


DASK_MISSING = "backend 'dask' needs dask[distributed], which is not installed: pip install 'mjcsd[dask]'"


def dask_available() -> bool:
    """Whether dask and distributed are installed: looked up, not imported.

    Dask is an extra (``pip install 'mjcsd[dask]'``); the process and serial backends never
    import it, and only `_run_dask` does, when the dask backend runs.
    """
    return all(importlib.util.find_spec(name) is not None for name in ("dask", "distributed"))


def _connect_dask(address: str):
    from dask.distributed import Client

    check_scheduler_reachable(address)
    try:
        return Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as error:
        raise SweepBackendError(f"cannot connect to the Dask scheduler at {address}: {_one_line(error)}",
                                exit_code=2) from None


def _run_dask(run_fn, todo: Sequence[RunSpec], keep: Keep, finish: Finish, jobs: int,
              address: str | None, client: Any, say: Callable[[str], None]) -> None:
    try:
        from dask.distributed import Client, LocalCluster, wait
    except ImportError:
        raise ValueError(DASK_MISSING) from None
    with contextlib.ExitStack() as stack:
        stack.enter_context(_one_thread_per_worker())
        if client is None:
            if address is not None:
                client = stack.enter_context(_connect_dask(address))
            else:
                cluster = stack.enter_context(LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                                                           dashboard_address=None))
                client = stack.enter_context(Client(cluster))
        threads = sum(client.nthreads().values()) or jobs
        window = max(2 * threads, 2 * jobs)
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
                    f"lost the Dask scheduler at {address or 'the given client'} (client {status}); every finished "
                    f"run is stored, {len(pending) + len(in_flight)} were not run: run the same sweep again to resume",
                    exit_code=1)

        try:
            while pending or in_flight:
                check_connection()
                while pending and len(in_flight) < window and disconnected_since is None:
                    spec = pending.popleft()
                    in_flight[client.submit(_execute, run_fn, spec, keep(spec), pure=False)] = spec
                try:
                    done, _ = wait(list(in_flight), timeout=DASK_POLL_S, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    continue
                except concurrent.futures.CancelledError:  # Dask's wait raises when a future was cancelled
                    done = [future for future in in_flight if future.done()]
                for future in done:
                    spec = in_flight.pop(future)
                    if future.status == "cancelled":
                        # Cancelled by Dask, not by this sweep (a lost scheduler cancels every
                        # future): not a result of the run; submitted again once connected.
                        pending.appendleft(spec)
                        continue
                    try:
                        payload = future.result()
                    except Exception as error:  # noqa: BLE001 - a run that kills its workers (KilledWorker)
                        payload = _failure_payload(_one_line(error), type(error).__name__)
                    finish(spec, payload)
                if disconnected_since is None and any(f.status == "cancelled" for f in done):
                    time.sleep(0.1)  # give the client a moment to notice a lost connection
        except KeyboardInterrupt:
            with contextlib.suppress(Exception):
                client.cancel(list(in_flight))
            raise
        except SweepBackendError:
            with contextlib.suppress(Exception):
                client.cancel(list(in_flight))
            raise
