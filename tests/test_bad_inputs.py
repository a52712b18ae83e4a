"""Every script refuses bad input cleanly: exit code 2, the error on the last line of stderr, no
traceback, and nothing left behind (no --out folder, no output file, no half-written output).

One table over every script and flag: the cases of issue 11 first, then a range check of each
flag (non-finite, negative, zero, absurdly large, wrong kind of path).
"""

from __future__ import annotations

import importlib.util
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from mjcsd import sweep
from mjcsd.sweep import store as sweep_store
from mjcsd.cli import quadrotor, vibration
from mjcsd.cli import indicators, real_craft

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ("cartpole_destabilize", "cartpole_mass", "cartpole_variants", "quad_hover", "quad_lemniscate",
           "quad_spiral", "quad_loe_sweep", "quad_vibration", "quad_real_craft")


def _experiment(name):
    spec = importlib.util.spec_from_file_location(f"_bad_input_{name}", ROOT / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def _entry_point(script: str):
    if script.startswith("cartpole"):
        return _experiment(script)
    if script in ("quad_hover", "quad_lemniscate", "quad_spiral"):
        trajectory = script.split("_", 1)[1]
        return lambda argv: quadrotor.single_flight_main(trajectory, argv)
    if script == "quad_loe_sweep":
        return quadrotor.sweep_main
    if script == "quad_vibration":
        return vibration.main
    if script == "quad_real_craft":
        return real_craft.main
    if script == "render":
        from mjcsd.cli import render as render_command

        return render_command.main
    if script == "replay_log":
        from mjcsd.cli import replay

        return replay.main
    if script == "quad_side_by_side":
        from mjcsd.cli import side_by_side

        return side_by_side.main
    return indicators.main


def _unused_port() -> str:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return str(probe.getsockname()[1])


# (script, argv, fragment of the last line).  {tmp}: a scratch folder; {log}: a good CSV log;
# {file}: an existing file; {ro}: a read-only folder; {port}: a loopback port where nothing listens.
CASES = [
    # --- the cases issue 11 lists ---
    ("quad_loe_sweep", ["--omega-max", "1"], "--omega-max"),
    ("quad_hover", ["--omega-max", "1e-3"], "--omega-max"),
    ("cartpole_destabilize", ["--conditions", "nope"], "unknown condition"),
    ("cartpole_mass", ["--masses", "1e-300"], "--masses"),
    ("cartpole_destabilize", ["--measurement-delay", "100000000"], "--measurement-delay"),
    ("cartpole_destabilize", ["--amplifiers", "1e308"], "--amplifiers"),
    ("cartpole_destabilize", ["--seeds", "1000000000000"], "--seeds"),
    ("indicators", ["{tmp}", "--fs", "100", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "is a folder"),
    ("indicators", ["{log}", "--columns", ",", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "--columns"),
    ("indicators", ["{log}", "--resample", "1e9", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "--resample"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{tmp}"], "--output"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{ro}/o.csv"], "not writable"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{file}/o.csv"], "not a folder"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{tmp}/o.csv", "--plot", "{ro}/p.png"],
     "not writable"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{tmp}/o.csv", "--plot", "{tmp}"], "--plot"),
    ("indicators", ["{text_log}", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "not a number"),
    ("indicators", ["{log}", "--columns", "time", "--detrend-window", "3", "--output", "{tmp}/o.csv"],
     "time column"),
    # --- common flags of the studies ---
    ("quad_loe_sweep", ["--seeds", "0"], "--seeds"),
    ("quad_vibration", ["--seeds", "nan"], "--seeds"),
    ("cartpole_mass", ["--first-seed", "-1"], "--first-seed"),
    ("cartpole_mass", ["--first-seed", str(2**63)], "--first-seed"),
    ("cartpole_mass", ["--first-seed", str(2**63 - 2), "--seeds", "5"], "largest seed"),
    ("quad_hover", ["--seed", "-1"], "--seed"),
    ("quad_hover", ["--seed", "1.5"], "--seed"),
    ("quad_loe_sweep", ["--jobs", "0"], "--jobs"),
    ("quad_loe_sweep", ["--jobs", "1000000"], "--jobs"),
    ("cartpole_destabilize", ["--jobs", "4000"], "worker processes per core"),
    ("quad_hover", ["--duration", "inf"], "--duration"),
    ("quad_hover", ["--duration", "-2"], "--duration"),
    ("cartpole_variants", ["--duration", "1e308"], "--duration"),
    ("quad_spiral", ["--duration", "0"], "--duration"),
    ("quad_loe_sweep", ["--backend", "serial", "--dask-address", "tcp://127.0.0.1:1"], "--dask-address needs"),
    ("quad_loe_sweep", ["--dask-address", "not an address"], "--dask-address"),
    ("cartpole_destabilize", ["--dask-address", "tcp://127.0.0.1:{port}", "--conditions", "d=1", "--seeds", "1"],
     "no Dask scheduler reachable"),
    ("quad_hover", ["--out", "{file}"], "not a folder"),
    ("quad_hover", ["--out", "{file}/sub"], "not a folder"),
    ("cartpole_mass", ["--out", "{ro}/out"], "not writable"),
    # --- issue 22: every --out is validated before anything is written ---
    ("cartpole_destabilize", ["--out", ""], "empty"),
    ("quad_hover", ["--out", "   "], "empty"),
    ("quad_loe_sweep", ["--out", "{tmp}/" + "n" * 300], "longer than the 255"),
    ("cartpole_variants", ["--out", "{tmp}/" + "/".join(["d" * 200] * 21)], "longer than the 4095"),
    ("quad_vibration", ["--out", "{dangling}"], "which does not exist"),
    ("quad_real_craft", ["--out", "{dangling}/sub"], "which does not exist"),
    ("cartpole_mass", ["--dask-timeout", "0"], "--dask-timeout"),
    ("cartpole_mass", ["--dask-wait-workers", "1e9"], "--dask-wait-workers"),
    ("quad_loe_sweep", ["--dask-wait-workers", "nan"], "--dask-wait-workers"),
    # --- video flags ---
    ("quad_hover", ["--fps", "0"], "--fps"),
    ("quad_hover", ["--fps", "1e9"], "--fps"),
    ("quad_hover", ["--size", "100000x100000"], "--size"),
    ("quad_hover", ["--size", "640x481"], "--size"),
    ("quad_hover", ["--video", "{tmp}"], "--video"),
    ("quad_hover", ["--video", "{file}/v.mp4"], "--video"),
    ("quad_loe_sweep", ["--video-seeds", "-1"], "--video-seeds"),
    # --- quadrotor flight flags ---
    ("quad_hover", ["--loe", "1"], "--loe"),
    ("quad_hover", ["--loe", "nan"], "--loe"),
    ("quad_hover", ["--rotor", "5"], "--rotor"),
    ("quad_hover", ["--omega-max", "300"], "--omega-max"),
    ("quad_hover", ["--omega-max", "1e12"], "--omega-max"),
    ("quad_hover", ["--fault-start", "-1"], "--fault-start"),
    ("quad_hover", ["--fault-start", "30", "--duration", "20"], "--fault-start"),
    ("quad_spiral", ["--climb-rate", "1e308"], "--climb-rate"),
    ("quad_spiral", ["--climb-rate", "-1"], "--climb-rate"),
    ("quad_lemniscate", ["--speed-reading", "fast"], "--speed-reading"),
    ("quad_lemniscate", ["--allocation", "magic"], "--allocation"),
    ("quad_loe_sweep", ["--lambdas", "0"], "--lambdas"),
    ("quad_loe_sweep", ["--lambdas", "1.5"], "--lambdas"),
    ("quad_loe_sweep", ["--lambdas", "0.5,0.5"], "--lambdas"),
    ("quad_loe_sweep", ["--trajectories", "circle"], "--trajectories"),
    ("quad_loe_sweep", ["--timeseries-seeds", "-1"], "--timeseries-seeds"),
    ("quad_loe_sweep", ["--omega-max-study", "1"], "--omega-max-study"),
    ("quad_loe_sweep", ["--omega-max-seeds", "1000000000000"], "--omega-max-seeds"),
    ("quad_loe_sweep", ["--omega-max-lambdas", "0"], "--omega-max-lambdas"),
    # --- vibration flags ---
    ("quad_vibration", ["--loe", "100"], "--loe"),
    ("quad_vibration", ["--imbalance-scale", "-1"], "--imbalance-scale"),
    ("quad_vibration", ["--imbalance-scale", "1e308"], "--imbalance-scale"),
    ("quad_vibration", ["--gyro-cutoff", "0"], "--gyro-cutoff"),
    ("quad_vibration", ["--gyro-cutoff", "1e9"], "--gyro-cutoff"),
    ("quad_vibration", ["--rotor", "0"], "--rotor"),
    ("quad_vibration", ["--trajectories", "circle"], "--trajectories"),
    # --- cart-pole flags ---
    ("cartpole_mass", ["--masses", "0"], "--masses"),
    ("cartpole_mass", ["--masses", "1e9"], "--masses"),
    ("cartpole_mass", ["--masses-without-actuator", "-1"], "--masses-without-actuator"),
    ("cartpole_destabilize", ["--amplifiers", "nan"], "--amplifiers"),
    ("cartpole_destabilize", ["--measurement-delay", "-1"], "--measurement-delay"),
    ("cartpole_destabilize", ["--measurement-delay", "200", "--duration", "1"], "--measurement-delay"),
    ("cartpole_mass", ["--conditions", ""], "unknown condition"),
    ("cartpole_mass", ["--conditions", "M=2,,M=3"], "unknown condition"),
    ("cartpole_variants", ["--variants", ","], "--variants"),
    # --- the indicator command ---
    ("indicators", ["{tmp}/missing.csv", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "no such file"),
    ("indicators", ["{binary}", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "readable"),
    ("indicators", ["{log}", "--output", "{tmp}/o.csv"], "--detrend-window"),
    ("indicators", ["{log}", "--detrend-window", "0", "--output", "{tmp}/o.csv"], "--detrend-window"),
    ("indicators", ["{log}", "--detrend-window", "1e12", "--output", "{tmp}/o.csv"], "--detrend-window"),
    ("indicators", ["{log}", "--detrend-window", "3", "--window", "2", "--output", "{tmp}/o.csv"], "--window"),
    ("indicators", ["{log}", "--detrend-window", "3", "--window", "1000000000000", "--output", "{tmp}/o.csv"],
     "--window"),
    ("indicators", ["{log}", "--cutoff", "nan", "--output", "{tmp}/o.csv"], "--cutoff"),
    ("indicators", ["{log}", "--cutoff", "-5", "--output", "{tmp}/o.csv"], "--cutoff"),
    ("indicators", ["{log}", "--cutoff", "1000", "--output", "{tmp}/o.csv"], "Fs / 4"),
    ("indicators", ["{log}", "--fs", "nan", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "--fs"),
    ("indicators", ["{log}", "--fs", "-100", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "--fs"),
    ("indicators", ["{log}", "--resample", "0", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "--resample"),
    ("indicators", ["{log}", "--resample", "inf", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "--resample"),
    ("indicators", ["{log}", "--columns", "x,x", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "--columns"),
    ("indicators", ["{log}", "--columns", "nope", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "nope"),
    ("indicators", ["{log}", "--time-column", "x", "--detrend-window", "3", "--output", "{tmp}/o.csv"],
     "time column"),
    ("indicators", ["{log}", "--time-unit", "h", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "--time-unit"),
    ("indicators", ["{log}", "--estimator", "kendall", "--detrend-window", "3", "--output", "{tmp}/o.csv"],
     "--estimator"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{log}"], "--output"),
    ("indicators", ["{tiny_log}", "--detrend-window", "3", "--output", "{tmp}/o.csv"], "rows"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{tmp}/o.csv", "--plot", "{tmp}/p.xyz"],
     "--plot"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{tmp}/o.csv", "--gaps", "sometimes"], "--gaps"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{tmp}/o.csv", "--max-gap", "3"],
     "--max-gap needs --gaps interpolate"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{tmp}/o.csv", "--gaps", "interpolate"],
     "needs --max-gap"),
    ("indicators", ["{log}", "--detrend-window", "3", "--output", "{tmp}/o.csv", "--gaps", "interpolate",
                    "--max-gap", "0"], "--max-gap"),
    ("indicators", ["{log}", "--detrend-window", "300000", "--output", "{tmp}/o.csv"], "--window"),
    ("indicators", ["{log}", "--detrend-window", "3", "--resample", "nan", "--output", "{tmp}/o.csv"],
     "--resample"),
    ("render", ["--clip", "{tmp}"], "--clip"),
    ("render", ["--clip", "{file}/clip.mp4"], "--clip"),
    ("quad_lemniscate", ["--render-workers", "0"], "--render-workers"),
    ("quad_lemniscate", ["--spectrum", "sound"], "--spectrum"),
    ("replay_log", ["{tmp}/none.BFL"], "no log file"),
    ("replay_log", ["{binary}"], "not a"),
    ("replay_log", ["{binary}", "--render-workers", "x"], "--render-workers"),
    ("replay_log", ["{binary}", "--alarm-threshold", "2"], "--alarm-threshold"),
    ("quad_side_by_side", ["--loe", "1.5"], "--loe"),
    ("quad_side_by_side", ["--duration", "0"], "--duration"),
    # --- flags with fixed choices ---
    ("quad_hover", ["--camera", "nope"], "--camera"),
    ("quad_hover", ["--fps", "nan"], "--fps"),
    ("quad_hover", ["--size", "0x0"], "--size"),
    ("quad_vibration", ["--gyro-filter", "sometimes"], "--gyro-filter"),
    ("quad_vibration", ["--gyro-cutoff", "2000", "--gyro-filter", "off"], "--gyro-cutoff"),
    ("cartpole_destabilize", ["--initial-guess", "random"], "--initial-guess"),
    ("cartpole_destabilize", ["--weight-order", "mixed"], "--weight-order"),
    ("cartpole_mass", ["--duration", "0.01"], "NMPC step"),
    ("quad_loe_sweep", ["--backend", "threads"], "--backend"),
    # --- the real-craft study (issue 10: unknown profile names, filters at or past Nyquist, Q <= 0,
    # negative damage) ---
    ("quad_real_craft", ["--chains", "betaflight"], "--chains"),
    ("quad_real_craft", ["--tasks", "loop"], "--tasks"),
    ("quad_real_craft", ["--damage", "dent"], "--damage"),
    ("quad_real_craft", ["--loe", "100"], "--loe"),
    ("quad_real_craft", ["--loe", "-1"], "--loe"),
    ("quad_real_craft", ["--loe", "0", "--damage", "mass"], "grid is empty"),
    ("quad_real_craft", ["--rotor", "7"], "--rotor"),
    ("quad_real_craft", ["--resampling", "spline"], "--resampling"),
    ("quad_real_craft", ["--seeds", "0"], "--seeds"),
    ("quad_real_craft", ["--duration", "nan"], "--duration"),
    ("quad_real_craft", ["--worst-videos", "-1"], "--worst-videos"),
    ("quad_real_craft", ["--rpm-q", "0"], "--rpm-q"),
    ("quad_real_craft", ["--rpm-q", "-1"], "--rpm-q"),
    ("quad_real_craft", ["--rpm-harmonics", "4"], "rpm_filter_harmonics"),
    ("quad_real_craft", ["--gyro-lpf", "1000"], "Nyquist"),
    ("quad_real_craft", ["--gyro-lpf", "-5"], "--gyro-lpf"),
    ("quad_real_craft", ["--soft-mount", "4000,0.1"], "Nyquist"),
    ("quad_real_craft", ["--soft-mount", "200"], "--soft-mount"),
    ("quad_real_craft", ["--soft-mount", "200,1.5"], "damping"),
    ("quad_real_craft", ["--harmonics", "-0.1,0"], "--harmonics"),
    ("quad_real_craft", ["--harmonics", "0.3"], "--harmonics"),
    ("quad_real_craft", ["--logged-rotor-speed", "gyro"], "--logged-rotor-speed"),
    ("quad_real_craft", ["--fps", "0"], "--fps"),
    ("quad_real_craft", ["--fps", "1e6"], "--fps"),
    ("quad_real_craft", ["--worst-videos", "1000000"], "--worst-videos"),
]


@pytest.fixture
def places(tmp_path):
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    rng = np.random.default_rng(0)
    log = scratch / "log.csv"
    n = 400
    log.write_text("time,x,y\n" + "".join(f"{k / 100:.2f},{v:.6f},{w:.6f}\n"
                                          for k, (v, w) in enumerate(rng.standard_normal((n, 2)))))
    text_log = scratch / "text_log.csv"
    lines = log.read_text().splitlines()
    lines[300] = lines[300].split(",")[0] + ",oops," + lines[300].split(",")[2]  # a text cell in a default column
    text_log.write_text("\n".join(lines) + "\n")
    tiny = scratch / "tiny.csv"
    tiny.write_text("time,x\n0,1\n0.01,2\n0.02,1.5\n0.03,1.7\n")
    binary = scratch / "binary.csv"
    binary.write_bytes(rng.integers(0, 256, 2048, dtype=np.uint8).tobytes())
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "missing")
    common = {"tmp": scratch, "log": log, "text_log": text_log, "tiny_log": tiny, "binary": binary, "file": a_file,
              "port": _unused_port(), "dangling": dangling}
    if os.geteuid() == 0:  # root writes into any folder; a pseudo file system refuses even root
        read_only = Path("/proc")
        yield {**common, "ro": read_only}
    else:
        read_only = tmp_path / "read_only"
        read_only.mkdir()
        read_only.chmod(stat.S_IRUSR | stat.S_IXUSR)
        yield {**common, "ro": read_only}
        read_only.chmod(stat.S_IRWXU)


class AcceptedBadInput(AssertionError):
    pass


def _accepted(*args, **kwargs):
    raise AcceptedBadInput("the bad input was accepted: the study started")


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(path.relative_to(folder)): path.read_bytes() for path in sorted(folder.rglob("*")) if path.is_file()}


@pytest.mark.parametrize("script, argv, fragment", CASES, ids=[f"{c[0]} {' '.join(c[1])}" for c in CASES])
def test_bad_input_is_refused_cleanly(script, argv, fragment, places, tmp_path, capsys, monkeypatch):
    from mjcsd import render

    renders = tmp_path / "renders"
    monkeypatch.setattr(render, "renders_dir", lambda: renders)
    for module, name in ((sweep, "run_sweep"), (quadrotor, "run_sweep"), (vibration, "run_sweep"),
                         (real_craft, "run_sweep"), (quadrotor, "fly")):
        monkeypatch.setattr(module, name, _accepted)  # a bad input that got past the checks fails here, at once
    argv = [item.format(**places) for item in argv]
    out = tmp_path / "out"
    if script not in ("indicators", "render", "replay_log", "quad_side_by_side") and "--out" not in argv:
        argv += ["--out", str(out)]
    before = _tree(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        _entry_point(script)(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and fragment in err[-1] and "error" in err[-1], err
    assert "Traceback" not in "\n".join(err)
    assert not out.exists()  # no empty --out folder
    assert _tree(tmp_path) == before  # nothing written, nothing half-written
    assert not renders.exists()  # no video either


@pytest.mark.parametrize("script", ["cartpole_destabilize", "cartpole_variants"])
def test_a_changed_condition_under_the_same_out_is_refused_in_one_line(script, tmp_path, capsys):
    out = tmp_path / "out"
    first = ["--seeds", "1", "--duration", "0.04", "--backend", "serial", "--quiet", "--out", str(out)]
    if script == "cartpole_destabilize":
        first += ["--conditions", "d=1"]
    else:
        first += ["--variants", "paper"]
    _entry_point(script)(first)
    stored = _tree(out)
    capsys.readouterr()
    changed = [("0.06" if item == "0.04" else item) for item in first]  # the same names, another duration
    with pytest.raises(SystemExit) as exit_info:
        _entry_point(script)(changed)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already holds condition" in err[0] and err[0].endswith("use another --out")
    assert {name: data for name, data in _tree(out).items() if not name.endswith("sweep.json")} == \
        {name: data for name, data in stored.items() if not name.endswith("sweep.json")}


def test_a_store_in_use_by_another_sweep_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    with sweep_store._store_lock(out / "runs"):
        with pytest.raises(SystemExit) as exit_info:
            _entry_point("cartpole_destabilize")(["--seeds", "1", "--duration", "0.04", "--backend", "serial",
                                                  "--quiet", "--conditions", "d=1", "--out", str(out)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "in use by another sweep" in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize("error, code", [
    (sweep.StoreConflict("store s already holds condition 'a' seed 0 with parameters {}"), 2),
    (sweep.StoreBusy("store s is in use by another sweep"), 2),
    (sweep.SweepBackendError("no Dask scheduler reachable at tcp://127.0.0.1:1: Connection refused", exit_code=2), 2),
    (sweep.SweepBackendError("lost the Dask scheduler at tcp://h:1 (client closed);\n every finished run is stored",
                             exit_code=1), 1),
])
def test_sweep_errors_become_one_line_and_their_exit_code(error, code, capsys):
    import argparse

    from mjcsd import cli

    with pytest.raises(SystemExit) as exit_info:
        with cli.sweep_errors(argparse.ArgumentParser(prog="study")):
            raise error
    assert exit_info.value.code == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("study: error: ")


def _broken_run(spec):
    raise RuntimeError("solver library missing")


@pytest.mark.parametrize("script, run_function, argv", [
    ("quad_loe_sweep", (quadrotor, "run_flight_spec"), ["--trajectories", "hover", "--lambdas", "1"]),
    ("quad_vibration", (vibration, "run_vibration_spec"), ["--trajectories", "hover", "--loe", "0",
                                                           "--imbalance-scale", "1"]),
])
def test_runs_that_raise_end_a_quadrotor_study_with_one_line(script, run_function, argv, tmp_path, monkeypatch,
                                                             capsys):
    monkeypatch.setattr(*run_function, _broken_run)
    with pytest.raises(SystemExit) as exit_info:
        _entry_point(script)(argv + ["--seeds", "2", "--duration", "0.1", "--backend", "serial", "--quiet",
                                     "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "runs raised" in err[-1] and "solver library missing" in err[-1] and err[-1].startswith(
        f"{_prog_of(script)}: error:")
    assert "Traceback" not in "\n".join(err)


def _prog_of(script):
    return {"quad_loe_sweep": quadrotor.sweep_parser().prog, "quad_vibration": vibration.parser().prog}[script]
