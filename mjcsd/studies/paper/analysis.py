"""The reproduction's tables, scatter over seeds and report.

Every part's table comes from its study's own code (`CartPoleStudy.table`, `LoeSweep.table`,
`RotorLimitStudy.table`, `VibrationStudy.table`) and its Markdown from the study's own report;
this module adds only what a reproduction needs beside them: the paper's numbers next to ours
in one table per part, the scatter over seeds (a Wilson 95 % interval on every escape % and
LOC %, the median AC1 with its interquartile range over the runs), the conclusions matrix of
`mjcsd.studies.paper.claims`, the summary at the top written from that matrix
(`mjcsd.studies.paper.summary`), and the settings (`mjcsd.studies.paper.settings`).

Definitions (the studies' own, restated): an escape % is over every run of the condition (the
cart-pole table's ``n_runs``), a LOC % over the runs that did not diverge (the paper's N); the
median AC1 is the median of the per-run medians over the runs that neither escaped / lost
control nor diverged, and its IQR the 25th and 75th percentiles of the same per-run medians
(numpy's linear interpolation).
"""

from __future__ import annotations

import dataclasses
import io
import math
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from mjcsd.report import format_number
from mjcsd.report.stats import wilson_interval
from mjcsd.studies.paper.settings import settings, settings_markdown  # settings: what run_paper calls
from mjcsd.studies.paper.summary import _other_parts, summary_markdown  # _other_parts: importable here as before

FIGURE_DPI = 110


# ---------------------------------------------------------------------------------------------
# Figures: PNG bytes without a timestamp or a version string, the same bytes on every run


def figure_png(figure, dpi: int = FIGURE_DPI) -> bytes:
    """A matplotlib figure as PNG bytes; no metadata (so no version string) in the file."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, metadata={"Software": None})
    return buffer.getvalue()


@dataclasses.dataclass(frozen=True)
class ReportFigure:
    """One figure of the report: its file name, PNG bytes and caption (Markdown)."""

    name: str
    png: bytes
    caption: str




@dataclasses.dataclass
class PartResult:
    """One part's tables (by study label), the studies' Markdown reports, extra Markdown and figures."""

    name: str
    title: str
    tables: dict[str, pd.DataFrame]
    runs: dict[str, pd.DataFrame]
    reports: dict[str, str]
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)
    figures: list = dataclasses.field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# Scatter over seeds


def iqr(values) -> tuple[float, float, float]:
    """(median, 25th, 75th percentile) of the finite `values`; NaNs when none is finite."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if not len(values):
        return math.nan, math.nan, math.nan
    low, median, high = np.percentile(values, [25.0, 50.0, 75.0])
    return float(median), float(low), float(high)


def cartpole_scatter(runs: pd.DataFrame, conditions, estimator: str = "pearson") -> pd.DataFrame:
    """Per Table I condition: escaped count k of n runs with its Wilson 95 % interval [%], and the
    per-run median AC1's median and IQR over the runs that stayed up (``outcome == "stable"``)."""
    from mjcsd.systems.cartpole import ESCAPED, STABLE

    rows = []
    for condition in conditions:
        group = runs[runs["condition"] == condition.name]
        n = len(group)
        k = int((group["outcome"] == ESCAPED).sum())
        low, high = wilson_interval(k, n) if n else (math.nan, math.nan)
        stable = group[group["outcome"] == STABLE]
        median, q25, q75 = iqr(pd.to_numeric(stable[f"median_ac1_{estimator}"], errors="coerce")) \
            if len(stable) else (math.nan,) * 3
        rows.append({"condition": condition.name, "n_runs": n, "n_escaped": k, "escaped_pct_low": low,
                     "escaped_pct_high": high, "n_stable": len(stable), "median_ac1": median,
                     "ac1_q25": q25, "ac1_q75": q75})
    return pd.DataFrame(rows)


