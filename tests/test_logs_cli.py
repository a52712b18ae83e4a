"""The ``mjcsd-log`` command (a log to CSV or Parquet) and ``mjcsd-indicators`` reading flight logs
directly: what they write, and bad input refused in one line with exit code 2, nothing written."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import _log_oracle as oracle
from mjcsd import indicators as ind
from mjcsd import logs
from mjcsd.cli import indicators as indicators_cli
from mjcsd.cli import logs as cli
from test_logs_synthetic import write_log


def _resampled(log, name, rate):
    """The field on the uniform grid t0 + k / rate, linearly interpolated (the command's --resample)."""
    grid = log.time_s[0] + np.arange(int(np.floor((log.time_s[-1] - log.time_s[0]) * rate * (1 + 1e-12))) + 1) / rate
    return grid, np.interp(grid, log.time_s, log.column(name))


@pytest.fixture
def bbl(tmp_path):
    data, names, truth = write_log(2, full=True, frames=300)
    path = tmp_path / "LOG00001.BBL"
    path.write_bytes(data)
    return path


def _refused(capsys, main, argv):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(("mjcsd-log: error: ", "mjcsd-indicators: error: ", "python -m mjcsd.indicators: error: "))
    return err[-1]


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_convert_chosen_fields(tmp_path, bbl, suffix, capsys):
    out = tmp_path / f"out{suffix}"
    assert cli.main([str(bbl), "--output", str(out), "--fields", "motor[1],rcCommand[3],flightModeFlags"]) == 0
    table = pd.read_parquet(out) if suffix == ".parquet" else pd.read_csv(out)
    (log,) = logs.read_log(bbl)
    assert list(table.columns) == ["time_s", "motor[1]", "rcCommand[3]", "flightModeFlags"]
    np.testing.assert_allclose(table["time_s"], log.time_s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(table["motor[1]"], log.column("motor[1]"))
    np.testing.assert_array_equal(table["flightModeFlags"].isna(), ~log.defined("flightModeFlags"))
    assert f"wrote {out}: {len(log)} rows, 3 fields" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([bbl.name, out.name])  # no temp file left


def test_convert_raw_all_fields_and_log_index(tmp_path):
    parts = [write_log(seed, frames=60)[0] for seed in (1, 2)]
    path = tmp_path / "TWO.TXT"
    path.write_bytes(b"".join(parts))
    out = tmp_path / "second.parquet"
    assert cli.main([str(path), "--output", str(out), "--log-index", "1", "--raw"]) == 0
    table = pd.read_parquet(out)
    second = logs.read_log(path)[1]
    assert list(table.columns) == ["time_s"] + list(second.fields)
    np.testing.assert_array_equal(table["motor[0]"], second.raw("motor[0]"))
    defined = second.defined("flightModeFlags")
    assert not defined.all() and table["flightModeFlags"].isna().to_numpy().tolist() == (~defined).tolist()
    np.testing.assert_array_equal(table["flightModeFlags"][defined].astype(np.int64), second.raw("flightModeFlags")[defined])


def test_list_prints_fields_and_units(bbl, capsys):
    assert cli.main([str(bbl), "--list"]) == 0
    out = capsys.readouterr().out
    assert "log 0: 300 rows" in out and "motor[0]  [1]" in out and "time  [s]" in out


@pytest.mark.parametrize("case", ["not-a-log", "empty", "unknown-field", "index", "suffix", "folder", "missing"])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, bbl, capsys, case):
    out = tmp_path / "out.csv"
    argv = {
        "not-a-log": [str(tmp_path / "notes.BFL"), "--output", str(out)],
        "empty": [str(tmp_path / "empty.BBL"), "--output", str(out)],
        "unknown-field": [str(bbl), "--output", str(out), "--fields", "omega[9]"],
        "index": [str(bbl), "--output", str(out), "--log-index", "1"],
        "suffix": [str(bbl), "--output", str(tmp_path / "out.xlsx")],
        "folder": [str(tmp_path), "--output", str(out)],
        "missing": [str(tmp_path / "nope.BFL"), "--output", str(out)],
    }[case]
    (tmp_path / "notes.BFL").write_text("flight notes, not a log\n")
    (tmp_path / "empty.BBL").write_bytes(b"")
    before = sorted(p.name for p in tmp_path.iterdir())
    message = _refused(capsys, cli.main, argv)
    assert {"not-a-log": "not a flight log", "empty": "empty", "unknown-field": "no field 'omega[9]'",
            "index": "out of range", "suffix": ".csv or .parquet", "folder": "folder",
            "missing": "cannot be read"}[case] in message
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_indicators_read_a_blackbox_log(tmp_path, bbl, capsys):
    out = tmp_path / "ac1.csv"
    assert indicators_cli.main([str(bbl), "--columns", "a[0],motor[2]", "--detrend-window", "3", "--window", "24",
                                "--resample", "1000", "--output", str(out)]) == 0
    table = pd.read_csv(out)
    (log,) = logs.read_log(bbl)
    grid, signal = _resampled(log, "a[0]", 1000)
    expected = ind.rolling_ac1(ind.moving_average_detrend(signal, 3), 24)
    np.testing.assert_allclose(table["ac1_a[0]"], expected, equal_nan=True, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(table["time"], grid)
    parts = [write_log(seed, frames=60)[0] for seed in (1, 2)]
    two = tmp_path / "TWO.BFL"
    two.write_bytes(b"".join(parts))
    message = _refused(capsys, indicators_cli.main, [str(two), "--columns", "a[0]", "--detrend-window", "3",
                                                     "--resample", "1000", "--output", str(tmp_path / "x.csv")])
    assert "holds 2 logs: pass --log-index 0 to 1" in message
    assert indicators_cli.main([str(two), "--log-index", "1", "--columns", "a[0]", "--detrend-window", "3",
                                "--resample", "1000", "--output", str(tmp_path / "x.csv")]) == 0
    message = _refused(capsys, indicators_cli.main, [str(tmp_path / "ac1.csv"), "--log-index", "0",
                                                     "--detrend-window", "3", "--output", str(tmp_path / "y.csv")])
    assert "--log-index is for flight logs" in message


def test_indicators_read_a_ulog(tmp_path, capsys):
    from test_logs_ulog import write_ulog

    path = tmp_path / "flight.ulg"
    write_ulog(path)
    out = tmp_path / "ac1.parquet"
    assert indicators_cli.main([str(path), "--columns", "omega[0],omega[3]", "--detrend-window", "4",
                                "--output", str(out)]) == 0
    assert "omega[3]" in capsys.readouterr().out
    assert {"ac1_omega[0]", "var_omega[3]"} <= set(pd.read_parquet(out).columns)


def test_indicators_on_a_real_log_match_the_decode(tmp_path):
    path = oracle.require_real_logs()[-1]
    out = tmp_path / "ac1.csv"
    assert indicators_cli.main([str(path), "--columns", "omega[0]", "--detrend-window", "6", "--window", "48",
                                "--resample", "500", "--output", str(out)]) == 0
    (log,) = logs.read_log(path)
    _, signal = _resampled(log, "omega[0]", 500)
    expected = ind.rolling_ac1(ind.moving_average_detrend(signal, 6), 48)
    np.testing.assert_allclose(pd.read_csv(out)["ac1_omega[0]"], expected, equal_nan=True, atol=1e-9)


def test_the_command_as_a_process(tmp_path, bbl):
    import subprocess
    import sys

    out = tmp_path / "out.csv"
    done = subprocess.run([sys.executable, "-m", "mjcsd.cli.logs", str(bbl), "--output", str(out),
                           "--fields", "nope"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and not out.exists()
    assert done.stderr.strip().splitlines()[-1] == "mjcsd-log: error: the log has no field 'nope'"
    done = subprocess.run([sys.executable, "-m", "mjcsd.cli.logs", str(bbl), "--output", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and out.exists() and not done.stderr
