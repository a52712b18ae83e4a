"""The real-craft study as one library call: `RealCraftStudy` (typed options) -> the runs in a
store -> table, runs, report, figures (and videos of the worst flights)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from mjcsd import render
from mjcsd.io import write_csv_atomic, write_figure_atomic, write_text_atomic
from mjcsd.studies.quadrotor.outputs import VideoOptions, render_flight
from mjcsd.studies.real_craft import analysis
from mjcsd.studies.real_craft.config import CHAINS, RealCraftCondition, condition_from_spec, study_specs
from mjcsd.studies.real_craft.run import blade_damage, fly_condition, run_spec, signal_chain
from mjcsd.sweep import RunSpec, load_timeseries, raise_for_errors, run_sweep
from mjcsd.systems.quadrotor import CHASE_CAMERA


@dataclasses.dataclass(frozen=True)
class RealCraftStudy:
    """What one real-craft study flies and where it writes.

    `out`: the store and output folder; `seeds`: the seeds of every condition; `conditions` the
    grid (`study_conditions`); `damaged_rotor` and `duration_s` as in the conditions (for the
    report and figure); `worst_videos` how many of the worst flights to render with `video`'s
    frame rate, size and progress bar; `sweep` the keyword arguments of `mjcsd.sweep.run_sweep`.
    """

    out: Path
    seeds: Sequence[int]
    conditions: Sequence[RealCraftCondition]
    damaged_rotor: int
    duration_s: float
    worst_videos: int = 0
    sweep: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    video: VideoOptions = VideoOptions()

    # The study protocol (`mjcsd.studies.protocol.Study`).
    def specs(self) -> list[RunSpec]:
        return study_specs(self.conditions, list(self.seeds))

    def run_function(self) -> Callable[[RunSpec], Any]:
        return run_spec

    def table(self, runs: pd.DataFrame) -> pd.DataFrame:
        return analysis.condition_table(runs)

    def report(self, table: pd.DataFrame, runs: pd.DataFrame) -> str:
        return analysis.report(table, runs, seeds=len(self.seeds), duration_s=self.duration_s)


def run_study(study: RealCraftStudy, *, run_spec: Callable[[RunSpec], Any] = run_spec,
              sweep_runner: Callable[..., Any] = run_sweep) -> tuple[dict[str, Path], pd.DataFrame]:
    """Fly the grid into the store `study.out`; write the table, runs, report, figures and videos.
    `run_spec` flies one run (default `mjcsd.studies.real_craft.run.run_spec`; any picklable function
    of a `RunSpec`) and
    `sweep_runner` runs them all (default `mjcsd.sweep.run_sweep`, whose signature it has)."""
    from mjcsd.plots import real_craft as plots

    out = Path(study.out)
    seeds = list(study.seeds)
    specs = study.specs()
    first_seed = min(seeds)
    runs = sweep_runner(run_spec, specs, out, keep_timeseries=lambda spec: spec.seed == first_seed,
                     **{**study.sweep, "name": "quad_real_craft"})
    raise_for_errors(runs)  # a table over runs that raised would count them as missing
    table = study.table(runs)
    paths = {"table": write_csv_atomic(out / "table.csv", table),
             "runs": write_csv_atomic(out / "runs.csv", runs),
             "report": write_text_atomic(out / "report.md", study.report(table, runs))}
    if not table.empty:
        paths["ac1_figure"] = write_figure_atomic(out / "ac1_vs_loe.png", plots.ac1_against_loe_figure(
            table, damaged_rotor=study.damaged_rotor, title=f"Median AC1 of the damaged rotor's measured speed "
                                                   f"({len(seeds)} flights per point, {study.duration_s:g} s)"), dpi=120)
    panels = _spectra_panels(runs, out)
    if panels:
        paths["spectra"] = write_figure_atomic(out / "spectra.png", plots.spectra_figure(
            panels, title="Damaged rotor's measured speed: Welch spectra, rotor lines marked where sampling puts them"),
            dpi=120)
    if study.worst_videos:
        paths.update(_videos(runs, study, specs))
    return paths, table


def _spectra_panels(runs: pd.DataFrame, store: Path):
    """Hover at the highest LOE: per chain and indicator rate, the spectra of variants none and all."""
    hover = runs[(runs["task"] == "hover") & (runs["outcome"] != "error")]
    if hover.empty:
        return []
    top = hover["loe_pct"].max()
    hover = analysis.with_airframe(hover)
    airframes = list(dict.fromkeys(hover["airframe"]))
    panels = []
    for airframe, chain in [(a, c) for a in airframes for c in CHAINS]:
        rows = hover[(hover["chain"] == chain) & (hover["loe_pct"] == top) & (hover["airframe"] == airframe)]
        rows = rows[rows["seed"] == rows["seed"].min()] if not rows.empty else rows
        rates = [250.0] if chain == "paper" else [500.0, 1000.0]
        for rate in rates:
            curves = []
            for _, row in rows.iterrows():
                series = load_timeseries(store, row["key"])
                column = f"measured_{rate:g}hz"
                if series is None or column not in series:
                    continue
                f, power = analysis.spectrum(series[column].to_numpy(float), rate)
                frequency = float(row["damaged_rotor_frequency_hz"])
                lines = analysis.line_positions(frequency, rate) if math.isfinite(frequency) else []
                curves.append((f"damage {row['damage']} (rotor at {frequency:.0f} Hz)", f, power, lines))
            if curves:
                panels.append((f"{chain} chain, hover, LOE {top:g} %, rotor {int(rows['rotor'].iloc[0])}"
                               + ("" if len(airframes) == 1 else f", {airframe} airframe"), curves, rate))
    return panels


def _videos(runs: pd.DataFrame, study: RealCraftStudy, specs) -> dict[str, Path]:
    from mjcsd.flight import flight_model

    by_key = {spec.key: spec for spec in specs}
    paths: dict[str, Path] = {}
    for _, row in analysis.worst_flights(runs, study.worst_videos).iterrows():
        spec = by_key[row["key"]]
        condition = condition_from_spec(spec)
        record = fly_condition(condition, spec.seed)
        model = flight_model(condition.flight_config(), chain=signal_chain(condition), damage=blade_damage(condition),
                             parameters=condition.parameters())
        target = render.video_path(f"quad_real_craft_{condition.task}",
                                   {"loe": condition.loss_of_effectiveness, "chain": condition.chain,
                                    "damage": condition.damage}, spec.seed)
        try:
            paths[f"video {spec.condition} seed {spec.seed}"] = render_flight(
                record, model, target, camera=CHASE_CAMERA, fps=study.video.fps, size=study.video.size,
                progress=study.video.progress, workers=study.video.workers,
                # what the firmware's gyro sees before its RPM notches (the paper chain: the rates)
                spectrum=study.video.spectrum or ("gyro_averaged" if "gyro_averaged" in record.log else "body_rates"))
        except render.RenderUnavailable as error:
            print(f"no videos: {error}")
            break
    return paths