def flight_scatter(table: pd.DataFrame, runs: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """Per row of a `loe_table`: its LOC % with the Wilson 95 % interval over the runs that did
    not diverge, and the damaged rotor's per-run median AC1 median and IQR over the tracked runs."""
    from mjcsd.studies.quadrotor.config import TRACKED

    rows = []
    for _, row in table.iterrows():
        match = np.ones(len(runs), dtype=bool)
        for key in keys:
            column = runs[key]
            match &= np.isclose(column.astype(float), float(row[key])) if key != "trajectory" else (column == row[key])
        group = runs[match]
        completed = int(row["n_runs"] - row["n_diverged"])
        low, high = wilson_interval(int(row["n_loc"]), completed) if completed else (math.nan, math.nan)
        tracked = group[group["outcome"] == TRACKED]
        median, q25, q75 = iqr(tracked[f"median_ac1_rotor{int(row['rotor'])}"]) if len(tracked) else (math.nan,) * 3
        rows.append({**{key: row[key] for key in keys}, "n_completed": completed, "n_loc": int(row["n_loc"]),
                     "loc_pct": row["loc_pct"], "loc_pct_low": low, "loc_pct_high": high,
                     "median_ac1": median, "ac1_q25": q25, "ac1_q75": q75})
    return pd.DataFrame(rows)


def _pct(value) -> str:
    return "n/a" if value is None or not math.isfinite(float(value)) else f"{float(value):.0f}"


def _ci(k: int, n: int, low: float, high: float) -> str:
    """``k/n = P % [low, high]``."""
    if not n:
        return "no runs"
    return f"{100.0 * k / n:.0f} [{low:.0f}, {high:.0f}] ({k}/{n})"


def _f(value, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}"


def _mae(value) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.2e}" if abs(value) < 0.1 else f"{value:.3f}"


def _ac1_iqr(median, q25, q75) -> str:
    if not math.isfinite(median):
        return "–"
    return f"{median:.2f} [{q25:.2f}, {q75:.2f}]"


# ---------------------------------------------------------------------------------------------
# Parts


def table1_markdown(table: pd.DataFrame, scatter: pd.DataFrame, conditions) -> str:
    """Table I beside the paper's: escape % with its Wilson interval, mean escape time, both MAE
    readings and the median AC1 with its IQR, each next to the paper's number."""
    by_name = {c.name: c for c in conditions}
    scatter = scatter.set_index("condition")
    lines = ["| condition | escaped %, ours [95 % CI] (k/n) | paper | mean escape time s, ours | paper "
             "| MAE theta rad, to the escape | MAE theta rad, whole episode | paper | median AC1 [IQR], ours "
             "| paper |", "|" + "---|" * 10]
    for _, row in table.iterrows():
        paper = by_name[row["condition"]].paper_row()
        stats = scatter.loc[row["condition"]]
        lines.append(" | ".join([
            f"| {row['condition']}",
            _ci(int(stats["n_escaped"]), int(stats["n_runs"]), stats["escaped_pct_low"], stats["escaped_pct_high"]),
            _pct(paper.escaped_pct) if paper else "not reported",
            _f(row["mean_escape_time_s"]), _f(paper.mean_escape_time_s) if paper else "not reported",
            _mae(row["mae_theta_rad"]), _mae(row.get("mae_theta_episode_rad", math.nan)),
            _mae(paper.mae_theta_rad) if paper else "not reported",
            _ac1_iqr(stats["median_ac1"], stats["ac1_q25"], stats["ac1_q75"]),
            _f(paper.median_ac1) if paper and paper.median_ac1 is not None else ("–" if paper else "not reported"),
        ]) + " |")
    return "\n".join(lines) + "\n"


def analyse_parts(parts, runs: Mapping[tuple[str, str], pd.DataFrame], store: Path) -> dict[str, PartResult]:
    """Each part's tables and reports from its studies' own code, plus the scatter and figures."""
    results: dict[str, PartResult] = {}
    for part in parts:
        part_runs = {label: runs[(part.name, label)] for label in part.studies}
        if part.name == "factorial":  # a table per combination; the matrix is its report
            combinations = {label: study.result(part_runs[label]) for label, study in part.studies.items()}
            result = PartResult(part.name, part.title, {label: r.table for label, r in combinations.items()},
                                part_runs, {}, {"combination_results": combinations})
        else:
            tables = {label: study.table(part_runs[label]) for label, study in part.studies.items()}
            reports = {label: study.report(tables[label], part_runs[label]) for label, study in part.studies.items()}
            result = PartResult(part.name, part.title, tables, part_runs, reports)
        _EXTRAS[part.name](result, part, store)
        results[part.name] = result
    return results


