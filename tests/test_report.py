"""The shared report helpers: `finite_median` is numpy's median of the finite entries, and
`format_number` prints like Python's own format specifications."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjcsd.report import finite_median, format_number, markdown_table


def test_finite_median_drops_non_finite_entries():
    rng = np.random.default_rng(3)
    for _ in range(50):
        values = rng.normal(size=rng.integers(1, 30))
        holes = values.copy()
        holes[rng.random(len(holes)) < 0.3] = rng.choice([np.nan, np.inf, -np.inf])
        finite = holes[np.isfinite(holes)]
        expected = float(np.median(finite)) if len(finite) else math.nan
        assert finite_median(holes) == pytest.approx(expected, nan_ok=True)
    assert math.isnan(finite_median([]))
    assert math.isnan(finite_median([math.nan, math.inf]))
    assert finite_median([3, 1, 2]) == 2.0


@pytest.mark.parametrize("value", [0.0, 1.23456, -0.000123456, 999.4, 12345.678, -2.5e7])
def test_format_number_follows_format_specifications(value):
    assert format_number(value) == f"{value:.3g}"
    assert format_number(value, 2) == f"{value:.2g}"
    whole = f"{value:.0f}" if abs(value) >= 1000 else f"{value:.3g}"
    assert format_number(value, whole_from=1000) == whole


def test_format_number_of_missing_and_non_floats():
    for missing in (None, math.nan, math.inf, -math.inf):
        assert format_number(missing) == "n/a"
    assert format_number(7) == "7"
    assert format_number("hover") == "hover"
    assert format_number(True) == "True"


def test_markdown_table_has_a_row_per_row():
    pd = pytest.importorskip("pandas")
    table = pd.DataFrame({"a": [1.0, 2500.0], "b": ["x", None]})
    lines = markdown_table(table, ["a", "b"]).splitlines()
    assert lines == ["| a | b |", "|---|---|", "| 1 | x |", "| 2500 | n/a |"]
