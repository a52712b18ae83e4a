"""benchmarks/compare_cartpole_table.py: its statistics on synthetic per-run records (no study is
run) and its refusals (exit 2, one line)."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from mjcsd.studies.cartpole.config import table_i_conditions

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "compare_cartpole_table.py"


def _module():
    spec = importlib.util.spec_from_file_location("_compare_cartpole_table", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


compare_table = _module()
CONDITIONS = table_i_conditions()
NAMES = [c.name for c in CONDITIONS]
MOSTLY_ESCAPING = {"d=2.5", "d=3", "M=0.1-no-actuator"}


def _records(seeds: int = 20, escapes: dict[str, int] | None = None, seed: int = 0) -> pd.DataFrame:
    """Synthetic per-run records of every Table I condition (the columns `run_metrics` gives and
    `summarize` reads): `escapes` maps a condition to its number of escaped seeds (the first ones)."""
    rng = np.random.default_rng(seed)
    escapes = {name: (seeds if name in MOSTLY_ESCAPING else 0) for name in NAMES} | dict(escapes or {})
    rows = []
    for index, condition in enumerate(CONDITIONS):
        for s in range(seeds if condition.noise else 1):
            escaped = s < escapes[condition.name]
            rows.append({
                "condition": condition.name, "seed": s, "outcome": "escaped" if escaped else "stable",
                "escape_time_s": float(rng.uniform(0.3, 5.0)) if escaped else None,
                "mae_theta_rad": float(rng.uniform(1e-3, 5e-3)) * (100 if escaped else 1),
                # AC1 rising with d and as the cart lightens, as in the paper
                "median_ac1_pearson": None if escaped else float(0.6 + 0.02 * index + rng.normal(0, 0.005)),
                "command_ac1_end": None if escaped else 0.5,
            })
    frame = pd.DataFrame(rows)
    frame["escape_time_s"] = pd.to_numeric(frame["escape_time_s"])
    frame["median_ac1_pearson"] = pd.to_numeric(frame["median_ac1_pearson"])
    return frame


def test_identical_records_give_p_1_and_full_agreement():
    before = _records()
    after = before.copy()
    table = compare_table.compare(before, after, NAMES)
    assert list(table["condition"]) == NAMES
    assert (table["fisher_p"] == 1.0).all() and (table["fisher_p_bonferroni"] == 1.0).all()
    for column in ("mean_escape_time_s", "median_ac1", "mae_theta_rad"):
        tested = table[f"{column}_mwu_p"].dropna()
        assert len(tested) and (tested == 1.0).all(), column
        assert np.array_equal(table[f"{column}_before"].to_numpy(), table[f"{column}_after"].to_numpy(),
                              equal_nan=True)
    assert (table["same_outcome"] == table["paired"]).all()
    assert (table["identical"] == table["paired"]).all()
    assert (table["same_escape_time"] == table["both_escaped"]).all()
    assert int(table["both_escaped"].sum()) == 20 * 3
    changes = compare_table.conclusion_changes(before, after, CONDITIONS)
    assert len(changes) == 8 and not any(c["changed"] for c in changes)
    result = compare_table.verdict(table, changes)
    assert result["unchanged"] and result["line"].startswith("verdict: UNCHANGED")
    assert not result["rows_differing"] and not result["conclusions_changed"]
    text = compare_table.markdown(table, changes, result, title="t")
    assert "same outcome 243 of 243 seeds" in text and text.rstrip().endswith(result["line"])


def test_a_row_with_0_of_100_against_30_of_100_escapes_is_flagged():
    before = _records(100, seed=1)
    after = _records(100, escapes={"M=2": 30}, seed=1)
    table = compare_table.compare(before, after, NAMES).set_index("condition")
    row = table.loc["M=2"]
    assert (row["escaped_before"], row["escaped_after"], row["runs_before"]) == (0, 30, 100)
    assert row["fisher_p"] == pytest.approx(stats.fisher_exact([[0, 100], [30, 70]]).pvalue) and row["fisher_p"] < 1e-9
    assert row["fisher_p_bonferroni"] == pytest.approx(row["fisher_p"] * len(NAMES))
    assert (row["same_outcome"], row["paired"], row["identical"]) == (70, 100, 70)
    assert (table.drop(index="M=2")["fisher_p"] == 1.0).all()
    changes = compare_table.conclusion_changes(before, after, CONDITIONS)
    changed = {c["id"] for c in changes if c["changed"]}
    assert changed == {"heavy_cart_holds"}  # M >= 1 kg no longer holds without escapes
    result = compare_table.verdict(table.reset_index(), changes)
    assert result["rows_differing"] == ["M=2"] and result["rows_differing_bonferroni"] == ["M=2"]
    assert not result["unchanged"] and result["line"].startswith("verdict: DIFFERENT")
    assert "M=2" in result["line"] and "heavy_cart_holds holds -> fails" in result["line"]


def test_a_small_difference_is_flagged_uncorrected_but_not_after_bonferroni():
    before = _records(100, seed=2)
    after = _records(100, escapes={"d=2": 6}, seed=2)
    table = compare_table.compare(before, after, NAMES)
    result = compare_table.verdict(table, [])
    assert 0.05 / len(NAMES) < table.set_index("condition").loc["d=2", "fisher_p"] < 0.05
    assert result["rows_differing"] == ["d=2"] and result["rows_differing_bonferroni"] == []


def test_a_last_bit_in_one_escape_time_is_counted_but_not_significant():
    before = _records(seed=3)
    after = before.copy()
    first = after.index[(after["condition"] == "d=3") & (after["seed"] == 0)][0]
    after.loc[first, "escape_time_s"] = np.nextafter(after.loc[first, "escape_time_s"], np.inf)
    row = compare_table.compare(before, after, NAMES).set_index("condition").loc["d=3"]
    assert (row["same_outcome"], row["same_escape_time"], row["both_escaped"], row["identical"]) == (20, 19, 20, 19)
    assert row["mean_escape_time_s_mwu_p"] > 0.9 and row["fisher_p"] == 1.0


def test_the_tests_themselves():
    assert math.isnan(compare_table.mann_whitney_p([], [1.0]))
    assert compare_table.mann_whitney_p([1.0], [1.0]) == 1.0
    assert compare_table.mann_whitney_p(np.arange(30.0), np.arange(30.0) + 100) < 1e-6
    assert compare_table.fisher_p(0, 2, 0, 2) == 1.0 and math.isnan(compare_table.fisher_p(0, 0, 0, 2))
    assert compare_table.fisher_p(3, 10, 7, 10) == pytest.approx(stats.fisher_exact([[3, 7], [7, 3]]).pvalue)


def _refused(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        compare_table.main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys):
    assert "not a source tree of mjcsd" in _refused(["--before", str(tmp_path)], capsys)
    assert "argument --seeds" in _refused(["--before", str(ROOT), "--seeds", "0"], capsys)
    assert "argument --duration" in _refused(["--before", str(ROOT), "--duration", "nan"], capsys)
    assert "argument --jobs" in _refused(["--before", str(ROOT), "--jobs", "0"], capsys)
    assert "--before" in _refused(["--seeds", "2"], capsys)
    (tmp_path / "file").write_text("x")
    assert "argument --out" in _refused(["--before", str(ROOT), "--out", str(tmp_path / "file")], capsys)


def test_an_out_folder_of_other_sources_or_durations_is_refused_before_anything_runs(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "after").mkdir(parents=True)
    (out / "after" / "tree.json").write_text(json.dumps({"source_hash": "0" * 16, "duration_s": 10.0}))
    line = _refused(["--before", str(ROOT), "--out", str(out)], capsys)
    assert "made from other sources" in line
    assert not (out / "before").exists()  # refused before anything was written
    (out / "after" / "tree.json").write_text(json.dumps({"source_hash": compare_table.source_hash(ROOT),
                                                         "duration_s": 10.0}))
    assert "not 2 s" in _refused(["--before", str(ROOT), "--out", str(out), "--duration", "2"], capsys)


def test_the_command_refuses_a_folder_that_is_not_a_source_tree(tmp_path):
    result = subprocess.run([sys.executable, str(SCRIPT), "--before", str(tmp_path)], capture_output=True,
                            text=True, cwd=tmp_path, timeout=120, check=False)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "error: --before" in result.stderr.strip().splitlines()[-1]
