"""The indicator command on logs of any length and with gaps: chunked reading and writing equals
the whole-log computation, the median is exact, Parquet in and out, and the --gaps policies
against pandas' rolling windows (an independent reference)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mjcsd import indicator_command as command
from mjcsd.cli import indicators as command_line
from mjcsd import indicators as ind


def _log(tmp_path, n=3000, columns=("a", "b"), seed=0, name="log.csv"):
    rng = np.random.default_rng(seed)
    table = pd.DataFrame({"time": np.arange(n) / 1000.0})
    for index, column in enumerate(columns):
        table[column] = 50.0 * index + np.cumsum(rng.standard_normal(n)) * 0.05 + rng.standard_normal(n)
    path = tmp_path / name
    if name.endswith(".parquet"):
        table.to_parquet(path)
    else:
        table.to_csv(path, index=False)
    return path, table


@pytest.fixture
def small_chunks(monkeypatch):
    """Chunks of a few dozen rows, and CSV blocks of a few hundred bytes: every boundary case."""
    monkeypatch.setattr(command, "CHUNK_ROWS", 37)
    monkeypatch.setattr(command, "CSV_BLOCK_BYTES", 700)


def _reference(values, detrend_window, window):
    """Detrend and AC1/variance by pandas' rolling windows (NaN in a window -> NaN): the
    definitions, computed by other code."""
    series = pd.Series(values)
    detrended = series - series.rolling(detrend_window).mean()
    ac1 = detrended.rolling(window).apply(lambda w: np.corrcoef(w[:-1], w[1:])[0, 1], raw=True)
    return ac1.to_numpy(), detrended.rolling(window).var(ddof=1).to_numpy()


def test_chunked_output_equals_the_whole_log_computation(tmp_path, small_chunks, capsys):
    path, table = _log(tmp_path)
    out = tmp_path / "out.csv"
    assert command_line.main([str(path), "--detrend-window", "4", "--window", "16", "--output", str(out)]) == 0
    result = pd.read_csv(out)
    assert len(result) == len(table)
    np.testing.assert_array_equal(result["time"], table["time"])
    for column in ("a", "b"):
        values = table[column].to_numpy()
        whole = ind.resilience_indicator(values, 4, 16)
        np.testing.assert_allclose(result[f"ac1_{column}"], whole, rtol=0, atol=1e-10, equal_nan=True)
        variance = ind.rolling_variance(ind.moving_average_detrend(values, 4), 16)
        np.testing.assert_allclose(result[f"var_{column}"], variance, rtol=1e-9, equal_nan=True)
        reference, _ = _reference(values, 4, 16)
        np.testing.assert_allclose(result[f"ac1_{column}"], reference, atol=1e-9, equal_nan=True)
    settings = json.loads((tmp_path / "out.json").read_text())
    for column in ("a", "b"):
        finite = result[f"ac1_{column}"].dropna().to_numpy()
        assert settings["median_ac1"][column] == pytest.approx(float(np.median(finite)), abs=1e-15)
    assert settings["rows_in"] == settings["rows_out"] == len(table)
    assert settings["gaps"]["a"]["gaps"] == 0


def test_chunked_resampling_equals_one_interpolation_over_the_whole_log(tmp_path, small_chunks):
    path, table = _log(tmp_path, n=2001)
    out = tmp_path / "out.csv"
    assert command_line.main([str(path), "--resample", "500", "--detrend-window", "3", "--output", str(out)]) == 0
    result = pd.read_csv(out)
    np.testing.assert_allclose(result["time"], np.arange(1001) / 500.0, atol=1e-12)
    resampled = np.interp(result["time"], table["time"], table["a"])
    np.testing.assert_allclose(result["ac1_a"], ind.resilience_indicator(resampled, 3, 24), atol=1e-10,
                               equal_nan=True)


def test_parquet_in_and_out_give_the_csv_results(tmp_path, small_chunks):
    csv_path, _ = _log(tmp_path)
    parquet_path, _ = _log(tmp_path, name="log.parquet")
    assert command_line.main([str(csv_path), "--detrend-window", "5", "--output", str(tmp_path / "c.csv")]) == 0
    assert command_line.main([str(parquet_path), "--detrend-window", "5", "--output", str(tmp_path / "p.parquet")]) == 0
    from_csv = pd.read_csv(tmp_path / "c.csv")
    from_parquet = pd.read_parquet(tmp_path / "p.parquet")
    pd.testing.assert_frame_equal(from_csv, from_parquet, check_exact=False, rtol=1e-12)
    settings = json.loads((tmp_path / "p.json").read_text())
    assert settings["input_format"] == "parquet" and settings["output_format"] == "parquet"


def test_median_of_mostly_one_repeated_value_is_exact(tmp_path):
    values = np.concatenate([np.full(50, 0.3), [0.1, 0.9, -0.2, 0.30000000000000004]])
    path = tmp_path / "v.f64"
    path.write_bytes(values.tobytes())
    for rank in range(len(values)):
        assert command._select(path, rank, float(values.min()), float(values.max()), budget=3) == \
            float(np.sort(values)[rank])


@pytest.mark.parametrize("seed", range(4))
def test_median_from_the_file_is_exact(tmp_path, seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5000))
    values = np.round(rng.uniform(-1, 1, n), int(rng.integers(1, 6)))  # many repeated values
    path = tmp_path / "v.f64"
    path.write_bytes(values.tobytes())
    median = command._file_median(path, n, float(values.min()), float(values.max()))
    assert median == float(np.median(values))
    # a bucket budget smaller than the data forces the narrowing passes
    ranks = sorted({(n - 1) // 2, n // 2})
    chosen = [command._select(path, rank, float(values.min()), float(values.max()), budget=3) for rank in ranks]
    assert sum(chosen) / len(chosen) == float(np.median(values))


def _with_gaps(table, gaps):
    table = table.copy()
    for column, start, length in gaps:
        table.loc[start:start + length - 1, column] = np.nan
    return table


GAPS = [("a", 100, 1), ("a", 300, 4), ("a", 36, 3), ("a", 72, 2), ("b", 500, 40), ("b", 1999, 1),
        ("a", 0, 2)]


def test_gaps_break_restarts_the_indicator_as_pandas_rolling_windows_do(tmp_path, small_chunks):
    _, table = _log(tmp_path, n=2000)
    gapped = _with_gaps(table, GAPS)
    path = tmp_path / "gapped.csv"
    gapped.to_csv(path, index=False)
    out = tmp_path / "out.csv"
    assert command_line.main([str(path), "--gaps", "break", "--detrend-window", "3", "--window", "10",
                         "--output", str(out)]) == 0
    result = pd.read_csv(out)
    for column in ("a", "b"):
        ac1, variance = _reference(gapped[column].to_numpy(), 3, 10)
        np.testing.assert_allclose(result[f"ac1_{column}"], ac1, atol=1e-9, equal_nan=True)
        np.testing.assert_allclose(result[f"var_{column}"], variance, rtol=1e-8, equal_nan=True)
    report = json.loads((tmp_path / "out.json").read_text())["gaps"]
    assert sorted(report["a"]["gap_lengths_rows"]) == sorted(length for c, _, length in GAPS if c == "a")
    assert sorted(report["b"]["gap_lengths_rows"]) == [1, 40]
    assert report["b"]["missing_rows"] == 41 and report["b"]["longest_gap_rows"] == 40


def _interpolated(values, max_gap):
    """Fill runs of NaN of at most max_gap rows linearly between their neighbours (reference)."""
    values = values.copy()
    missing = np.isnan(values)
    index = 0
    while index < len(values):
        if not missing[index]:
            index += 1
            continue
        end = index
        while end < len(values) and missing[end]:
            end += 1
        if index > 0 and end < len(values) and end - index <= max_gap:
            values[index:end] = np.interp(np.arange(index, end), [index - 1, end], [values[index - 1], values[end]])
        index = end
    return values


@pytest.mark.parametrize("chunk_rows", [5, 37, 1000])
def test_gaps_interpolate_fills_short_gaps_and_breaks_at_long_ones(tmp_path, monkeypatch, chunk_rows):
    monkeypatch.setattr(command, "CHUNK_ROWS", chunk_rows)
    monkeypatch.setattr(command, "CSV_BLOCK_BYTES", 700)
    _, table = _log(tmp_path, n=2000)
    gapped = _with_gaps(table, GAPS)
    path = tmp_path / "gapped.csv"
    gapped.to_csv(path, index=False)
    out = tmp_path / "out.csv"
    assert command_line.main([str(path), "--gaps", "interpolate", "--max-gap", "3", "--detrend-window", "3",
                         "--window", "10", "--output", str(out)]) == 0
    result = pd.read_csv(out)
    for column in ("a", "b"):
        filled = _interpolated(gapped[column].to_numpy(), 3)
        ac1, _ = _reference(filled, 3, 10)
        np.testing.assert_allclose(result[f"ac1_{column}"], ac1, atol=1e-9, equal_nan=True)
    report = json.loads((tmp_path / "out.json").read_text())["gaps"]
    # a: gaps of 1, 3, 2 rows are filled; 4 rows is too long; 2 at the start has no left neighbour
    assert report["a"]["interpolated_gaps"] == 3 and report["a"]["interpolated_rows"] == 6
    assert report["a"]["gaps"] == 5
    assert report["b"]["interpolated_gaps"] == 0  # 40 rows too long; the last row has no right neighbour


def test_gaps_are_refused_by_default_with_the_row(tmp_path, capsys):
    _, table = _log(tmp_path, n=500)
    path = tmp_path / "gapped.csv"
    _with_gaps(table, [("b", 321, 2)]).to_csv(path, index=False)
    with pytest.raises(SystemExit) as stop:
        command_line.main([str(path), "--detrend-window", "3", "--output", str(tmp_path / "o.csv")])
    assert stop.value.code == 2
    assert "column 'b' row 322: value is missing (NaN); pass --gaps break" in capsys.readouterr().err
    assert not list(tmp_path.glob("o.*")) and not list(tmp_path.glob(".mjcsd-*"))


def test_a_text_column_is_left_out_with_a_note_and_a_text_cell_among_numbers_is_refused(tmp_path, capsys):
    _, table = _log(tmp_path, n=300)
    table["mode"] = "hover"
    path = tmp_path / "log.csv"
    table.to_csv(path, index=False)
    assert command_line.main([str(path), "--detrend-window", "3", "--output", str(tmp_path / "o.csv")]) == 0
    assert "note: column 'mode' is not numeric, left out" in capsys.readouterr().out
    assert json.loads((tmp_path / "o.json").read_text())["columns"] == ["a", "b"]
    table["b"] = table["b"].astype(object)
    table.loc[250, "b"] = "oops"
    table.to_csv(path, index=False)
    with pytest.raises(SystemExit):
        command_line.main([str(path), "--detrend-window", "3", "--output", str(tmp_path / "p.csv")])
    assert "column 'b' row 251: value is not a number ('oops')" in capsys.readouterr().err


def test_the_program_names_itself_as_it_was_called(monkeypatch):
    monkeypatch.setattr("sys.argv", ["/usr/local/bin/mjcsd-indicators"])
    assert command_line.build_parser().prog == "mjcsd-indicators"
    monkeypatch.setattr("sys.argv", ["/x/mjcsd/indicators.py"])
    assert command_line.build_parser().prog == "python -m mjcsd.indicators"


def _refusal(argv, capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        command_line.main([str(item) for item in argv])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    return err[-1]


def test_damage_far_into_a_long_log_is_refused_with_its_row_and_nothing_written(tmp_path, small_chunks, capsys):
    _, table = _log(tmp_path, n=1500)
    lines = (tmp_path / "log.csv").read_text().splitlines()
    text_cell = list(lines)
    text_cell[1201] = text_cell[1201].split(",")[0] + ",12..5," + text_cell[1201].split(",")[2]
    (tmp_path / "text.csv").write_text("\n".join(text_cell) + "\n")
    ragged = list(lines)
    ragged[900] += ",7"
    (tmp_path / "ragged.csv").write_text("\n".join(ragged) + "\n")
    out = tmp_path / "o.csv"
    line = _refusal([tmp_path / "text.csv", "--detrend-window", "3", "--output", out], capsys)
    assert "column 'a' row 1201: value is not a number ('12..5')" in line
    line = _refusal([tmp_path / "ragged.csv", "--detrend-window", "3", "--output", out], capsys)
    assert "unreadable after data row" in line
    parquet = tmp_path / "log.parquet"
    table.to_parquet(parquet, row_group_size=100)
    data = parquet.read_bytes()
    damaged = tmp_path / "damaged.parquet"
    damaged.write_bytes(data[:len(data) // 2])
    line = _refusal([damaged, "--detrend-window", "3", "--output", out], capsys)
    assert "not a readable Parquet file" in line or "unreadable after row" in line
    table.assign(time=pd.to_datetime(table["time"], unit="s")).to_parquet(tmp_path / "dates.parquet")
    line = _refusal([tmp_path / "dates.parquet", "--detrend-window", "3", "--output", out], capsys)
    assert "time column 'time'" in line and "is not numeric" in line
    assert not list(tmp_path.glob("o.*")) and not list(tmp_path.glob(".mjcsd-*"))


def test_an_interrupt_half_way_leaves_nothing_behind(tmp_path, small_chunks, monkeypatch, capsys):
    path, _ = _log(tmp_path, n=2000)
    real_write = command._write_rows
    calls = {"n": 0}

    def write_then_interrupt(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt  # Ctrl-C while the output is half written
        return real_write(*args, **kwargs)

    monkeypatch.setattr(command, "_write_rows", write_then_interrupt)
    before = sorted(tmp_path.iterdir())
    with pytest.raises(SystemExit) as stop:
        command_line.main([str(path), "--detrend-window", "3", "--output", str(tmp_path / "new" / "o.csv"),
                      "--plot", str(tmp_path / "p.png")])
    assert stop.value.code == 130
    assert capsys.readouterr().err == "interrupted: nothing was written\n"
    assert sorted(tmp_path.iterdir()) == before  # no output, no sidecar, no figure, no scratch, no folder


@pytest.mark.parametrize("jump_row", [20, 111, 222])
def test_a_time_jump_is_refused_wherever_it_falls_even_on_a_chunk_boundary(tmp_path, small_chunks, capsys, jump_row):
    # Rows 111 and 222 start a new chunk (whole 37-row batches, at least 4 (D + W) = 80 rows):
    # the step between two chunks is checked too.
    path, table = _log(tmp_path, n=400, name="log.parquet")
    table.loc[jump_row:, "time"] += 0.5
    table.to_parquet(path)
    out = tmp_path / "out.csv"
    with pytest.raises(SystemExit) as stop:
        command_line.main([str(path), "--detrend-window", "4", "--window", "16", "--output", str(out)])
    assert stop.value.code == 2
    assert "not uniformly sampled" in capsys.readouterr().err
    assert not out.exists()


def test_output_and_plot_paths_with_a_tilde_go_to_the_home_folder(tmp_path, monkeypatch):
    # A quoted '~' reaches the command unexpanded: the files go where the checks looked, under $HOME.
    path, _ = _log(tmp_path, n=400)
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(tmp_path)
    assert command_line.main([str(path), "--detrend-window", "4", "--window", "16", "--output", "~/sub/out.csv",
                              "--plot", "~/sub/out.png"]) == 0
    assert (home / "sub" / "out.csv").stat().st_size > 0
    assert (home / "sub" / "out.json").exists() and (home / "sub" / "out.png").stat().st_size > 0
    assert not (tmp_path / "~").exists()
