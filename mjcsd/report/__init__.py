"""Numbers for the studies' tables and Markdown reports, written once.

MuJoCo-free and free of pandas and matplotlib (a sweep worker may import it): `finite_median`
is the median every study table takes over its runs, `format_number` the way every report
prints a number, `markdown_table` a table of selected columns.  `mjcsd.report.stats` holds the
statistics (Wilson, Fisher, Spearman, Mann-Whitney, Poisson) and `mjcsd.report.verdicts` the one
set of rules that turn them into "holds" / "fails" / "n/a" for every study and the paper report.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

__all__ = ["finite_median", "format_number", "markdown_table"]


def finite_median(values) -> float:
    """The median of the finite entries of `values` (NaN and +-inf dropped); NaN when none is finite."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    return float(np.median(values)) if len(values) else math.nan


def format_number(value: Any, digits: int = 3, *, whole_from: float | None = None) -> str:
    """`value` as a report prints it: ``n/a`` for None and non-finite floats, floats to `digits`
    significant digits (whole numbers once ``abs(value) >= whole_from``, when given), anything
    else as ``str``."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    if isinstance(value, float):
        if whole_from is not None and abs(value) >= whole_from:
            return f"{value:.0f}"
        return f"{value:.{digits}g}"
    return str(value)


def markdown_table(table, columns: Sequence[str]) -> str:
    """The `columns` of `table` (a pandas DataFrame, read through ``iterrows``) as a Markdown table;
    numbers as `format_number` writes them, whole from 1000 on."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(format_number(row[c], whole_from=1000) for c in columns) + " |")
    return "\n".join(lines)