def _table1_extra(result: PartResult, part, store: Path) -> None:
    from mjcsd.studies.cartpole.analysis import traces_by_condition
    from mjcsd.systems.cartpole import STABLE

    study = part.studies["paper"]
    table, runs = result.tables["paper"], result.runs["paper"]
    result.extra["scatter"] = cartpole_scatter(runs, study.conditions, study.variant.estimator)
    result.extra["claims"] = paper_reading_claims("cartpole", table, runs)
    result.extra["notes"] = study.notes(table)
    traces = traces_by_condition(runs, study.conditions)
    if any(traces.values()):
        from mjcsd.plots import cartpole as plots

        medians = {c.name: runs.loc[(runs["condition"] == c.name) & (runs["outcome"] == STABLE),
                                    f"median_ac1_{study.variant.estimator}"].astype(float).to_numpy()
                   for c in study.conditions}
        result.figures.append(_figure("table1_state_evolution", plots.state_evolution_figure(
            traces, title="Table I: state and input"),
            "The paper's figure 3: pole angle, cart position and force of the first traced seeds of each Table I "
            "row (the escaped runs go on to the end of the episode with the pole free to swing)."))
        result.figures.append(_figure("table1_ac1", plots.ac1_figure(
            traces, medians, estimator=study.variant.estimator, title="Table I: AC1 of u_act"),
            "The paper's figure 4: AC1 of the actuator force (top) and the per-run median AC1 over the runs "
            "that stayed up (bottom: the scatter over seeds)."))
    result.figures.append(_figure("table1_escapes", _escape_figure(table, result.extra["scatter"], study.conditions),
                                  "Escaped % per Table I row with its Wilson 95 % interval (ours) and the paper's "
                                  "value (crosses)."))


def _escape_figure(table: pd.DataFrame, scatter: pd.DataFrame, conditions):
    from matplotlib.figure import Figure as MplFigure

    by_name = {c.name: c for c in conditions}
    noisy = [name for name in table["condition"] if by_name[name].noise]
    stats = scatter.set_index("condition").loc[noisy]
    figure = MplFigure(figsize=(8.0, 3.4), layout="constrained")
    axis = figure.subplots()
    x = np.arange(len(noisy))
    ours = 100.0 * stats["n_escaped"].to_numpy(float) / np.maximum(stats["n_runs"].to_numpy(float), 1)
    axis.errorbar(x, ours, yerr=[ours - stats["escaped_pct_low"].to_numpy(float),
                                 stats["escaped_pct_high"].to_numpy(float) - ours],
                  fmt="o", capsize=3, label="ours, Wilson 95 % interval")
    paper = [by_name[name].paper_row() for name in noisy]
    px = [i for i, row in enumerate(paper) if row is not None]
    axis.plot(px, [paper[i].escaped_pct for i in px], "x", color="black", markersize=8, label="paper")
    axis.set_xticks(x, noisy, rotation=25, fontsize=8)
    axis.set_ylabel("escaped %")
    axis.set_ylim(-5, 105)
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8)
    return figure


def _variants_extra(result: PartResult, part, store: Path) -> None:
    from mjcsd.studies.cartpole.analysis import conclusions

    result.extra["verdicts"] = {label: conclusions(table, result.runs[label]) for label, table in result.tables.items()}
    result.extra["scatter"] = {label: cartpole_scatter(result.runs[label], study.conditions, study.variant.estimator)
                               for label, study in part.studies.items()}


