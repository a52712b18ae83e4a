"""Fault injection on the sweep store and engine: damaged files of every kind, killed sessions,
a Ctrl-C while workers start, an unreachable or dying Dask scheduler.

The property each test checks: a damaged file is moved aside (never deleted) with one warning
line, that run alone is redone, and the table afterwards equals the table of a fresh store.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mjcsd import sweep
from mjcsd.sweep import dask_backend, store as sweep_store
from mjcsd.sweep import run as sweep_run
from mjcsd.sweep import grid, load_results, load_timeseries, run_sweep

sys.path.insert(0, str(Path(__file__).parent))
import _sweep_fixtures as fixtures  # noqa: E402 - worker processes import it by this name too

SPECS = grid({"a": {"scale": 1.0}, "b": {"scale": 0.5}}, 3)


@pytest.fixture(autouse=True)
def _importable_fixtures(monkeypatch):
    tests = str(Path(__file__).parent)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [tests, os.environ.get("PYTHONPATH")])))


def _fresh(tmp_path, run_fn=fixtures.noisy_mean, **options):
    return run_sweep(run_fn, SPECS, tmp_path / "fresh", backend="serial", progress=False, **options)


def _store(tmp_path, run_fn=fixtures.noisy_mean, **options) -> Path:
    store = tmp_path / "store"
    run_sweep(run_fn, SPECS, store, backend="serial", progress=False, **options)
    return store


def _rewrite(path: Path, change) -> None:
    """Edit a record and give it a valid checksum again: a record whose schema is wrong, not its bytes."""
    record = json.loads(path.read_text())
    change(record)
    record["checksum"] = sweep_store._record_checksum(record)
    path.write_text(json.dumps(record))


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _garble(path: Path) -> None:
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(7)
    for index in rng.choice(len(data), size=max(1, len(data) // 20), replace=False):
        data[index] = ord("#")
    path.write_bytes(bytes(data))


def _binary(path: Path) -> None:
    path.write_bytes(np.random.default_rng(3).integers(0, 256, 512, dtype=np.uint8).tobytes())


def _flip_a_digit(path: Path) -> None:
    """A silent one-character change that keeps the JSON valid: only the checksum can see it."""
    text = path.read_text()
    index = text.index('"mean": ') + len('"mean": ')
    while not text[index].isdigit():
        index += 1
    digit = "1" if text[index] != "1" else "2"
    path.write_text(text[:index] + digit + text[index + 1:])


RECORD_DAMAGE = {
    "truncated": _truncate,
    "empty": lambda path: path.write_bytes(b""),
    "whitespace": lambda path: path.write_bytes(b"\n  \n"),
    "garbled": _garble,
    "binary": _binary,
    "not an object": lambda path: path.write_text("[1, 2, 3]\n"),
    "edited value": _flip_a_digit,
    "done with a null summary": lambda path: _rewrite(path, lambda r: r.update(summary=None)),
    "unknown status": lambda path: _rewrite(path, lambda r: r.update(status="finished")),
    "error without a message": lambda path: _rewrite(path, lambda r: r.update(status="error", error=None)),
    "unknown format": lambda path: _rewrite(path, lambda r: r.update(format=99)),
    "no spec": lambda path: _rewrite(path, lambda r: r.pop("spec")),
    "bad spec": lambda path: _rewrite(path, lambda r: r["spec"].update(seed=-4)),
    "foreign time-series path": lambda path: _rewrite(path, lambda r: r.update(timeseries="../../etc/passwd")),
    "checksum removed": lambda path: path.write_text(
        json.dumps({k: v for k, v in json.loads(path.read_text()).items() if k != "checksum"})),
}


@pytest.mark.parametrize("damage", list(RECORD_DAMAGE))
def test_a_damaged_record_is_set_aside_and_that_run_alone_is_redone(tmp_path, capsys, damage):
    store = _store(tmp_path)
    victim = store / "runs" / f"{SPECS[2].key}.json"
    original = victim.read_bytes()
    RECORD_DAMAGE[damage](victim)
    damaged_bytes = victim.read_bytes()
    capsys.readouterr()

    frame = run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False)

    assert frame.attrs["sweep"]["ran"] == 1 and frame.attrs["sweep"]["skipped"] == len(SPECS) - 1
    pd.testing.assert_frame_equal(frame, _fresh(tmp_path))
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and SPECS[2].key in warnings[0] and "redone" in warnings[0]
    aside = list((store / "damaged").iterdir())
    assert len(aside) == 1 and aside[0].read_bytes() == damaged_bytes  # kept, never deleted
    assert json.loads(victim.read_text())["summary"] == json.loads(original)["summary"]
    # the healed store reads back without a word
    assert run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False).attrs["sweep"]["ran"] == 0
    assert "warning" not in capsys.readouterr().err


def test_load_results_leaves_a_damaged_record_out_with_a_warning_and_moves_nothing(tmp_path, capsys):
    store = _store(tmp_path)
    victim = store / "runs" / f"{SPECS[0].key}.json"
    _truncate(victim)
    frame = load_results(store)
    assert SPECS[0].key not in set(frame["key"]) and len(frame) == len(SPECS) - 1
    assert "damaged" in capsys.readouterr().err
    assert victim.is_file() and not (store / "damaged").exists()  # a reader changes nothing


@pytest.mark.parametrize("edit", ["format 1, no checksum", "format 1, checksum kept"])
def test_a_record_claiming_format_1_never_skips_the_checksum(tmp_path, capsys, edit):
    """Format 1 (before checksums) cannot be told from an edited record: such a record is set aside
    (kept in damaged/) and its run redone, so an edited value is never used."""
    store = _store(tmp_path)
    victim = store / "runs" / f"{SPECS[0].key}.json"
    record = json.loads(victim.read_text())
    record["format"] = 1
    record["summary"]["mean"] = 1e9  # the edit that must not be used
    if edit == "format 1, no checksum":
        for name in ("checksum", "timeseries_sha256"):
            record.pop(name)
    victim.write_text(json.dumps(record))
    capsys.readouterr()
    frame = run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False)
    assert frame.attrs["sweep"]["ran"] == 1
    pd.testing.assert_frame_equal(frame, _fresh(tmp_path))
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "format 1" in warnings[0] and "checksum" in warnings[0]
    assert len(list((store / "damaged").iterdir())) == 1
    # a reader leaves it out too
    victim.write_text(json.dumps(record))
    assert SPECS[0].key not in set(load_results(store)["key"])


SWEEP_FILE_DAMAGE = {
    "truncated": _truncate,
    "empty": lambda path: path.write_bytes(b""),
    "binary": _binary,
    "no sessions": lambda path: path.write_text('{"name": "x"}'),
    "sessions not a list": lambda path: path.write_text('{"name": "x", "sessions": 3}'),
}


@pytest.mark.parametrize("damage", list(SWEEP_FILE_DAMAGE))
def test_a_damaged_sweep_description_is_set_aside_and_no_run_is_redone(tmp_path, capsys, damage):
    store = _store(tmp_path)
    SWEEP_FILE_DAMAGE[damage](store / "sweep.json")
    capsys.readouterr()
    frame = run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False)
    assert frame.attrs["sweep"]["ran"] == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "sweep.json" in warnings[0]
    sessions = json.loads((store / "sweep.json").read_text())["sessions"]
    assert len(sessions) == 1 and sessions[0]["status"] == "completed"
    assert [path.name.split(".json")[0] for path in (store / "damaged").iterdir()] == ["sweep"]


PARQUET_DAMAGE = {
    "truncated": _truncate,
    "garbled": _garble,
    "empty": lambda path: path.write_bytes(b""),
    "deleted": lambda path: path.unlink(),
    "a valid parquet of another run": None,  # filled in the test
}


@pytest.mark.parametrize("damage", list(PARQUET_DAMAGE))
def test_a_damaged_time_series_is_set_aside_and_its_run_redone(tmp_path, capsys, damage):
    store = _store(tmp_path, fixtures.with_timeseries, keep_timeseries=True)
    victim = store / "timeseries" / f"{SPECS[1].key}.parquet"
    if PARQUET_DAMAGE[damage] is None:
        victim.write_bytes((store / "timeseries" / f"{SPECS[4].key}.parquet").read_bytes())
    else:
        PARQUET_DAMAGE[damage](victim)
    with pytest.raises(ValueError, match="no time series|damaged"):
        load_timeseries(store, SPECS[1].key)  # never a wrong or shorter series
    capsys.readouterr()
    frame = run_sweep(fixtures.with_timeseries, SPECS, store, backend="serial", progress=False, keep_timeseries=True)
    assert frame.attrs["sweep"]["ran"] == 1
    pd.testing.assert_frame_equal(frame, _fresh(tmp_path, fixtures.with_timeseries, keep_timeseries=True))
    pd.testing.assert_frame_equal(load_timeseries(store, SPECS[1].key),
                                  load_timeseries(tmp_path / "fresh", SPECS[1].key))
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and SPECS[1].key in warnings[0]


def test_a_damaged_time_series_not_asked_for_again_keeps_the_summary(tmp_path):
    store = _store(tmp_path, fixtures.with_timeseries, keep_timeseries=True)
    _truncate(store / "timeseries" / f"{SPECS[1].key}.parquet")
    frame = run_sweep(fixtures.with_timeseries, SPECS, store, backend="serial", progress=False)
    assert frame.attrs["sweep"]["ran"] == 0  # the summary is intact; only the series was asked for before
    with pytest.raises(ValueError, match="damaged"):
        load_timeseries(store, SPECS[1].key)  # and reading it says so


# --- killed sessions ---------------------------------------------------------------------------

_CHILD = """
import sys
sys.path.insert(0, {tests!r})
import _sweep_fixtures as fixtures
from mjcsd.sweep import grid, run_sweep
run_sweep(fixtures.sleeps_then_noisy_mean, grid({{"slow": {{"scale": 1.0, "sleep_s": 0.05}}}}, 40), {store!r},
          backend="serial", progress=False, keep_timeseries=False)
