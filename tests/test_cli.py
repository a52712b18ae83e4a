"""The shared command-line helpers: good values parse, bad ones exit 2 with one line, writers are atomic."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mjcsd import cli, io


def _parser(type_function) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tool")
    parser.add_argument("--value", type=type_function)
    return parser


def _refused(parser: argparse.ArgumentParser, argv: list[str], capsys) -> str:
    """Parse `argv`, expect exit code 2, return argparse's error line."""
    with pytest.raises(SystemExit) as exit_info:
        parser.parse_args(argv)
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(lines)
    error_lines = [line for line in lines if line.startswith("tool: error:")]
    assert len(error_lines) == 1, lines
    assert lines[-1] == error_lines[0]  # the message is the last line, on its own
    return error_lines[0]


GOOD = [
    (cli.positive_int, "3", 3),
    (cli.positive_int, " 12 ", 12),
    (cli.non_negative_int, "0", 0),
    (cli.non_negative_int, "7", 7),
    (cli.positive_float, "2.5", 2.5),
    (cli.positive_float, "1e-3", 1e-3),
    (cli.non_negative_float, "0", 0.0),
    (cli.fraction_open, "0", 0.0),
    (cli.fraction_open, "0.9", 0.9),
    (cli.fraction_open, "0.999", 0.999),
    (cli.size_wh, "640x480", (640, 480)),
    (cli.size_wh, "1920X1080", (1920, 1080)),
    (cli.float_list, "0.5,1.0,2.5", [0.5, 1.0, 2.5]),
    (cli.float_list, "3", [3.0]),
    (cli.comma_list(cli.fraction_open), "0,0.5, 0.8", [0.0, 0.5, 0.8]),
    (cli.comma_list(cli.non_negative_int), "3,1,2", [3, 1, 2]),
    (cli.choice_list(["d0.5", "d1.0", "d3.0"]), "d3.0,d0.5", ["d3.0", "d0.5"]),
    (cli.choice_list(["d0.5", "d1.0", "d3.0"]), "all", ["d0.5", "d1.0", "d3.0"]),
    (cli.dask_address, "tcp://10.0.0.5:8786", "tcp://10.0.0.5:8786"),
    (cli.dask_address, "scheduler:8786", "scheduler:8786"),
]


@pytest.mark.parametrize("type_function, text, expected", GOOD)
def test_good_values_parse(type_function, text, expected):
    assert _parser(type_function).parse_args(["--value", text]).value == expected


BAD = [
    (cli.positive_int, "0", "positive integer"),
    (cli.positive_int, "-1", "positive integer"),
    (cli.positive_int, "abc", "integer"),
    (cli.positive_int, "2.5", "integer"),
    (cli.non_negative_int, "-1", "non-negative integer"),
    (cli.non_negative_int, "x", "integer"),
    (cli.positive_float, "0", "positive number"),
    (cli.positive_float, "-1", "positive number"),
    (cli.positive_float, "abc", "number"),
    (cli.positive_float, "nan", "finite"),
    (cli.positive_float, "inf", "finite"),
    (cli.non_negative_float, "-0.1", "non-negative"),
    (cli.non_negative_float, "NaN", "finite"),
    (cli.fraction_open, "1.0", "[0, 1)"),
    (cli.fraction_open, "1", "[0, 1)"),
    (cli.fraction_open, "-0.1", "[0, 1)"),
    (cli.fraction_open, "nan", "finite"),
    (cli.size_wh, "640x", "WIDTHxHEIGHT"),
    (cli.size_wh, "640", "WIDTHxHEIGHT"),
    (cli.size_wh, "0x480", "positive"),
    (cli.size_wh, "-640x480", "WIDTHxHEIGHT"),
    (cli.float_list, "", "at least one"),
    (cli.float_list, "0.5,,1", "empty"),
    (cli.float_list, "0.5,abc", "item 2"),
    (cli.float_list, "1,nan", "finite"),
    (cli.float_list, "1,1", "repeats"),
    (cli.comma_list(cli.fraction_open), "0.5,1.0", "[0, 1)"),
    (cli.choice_list(["d0.5", "d1.0"]), "d0.5,d2.0", "unknown name 'd2.0'"),
    (cli.dask_address, "nonsense", "scheduler address"),
]


@pytest.mark.parametrize("type_function, text, fragment", BAD)
def test_bad_values_exit_2_with_one_line(type_function, text, fragment, capsys):
    line = _refused(_parser(type_function), [f"--value={text}"], capsys)
    assert "argument --value" in line
    assert fragment in line