def _loe_extra(result: PartResult, part, store: Path) -> None:
    from mjcsd.studies.quadrotor.outputs import hover_ac1_figure, spiral_figure
    from mjcsd.sweep import load_timeseries

    table, runs = result.tables["paper"], result.runs["paper"]
    result.extra["scatter"] = flight_scatter(table, runs, ("trajectory", "lambda"))
    result.extra["claims"] = paper_reading_claims("quadrotor", table, runs)

    def series(row):
        try:
            return load_timeseries(store, row["store_key"])
        except ValueError:
            return None

    figure = spiral_figure(runs, series)
    if figure is not None:
        result.figures.append(_figure("loe_fig5_spiral", figure, "The paper's figure 5: the spiral flown at each "
                                      "LOE (the kept time series of the first seeds)."))
    figure = hover_ac1_figure(runs)
    if figure is not None:
        result.figures.append(_figure("loe_fig6_hover_ac1", figure, "The paper's figure 6: per-flight median AC1 "
                                      "of each rotor's measured speed in hover, per LOE (the scatter over seeds)."))


def _omega_max_extra(result: PartResult, part, store: Path) -> None:
    from mjcsd.parameters.quadrotor import QuadrotorParameters
    from mjcsd.plots import quadrotor as quadrotor_plots

    from mjcsd.studies.quadrotor.analysis import omega_max_findings

    table, runs = result.tables["paper"], result.runs["paper"]
    result.extra["scatter"] = flight_scatter(table, runs, ("trajectory", "lambda", "omega_max"))
    result.extra["findings"] = omega_max_findings(table)
    study = part.studies["paper"]
    result.figures.append(_figure("omega_max_loc", quadrotor_plots.loss_of_control_vs_rotor_limit_figure(
        table, hover_rotor_speed=QuadrotorParameters().hover_rotor_speed(),
        title=f"Loss of control against the top rotor speed ({len(study.seeds)} seeds per point)"),
        "Loss-of-control rate against the top rotor speed (the rotor-limit study), per trajectory and LOE."))


def _vibration_extra(result: PartResult, part, store: Path) -> None:
    from mjcsd.plots import vibration as vibration_plots
    from mjcsd.studies.vibration.analysis import vibration_findings
    from mjcsd.studies.vibration.config import diagonal_rotor

    study = part.studies["paper"]
    rotor = study.base.damaged_rotor
    result.extra["findings"] = vibration_findings(result.tables["paper"])
    result.figures.append(_figure("vibration_ac1", vibration_plots.ac1_against_imbalance_figure(
        result.tables["paper"], damaged_rotor=rotor, healthy_rotor=diagonal_rotor(rotor),
        title=f"Median AC1 against blade imbalance ({len(study.seeds)} seeds per point)"),
        "Median AC1 of the damaged and of a healthy rotor's measured speed against the blade imbalance, "
        "per LOE, with and without the gyro anti-alias filter."))


def _factorial_extra(result: PartResult, part, store: Path) -> None:
    """The conclusions matrix of each system (`mjcsd.studies.paper.claims`) over its combinations."""
    from mjcsd.studies.paper import claims

    for system in ("cartpole", "quadrotor"):
        studies = {label: study for label, study in part.studies.items() if label.startswith(f"{system}:")}
        if not studies:
            continue
        combined = {study.combination.label: result.extra["combination_results"][label]
                    for label, study in studies.items()}
        verdicts = claims.evaluate(combined)  # once, for both forms
        matrix = claims.claims_matrix(combined, verdicts)
        result.extra[f"{system}_matrix"] = matrix
        result.extra[f"{system}_claims_long"] = claims.claims_long(combined, verdicts)
        result.extra[f"{system}_combinations"] = {study.combination.label: study.combination
                                                  for study in studies.values()}


def paper_reading_claims(system: str, table: pd.DataFrame, runs: pd.DataFrame) -> dict[str, Any]:
    """The paper's claims (`mjcsd.studies.paper.claims`) checked on a main part's table and runs,
    under the combination that is the testbed's default reading of the open choices."""
    from mjcsd.studies.paper import claims
    from mjcsd.studies.paper.factorial import CartPoleCombination, CombinationResult, QuadrotorCombination

    combination = CartPoleCombination() if system == "cartpole" else QuadrotorCombination()
    verdicts = claims.evaluate({combination.label: CombinationResult(combination, table, runs)})[combination.label]
    return {"combination": combination.label, "claims": claims.claims_for(system), "verdicts": verdicts}


