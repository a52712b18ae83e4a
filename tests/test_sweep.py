"""The sweep runner: keys, grids, the store (atomic, resumable, never mixed), errors, and backend equivalence."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjcsd import sweep
from mjcsd.sweep import store as sweep_store
from mjcsd.sweep import RunResult, RunSpec, grid, load_results, load_timeseries, run_sweep

sys.path.insert(0, str(Path(__file__).parent))
import _sweep_fixtures as fixtures  # noqa: E402 - worker processes import it by this name too

CONDITIONS = {"d=0.5": {"scale": 0.5}, "d=2.5": {"scale": 2.5}, "lemniscate/lambda=0.8": {"scale": 1.0}}


@pytest.fixture(autouse=True)
def _importable_fixtures(monkeypatch):
    # Spawned workers must find `_sweep_fixtures` by name, as the parent does.
    tests = str(Path(__file__).parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [tests, os.environ.get("PYTHONPATH")])))


def _sorted(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.sort_values(["condition", "seed"]).reset_index(drop=True)


def _stored_files(store: Path) -> list[str]:
    return sorted(str(path.relative_to(store)) for path in store.rglob("*") if path.is_file())


# --- RunSpec and grid ----------------------------------------------------------------------------

def test_key_is_file_name_safe_readable_and_sensitive_to_every_field():
    spec = RunSpec("lemniscate/lambda=0.8", {"loe": 0.2, "trajectory": "lemniscate"}, 7)
    assert re.fullmatch(r"[A-Za-z0-9._=+-]+", spec.key)
    assert spec.key.startswith("lemniscate_lambda=0.8-s7-")
    others = [RunSpec("lemniscate/lambda=0.8", {"loe": 0.3, "trajectory": "lemniscate"}, 7),
              RunSpec("lemniscate/lambda=0.8", {"loe": 0.2, "trajectory": "lemniscate"}, 8),
              RunSpec("lemniscate-lambda=0.8", {"loe": 0.2, "trajectory": "lemniscate"}, 7),
              RunSpec("lemniscate/lambda=0.8", {"loe": 0.2, "trajectory": "lemniscate", "extra": 1}, 7)]
    assert len({spec.key, *(other.key for other in others)}) == 5


def test_key_ignores_representation_but_not_value():
    a = RunSpec("c", {"b": (1.0, 2.0), "a": np.float64(0.5)}, np.int64(3))
    b = RunSpec("c", {"a": 0.5, "b": [1.0, 2.0]}, 3)
    assert a == b and a.key == b.key and hash(a) == hash(b)
    assert a.params == {"a": 0.5, "b": [1.0, 2.0]} and type(a.seed) is int


def test_key_is_the_same_in_another_process():
    spec = RunSpec("d=2.5", {"gravity_scale": 2.5, "duration_s": 10.0, "nested": {"x": [1, 2]}}, 42)
    code = ("from mjcsd.sweep import RunSpec; "
            "print(RunSpec('d=2.5', {'nested': {'x': [1, 2]}, 'duration_s': 10.0, 'gravity_scale': 2.5}, 42).key)")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": "123"})
    assert other.stdout.strip() == spec.key


@pytest.mark.parametrize("condition, params, seed, fragment", [
    ("", {}, 0, "non-empty"),
    ("a\nb", {}, 0, "one line"),
    ("c", {}, -1, "non-negative"),
    ("c", {}, True, "integer"),
    ("c", {}, 1.5, "integer"),
    ("c", {"x": float("nan")}, 0, "finite"),
    ("c", {"x": object()}, 0, "JSON"),
    ("c", {"seed": 1}, 0, "reserved"),
    ("c", [("x", 1)], 0, "mapping"),
])
def test_bad_specs_are_refused(condition, params, seed, fragment):
    with pytest.raises(ValueError, match=re.escape(fragment)):
        RunSpec(condition, params, seed)


def test_grid_is_condition_major_and_validates():
    specs = grid(CONDITIONS, 2)
    assert [(spec.condition, spec.seed) for spec in specs] == [
        ("d=0.5", 0), ("d=0.5", 1), ("d=2.5", 0), ("d=2.5", 1), ("lemniscate/lambda=0.8", 0),
        ("lemniscate/lambda=0.8", 1)]
    assert [spec.seed for spec in grid([("b", {}), ("a", {})], [10, 3])] == [10, 3, 10, 3]
    with pytest.raises(ValueError, match="unique"):
        grid([("a", {}), ("a", {"x": 1})], 1)
    with pytest.raises(ValueError, match="positive"):
        grid(CONDITIONS, 0)
    with pytest.raises(ValueError, match="unique"):
        grid(CONDITIONS, [1, 1])
    with pytest.raises(ValueError, match="at least one condition"):
        grid({}, 1)


def test_conditions_product_names_every_combination():
    conditions = sweep.conditions_product({"trajectory": ["hover", "lemniscate"], "loss_of_effectiveness": [0.0, 0.8]},
                                          fixed={"duration_s": 20.0})
    assert list(conditions) == ["trajectory=hover/loss_of_effectiveness=0.0", "trajectory=hover/loss_of_effectiveness=0.8",
                                "trajectory=lemniscate/loss_of_effectiveness=0.0",
                                "trajectory=lemniscate/loss_of_effectiveness=0.8"]
    assert conditions["trajectory=lemniscate/loss_of_effectiveness=0.8"] == {
        "trajectory": "lemniscate", "loss_of_effectiveness": 0.8, "duration_s": 20.0}
    assert list(sweep.conditions_product({"d": [0.1 + 0.2, 0.3]})) == ["d=0.30000000000000004", "d=0.3"]
    assert len(grid(conditions, 3)) == 12
    with pytest.raises(ValueError, match="repeat the axes"):
        sweep.conditions_product({"d": [1.0]}, fixed={"d": 2.0})
    with pytest.raises(ValueError, match="appears twice"):
        sweep.conditions_product({"d": [1.0, 1.0]})
    with pytest.raises(ValueError, match="no values"):
        sweep.conditions_product({"d": []})


# --- the store -----------------------------------------------------------------------------------

def test_serial_sweep_stores_one_file_per_run_and_returns_the_table(tmp_path):
    specs = grid(CONDITIONS, 3)
    frame = run_sweep(fixtures.noisy_mean, specs, tmp_path / "store", backend="serial", progress=False)
    assert list(frame.columns[:4]) == ["key", "condition", "seed", "scale"]
    assert {"outcome", "mean", "peak", "median_ac1"} <= set(frame.columns) and "error" not in frame.columns
    assert list(frame["key"]) == [spec.key for spec in specs]  # in the order asked for
    expected = fixtures.noisy_mean(specs[4])
    assert frame.loc[4, "mean"] == expected["mean"] and frame.loc[4, "peak"] == expected["peak"]
    assert frame.loc[frame.condition == "d=2.5", "median_ac1"].isna().all()  # NaN survives the JSON store

    store = tmp_path / "store"
    assert _stored_files(store) == sorted([".lock", "sweep.json"] + [f"runs/{spec.key}.json" for spec in specs])
    record = json.loads((store / "runs" / f"{specs[0].key}.json").read_text())
    assert record["spec"] == {"condition": "d=0.5", "params": {"scale": 0.5}, "seed": 0}
    assert record["status"] == "done" and record["summary"]["mean"] == frame.loc[0, "mean"]
    description = json.loads((store / "sweep.json").read_text())
    assert description["name"] == "store"
    (session,) = description["sessions"]
    assert session["status"] == "completed" and session["requested"] == 9 and session["ran"] == 9
    assert {"mjcsd", "mujoco", "numpy", "python"} <= set(session["versions"])
    pd.testing.assert_frame_equal(load_results(store), _sorted(frame))
    assert frame.attrs["sweep"] == {"store": str(store), "requested": 9, "skipped": 0, "ran": 9, "errors": 0}


def test_rerun_skips_finished_runs_and_says_so(tmp_path, capsys):
    store = tmp_path / "store"
    calls: list[RunSpec] = []

    def counting(spec):
        calls.append(spec)
        return fixtures.noisy_mean(spec)

    specs = grid(CONDITIONS, 4)
    first = run_sweep(counting, specs[:5], store, backend="serial", progress=False)
    assert len(calls) == 5 and len(first) == 5
    capsys.readouterr()
    calls.clear()
    full = run_sweep(counting, specs, store, backend="serial", progress=True)
    assert [spec.key for spec in calls] == [spec.key for spec in specs[5:]]
    assert "12 runs, 5 already in" in capsys.readouterr().err
    assert full.attrs["sweep"]["skipped"] == 5 and full.attrs["sweep"]["ran"] == 7
    fresh = run_sweep(fixtures.noisy_mean, specs, tmp_path / "fresh", backend="serial", progress=False)
    pd.testing.assert_frame_equal(full, fresh, check_like=False)
    calls.clear()
    run_sweep(counting, specs, store, backend="serial", progress=False)
    assert calls == []
    assert [session["skipped"] for session in json.loads((store / "sweep.json").read_text())["sessions"]] == [0, 5, 12]


def test_an_interrupted_sweep_keeps_finished_runs_and_resumes(tmp_path):
    store = tmp_path / "store"
    specs = grid({"only": {"scale": 1.0}}, 6)
    with pytest.raises(sweep.SweepInterrupted, match="3 of 6 runs are stored") as interrupt:
        run_sweep(fixtures.interrupted_at_seed_3, specs, store, backend="serial", progress=False)
    assert isinstance(interrupt.value, KeyboardInterrupt) and interrupt.value.stored == 3
    assert _stored_files(store / "runs") == sorted(f"{spec.key}.json" for spec in specs[:3])
    assert json.loads((store / "sweep.json").read_text())["sessions"][-1]["status"] == "interrupted"

    resumed = run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False)
    assert resumed.attrs["sweep"]["skipped"] == 3 and resumed.attrs["sweep"]["ran"] == 3
    fresh = run_sweep(fixtures.noisy_mean, specs, tmp_path / "fresh", backend="serial", progress=False)
    pd.testing.assert_frame_equal(resumed, fresh)


def test_an_interrupt_during_a_write_leaves_no_partial_file(tmp_path, monkeypatch):
    store = tmp_path / "store"
    specs = grid({"only": {"scale": 1.0}}, 5)
    real_replace = os.replace
    renames = {"count": 0}

    def replace_then_interrupt(source, target):
        if str(target).endswith(".json") and "runs" in str(target):
            renames["count"] += 1
            if renames["count"] == 3:
                raise KeyboardInterrupt  # Ctrl-C exactly while the third record is being written
        return real_replace(source, target)

    monkeypatch.setattr(os, "replace", replace_then_interrupt)
    with pytest.raises(sweep.SweepInterrupted):
        run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False)
    monkeypatch.setattr(os, "replace", real_replace)
    files = _stored_files(store)
    assert not [name for name in files if name.endswith(".tmp")]
    assert [name for name in files if name.startswith("runs/")] == sorted(f"runs/{s.key}.json" for s in specs[:2])
    for name in files:
        if name.endswith(".json"):
            json.loads((store / name).read_text())  # every file there is complete
    assert run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False).attrs["sweep"]["ran"] == 3


def test_a_record_whose_spec_differs_from_its_key_is_an_error(tmp_path):
    store = tmp_path / "store"
    specs = grid({"d=1.0": {"scale": 1.0}}, 2)
    run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False)
    path = store / "runs" / f"{specs[0].key}.json"
    record = json.loads(path.read_text())
    record["spec"]["params"]["scale"] = 1.5  # a foreign record (intact: its checksum holds) under the same key
    record["checksum"] = sweep_store._record_checksum(record)
    path.write_text(json.dumps(record))
    with pytest.raises(sweep.StoreConflict, match=f"holds the spec of key .* not {specs[0].key}"):
        run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False)
    with pytest.raises(ValueError, match="holds the spec"):
        load_results(store)


def test_the_same_condition_with_other_parameters_is_never_mixed_in(tmp_path):
    store = tmp_path / "store"
    run_sweep(fixtures.noisy_mean, grid({"d=2.5": {"scale": 2.5, "samples": 200}}, 2), store,
              backend="serial", progress=False)
    with pytest.raises(sweep.StoreConflict, match="already holds condition 'd=2.5' seed 0 with parameters"):
        run_sweep(fixtures.noisy_mean, grid({"d=2.5": {"scale": 2.5, "samples": 400}}, 2), store,
                  backend="serial", progress=False)
    # another condition name, or more seeds of the same condition, are fine
    frame = run_sweep(fixtures.noisy_mean, grid({"d=2.5": {"scale": 2.5, "samples": 200}}, 3), store,
                      backend="serial", progress=False)
    assert frame.attrs["sweep"]["skipped"] == 2


def test_bad_arguments_are_refused(tmp_path):
    specs = grid({"a": {"scale": 1.0}}, 2)
    with pytest.raises(ValueError, match="requested twice"):
        run_sweep(fixtures.noisy_mean, specs + specs[:1], tmp_path, backend="serial")
    with pytest.raises(ValueError, match="backend"):
        run_sweep(fixtures.noisy_mean, specs, tmp_path, backend="threads")
    with pytest.raises(ValueError, match="jobs"):
        run_sweep(fixtures.noisy_mean, specs, tmp_path, jobs=0)
    with pytest.raises(ValueError, match="backend='dask'"):
        run_sweep(fixtures.noisy_mean, specs, tmp_path, dask_address="tcp://127.0.0.1:1")
    with pytest.raises(ValueError, match="picklable"):
        run_sweep(lambda spec: {}, specs, tmp_path, backend="process", jobs=1)
    with pytest.raises(ValueError, match="RunSpec"):
        run_sweep(fixtures.noisy_mean, [("a", {}, 0)], tmp_path, backend="serial")
    with pytest.raises(ValueError, match="not a sweep store"):
        load_results(tmp_path / "nothing")


def test_a_second_writer_is_refused(tmp_path):
    store = tmp_path / "store"
    store.mkdir()
    with sweep_store._store_lock(store):
        with pytest.raises(sweep.StoreBusy):
            run_sweep(fixtures.noisy_mean, grid({"a": {"scale": 1.0}}, 1), store, backend="serial", progress=False)


# --- errors --------------------------------------------------------------------------------------

def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path, capsys):
    store = tmp_path / "store"
    specs = grid({"a": {"scale": 1.0}}, 4)
    frame = run_sweep(fixtures.fails_on_odd_seeds, specs, store, backend="serial", progress=True)
    assert list(frame["outcome"]) == ["stable", "error", "stable", "error"]
    assert frame.loc[1, "error"] == "ZeroDivisionError: seed 1 is odd" and pd.isna(frame.loc[0, "error"])
    assert frame.attrs["sweep"]["errors"] == 2
    assert "error in a seed 3: ZeroDivisionError: seed 3 is odd" in capsys.readouterr().err
    record = json.loads((store / "runs" / f"{specs[1].key}.json").read_text())
    assert record["status"] == "error" and record["summary"] is None
    assert "fails_on_odd_seeds" in record["error"]["traceback"] and "ZeroDivisionError" in record["error"]["traceback"]

    kept = run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False, retry_errors=False)
    assert kept.attrs["sweep"]["ran"] == 0 and kept.attrs["sweep"]["errors"] == 2
    retried = run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False)
    assert retried.attrs["sweep"]["ran"] == 2 and (retried["outcome"] == "stable").all()
    assert "error" not in retried.columns


def test_a_summary_that_cannot_be_stored_is_that_runs_error(tmp_path):
    frame = run_sweep(fixtures.unstorable_summary, grid({"a": {}}, 1), tmp_path, backend="serial", progress=False)
    assert frame.loc[0, "outcome"] == "error" and "not JSON serialisable" in frame.loc[0, "error"]


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_sys_exit_in_a_run_is_that_runs_error(tmp_path, backend):
    frame = run_sweep(fixtures.calls_sys_exit, grid({"a": {}}, 2), tmp_path, backend=backend, jobs=1, progress=False)
    assert list(frame["outcome"]) == ["error", "error"] and set(frame["error"]) == {"SystemExit: solver gave up"}


def test_process_backend_records_errors_and_a_dying_worker(tmp_path):
    specs = grid({"a": {"scale": 1.0}}, 5)
    frame = run_sweep(fixtures.dies_on_seed_2, specs, tmp_path / "store", backend="process", jobs=2, progress=False)
    assert list(frame["outcome"]) == ["stable", "stable", "error", "stable", "stable"]
    assert "worker process running this run died" in frame.loc[2, "error"]
    assert frame.loc[3, "mean"] == fixtures.noisy_mean(specs[3])["mean"]


def test_ctrl_c_on_a_process_sweep_exits_130_keeps_finished_runs_and_resumes(tmp_path):
    store = tmp_path / "store"
    runs, sleep_s = 10, 0.4
    script = Path(fixtures.__file__)
    child = subprocess.Popen([sys.executable, str(script), str(store), str(runs), str(sleep_s)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while len(list((store / "runs").glob("*.json"))) < 2 and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.05)
    os.killpg(child.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole process group
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 130, stderr
    last = stderr.strip().splitlines()[-1]
    assert re.fullmatch(rf"interrupted: (\d+) of {runs} runs are stored in .*; run the same sweep again to resume",
                        last), stderr
    assert "Traceback" not in stderr
    stored = int(re.search(r"interrupted: (\d+)", last).group(1))
    assert 2 <= stored < runs and len(list((store / "runs").glob("*.json"))) == stored
    assert not list(store.rglob("*.tmp"))
    deadline = time.monotonic() + 10  # workers and the resource tracker exit once their pipes close
    while _live_processes_in_group(child.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _live_processes_in_group(child.pid) == []  # no worker outlived the sweep
    specs = grid({"slow": {"scale": 1.0, "sleep_s": sleep_s}}, runs)
    resumed = run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False)
    assert resumed.attrs["sweep"]["skipped"] == stored


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's prctl")
def test_workers_of_a_killed_sweep_do_not_outlive_it(tmp_path):
    # kill -9 of the sweep's own process: it cannot shut its pool down, so the workers must
    # notice by themselves (mjcsd.sweep._exit_with_parent) instead of sleeping forever.
    store = tmp_path / "store"
    child = subprocess.Popen([sys.executable, str(Path(fixtures.__file__)), str(store), "40", "0.4"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 60
    while len(list((store / "runs").glob("*.json"))) < 2 and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.05)
    assert len(_live_processes_in_group(child.pid)) >= 3  # the sweep, its two workers (and the tracker)
    child.kill()
    child.wait(timeout=10)
    deadline = time.monotonic() + 15
    while _live_processes_in_group(child.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _live_processes_in_group(child.pid) == []


def _live_processes_in_group(group: int) -> list[int]:
    """Processes of process group `group` that are not zombies (exited, waiting to be reaped by init)."""
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc")
    live = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == group and fields[0] != "Z":
            live.append(int(stat.parent.name))
    return live


# --- backends ------------------------------------------------------------------------------------

def test_results_do_not_depend_on_backend_or_jobs(tmp_path):
    specs = grid(CONDITIONS, 4)
    serial = run_sweep(fixtures.noisy_mean, specs, tmp_path / "serial", backend="serial", progress=False)
    processes = run_sweep(fixtures.noisy_mean, specs, tmp_path / "process", backend="process", jobs=2,
                          progress=False)
    pd.testing.assert_frame_equal(_sorted(serial), _sorted(processes))
    pd.testing.assert_frame_equal(serial, processes)  # and in the order asked for
    pd.testing.assert_frame_equal(load_results(tmp_path / "serial"), load_results(tmp_path / "process"))


def test_process_workers_run_single_threaded_blas_and_the_parent_is_left_alone(tmp_path, monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")  # a setting of the user's own is kept
    frame = run_sweep(fixtures.worker_environment, grid({"a": {}}, 4), tmp_path, backend="process", jobs=2,
                      progress=False)
    assert set(frame["omp_threads"]) == {"1"} and set(frame["openblas_threads"]) == {"3"}
    assert os.getpid() not in set(frame["pid"])
    assert "OMP_NUM_THREADS" not in os.environ and os.environ["OPENBLAS_NUM_THREADS"] == "3"


def test_dask_backend_on_a_local_in_process_cluster(tmp_path):
    from dask import distributed  # from the test extra: pip install -e ".[test]"; never skipped
    specs = grid(CONDITIONS, 2)
    serial = run_sweep(fixtures.fails_on_odd_seeds, specs, tmp_path / "serial", backend="serial", progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        dask = run_sweep(fixtures.fails_on_odd_seeds, specs, tmp_path / "dask", backend="dask", dask_client=client,
                         progress=False)
    pd.testing.assert_frame_equal(serial, dask)
    assert json.loads((tmp_path / "dask" / "sweep.json").read_text())["sessions"][0]["backend"] == "dask"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                                  dashboard_address=None) as cluster:
        by_address = run_sweep(fixtures.fails_on_odd_seeds, specs, tmp_path / "address", backend="dask",
                               dask_address=cluster.scheduler_address, progress=False)
    pd.testing.assert_frame_equal(serial, by_address)


def test_dask_backend_runs_on_a_given_client_that_is_not_the_default_one(tmp_path):
    """The sweep uses the client it is given, not Dask's default client (there is none here)."""
    from dask import distributed  # noqa: F401 - the test extra installs it; never skipped
    specs = grid(CONDITIONS, 2)
    serial = run_sweep(fixtures.noisy_mean, specs, tmp_path / "serial", backend="serial", progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster, set_as_default=False) as client:
            dask = run_sweep(fixtures.noisy_mean, specs, tmp_path / "dask", backend="dask", dask_client=client,
                             progress=False)
    pd.testing.assert_frame_equal(serial, dask)