def test_type_functions_raise_argument_type_error_directly():
    with pytest.raises(argparse.ArgumentTypeError, match="positive"):
        cli.positive_int("0")
    with pytest.raises(ValueError, match="at least one"):
        cli.choice_list([])


def test_sweep_arguments_defaults_and_overrides(tmp_path, monkeypatch):
    parser = cli.add_common_arguments(argparse.ArgumentParser(prog="tool"), sweep=True,
                                      seeds_default=7, duration_default=4.0, out_default=tmp_path / "out")
    args = cli.parse_arguments(parser, [])
    assert (args.seeds, args.first_seed, args.duration, args.quiet) == (7, 0, 4.0, False)
    assert args.jobs == cli.default_jobs() >= 1
    assert args.backend == "process" and args.dask_address is None
    assert args.out == tmp_path / "out" and not args.out.exists()  # created by the first file written
    assert cli.seeds_from_arguments(args) == list(range(7))

    from mjcsd import sweep

    probed = []  # the address is asked at parse time whether it is an answering scheduler (tests/test_commands.py)
    monkeypatch.setattr(sweep, "check_scheduler_reachable", lambda address, timeout_s: probed.append((address, timeout_s)))
    address = "tcp://127.0.0.1:8786"
    args = cli.parse_arguments(parser, ["--seeds", "3", "--first-seed", "10", "--jobs", "2", "--duration", "1.5",
                                        "--quiet", "--dask-address", address, "--dask-timeout", "3"])
    assert probed == [(address, 3.0)]
    assert cli.seeds_from_arguments(args) == [10, 11, 12]
    assert args.backend == "dask"  # implied by the address
    assert cli.sweep_options(args) == {"jobs": 2, "backend": "dask", "dask_address": address, "progress": False,
                                       "dask_timeout_s": 3.0, "dask_wait_workers_s": sweep.DASK_WAIT_WORKERS_S,
                                       "experiment": "tool"}


def test_single_run_arguments(tmp_path):
    parser = cli.add_common_arguments(argparse.ArgumentParser(prog="tool"), sweep=False, seed_default=5,
                                      duration_default=None, out_default=tmp_path)
    args = cli.parse_arguments(parser, [])
    assert args.seed == 5 and not hasattr(args, "duration") and not hasattr(args, "jobs")
    assert cli.parse_arguments(parser, ["--seed", "0"]).seed == 0


@pytest.mark.parametrize("argv, fragment", [
    (["--seeds", "0"], "argument --seeds"),
    (["--jobs", "0"], "argument --jobs"),
    (["--duration", "-1"], "argument --duration"),
    (["--duration", "nan"], "argument --duration"),
    (["--backend", "threads"], "argument --backend"),
    (["--backend", "serial", "--dask-address", "tcp://h:1"], "--dask-address needs --backend dask"),
])
def test_bad_common_arguments_exit_2(argv, fragment, capsys, tmp_path):
    parser = cli.add_common_arguments(argparse.ArgumentParser(prog="tool"), sweep=True, out_default=tmp_path)
    line = _refused_parse(parser, argv, capsys)
    assert fragment in line


def _refused_parse(parser, argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        cli.parse_arguments(parser, argv)
    assert exit_info.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1].startswith("tool: error:") and "Traceback" not in "\n".join(lines)
    return lines[-1]


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    a_file = tmp_path / "taken"
    a_file.write_text("x")
    parser = cli.add_common_arguments(argparse.ArgumentParser(prog="tool"), sweep=False)
    assert "not a folder" in _refused_parse(parser, ["--out", str(a_file)], capsys)
    assert a_file.read_text() == "x"


def test_out_is_required_without_a_default(capsys):
    parser = cli.add_common_arguments(argparse.ArgumentParser(prog="tool"), sweep=False)
    assert "--out" in _refused_parse(parser, [], capsys)


def test_prepare_out_dir_creates_parents_and_keeps_contents(tmp_path):
    folder = tmp_path / "a" / "b"
    assert cli.prepare_out_dir(folder) == folder and folder.is_dir()
    (folder / "kept.txt").write_text("kept")
    cli.prepare_out_dir(folder)
    assert (folder / "kept.txt").read_text() == "kept"


def test_exit_on_interrupt_prints_one_line_and_exits_130(capsys):
    @cli.exit_on_interrupt
    def main():
        raise KeyboardInterrupt("12 of 40 runs kept in store/")

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(SystemExit) as exit_info:
        main()
    assert exit_info.value.code == 130
    assert capsys.readouterr().err == "interrupted: 12 of 40 runs kept in store/\n"
    # the handler of before is back (not the SIG_IGN that guards the message): a caller in the same
    # process, a notebook or a test runner, can still be interrupted
    assert signal.getsignal(signal.SIGINT) is before