"""


@pytest.mark.parametrize("draw", range(3))
def test_a_session_killed_at_a_random_point_is_marked_stale_and_resumes_to_the_same_table(tmp_path, draw):
    store = tmp_path / "store"
    code = _CHILD.format(tests=str(Path(__file__).parent), store=str(store))
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wanted = int(np.random.default_rng(draw).integers(1, 30))  # kill after a random number of runs
    deadline = time.monotonic() + 60
    while (len(list((store / "runs").glob("*.json"))) if (store / "runs").is_dir() else 0) < wanted \
            and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    child.kill()  # SIGKILL: no handler runs, the session stays "running"
    child.wait(timeout=30)
    assert json.loads((store / "sweep.json").read_text())["sessions"][-1]["status"] == "running"

    specs = grid({"slow": {"scale": 1.0, "sleep_s": 0.05}}, 40)
    resumed = run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False)
    fresh = run_sweep(fixtures.noisy_mean, specs, tmp_path / "fresh", backend="serial", progress=False)
    pd.testing.assert_frame_equal(resumed, fresh)
    sessions = json.loads((store / "sweep.json").read_text())["sessions"]
    assert [entry["status"] for entry in sessions] == ["stale", "completed"]
    assert "ended without closing" in sessions[0]["stale_note"] and sessions[0]["pid"] == child.pid


def test_a_running_session_of_a_live_process_is_not_called_stale_without_a_lock(tmp_path):
    entry = {"host": socket.gethostname(), "pid": os.getppid()}
    assert not sweep_store._process_gone(entry)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    assert sweep_store._process_gone({"host": socket.gethostname(), "pid": gone.pid})
    assert not sweep_store._process_gone({"host": "another-host", "pid": gone.pid})


@pytest.mark.parametrize("delay_s", [0.0, 0.1, 0.3])
def test_ctrl_c_while_workers_start_prints_one_line(tmp_path, delay_s):
    """Ctrl-C just after the session starts, while the spawned workers are still importing."""
    store = tmp_path / "store"
    child = subprocess.Popen([sys.executable, fixtures.__file__, str(store), "6", "0.3"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while not (store / "sweep.json").is_file() and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
    time.sleep(delay_s)
    os.killpg(child.pid, signal.SIGINT)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 130, stderr
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert stderr.startswith("interrupted")


# --- Dask ----------------------------------------------------------------------------------------

def _free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_a_dask_address_where_nothing_listens_is_refused_at_once(tmp_path):
    from dask import distributed  # noqa: F401 - the test extra installs it; never skipped
    address = f"tcp://127.0.0.1:{_free_port()}"
    with pytest.raises(sweep.SweepBackendError, match=f"no Dask scheduler reachable at {address}") as error:
        run_sweep(fixtures.noisy_mean, SPECS, tmp_path / "store", backend="dask", dask_address=address,
                  progress=False)
    assert error.value.exit_code == 2
    sessions = json.loads((tmp_path / "store" / "sweep.json").read_text())["sessions"]
    assert sessions[-1]["status"] == "failed"


@pytest.mark.parametrize("address, expected", [
    ("tcp://127.0.0.1:8786", ("127.0.0.1", 8786)),
    ("127.0.0.1:8786", ("127.0.0.1", 8786)),
    ("tls://sched.example:9000", ("sched.example", 9000)),
    ("tcp://[::1]:8786", ("::1", 8786)),
    ("inproc://10.0.0.1/123/4", None),
    ("ucx://10.0.0.1:8786", None),
])
def test_scheduler_addresses_are_read_for_the_reachability_check(address, expected):
    assert dask_backend._scheduler_host_port(address) == expected


def test_a_scheduler_that_dies_mid_sweep_ends_it_with_a_clear_error_and_nothing_lost(tmp_path, monkeypatch):
    from dask import distributed  # from the test extra: pip install -e ".[test]"; never skipped
    monkeypatch.setattr(dask_backend, "DASK_CONNECT_TIMEOUT_S", 1.0)
    monkeypatch.setattr(dask_backend, "DASK_POLL_S", 0.2)
    specs = grid({"slow": {"scale": 1.0, "sleep_s": 0.2}}, 30)
    store = tmp_path / "store"
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                       host="127.0.0.1", dashboard_address=None)
    try:
        def kill_scheduler_after_some_runs():
            deadline = time.monotonic() + 30
            while len(list((store / "runs").glob("*.json"))) < 3 and time.monotonic() < deadline:
                time.sleep(0.02)
            cluster.sync(cluster.scheduler.close)

        killer = threading.Thread(target=kill_scheduler_after_some_runs, daemon=True)
        killer.start()
        with pytest.raises(sweep.SweepBackendError, match="lost the Dask scheduler") as error:
            run_sweep(fixtures.sleeps_then_noisy_mean, specs, store, backend="dask",
                      dask_address=cluster.scheduler_address, progress=False)
        killer.join(timeout=30)
    finally:
        with contextlib.suppress(Exception):  # its scheduler is gone already
            cluster.close(timeout=1)
    assert error.value.exit_code == 1
    stored = load_results(store)
    assert 3 <= len(stored) < len(specs) and set(stored["outcome"]) == {"stable"}  # no run stored as an error
    assert json.loads((store / "sweep.json").read_text())["sessions"][-1]["status"] == "failed"
    resumed = run_sweep(fixtures.noisy_mean, specs, store, backend="serial", progress=False)
    assert resumed.attrs["sweep"]["skipped"] == len(stored)
    pd.testing.assert_frame_equal(
        resumed, run_sweep(fixtures.noisy_mean, specs, tmp_path / "fresh", backend="serial", progress=False))


# --- the studies on a damaged store ------------------------------------------------------------

def test_the_quadrotor_sweep_redoes_a_damaged_record_and_time_series_instead_of_refusing(tmp_path, capsys):
    from mjcsd.cli import quadrotor as quadrotor_cli

    out = tmp_path / "sweep"
    argv = ["--trajectories", "hover", "--lambdas", "1,0.5", "--seeds", "2", "--duration", "0.2",
            "--timeseries-seeds", "1", "--backend", "serial", "--quiet", "--out", str(out)]
    first = quadrotor_cli.sweep_main(argv)
    records = sorted((out / "runs").glob("*.json"))
    _truncate(records[0])
    _garble(next(path for path in sorted((out / "timeseries").glob("*.parquet")) if path.stem != records[0].stem))
    capsys.readouterr()
    second = quadrotor_cli.sweep_main(argv)
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 2 and len(list((out / "damaged").iterdir())) == 2
    columns = ["trajectory", "lambda", "n_runs", "loc_pct", "median_ac1"]
    pd.testing.assert_frame_equal(first[columns], second[columns])


def test_a_cart_pole_study_redoes_a_damaged_record_instead_of_a_traceback(tmp_path, capsys):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "_faults_destabilize", Path(__file__).resolve().parents[1] / "experiments" / "cartpole_destabilize.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "cartpole"
    argv = ["--seeds", "2", "--duration", "0.1", "--backend", "serial", "--quiet", "--conditions", "d=1",
            "--out", str(out)]
    script.main(argv)
    table = (out / "table.csv").read_text()
    victim = sorted((out / "runs" / "runs").glob("*.json"))[1]
    victim.write_bytes(b"\x00\xff" * 40)
    (out / "runs" / "sweep.json").write_text('{"name": "runs", "sess')
    capsys.readouterr()
    script.main(argv)
    assert (out / "table.csv").read_text() == table
    assert len([line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]) == 2


def test_a_full_disk_ends_the_sweep_with_one_clear_error_and_keeps_what_was_stored(tmp_path, monkeypatch, capsys):
    import argparse
    import errno

    from mjcsd import cli

    store = tmp_path / "store"
    real_write = sweep_run.write_json_atomic
    written = {"runs": 0}

    def write_until_full(path, obj, **options):
        if Path(path).parent.name == "runs":
            if written["runs"] == 2:
                raise OSError(errno.ENOSPC, "No space left on device")
            written["runs"] += 1
        elif written["runs"] == 2:
            raise OSError(errno.ENOSPC, "No space left on device")  # sweep.json cannot be closed either
        return real_write(path, obj, **options)

    for module in (sweep_run, sweep_store):  # the run records; sweep.json
        monkeypatch.setattr(module, "write_json_atomic", write_until_full)
    with pytest.raises(SystemExit) as exit_info:
        with cli.sweep_errors(argparse.ArgumentParser(prog="study")):
            run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False)
    assert exit_info.value.code == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith("study: error: cannot write run") and "No space left on device" in last
    assert "the 2 runs stored before it are kept" in last
    for module in (sweep_run, sweep_store):
        monkeypatch.setattr(module, "write_json_atomic", real_write)
    resumed = run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False)
    assert resumed.attrs["sweep"]["skipped"] == 2
    pd.testing.assert_frame_equal(resumed, _fresh(tmp_path))
    assert [entry["status"] for entry in json.loads((store / "sweep.json").read_text())["sessions"]] == \
        ["stale", "completed"]


def test_temp_files_a_killed_writer_left_are_removed_by_the_next_sweep(tmp_path):
    store = _store(tmp_path)
    leftovers = [store / "runs" / f".{SPECS[0].key}.json.k3j2.tmp", store / ".sweep.json.x81.tmp"]
    for path in leftovers:
        path.write_text('{"half": ')
    run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False)
    assert not any(path.exists() for path in leftovers)
    assert json.loads((store / "sweep.json").read_text())["sessions"][-1]["removed_temp_files"] == 2


# --- entries of the wrong kind; the store's owner (issue 22) ----------------------------------------

def _folder_instead(path: Path) -> None:
    path.unlink()
    path.mkdir()
    (path / "inside").write_text("kept")


def _file_instead(path: Path) -> None:
    import shutil

    shutil.rmtree(path)
    path.write_text("a file")


def _link_to_nothing(path: Path) -> None:
    import shutil

    shutil.rmtree(path) if path.is_dir() else path.unlink()
    path.symlink_to(path.parent / "missing")


WRONG_KINDS = {
    "sweep.json a folder": ("sweep.json", _folder_instead, 0),
    ".lock a folder": (".lock", _folder_instead, 0),
    "runs a file": ("runs", _file_instead, len(SPECS)),
    "runs a link to nothing": ("runs", _link_to_nothing, len(SPECS)),
    "damaged a file": ("damaged", lambda path: path.write_text("a file"), 0),
    "timeseries a file": ("timeseries", _file_instead, 2),
}


@pytest.mark.parametrize("kind", list(WRONG_KINDS))
def test_an_entry_of_the_wrong_kind_is_moved_aside_in_one_line_and_the_store_heals(tmp_path, capsys, kind):
    name, damage, redone = WRONG_KINDS[kind]
    keep = lambda spec: spec.seed == 0  # noqa: E731 - three runs keep a time series
    store = _store(tmp_path, fixtures.with_timeseries, keep_timeseries=keep)
    damage(store / name)
    capsys.readouterr()
    frame = run_sweep(fixtures.with_timeseries, SPECS, store, backend="serial", progress=False, keep_timeseries=keep)
    assert frame.attrs["sweep"]["ran"] == redone
    pd.testing.assert_frame_equal(frame, _fresh(tmp_path, fixtures.with_timeseries, keep_timeseries=keep))
    warnings = [line for line in capsys.readouterr().err.splitlines() if line.startswith("warning:")]
    moved = [line for line in warnings if "belongs" in line or "was not a folder" in line]
    assert len(moved) == 1 and f"warning: {name} in" in moved[0], warnings
    assert (store / name).is_dir() == (name in ("runs", "timeseries", "damaged"))
    assert len(list((store / "damaged").iterdir())) >= 1  # kept, never deleted
    capsys.readouterr()
    run_sweep(fixtures.with_timeseries, SPECS, store, backend="serial", progress=False, keep_timeseries=keep)
    assert "warning" not in capsys.readouterr().err  # healed


def test_a_store_path_that_is_a_file_is_refused_in_one_line(tmp_path):
    path = tmp_path / "store"
    path.write_text("x")
    with pytest.raises(sweep.StoreUnusable, match="is not a folder"):
        run_sweep(fixtures.noisy_mean, SPECS, path, backend="serial", progress=False)
    assert path.read_text() == "x"


def test_a_store_belongs_to_one_experiment_and_refuses_another_before_touching_anything(tmp_path):
    store = tmp_path / "store"
    run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False, experiment="first")
    assert json.loads((store / "sweep.json").read_text())["experiment"] == "first"
    (store / "runs" / f".{SPECS[0].key}.json.k3j2.tmp").write_text('{"half": ')  # would be cleaned by its owner
    before = {str(path): path.read_bytes() for path in store.rglob("*") if path.is_file()}
    with pytest.raises(sweep.StoreConflict, match="experiment 'first', not 'second'"):
        run_sweep(fixtures.noisy_mean, SPECS[:2], store, backend="serial", progress=False, experiment="second")
    assert {str(path): path.read_bytes() for path in store.rglob("*") if path.is_file()} == before
    # the owner, and a caller that names none, go on; a store without an owner takes the first one named
    run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False, experiment="first")
    run_sweep(fixtures.noisy_mean, SPECS, store, backend="serial", progress=False)
    unowned = tmp_path / "unowned"
    run_sweep(fixtures.noisy_mean, SPECS, unowned, backend="serial", progress=False)
    assert "experiment" not in json.loads((unowned / "sweep.json").read_text())
    run_sweep(fixtures.noisy_mean, SPECS, unowned, backend="serial", progress=False, experiment="later")
    assert json.loads((unowned / "sweep.json").read_text())["experiment"] == "later"