@pytest.mark.slow
def test_dask_backend_with_its_own_local_cluster_of_processes(tmp_path):
    from dask import distributed  # noqa: F401 - the test extra installs it; never skipped
    specs = grid(CONDITIONS, 2)
    serial = run_sweep(fixtures.noisy_mean, specs, tmp_path / "serial", backend="serial", progress=False)
    dask = run_sweep(fixtures.noisy_mean, specs, tmp_path / "dask", backend="dask", jobs=2, progress=False)
    pd.testing.assert_frame_equal(serial, dask)



@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the GIL is held by a libc sleep through ctypes")
def test_a_dask_worker_that_cannot_hand_results_over_holds_back_no_other_run(tmp_path, monkeypatch):
    """The results are fetched concurrently, not one at a time by the sweep's loop: while one worker
    cannot hand a finished run over (its GIL held for 3 s, as by a compiled kernel of its next run),
    the other worker's runs go on being stored.  The blocker's worker takes the GIL while the client
    is busy storing the run "first" (slowed to 1 s here), so the client asks for the blocker's result
    only once that worker cannot answer.  Fetched in the sweep's loop, that one result held every
    other run back until the GIL was released (only "first" was stored meanwhile)."""
    from dask import distributed  # noqa: F401 - the test extra installs it; never skipped
    from mjcsd.sweep import run as sweep_run

    marker = tmp_path / "blocker"
    specs = [RunSpec("blocker", {"sleep_s": 0.2, "hold_after_s": 0.3, "hold_s": 3.0, "marker": str(marker)}, 0),
             RunSpec("first", {}, 0), *(RunSpec("short", {"sleep_s": 0.05}, seed) for seed in range(30))]
    stored_while_held = []
    write = sweep_run.write_json_atomic

    def write_noting_the_hold(path, record):
        if record["spec"]["condition"] == "first":
            time.sleep(1.0)
        if marker.with_suffix(".held").exists() and not marker.with_suffix(".released").exists():
            stored_while_held.append(record["spec"]["condition"])
        return write(path, record)

    monkeypatch.setattr(sweep_run, "write_json_atomic", write_noting_the_hold)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        client.wait_for_workers(2)
        frame = run_sweep(fixtures.holds_its_workers_gil_after_returning, specs, tmp_path / "store",
                          backend="dask", dask_client=client, progress=False)
    assert set(frame["outcome"]) == {"stable"} and marker.with_suffix(".released").exists()
    assert stored_while_held.count("short") >= 10, stored_while_held