def claims_list(entry: Mapping[str, Any]) -> str:
    """A part's claims as a Markdown list: holds / fails / n/a, the paper's words, our numbers."""
    verdict = {"holds": "**holds**", "fails": "**fails**", "n/a": "n/a"}
    lines = []
    for claim in entry["claims"]:
        found = entry["verdicts"][claim.id]
        lines.append(f"- {verdict[found.status]}: *{claim.id}* ({claim.where}; the paper: {claim.paper}). "
                     f"Ours: {found.numbers}.")
    return "\n".join(lines) + "\n"


_EXTRAS = {"table1": _table1_extra, "variants": _variants_extra, "loe": _loe_extra, "omega_max": _omega_max_extra,
           "vibration": _vibration_extra, "factorial": _factorial_extra}


def _figure(name: str, figure, caption: str) -> ReportFigure:
    return ReportFigure(name, figure_png(figure), caption)


# ---------------------------------------------------------------------------------------------
# The report


def demote(markdown: str, levels: int) -> str:
    """`markdown` with every ATX heading `levels` deeper (at most ######)."""
    def deeper(match: re.Match) -> str:
        return "#" * min(6, len(match.group(1)) + levels) + " "

    return re.sub(r"^(#{1,6}) ", deeper, markdown, flags=re.MULTILINE)


def tables(results: Mapping[str, PartResult]) -> dict[str, pd.DataFrame]:
    """The CSV tables to write: each part's table(s) (labelled when a part has several), its
    scatter, and the claims matrix."""
    out: dict[str, pd.DataFrame] = {}
    for name, result in results.items():
        if len(result.tables) == 1:
            out[name] = next(iter(result.tables.values()))
        else:
            out[name] = pd.concat([table.assign(study=label) for label, table in result.tables.items()],
                                  ignore_index=True)
        scatter = result.extra.get("scatter")
        if isinstance(scatter, pd.DataFrame):
            out[f"{name}_scatter"] = scatter
        elif isinstance(scatter, dict):
            out[f"{name}_scatter"] = pd.concat([s.assign(study=label) for label, s in scatter.items()],
                                               ignore_index=True)
        for system in ("cartpole", "quadrotor"):
            if f"{system}_claims_long" in result.extra:
                out[f"claims_{system}"] = result.extra[f"{system}_claims_long"]
    return out


def _figure_markdown(figure) -> str:
    return f"![{figure.caption}](figures/{figure.name}.png)\n"


def report_markdown(results: Mapping[str, PartResult], settings: Mapping[str, Any]) -> tuple[str, list]:
    """The report (Markdown) and its figures, in the paper's order."""
    figures: list = []
    lines = ["# Reproducing \"Indicators of resilience for autonomous control systems\"", "",
             f"One sweep ran {settings['runs']['distinct']} distinct runs ({settings['runs']['requested']} "
             f"asked for by the parts, shared where two parts need the same run): {settings['seeds']} seeds per "
             f"condition (the paper used 100), {settings['factorial_seeds']} per combination of the factorial.  "
             "Each of the paper's numbers and statements is set beside ours, in the paper's order; every "
             "escape % and LOC % carries its Wilson 95 % interval over the seeds and every median AC1 its "
             "interquartile range over the runs.  The settings are listed at the end and in `settings.json`.", ""]
    lines += summary_markdown(results).splitlines() + [""]
    for name, result in results.items():
        lines += [f"## {result.title}", ""]
        lines += _PART_MARKDOWN[name](result).splitlines()
        for figure in result.figures:
            lines += ["", _figure_markdown(figure)]
            figures.append(figure)
        lines.append("")
    lines += settings_markdown(settings).splitlines()
    text = "\n".join(lines).rstrip() + "\n"
    return re.sub(r"\n{3,}", "\n\n", text), figures


