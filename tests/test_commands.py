"""The real commands in real processes, as a user runs them: what they print and exit with when
something is wrong (issue 22).

Each case runs ``python experiments/<script>.py ...`` (or the indicator command) in a subprocess
and checks the exit code, that stderr's error is one line without a traceback, and what is left
on disk.  Ctrl-C is sent at seeded random moments of the start-up (imports included); the Dask
cases use a scheduler, or a silent listener, on 127.0.0.1 only, with their waits bounded by the
commands' own flags.  Processes are started side by side where they do not depend on each
other, to keep the file's time small on a two-core machine.  The in-process tables of
tests/test_bad_inputs.py and tests/test_store_faults.py cover the same refusals flag by flag.
"""

from __future__ import annotations

import ast
import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable
CARTPOLE = ["--seeds", "1", "--amplifiers", "1", "--duration", "0.1", "--backend", "serial", "--quiet"]


def _script(name: str) -> str:
    return str(ROOT / "experiments" / f"{name}.py")


def _start(argv: list[str], **options) -> subprocess.Popen:
    return subprocess.Popen([PYTHON, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=options.pop("cwd", ROOT), start_new_session=True, **options)


def _finish(process: subprocess.Popen, timeout: float = 120) -> tuple[int, str, str]:
    out, err = process.communicate(timeout=timeout)
    return process.returncode, out, err


def _run(argv: list[str], timeout: float = 120, **options) -> tuple[int, str, str]:
    return _finish(_start(argv, **options), timeout)


def _one_line_error(err: str, code: int, fragment: str) -> None:
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert lines and fragment in lines[-1] and "error" in lines[-1], err
    if code == 1:  # a sweep's own refusal: that one line, no usage
        assert len([line for line in lines if "error" in line]) == 1, err


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


# --- Ctrl-C at any moment of the start-up ----------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1])
def test_ctrl_c_at_a_random_moment_of_the_start_up_ends_with_one_line_and_130(tmp_path, seed):
    """A cart-pole and a quadrotor script, each interrupted at a seeded moment of its first ~2 s
    (their imports; the quadrotor's take ~2 s, the cart-pole's ~0.5 s).  Before the interpreter
    has installed its own handler (its first ~30 ms) the signal ends it silently (-SIGINT, 130
    in a shell); from the script's first line on, one line and exit status 130."""
    rng = random.Random(seed)
    started = []
    # The cart-pole run is made long enough (3 s episodes) that it is still running when the signal
    # comes; a process that has already ended when it would be sent is not signalled, and must
    # have ended cleanly.
    cartpole = [*CARTPOLE[:CARTPOLE.index("--duration")], "--duration", "3", *CARTPOLE[CARTPOLE.index("--duration") + 2:]]
    for name, argv in (("cartpole_destabilize", cartpole), ("quad_loe_sweep", ["--seeds", "1", "--quiet"])):
        process = _start([_script(name), *argv, "--out", str(tmp_path / name)])
        started.append((process, time.monotonic() + rng.uniform(0.0, 2.0)))
    signalled = set()
    for process, at in sorted(started, key=lambda pair: pair[1]):
        time.sleep(max(0.0, at - time.monotonic()))
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGINT)
            signalled.add(process.pid)
    for process, _ in started:
        code, _, err = _finish(process, 60)
        if process.pid not in signalled:
            assert code == 0 and "Traceback" not in err, (code, err)
            continue
        assert code in (130, -signal.SIGINT), (code, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
        if code == 130:
            assert err.startswith("interrupted"), err


# --- every --out is checked before anything is written ---------------------------------------------

def test_every_bad_out_is_refused_in_one_line_before_anything_is_written(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "missing")
    unwritable = Path("/proc") if os.geteuid() == 0 else tmp_path / "read_only"  # root writes anywhere else
    if os.geteuid() != 0:
        unwritable.mkdir()
        unwritable.chmod(0o500)
    cases = [
        ("cartpole_destabilize", "", "empty"),
        ("cartpole_mass", str(tmp_path / ("n" * 300)), "longer than the 255"),
        ("quad_hover", str(dangling), "which does not exist"),
        ("quad_loe_sweep", str(dangling / "sub"), "which does not exist"),
        ("cartpole_variants", str(a_file), "not a folder"),
        ("reproduce_paper", str(unwritable / "out"), "not writable"),
    ]
    before = _tree(tmp_path)
    started = [(_start([_script(name), "--out", out], cwd=tmp_path), fragment) for name, out, fragment in cases]
    for process, fragment in started:
        code, _, err = _finish(process)
        assert code == 2, err
        _one_line_error(err, code, fragment)
    assert _tree(tmp_path) == before and sorted(path.name for path in tmp_path.iterdir()) == \
        sorted(["a_file", "dangling", *(["read_only"] if os.geteuid() != 0 else [])])


# --- one cart-pole store: another experiment, temp files, damage of every kind ------------------------

def _plant_temp_files(out: Path) -> tuple[list[Path], list[Path]]:
    """Temp files of atomic writes: of a writer that is gone (a pid that cannot exist), old ones
    without a writer's tag, and one of a live writer (this test's process) that must stay."""
    from mjcsd.io import _host_tag

    dead_pid = 2**22 + 12345  # above Linux's largest pid (pid_max is at most 2^22)
    gone = [out / f".ac1.png.k2j4h1.{dead_pid}-{_host_tag()}.tmp",
            out / "runs" / f".sweep.json.a1b2c3.{dead_pid}-{_host_tag()}.tmp",
            out / ".table.csv.q9w8e7.tmp"]
    alive = [out / f".state_evolution.png.z1x2c3.{os.getpid()}-{_host_tag()}.tmp"]
    for path in gone + alive:
        path.write_bytes(b"half a file")
    old = time.time() - 2 * 86_400  # an untagged temp file is taken as abandoned when old
    os.utime(gone[2], (old, old))
    return gone, alive


def test_a_cartpole_out_refuses_another_experiment_removes_dead_temp_files_and_heals_every_kind(tmp_path):
    import shutil

    import importlib.util

    out = tmp_path / "m"
    # The first run in this process (its imports are paid already); every later one as a command.
    spec = importlib.util.spec_from_file_location("_commands_cartpole", _script("cartpole_destabilize"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with contextlib.redirect_stdout(None):
        module.main([*CARTPOLE, "--out", str(out)])
    owner = json.loads((out / "runs" / "sweep.json").read_text())
    assert owner["experiment"] == "cartpole_destabilize"
    first = _tree(out)

    # Another experiment on the same --out, with a sweep or without: refused before anything is touched.
    mass = _start([_script("cartpole_mass"), "--seeds", "1", "--masses", "1", "--no-baseline", "--duration",
                   "0.1", "--backend", "serial", "--quiet", "--out", str(out)])
    flight = _start([_script("quad_hover"), "--duration", "0.1", "--no-video", "--quiet", "--out", str(out)])
    for process, name in ((mass, "cartpole_mass"), (flight, "quad_hover")):
        code, _, err = _finish(process)
        assert code == 2
        _one_line_error(err, code, f"holds the store of the experiment 'cartpole_destabilize', not '{name}'")
    assert _tree(out) == first

    # The same experiment again, on a store with every kind of wrong entry, dead writers' temp
    # files and a record that claims the old format (a changed value in it must not be used);
    # a copy of the store has its runs folder replaced by a file.  Both run side by side.
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "runs" / "runs").rename(copy / "runs" / "runs_moved")
    (copy / "runs" / "runs").write_text("not a folder")
    gone, alive = _plant_temp_files(out)
    (out / "runs" / "sweep.json").rename(out / "runs" / "sweep_moved.json")
    (out / "runs" / "sweep.json").mkdir()
    (out / "runs" / "damaged").write_text("not a folder")
    (out / "runs" / ".lock").unlink()
    (out / "runs" / ".lock").mkdir()
    record_path = next((out / "runs" / "runs").glob("*.json"))
    record = json.loads(record_path.read_text())
    record["format"] = 1
    record.pop("checksum")
    record["summary"]["mae_x_m"] = 123.0
    record_path.write_text(json.dumps(record))
    healing = _start([_script("cartpole_destabilize"), *CARTPOLE, "--out", str(out)])
    copied = _start([_script("cartpole_destabilize"), *CARTPOLE, "--out", str(copy)])
    code, _, err = _finish(healing)
    assert code == 0 and "Traceback" not in err, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == len(err.strip().splitlines()) == 4, err  # one line each
    for fragment in ("sweep.json", "damaged", ".lock", "format 1"):
        assert any(fragment in line for line in warnings), (fragment, err)
    assert not any(path.exists() for path in gone) and all(path.exists() for path in alive)
    assert (out / "table.csv").read_bytes() == first["table.csv"]  # the edited value was not used
    assert json.loads(record_path.read_text())["checksum"]
    code, _, err = _finish(copied)
    assert code == 0 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "runs in" in err and "a file where a folder belongs" in err
    assert (copy / "table.csv").read_bytes() == first["table.csv"]


# --- Dask: not a scheduler, no workers, a hung scheduler ---------------------------------------------

def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _wait_for_line(process: subprocess.Popen, fragment: str, timeout: float) -> str:
    """Read `process`' stderr until a line holding `fragment` (the line), or fail after `timeout`."""
    import selectors

    selector = selectors.DefaultSelector()
    selector.register(process.stderr, selectors.EVENT_READ)
    deadline, seen = time.monotonic() + timeout, []
    while time.monotonic() < deadline:
        if selector.select(timeout=0.2):
            line = process.stderr.readline()
            if not line:
                break
            seen.append(line)
            if fragment in line:
                return line
    raise AssertionError(f"no line with {fragment!r} in {timeout} s: {seen}")


def test_dask_a_non_scheduler_a_scheduler_without_workers_and_a_hung_one_end_in_one_line(tmp_path):
    pytest.importorskip("distributed")
    silent = socket.socket()  # accepts connections and never answers: an HTTP server, a hung scheduler
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    port = _free_port()
    scheduler = subprocess.Popen([PYTHON, "-c", "from distributed.cli.dask_scheduler import main; main()",
                                  "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        sweep = [_script("cartpole_destabilize"), "--seeds", "2", "--amplifiers", "1", "--duration", "0.1",
                 "--quiet"]
        started = time.monotonic()
        code, _, err = _run([*sweep, "--out", str(tmp_path / "a"), "--dask-address",
                             f"tcp://127.0.0.1:{silent.getsockname()[1]}", "--dask-timeout", "1"])
        assert code == 2
        _one_line_error(err, code, "within 1 s: not a Dask scheduler, or a hung one")
        assert time.monotonic() - started < 30 and not (tmp_path / "a").exists()

        address = f"tcp://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while True:  # the scheduler is up once it accepts connections
            with socket.socket() as probe:
                if probe.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert time.monotonic() < deadline and scheduler.poll() is None, "the scheduler did not start"
            time.sleep(0.1)
        no_workers = _start([*sweep, "--out", str(tmp_path / "b"), "--dask-address", address,
                             "--dask-wait-workers", "2", "--dask-timeout", "5"])
        hung = _start([*sweep, "--out", str(tmp_path / "c"), "--dask-address", address,
                       "--dask-wait-workers", "60", "--dask-timeout", "3"])
        code, _, err = _finish(no_workers)
        assert code == 1, err
        _one_line_error(err, code, "no Dask worker connected to the scheduler at")
        assert "waiting for Dask workers" in err and "0 connected, 2 runs waiting" in err
        sessions = json.loads((tmp_path / "b" / "runs" / "sweep.json").read_text())["sessions"]
        assert [session["status"] for session in sessions] == ["failed"]

        _wait_for_line(hung, "waiting for Dask workers", 60)
        os.kill(scheduler.pid, signal.SIGSTOP)  # alive, its connections open, not answering
        stopped = time.monotonic()
        code, _, err = _finish(hung, 60)
        assert code == 1, err
        _one_line_error(err, code, "did not answer within 3 s")
        assert time.monotonic() - stopped < 20
    finally:
        silent.close()
        for number in (signal.SIGCONT, signal.SIGKILL):
            with contextlib.suppress(ProcessLookupError):
                os.kill(scheduler.pid, number)
        scheduler.wait(timeout=30)


# --- the indicator command -----------------------------------------------------------------------

def test_the_indicator_command_refuses_repeated_column_names_in_one_line(tmp_path):
    rows = "".join(f"{k / 100:.2f},{np.sin(k):.5f},{np.cos(k):.5f}\n" for k in range(200))
    csv = tmp_path / "log.csv"
    csv.write_text("time,x, x\n" + rows)  # "x" twice once the spaces are stripped
    code, _, err = _run(["-m", "mjcsd.indicators", str(csv), "--detrend-window", "4", "--output",
                         str(tmp_path / "out.csv")])
    assert code == 2
    _one_line_error(err, code, "repeated column names in the header ('x'")
    assert sorted(path.name for path in tmp_path.iterdir()) == ["log.csv"]


def test_random_logs_never_end_the_indicator_command_in_a_traceback(tmp_path):
    """A seeded, bounded fuzz of CSV and Parquet logs (tests/_indicator_fuzz.py: names, types,
    encodings, delimiters, line endings, sizes, truncation; random flags), in this process for
    speed (the command's own `main`): every case ends in exit 0 or a one-line refusal (exit 2)."""
    sys.path.insert(0, str(Path(__file__).parent))
    import _indicator_fuzz as fuzz

    rng = np.random.default_rng(2026)
    codes = []
    for number in range(120):
        folder = tmp_path / str(number)
        folder.mkdir()
        argv = fuzz.case(rng, folder)
        code, err = fuzz.run_case(argv)  # an exception other than SystemExit fails the test here
        assert code in (0, 2) and "Traceback" not in err, (argv, err)
        if code == 2:
            assert ": error: " in err.strip().splitlines()[-1], (argv, err)
        codes.append(code)
    assert 0 < codes.count(0) < len(codes)  # both the computation and the refusals were reached


# --- the benchmarks' flags ---------------------------------------------------------------------

def test_benchmark_flags_out_of_range_are_refused_in_one_line():
    cases = [("bench_sweep", ["--runs", "10000000"], "--runs"), ("bench_indicators", ["--samples", "-5"], "--samples"),
             ("bench_nmpc", ["--seconds", "nan"], "--seconds")]
    started = [(_start([str(ROOT / "benchmarks" / f"{name}.py"), *argv]), flag) for name, argv, flag in cases]
    for process, flag in started:
        code, _, err = _finish(process)
        assert code == 2
        _one_line_error(err, code, f"argument {flag}")


def test_every_benchmark_flag_has_a_range():
    """No benchmark flag takes a bare int or float, or a type without an upper bound: each count, size
    and time goes through `mjcsd.cli`'s `int_in` / `float_in` (or another checked type)."""
    unbounded = {"int", "float", "positive_int", "positive_float", "non_negative_int", "non_negative_float"}
    found = []
    for path in sorted((ROOT / "benchmarks").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "add_argument":
                for keyword in node.keywords:
                    if keyword.arg == "type":
                        name = ast.unparse(keyword.value).split(".")[-1]
                        if name in unbounded:
                            found.append(f"{path.name}: {ast.unparse(node.args[0])} type={name}")
    assert not found, found