def test_a_real_script_exits_2_without_traceback(tmp_path):
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent("""
        import argparse
        from mjcsd import cli
        parser = cli.add_common_arguments(argparse.ArgumentParser(prog="study"), sweep=True, out_default="unused")
        cli.parse_arguments(parser)
    """))
    result = subprocess.run([sys.executable, str(script), "--seeds", "-3"], capture_output=True, text=True,
                            cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == \
        "study: error: argument --seeds: must be an integer from 1 to 100000 (seeds per condition), got '-3'"
    assert "Traceback" not in result.stderr


# --- atomic writers ---------------------------------------------------------------------------

def _leftovers(folder: Path) -> list[str]:
    return sorted(path.name for path in folder.iterdir() if path.name.endswith(".tmp"))


def test_json_and_text_writers_round_trip(tmp_path):
    import numpy as np

    target = tmp_path / "deep" / "result.json"
    data = {"a": np.float64(0.5), "b": np.int64(3), "c": np.arange(3), "d": float("nan"), "e": True}
    cli.write_json_atomic(target, data)
    back = json.loads(target.read_text())
    assert back["a"] == 0.5 and back["b"] == 3 and back["c"] == [0, 1, 2] and back["e"] is True
    assert math.isnan(back["d"])
    cli.write_text_atomic(tmp_path / "note.txt", "héllo\n")
    assert (tmp_path / "note.txt").read_text(encoding="utf-8") == "héllo\n"
    assert _leftovers(tmp_path) == [] and _leftovers(target.parent) == []


def test_written_files_get_the_usual_permissions(tmp_path):
    target = cli.write_text_atomic(tmp_path / "x.txt", "x")
    reference = tmp_path / "reference.txt"
    reference.write_text("x")
    assert stat.S_IMODE(os.stat(target).st_mode) == stat.S_IMODE(os.stat(reference).st_mode)


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    target = tmp_path / "result.json"
    cli.write_json_atomic(target, {"old": 1})
    with pytest.raises(TypeError, match="not JSON serialisable"):
        cli.write_json_atomic(target, {"new": object()})
    assert json.loads(target.read_text()) == {"old": 1}
    assert _leftovers(tmp_path) == []

    with pytest.raises(RuntimeError):
        with io.atomic_path(target) as temp:
            temp.write_text("half of a fi")
            raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"old": 1}
    assert _leftovers(tmp_path) == []


def test_csv_parquet_and_figure_writers(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    frame = pd.DataFrame({"seed": [0, 1], "median_ac1": [0.71, 0.74]})
    cli.write_csv_atomic(tmp_path / "table.csv", frame)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "table.csv"), frame)
    cli.write_parquet_atomic(tmp_path / "table.parquet", frame)
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "table.parquet"), frame)

    figure, axes = plt.subplots()
    axes.plot([0, 1], [0, 1])
    cli.write_figure_atomic(tmp_path / "figure.png", figure)
    cli.write_figure_atomic(tmp_path / "figure.pdf", figure)
    plt.close(figure)
    assert (tmp_path / "figure.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "figure.pdf").read_bytes()[:5] == b"%PDF-"
    with pytest.raises(ValueError, match="no suffix"):
        cli.write_figure_atomic(tmp_path / "figure", figure)
    assert _leftovers(tmp_path) == []


def test_an_out_holding_another_experiments_store_is_refused_when_the_flags_are_parsed(tmp_path, capsys):
    import json

    for place in (tmp_path / "quad", tmp_path / "cart" / "runs"):  # the two layouts: OUT and OUT/runs
        place.mkdir(parents=True)
        (place / "sweep.json").write_text(json.dumps({"name": "x", "experiment": "other", "sessions": []}))
    for out in (tmp_path / "quad", tmp_path / "cart"):
        for sweep in (True, False):
            parser = cli.add_common_arguments(argparse.ArgumentParser(prog="mine.py"), sweep=sweep, out_default="x")
            with pytest.raises(SystemExit) as exit_info:
                cli.parse_arguments(parser, ["--out", str(out)])
            assert exit_info.value.code == 2
            last = capsys.readouterr().err.strip().splitlines()[-1]
            assert "holds the store of the experiment 'other', not 'mine'" in last
    parser = cli.add_common_arguments(argparse.ArgumentParser(prog="other.py"), sweep=True, out_default="x")
    assert cli.parse_arguments(parser, ["--out", str(tmp_path / "cart")]).experiment == "other"  # its owner