def _table1_markdown(result: PartResult) -> str:
    table = result.tables["paper"]
    from mjcsd.studies.cartpole.config import table_i_conditions

    lines = [table1_markdown(table, result.extra["scatter"], table_i_conditions()), ""]
    lines += result.extra["notes"]
    lines += ["", "Both MAE readings come from the same runs: the episode goes on after an escape with the pole "
              "free to swing; \"to the escape\" averages |theta| up to it, \"whole episode\" over the whole run, "
              "as the paper's escaped rows (0.5-2.8 rad) evidently did.", "",
              "### The paper's Section III-A claims on these runs", "",
              f"The claims of the conclusions matrix (rules in its section), checked on this part's runs "
              f"(the testbed's reading, `{result.extra['claims']['combination']}`):", "",
              claims_list(result.extra["claims"])]
    return "\n".join(lines)


def _variants_markdown(result: PartResult) -> str:
    from mjcsd.studies.cartpole.analysis import conclusions_markdown

    labels = list(result.tables)
    names = list(result.tables[labels[0]]["condition"])
    lines = ["Escaped % [Wilson 95 % CI] per Table I row under each variant (one open choice changed at a time):", "",
             "| condition | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for name in names:
        cells = []
        for label in labels:
            row = result.extra["scatter"][label].set_index("condition").loc[name]
            cells.append(_ci(int(row["n_escaped"]), int(row["n_runs"]), row["escaped_pct_low"], row["escaped_pct_high"]))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", demote(conclusions_markdown(result.extra["verdicts"]), 1)]
    return "\n".join(lines)


def _flight_scatter_markdown(scatter: pd.DataFrame, keys: Sequence[str]) -> str:
    lines = ["| " + " | ".join(keys) + " | LOC %, ours [95 % CI] (k/n) | median AC1 of the damaged rotor [IQR] |",
             "|" + "---|" * (len(keys) + 2)]
    for _, row in scatter.iterrows():
        cells = [format_number(row[key], whole_from=1000) for key in keys]
        lines.append("| " + " | ".join(cells) + f" | {_ci(int(row['n_loc']), int(row['n_completed']), row['loc_pct_low'], row['loc_pct_high'])}"
                     f" | {_ac1_iqr(row['median_ac1'], row['ac1_q25'], row['ac1_q75'])} |")
    return "\n".join(lines) + "\n"


def _loe_markdown(result: PartResult) -> str:
    report = demote(result.reports["paper"], 1)
    report = re.sub(r"^#+ Quadrotor LOE sweep against the paper.*\n", "", report, flags=re.MULTILINE)
    return "\n".join([report, "### The paper's Section III-B-4 claims on these runs", "",
                      f"The claims of the conclusions matrix (rules in its section), checked on this part's runs "
                      f"(the testbed's reading, `{result.extra['claims']['combination']}`):", "",
                      claims_list(result.extra["claims"]), "### The scatter over seeds", "",
                      _flight_scatter_markdown(result.extra["scatter"], ("trajectory", "lambda"))])


def _omega_max_markdown(result: PartResult) -> str:
    report = demote(result.reports["paper"], 1)
    report = re.sub(r"^#+ Loss of control against the top rotor speed\n", "", report, flags=re.MULTILINE)
    return "\n".join([report, "### The scatter over seeds", "",
                      _flight_scatter_markdown(result.extra["scatter"], ("trajectory", "lambda", "omega_max"))])


def _vibration_markdown(result: PartResult) -> str:
    report = demote(result.reports["paper"], 1)
    return re.sub(r"^#+ Blade-vibration study\n", "", report, flags=re.MULTILINE)


def _factorial_markdown(result: PartResult) -> str:
    from mjcsd.studies.paper import claims

    lines = ["Every combination of the open choices' levels (`mjcsd.studies.paper.factorial`) at the factorial's "
             "seeds, and the paper's claims checked under each (`mjcsd.studies.paper.claims`).  Runs a combination "
             "shares with Table I or the variants are the same runs.", ""]
    for system in ("cartpole", "quadrotor"):
        if f"{system}_matrix" in result.extra:
            lines.append(demote(claims.matrix_markdown(result.extra[f"{system}_matrix"], max_rows=None), 1))
    return "\n".join(lines)


_PART_MARKDOWN = {"table1": _table1_markdown, "variants": _variants_markdown, "loe": _loe_markdown,
                  "omega_max": _omega_max_markdown, "vibration": _vibration_markdown,
                  "factorial": _factorial_markdown}