# Dask is the extra mjcsd[dask]: a Python where it is not installed (sys.modules entries of None
# make `import dask` fail and `importlib.util.find_spec` find nothing, as on such a machine).
_WITHOUT_DASK = "import sys; sys.modules['dask'] = None; sys.modules['distributed'] = None; "


def test_without_dask_the_process_backend_runs_and_never_imports_it(tmp_path):
    code = _WITHOUT_DASK + (
        "import sys; from mjcsd import sweep; import _sweep_fixtures as fixtures; "
        "assert not sweep.dask_available(); "
        f"frame = sweep.run_sweep(fixtures.noisy_mean, sweep.grid({{'a': {{'scale': 1.0}}}}, 2), {str(tmp_path)!r}, "
        "backend='process', jobs=2, progress=False); print(len(frame), frame['outcome'].tolist())")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "2 ['stable', 'stable']"
    # And in this (test) environment, where Dask is installed, a process sweep leaves it unimported.
    code = ("import sys; from mjcsd import sweep; import _sweep_fixtures as fixtures; "
            f"sweep.run_sweep(fixtures.noisy_mean, sweep.grid({{'a': {{'scale': 1.0}}}}, 2), {str(tmp_path / 'b')!r}, "
            "backend='process', jobs=2, progress=False); print(sweep.dask_available(), 'dask' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True False"


def test_without_dask_the_dask_backend_is_refused_in_one_line(tmp_path):
    """The library raises a ValueError naming the extra; a command line ends with that one line, exit 2."""
    code = _WITHOUT_DASK + (
        "from mjcsd import sweep; import _sweep_fixtures as fixtures; "
        f"sweep.run_sweep(fixtures.noisy_mean, sweep.grid({{'a': {{'scale': 1.0}}}}, 1), {str(tmp_path / 'lib')!r}, "
        "backend='dask', progress=False)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1] == f"ValueError: {sweep.DASK_MISSING}"
    assert "pip install 'mjcsd[dask]'" in sweep.DASK_MISSING
    script = Path(__file__).resolve().parents[1] / "experiments" / "cartpole_destabilize.py"
    out = tmp_path / "study"
    # As `python script.py` does: the script's folder first on sys.path.
    code = _WITHOUT_DASK + (f"import runpy; sys.argv = [{str(script)!r}, '--seeds', '1', '--backend', 'dask', "
                            f"'--out', {str(out)!r}]; sys.path.insert(0, {str(script.parent)!r}); "
                            "runpy.run_path(sys.argv[0], run_name='__main__')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr == ("cartpole_destabilize.py: error: backend 'dask' needs dask[distributed], which is not "
                           "installed: pip install 'mjcsd[dask]'\n")
    assert not out.exists()


# --- time series and run-function results --------------------------------------------------------

def test_time_series_are_kept_when_asked_and_resume_fills_them_in(tmp_path):
    store = tmp_path / "store"
    specs = grid({"a": {"scale": 1.0}, "b": {"scale": 2.0}}, 2)
    run_sweep(fixtures.with_timeseries, specs, store, backend="serial", progress=False)
    assert not (store / "timeseries").exists()  # not asked for: dropped in the worker
    frame = run_sweep(fixtures.with_timeseries, specs, store, backend="process", jobs=2, progress=False,
                      keep_timeseries=True)
    assert frame.attrs["sweep"]["ran"] == 4  # stored runs lacking their time series are run again
    for spec, last in zip(specs, frame["last"]):
        series = load_timeseries(store, spec.key)
        pd.testing.assert_frame_equal(series, fixtures.with_timeseries(spec).timeseries)
        assert series["u_act"].iloc[-1] == last
    again = run_sweep(fixtures.with_timeseries, specs, store, backend="serial", progress=False, keep_timeseries=True)
    assert again.attrs["sweep"]["ran"] == 0
    with pytest.raises(ValueError, match="no time series"):
        load_timeseries(store, "missing-key")


def test_time_series_of_some_runs_only(tmp_path):
    specs = grid({"a": {"scale": 1.0}}, 4)
    frame = run_sweep(fixtures.with_timeseries, specs, tmp_path, backend="serial", progress=False,
                      keep_timeseries=lambda spec: spec.seed < 2)
    assert sorted(path.stem for path in (tmp_path / "timeseries").glob("*.parquet")) == sorted(
        spec.key for spec in specs[:2])
    again = run_sweep(fixtures.with_timeseries, specs, tmp_path, backend="serial", progress=False,
                      keep_timeseries=lambda spec: spec.seed < 3)
    assert again.attrs["sweep"]["ran"] == 1  # only seed 2 lacked the series now asked for
    pd.testing.assert_frame_equal(frame, again)


def _episode_record(spec: RunSpec):
    from mjcsd.episode import EpisodeRecord, IndicatorSettings

    rng = np.random.default_rng(spec.seed)
    n = 60
    signal = rng.standard_normal((n, 1))
    return EpisodeRecord(
        outcome="stable", nominal_outcome="stable", failure_time_s=None, failure_reason=None,
        time=0.01 * np.arange(1, n + 1), log={"u_act": signal[:, 0], "qpos": rng.standard_normal((n, 2))},
        monitored=signal, ac1=np.full((n, 1), 0.5), indicator=IndicatorSettings(3, 24, ("u_act",)),
        seed=spec.seed, duration_s=0.6, wall_time_s=0.0, metadata={"gravity_scale": spec.params["d"]})


def test_an_episode_record_is_stored_by_its_summary_and_frame(tmp_path):
    specs = grid({"d=1.0": {"d": 1.0}}, 2)
    frame = run_sweep(_episode_record, specs, tmp_path, backend="serial", progress=False, keep_timeseries=True)
    assert list(frame["median_ac1_u_act"]) == [0.5, 0.5] and list(frame["gravity_scale"]) == [1.0, 1.0]
    assert "result_seed" not in frame.columns  # the summary's seed repeats the spec's, one column
    series = load_timeseries(tmp_path, specs[1].key)
    assert list(series.columns) == ["time", "u_act", "qpos_0", "qpos_1", "monitored_u_act", "ac1_u_act"]


def test_run_result_and_summary_columns_that_clash_with_the_spec(tmp_path):
    frame = run_sweep(_clashing, grid({"a": {"scale": 1.0, "nested": {"depth": 2}}}, 1), tmp_path,
                      backend="serial", progress=False)
    assert frame.loc[0, "nested.depth"] == 2 and frame.loc[0, "scale"] == 1.0
    assert frame.loc[0, "result_scale"] == 9.0 and frame.loc[0, "inner.x"] == 1


def _clashing(spec: RunSpec) -> RunResult:
    return RunResult({"outcome": "stable", "scale": 9.0, "inner": {"x": 1}})


def test_an_empty_sweep_returns_an_empty_table(tmp_path):
    frame = run_sweep(fixtures.noisy_mean, [], tmp_path, backend="serial", progress=False)
    assert frame.empty and list(frame.columns) == ["key", "condition", "seed"]
