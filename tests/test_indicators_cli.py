"""End-to-end tests of ``python -m mjcsd.indicators`` (the CLI on a logged signal)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from mjcsd import indicators as ind
from mjcsd.cli import indicators as indicators_command


@pytest.fixture
def rotor_log(tmp_path):
    """A 1000 Hz log of four rotor speeds (~1100 rad/s) with a time column in seconds."""
    rng = np.random.default_rng(0)
    n = 4000
    time = np.arange(n) / 1000.0
    speeds = (
        1100.0 + 0.3 * np.sin(2 * np.pi * 0.5 * time)[:, None] + 0.01 * rng.standard_normal((n, 4))
    )
    table = pd.DataFrame({"time": time, **{f"omega{i + 1}": speeds[:, i] for i in range(4)}})
    table["mode"] = "hover"
    path = tmp_path / "log.csv"
    table.to_csv(path, index=False)
    return path, table


def run_cli(*args):
    return indicators_command.main([str(a) for a in args])


def test_cli_end_to_end_with_resampling(rotor_log, tmp_path, capsys):
    path, table = rotor_log
    out = tmp_path / "res" / "OUT.csv"
    plot = tmp_path / "fig.png"
    code = run_cli(
        path,
        "--columns",
        "omega1,omega3",
        "--detrend-window",
        6,
        "--window",
        48,
        "--resample",
        500,
        "--output",
        out,
        "--plot",
        plot,
    )
    assert code == 0
    result = pd.read_csv(out)
    assert list(result.columns) == ["time", "ac1_omega1", "var_omega1", "ac1_omega3", "var_omega3"]
    # 1000 Hz -> 500 Hz on the grid starting at the first sample
    np.testing.assert_allclose(result["time"], np.arange(2000) / 500.0, atol=1e-12)
    resampled = np.interp(result["time"], table["time"], table["omega3"])
    expected = ind.resilience_indicator(resampled, 6, 48)
    np.testing.assert_allclose(result["ac1_omega3"], expected, atol=1e-12, equal_nan=True)
    assert result["ac1_omega3"].isna().sum() == 6 + 48 - 2
    variance = ind.rolling_variance(ind.moving_average_detrend(resampled, 6), 48)
    np.testing.assert_allclose(result["var_omega3"], variance, rtol=1e-9, equal_nan=True)

    settings = json.loads((tmp_path / "res" / "OUT.json").read_text())
    assert settings["ac1_estimator"] == "pearson"
    assert (settings["detrend_window"], settings["ac1_window"]) == (6, 48)
    assert settings["sampling_rate_hz"] == 500 and settings["resampled_from_hz"] == 1000
    printed = capsys.readouterr().out
    assert "pearson" in printed and "omega1" in printed and "omega3" in printed
    assert f"{ind.median_ac1(expected):+.4f}" in printed
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list((tmp_path / "res").glob("*.tmp"))


def test_cli_fs_from_time_and_rules(rotor_log, tmp_path, capsys):
    path, table = rotor_log
    out = tmp_path / "OUT.csv"
    assert (
        run_cli(path, "--columns", "omega2", "--cutoff", 20, "--estimator", "acf", "--output", out)
        == 0
    )
    result = pd.read_csv(out)
    np.testing.assert_allclose(result["time"], table["time"])
    d, w = ind.indicator_windows(1000, 20)
    np.testing.assert_allclose(
        result["ac1_omega2"],
        ind.resilience_indicator(table["omega2"].to_numpy(), d, w, "acf"),
        atol=1e-12,
        equal_nan=True,
    )
    assert "acf" in capsys.readouterr().out


def test_cli_keeps_time_column_name_and_unit(tmp_path):
    rng = np.random.default_rng(3)
    n = 3000  # 1 kHz in microseconds, resampled to 500 Hz
    table = pd.DataFrame(
        {"timestamp": 5_000_000 + 1000 * np.arange(n), "u": rng.standard_normal(n)}
    )
    path = tmp_path / "us.csv"
    table.to_csv(path, index=False)
    out = tmp_path / "o.csv"
    code = run_cli(
        path, "--time-unit", "us", "--resample", 500, "--detrend-window", 4, "--output", out
    )
    assert code == 0
    result = pd.read_csv(out)
    assert list(result.columns) == ["timestamp", "ac1_u", "var_u"]
    np.testing.assert_allclose(result["timestamp"], 5_000_000 + 2000 * np.arange(1500))
    settings = json.loads((tmp_path / "o.json").read_text())
    assert settings["time_unit"] == "us" and settings["ac1_window"] == 32


def test_cli_without_time_column_needs_fs(tmp_path):
    path = tmp_path / "plain.csv"
    pd.DataFrame({"u_act": np.random.default_rng(1).standard_normal(300)}).to_csv(path, index=False)
    out = tmp_path / "o.csv"
    assert run_cli(path, "--fs", 100, "--detrend-window", 4, "--window", 32, "--output", out) == 0
    np.testing.assert_allclose(pd.read_csv(out)["time"], np.arange(300) / 100.0)
    with pytest.raises(SystemExit) as stop:
        run_cli(path, "--detrend-window", 4, "--output", out)
    assert stop.value.code == 2


def test_cli_as_module_subprocess(rotor_log, tmp_path):
    path, _ = rotor_log
    out = tmp_path / "OUT.csv"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "mjcsd.indicators",
            str(path),
            "--columns",
            "omega1",
            "--detrend-window",
            "12",
            "--output",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "median AC1" in done.stdout
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "mjcsd.indicators",
            str(path),
            "--columns",
            "nope",
            "--detrend-window",
            "6",
            "--output",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2
    assert "Traceback" not in bad.stderr
    assert (
        bad.stderr.strip()
        .splitlines()[-1]
        .endswith(
            "column(s) nope not in "
            + str(path)
            + " (it has: time, omega1, omega2, omega3, omega4, mode)"
        )
    )


def _write(tmp_path, name, table):
    path = tmp_path / name
    table.to_csv(path, index=False)
    return path


@pytest.mark.parametrize(
    "case, extra, message",
    [
        ("good", ["--detrend-window", "0"], "detrend window D must be >= 1"),
        ("good", ["--detrend-window", "3", "--window", "2"], "AC1 window W must be >= 3"),
        ("good", ["--detrend-window", "3", "--window", "500"], "longer than the signal"),
        ("good", ["--columns", "omega9", "--detrend-window", "3"], "column(s) omega9 not in"),
        ("good", ["--columns", "mode", "--detrend-window", "3"], "column 'mode' row 1"),
        ("nan", ["--detrend-window", "3"], "column 'omega1' row 51: value is missing (NaN)"),
        ("text_time", ["--detrend-window", "3"], "time column 'time' row 3"),
        ("backwards", ["--detrend-window", "3"], "not strictly increasing at row 11"),
        ("jitter", ["--detrend-window", "3"], "not uniformly sampled"),
        ("good", ["--detrend-window", "3", "--fs", "50"], "disagrees with time column"),
        ("good", ["--cutoff", "30"], "above Fs / 4"),
        ("good", [], "pass --detrend-window D"),
        ("good", ["--detrend-window", "3", "--resample", "-5"], "--resample must be positive"),
        ("constant", ["--detrend-window", "3"], "column 'omega1' has no valid AC1"),
        ("good", ["--detrend-window", "3", "--plot", "fig.xyz"], "--plot: cannot draw a 'xyz' file"),
        (
            "good",
            ["--detrend-window", "3", "--estimator", "spearman"],
            "invalid choice: 'spearman'",
        ),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys, case, extra, message):
    rng = np.random.default_rng(2)
    n = 200
    table = pd.DataFrame({"time": np.arange(n) / 100.0, "omega1": 1100 + rng.standard_normal(n)})
    table["mode"] = "x"
    if case == "constant":
        table["omega1"] = 1100.0
    if case == "nan":
        table.loc[50, "omega1"] = np.nan
    elif case == "text_time":
        table["time"] = table["time"].astype(object)
        table.loc[2, "time"] = "soon"
    elif case == "backwards":
        table.loc[10, "time"] = table.loc[8, "time"]
    elif case == "jitter":
        table["time"] = table["time"] + rng.uniform(0, 0.004, n)
        table["time"] = np.sort(table["time"])
    path = _write(tmp_path, "in.csv", table)
    args = [path, "--output", tmp_path / "o.csv"]
    if "--columns" not in extra:
        args += ["--columns", "omega1"]
    with pytest.raises(SystemExit) as stop:
        run_cli(*args, *extra)
    assert stop.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert message in error
    assert not (tmp_path / "o.csv").exists()


def test_cli_missing_file(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        run_cli(tmp_path / "nope.csv", "--detrend-window", 3, "--output", tmp_path / "o.csv")
    assert stop.value.code == 2
    assert "no such file" in capsys.readouterr().err


def test_cli_plot_without_suffix_is_png_and_svg_is_svg(tmp_path):
    rng = np.random.default_rng(3)
    table = pd.DataFrame({"time": np.arange(300) / 100.0, "omega1": 1100 + rng.standard_normal(300)})
    path = _write(tmp_path, "in.csv", table)
    for name, magic in (("figure", b"\x89PNG"), ("figure.svg", b"<?xml")):
        assert run_cli(path, "--columns", "omega1", "--detrend-window", 3, "--output", tmp_path / "o.csv",
                       "--plot", tmp_path / name) == 0
        assert (tmp_path / name).read_bytes().startswith(magic)
