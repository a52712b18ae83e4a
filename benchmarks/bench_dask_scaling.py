"""Wall time of the paper's reproduction on a Dask cluster of 1, then 2 workers, and where the client's time goes.

The runs are a slice of `experiments/reproduce_paper.py`'s own sweep: its plan
(`mjcsd.studies.paper.study.build_parts` and `plan_sweep`, by default the parts table1,loe at
``--seeds 3``: the cart-pole Table I episodes under NMPC and the LOE flights, whose time series
the reproduction keeps) through its worker function `run_paper_spec` and `mjcsd.sweep.run_sweep`
with ``backend="dask"``, each sweep into a fresh temporary store.

For each worker count N (``--workers 1 2``) a `distributed.LocalCluster` of N single-threaded
worker processes is started in a child process (so the scheduler's CPU is not counted as the
client's; the sweep reaches it as ``reproduce_paper.py --dask-address`` would, through a client
connected to its address) and warmed: one run of each kind on every worker (imports, numba's
cache, the compiled NMPC library), after one serial sweep of the same runs here that builds the
caches on disk and warms this process's own code.  The figures are steady-state.  Per sweep:

- wall: `run_sweep`'s wall time (from the lock to the result table);
- sum run: the sum of the runs' own wall times in their workers (the store's ``wall_time_s``),
  and worker CPU: the worker processes' CPU seconds over the sweep (psutil);
- efficiency: sum run / (N x wall);
- client CPU: ``time.process_time()`` of this process over the sweep (every thread: the sweep's
  loop in the main thread, the Dask client's IO-loop thread), per run, and split by thread;
- scheduler CPU: the cluster process's (the scheduler and the nannies).

Then one more sweep on the largest cluster under cProfile (not counted in the figures above):
the main thread's wall time in the sweep's steps (waiting for results, storing them, submitting)
and the top ``--profile-top`` functions by own time.  The profiler slows pure-Python code (the
records' JSON encoding) several-fold: the client's CPU is the unprofiled sweeps' figure.  The same runs on the process
backend (``--jobs`` 1 and 2; the pool is started by each sweep, so its start-up and each
worker's first-run loads are in its wall time) follow for comparison unless ``--no-process``.

The machine may be shared: the load average is printed before each sweep; the figures to quote
are the ratios within one invocation.  Nothing here is asserted.

    python benchmarks/bench_dask_scaling.py                       # parts table1,loe, 3 seeds, 1 and 2 workers
    python benchmarks/bench_dask_scaling.py --seeds 10 --parts table1 --repeats 3 --no-process
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import json
import os
import platform
import pstats
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from mjcsd import cli
from mjcsd.studies.paper.config import PARTS, PaperOptions, unwrap_spec
from mjcsd.studies.paper.run import run_paper_spec
from mjcsd.studies.paper.study import build_parts, plan_sweep
from mjcsd.sweep import WORKER_THREAD_VARIABLES, run_sweep

# The main thread's steps of a Dask sweep, as (file, function) in the profile, and what each is.
STEPS = (
    (("distributed/client.py", "wait"), "waiting for a run to finish (distributed.wait)"),
    (("distributed/client.py", "result"), "fetching each result (Future.result)"),
    (("~", "<method 'get' of '_queue.SimpleQueue' objects>"), "waiting for results (fetched on the event loop)"),
    (("distributed/client.py", "gather"), "asking for each result (Client.gather, asynchronous)"),
    (("mjcsd/sweep/run.py", "finish"), "storing each run (record, checksums, atomic writes)"),
    (("distributed/client.py", "submit"), "submitting (Client.submit)"),
    (("mjcsd/sweep/dask_backend.py", "check"), "the scheduler heartbeat (_SchedulerWatch)"),
    (("mjcsd/sweep/run.py", "_open_session"), "opening the session (read and heal the store)"),
    (("mjcsd/sweep/run.py", "_result_table"), "the result table"),
)


def _serve(workers: int) -> None:
    """In the cluster's process: a LocalCluster of `workers` single-threaded worker processes; its
    address on stdout; closed when stdin closes."""
    import logging

    from distributed import LocalCluster

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        print(cluster.scheduler_address, flush=True)
        sys.stdin.read()


class _Cluster:
    """A LocalCluster in a child process (so its scheduler's CPU is not this process's)."""

    def __init__(self, workers: int) -> None:
        import psutil

        environment = dict(os.environ)
        for name in WORKER_THREAD_VARIABLES:  # one BLAS thread per worker, as run_sweep's own workers
            environment.setdefault(name, "1")
        code = ("import sys; sys.path.insert(0, %r); import bench_dask_scaling; bench_dask_scaling._serve(%d)"
                % (str(Path(__file__).parent), workers))
        self.process = subprocess.Popen([sys.executable, "-c", code], env=environment, stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True)
        self.address = self.process.stdout.readline().strip()
        if not self.address:
            self.close()
            raise SystemExit("the LocalCluster's process ended before it gave its address")
        self.psutil = psutil.Process(self.process.pid)

    def cpu(self) -> tuple[float, float]:
        """(the cluster process's CPU s: scheduler and nannies; its worker processes' CPU s)."""
        own = self.psutil.cpu_times()
        workers = 0.0
        for child in self.psutil.children(recursive=True):
            with contextlib.suppress(Exception):
                times = child.cpu_times()
                workers += times.user + times.system
        return own.user + own.system, workers

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.process.stdin.close()
        self.process.wait()


def _thread_cpu() -> dict[str, float]:
    """CPU seconds of each live thread of this process, by name."""
    import psutil

    names = {thread.native_id: thread.name for thread in threading.enumerate()}
    out: dict[str, float] = {}
    for thread in psutil.Process().threads():
        name = names.get(thread.id, f"thread {thread.id}")
        out[name] = out.get(name, 0.0) + thread.user_time + thread.system_time
    return out


def _sum_run_wall(store: Path) -> float:
    return sum(float(json.loads(path.read_text(encoding="utf-8"))["wall_time_s"])
               for path in (store / "runs").glob("*.json"))


def _one_per_kind(specs):
    """The first spec of each run kind: the warm-up."""
    first = {}
    for spec in specs:
        first.setdefault(unwrap_spec(spec)[0], spec)
    return list(first.values())


def _warm_workers(client, specs) -> None:
    """One run of each kind on every worker of `client`'s cluster (pinned to it) as the sweep's worker runs
    it (`mjcsd.sweep.worker._execute`, its time series encoded), its result dropped."""
    from mjcsd.sweep.worker import _execute

    workers = list(client.scheduler_info(n_workers=-1)["workers"])
    futures = [client.submit(_execute, run_paper_spec, spec, True, workers=[worker], allow_other_workers=False,
                             pure=False) for worker in workers for spec in specs]
    client.gather(futures)


def _sweep(specs, keep, *, profile: cProfile.Profile | None = None, cluster: _Cluster | None = None,
           **options) -> dict:
    """One sweep of `specs` into a fresh store; its figures."""
    with tempfile.TemporaryDirectory(prefix="bench_dask_scaling_") as folder:
        store = Path(folder) / "store"
        load = os.getloadavg()[0]
        threads_before = _thread_cpu()
        cluster_before = cluster.cpu() if cluster is not None else None
        children_before = os.times()
        cpu_before = time.process_time()
        started = time.perf_counter()
        if profile is not None:
            profile.enable()
        frame = run_sweep(run_paper_spec, specs, store, keep_timeseries=keep, progress=False, name="paper",
                          **options)
        if profile is not None:
            profile.disable()
        wall = time.perf_counter() - started
        client_cpu = time.process_time() - cpu_before
        children_after = os.times()
        threads_after = _thread_cpu()
        figures = {"runs": frame.attrs["sweep"]["ran"], "wall": wall, "client_cpu": client_cpu,
                   "sum_run": _sum_run_wall(store), "load": load,
                   "threads": {name: cpu - threads_before.get(name, 0.0) for name, cpu in threads_after.items()}}
        errors = frame[frame["outcome"] == "error"]
        if len(errors):
            print(f"  ({len(errors)} runs of this sweep are errors, e.g. {errors['error'].iloc[0]})")
        if cluster is not None:
            scheduler_after, workers_after = cluster.cpu()
            figures["scheduler_cpu"] = scheduler_after - cluster_before[0]
            figures["worker_cpu"] = workers_after - cluster_before[1]
        else:  # the process pool's workers, reaped by the end of the sweep
            figures["worker_cpu"] = ((children_after.children_user + children_after.children_system)
                                     - (children_before.children_user + children_before.children_system))
    return figures


HEADER = (f"{'backend':<8} {'N':>2} {'runs':>5} {'wall s':>7} {'sum run s':>9} {'worker CPU s':>12} "
          f"{'efficiency':>10} {'client CPU s':>12} {'client ms/run':>13} {'sched CPU s':>11} {'load':>5}")


def _row(backend: str, n: int, f: dict) -> str:
    scheduler = f"{f['scheduler_cpu']:11.2f}" if "scheduler_cpu" in f else f"{'-':>11}"
    return (f"{backend:<8} {n:>2} {f['runs']:>5} {f['wall']:7.2f} {f['sum_run']:9.2f} {f['worker_cpu']:12.2f} "
            f"{f['sum_run'] / (n * f['wall']):10.2f} {f['client_cpu']:12.3f} {1e3 * f['client_cpu'] / f['runs']:13.2f} "
            f"{scheduler} {f['load']:5.2f}")


def _threads_line(f: dict) -> str:
    busy = sorted(((cpu, name) for name, cpu in f["threads"].items() if cpu >= 0.005), reverse=True)
    return "           client threads' CPU s: " + ", ".join(f"{name} {cpu:.3f}" for cpu, name in busy)


def _median(rows: list[dict]) -> dict:
    middle = statistics.median(row["wall"] for row in rows)
    return min(rows, key=lambda row: abs(row["wall"] - middle))


def _scaling(label: str, medians: dict[int, dict]) -> None:
    counts = sorted(medians)
    base = counts[0]
    for n in counts[1:]:
        speedup = medians[base]["wall"] / medians[n]["wall"]
        busy = medians[n]["sum_run"] / (n * medians[n]["wall"])
        print(f"{label}: wall({base})/wall({n}) = {speedup:.2f} (ideal {n / base:g}); parallel efficiency "
              f"{speedup * base / n:.2f} (speed-up / ideal), sum run / (N x wall) {busy:.2f}")
    print(f"{label}: client CPU per run " + ", ".join(
        f"N={n}: {1e3 * medians[n]['client_cpu'] / medians[n]['runs']:.2f} ms" for n in counts))


def _print_profile(profile: cProfile.Profile, runs: int, wall: float, top: int) -> None:
    stats = pstats.Stats(profile)
    print(f"\nthe client's main thread under cProfile, one more dask sweep of {runs} runs ({wall:.2f} s wall, "
          "profiled: not in the figures above); cumulative wall s of each step:")
    for (suffix, function), what in STEPS:
        found = [(value[3], value[1]) for (path, _, name), value in stats.stats.items()
                 if name == function and path.replace(os.sep, "/").endswith(suffix)]
        if found:
            cumulative, calls = max(found)
            print(f"  {cumulative:8.3f} s  {calls:6d} calls  {1e3 * cumulative / runs:8.3f} ms/run  {what}")
    print(f"  top {top} functions by own time (s, calls):")
    rows = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)[:top]
    for (path, line, name), (_, calls, own, cumulative, _) in rows:
        where = f"{Path(path).parent.name}/{Path(path).name}:{line}" if line else path
        print(f"  {own:8.3f} s  {calls:6d}  {name}  ({where})")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=cli.int_in(1, cli.MAX_JOBS, why="Dask workers"), nargs="+", default=[1, 2],
                        metavar="N", help="worker counts, each a fresh LocalCluster (default: 1 2)")
    parser.add_argument("--parts", type=cli.choice_list(PARTS), default=["table1", "loe"], metavar="NAMES",
                        help="the reproduction's parts whose runs are swept (default: table1,loe)")
    parser.add_argument("--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"), default=3, metavar="N",
                        help="seeds per condition (default: 3)")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=1,
                        metavar="R", help="sweeps per worker count; the median's is the figure (default: 1)")
    parser.add_argument("--profile-top", type=cli.int_in(0, 200), default=12, metavar="K",
                        help="profile one more sweep on the largest cluster and show K functions (0: none; default 12)")
    parser.add_argument("--no-process", action="store_true", help="leave out the process backend's comparison")
    args = parser.parse_args(argv)
    options = PaperOptions(seeds=args.seeds, omega_max_seeds=args.seeds, vibration_seeds=1, factorial_seeds=1,
                           parts=tuple(args.parts))
    with tempfile.TemporaryDirectory() as folder:
        plan = plan_sweep(build_parts(options, Path(folder) / "store"))
    specs, timeseries = plan.specs, plan.timeseries_keys

    def keep(spec) -> bool:
        return spec.key in timeseries

    counts = sorted(set(args.workers))
    print(f"python {platform.python_version()}, {cli.default_jobs()} cores available, {platform.machine()}; "
          f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (shared machine)")
    print(f"parts {','.join(options.parts)}, {args.seeds} seeds: {len(specs)} runs per sweep "
          f"({len(timeseries)} keep their time series); workers {' '.join(map(str, counts))}; {args.repeats} repeat(s)")
    warm = _one_per_kind(specs)
    started = time.perf_counter()
    _sweep(warm, keep, backend="serial")  # the disk caches (numba, the NMPC library) and this process's code
    print(f"warm-up here: {len(warm)} runs serially in {time.perf_counter() - started:.1f} s\n")

    from dask.distributed import Client

    print(HEADER)
    dask_medians: dict[int, dict] = {}
    profiled = None
    for n in counts:
        cluster = _Cluster(n)
        try:
            with Client(cluster.address, timeout=30) as client:
                client.wait_for_workers(n, timeout=60)
                started = time.perf_counter()
                _warm_workers(client, warm)
                print(f"{'':<8} {n:>2} warm-up: {len(warm)} runs on each of {n} workers in "
                      f"{time.perf_counter() - started:.1f} s")
                rows = []
                for _ in range(args.repeats):
                    rows.append(_sweep(specs, keep, cluster=cluster, backend="dask", dask_client=client))
                    print(_row("dask", n, rows[-1]))
                    print(_threads_line(rows[-1]))
                dask_medians[n] = _median(rows)
                if args.profile_top and n == counts[-1]:
                    profile = cProfile.Profile()
                    profiled = (profile, _sweep(specs, keep, profile=profile, cluster=cluster, backend="dask",
                                                dask_client=client))
        finally:
            cluster.close()
    process_medians: dict[int, dict] = {}
    if not args.no_process:
        for n in counts:
            rows = [_sweep(specs, keep, backend="process", jobs=n) for _ in range(args.repeats)]
            for row in rows:
                print(_row("process", n, row))
                print(_threads_line(row))
            process_medians[n] = _median(rows)
    print()
    if len(counts) > 1:
        _scaling("dask", dask_medians)
        if process_medians:
            _scaling("process", process_medians)
    if profiled is not None:
        profile, figures = profiled
        _print_profile(profile, figures["runs"], figures["wall"], args.profile_top)
    print(f"\nload average at the end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
