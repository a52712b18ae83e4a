"""The cart-pole study in the study protocol's shape (`CartPoleStudy`, `mjcsd.studies.protocol`),
and the calls the scripts make: `run_study` (a table's conditions x seeds, resumable, with its
files and figures), `run_variants` (Table I under each variant) and `render_video`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping, Sequence

from mjcsd.studies.cartpole.analysis import (
    conclusions,
    conclusions_markdown,
    markdown_table,
    summarize,
    table_notes,
    traces_by_condition,
)
from mjcsd.studies.cartpole.config import (
    DEFAULT_DURATION_S,
    VARIANTS,
    Condition,
    StudyError,
    Variant,
    study_specs,
    table_i_conditions,
)
from mjcsd.studies.cartpole.run import run_cartpole_episode, run_spec
from mjcsd.systems.cartpole import CAMERAS, STABLE, build_model


@dataclasses.dataclass(frozen=True)
class CartPoleStudy:
    """A cart-pole study in the study protocol's shape (`mjcsd.studies.protocol.Study`): the
    `conditions` x `seeds` of `duration_s` s episodes under `variant`, reported under `title`;
    `continue_after_escape` True simulates an escaped pole on to the end of the episode (for the
    whole-episode MAE, `run_cartpole_episode`)."""

    conditions: Sequence[Condition]
    seeds: Sequence[int]
    duration_s: float = DEFAULT_DURATION_S
    variant: Variant = Variant()
    title: str = "Table I"
    continue_after_escape: bool = False

    def specs(self) -> list:
        return study_specs(self.conditions, self.seeds, duration_s=self.duration_s, variant=self.variant,
                           continue_after_escape=self.continue_after_escape)

    def run_function(self):
        return run_spec

    def table(self, runs):
        return summarize(runs, self.conditions, self.variant.estimator)

    def settings_note(self) -> str:
        """The line the report adds under the table's notes: variant, seeds, episode length."""
        return (f"Variant: {self.variant.label}; {len(self.seeds)} seeds; {self.duration_s:g} s episodes; "
                + ("escaped runs simulated to the end of the episode."
                   if self.continue_after_escape else "runs stop at the escape."))

    def notes(self, table) -> list[str]:
        """The report's prose under the table, as data (`table_notes` and `settings_note`)."""
        return table_notes(table) + [self.settings_note()]

    def report(self, table, runs) -> str:
        return markdown_table(table, self.conditions, title=self.title, notes=[self.settings_note()])


def run_study(conditions: Sequence[Condition], seeds: Sequence[int], *, out: Path,
              duration_s: float = DEFAULT_DURATION_S, variant: Variant = Variant(),
              sweep_options: Mapping[str, Any] | None = None, title: str = "Table I",
              figures: bool = True, store: Path | None = None, continue_after_escape: bool = False):
    """Run the conditions (resumable store, by default ``out/runs``), write the table and figures.

    `continue_after_escape` (`CartPoleStudy`) changes the runs' specs, so a store of runs
    stopped at their escape does not resume with it: the sweep refuses the same condition and
    seed with other parameters (use another ``out``).

    Writes ``out/table.csv``, ``out/table.md``, ``out/runs.csv`` (one row per run, no time
    series) and, with `figures`, ``out/state_evolution.png`` and ``out/ac1.png``.
    Returns (table, results).
    """
    from mjcsd import sweep
    from mjcsd.io import write_csv_atomic, write_figure_atomic, write_text_atomic

    out = Path(out)
    study = CartPoleStudy(conditions, seeds, duration_s=duration_s, variant=variant, title=title,
                          continue_after_escape=continue_after_escape)
    results = sweep.run_sweep(run_spec, study.specs(), out / "runs" if store is None else Path(store),
                              **dict(sweep_options or {}))
    if "error" in results.columns and results["error"].notna().any():
        failed = results[results["error"].notna()]
        raise StudyError(f"{len(failed)} of {len(results)} runs raised (kept as errors in the store and run "
                         f"again next time); the first, {failed['key'].iloc[0]}: {failed['error'].iloc[0]}")
    table = study.table(results)
    write_csv_atomic(out / "table.csv", table)
    write_text_atomic(out / "table.md", study.report(table, results))
    flat = results.drop(columns=[c for c in results.columns if c.startswith("trace.") or c == "solve_times_us"])
    write_csv_atomic(out / "runs.csv", flat)
    if figures:
        from mjcsd.plots import cartpole as plots

        traces = traces_by_condition(results, conditions)
        medians = {c.name: results.loc[(results["condition"] == c.name) & (results["outcome"] == STABLE),
                                       f"median_ac1_{variant.estimator}"].astype(float).to_numpy()
                   for c in conditions}
        write_figure_atomic(out / "state_evolution.png",
                            plots.state_evolution_figure(traces, title=f"{title}: state and input"), dpi=110)
        write_figure_atomic(out / "ac1.png",
                            plots.ac1_figure(traces, medians, estimator=variant.estimator,
                                             title=f"{title}: AC1 of u_act"), dpi=110)
    return table, results


def render_video(condition: Condition, seed: int, *, duration_s: float, variant: Variant, experiment: str,
                 camera: str = CAMERAS[0], continue_after_escape: bool = False, **options) -> Path:
    """Re-run one episode (a seed fixes it) and write its MP4 under ``renders/`` with the AC1 panel."""
    from mjcsd import render

    record, _ = run_cartpole_episode(condition, seed, duration_s=duration_s, variant=variant,
                                     continue_after_escape=continue_after_escape)
    parameters = {} if variant.label == "paper" else {"variant": variant.label}
    if continue_after_escape:
        parameters["continued"] = 1
    target = render.video_path(f"{experiment}_{condition.name}", parameters, seed)
    model = build_model(condition.parameters())
    return render.render_episode(record, model, target, camera=camera, fault=condition.name,
                                 title=f"cart-pole {condition.name}, seed {seed}", **options)


def run_variants(variant_labels: Sequence[str], seeds: Sequence[int], *, out: Path,
                 duration_s: float = DEFAULT_DURATION_S, sweep_options: Mapping[str, Any] | None = None,
                 continue_after_escape: bool = False):
    """Table I under each variant (``out/<label>/``), then ``out/variants.md``/``.csv`` and ``out/tables.csv``.

    Estimator-only variants reuse the runs of the variant with the same simulation choices
    (its store), so they cost no simulation.  Returns (tables, conclusions by label).
    """
    import pandas as pd

    from mjcsd.io import write_csv_atomic, write_text_atomic

    out = Path(out)
    conditions = table_i_conditions()
    tables, verdicts = [], {}
    store_of: dict[str, Path] = {}
    for label in variant_labels:
        variant = VARIANTS[label]
        simulation_key = repr(sorted(variant.simulation().items()))
        store = store_of.setdefault(simulation_key, out / label / "runs")
        table, runs = run_study(conditions, seeds, out=out / label, duration_s=duration_s, variant=variant,
                                sweep_options=sweep_options, title=f"Table I, variant {label}",
                                store=store, continue_after_escape=continue_after_escape)
        tables.append(table.assign(variant=label))
        verdicts[label] = conclusions(table, runs)
    combined = pd.concat(tables, ignore_index=True)
    write_csv_atomic(out / "tables.csv", combined)
    long = pd.DataFrame([{"variant": label, **{k: v for k, v in entry.items() if k != "verdict"}}
                         for label, entries in verdicts.items() for entry in entries])
    write_csv_atomic(out / "variants.csv", long)
    write_text_atomic(out / "variants.md", conclusions_markdown(verdicts))
    return combined, verdicts
