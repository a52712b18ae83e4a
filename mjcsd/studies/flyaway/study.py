"""The flyaway study as one library call: `FlyawayStudy` (typed options) -> the runs in a store ->
table, runs, report (with its findings as data), figures and a video of the worst flight."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from mjcsd import render
from mjcsd.io import write_csv_atomic, write_figure_atomic, write_text_atomic
from mjcsd.studies.flyaway import analysis
from mjcsd.studies.flyaway.config import FlyawayCell, condition_of, study_specs
from mjcsd.studies.flyaway.run import mechanism_series, run_spec
from mjcsd.studies.quadrotor.outputs import VideoOptions, render_flight
from mjcsd.sweep import RunSpec, raise_for_errors, run_sweep
from mjcsd.systems.quadrotor import CHASE_CAMERA


@dataclasses.dataclass(frozen=True)
class FlyawayStudy:
    """What one flyaway study flies and where it writes: `out` the store and output folder,
    `seeds` every cell's seeds, `cells` the grid (`config.cells`), `duration_s` each flight's,
    `worst_video` whether to render the flight with the largest climb, `sweep` the keyword
    arguments of `mjcsd.sweep.run_sweep`."""

    out: Path
    seeds: Sequence[int]
    cells: Sequence[FlyawayCell]
    duration_s: float = 20.0
    worst_video: bool = True
    sweep: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    video: VideoOptions = VideoOptions()
    publish: Path | None = None  # a docs folder: also write the report there as flyaway.md, stamped
    command: Sequence[str] | None = None  # the command line, for the stamp

    def specs(self) -> list[RunSpec]:
        return study_specs(self.cells, list(self.seeds), self.duration_s)

    def run_function(self) -> Callable[[RunSpec], Any]:
        return run_spec

    def table(self, runs: pd.DataFrame) -> pd.DataFrame:
        return analysis.cell_table(runs)

    def report(self, table: pd.DataFrame, runs: pd.DataFrame) -> str:
        return analysis.report(table, runs, seeds=len(self.seeds), duration_s=self.duration_s)


def _findings_json(found) -> str:
    def plain(verdict):
        return None if verdict is None else {"status": verdict.status, "evidence": verdict.evidence}
    return json.dumps([{"variant": f["variant"], "task": f["task"], "flyaways": plain(f["flyaways"]),
                        "ac1_ordering": plain(f["ac1_ordering"]),
                        "ac1_middle_vs_healthy": plain(f["ac1_middle_vs_healthy"])} for f in found], indent=2)


def run_study(study: FlyawayStudy, *, run_spec: Callable[[RunSpec], Any] = run_spec,
              sweep_runner: Callable[..., Any] = run_sweep) -> tuple[dict[str, Path], pd.DataFrame]:
    """Fly the grid into `study.out` (resumable); write table.csv, runs.csv, report.md,
    findings.json, rates.png, mechanism.png (the flight with the largest climb, flown again), with
    `study.publish` the stamped page ``flyaway.md`` there, and the flight's video under renders/."""
    from mjcsd.plots import flyaway as plots
    from mjcsd.studies.real_craft.run import fly_condition

    out = Path(study.out)
    specs = study.specs()
    first_seed = min(study.seeds)
    runs = sweep_runner(run_spec, specs, out, keep_timeseries=lambda spec: spec.seed == first_seed,
                        **{**study.sweep, "name": "quad_flyaway"})
    raise_for_errors(runs)
    table = study.table(runs)
    paths = {"table": write_csv_atomic(out / "table.csv", table),
             "runs": write_csv_atomic(out / "runs.csv", runs),
             "findings": write_text_atomic(out / "findings.json", _findings_json(analysis.findings(table, runs)))}
    report = study.report(table, runs)
    if table.empty:
        paths["report"] = write_text_atomic(out / "report.md", report)
        return paths, table
    paths["rates_figure"] = write_figure_atomic(out / "rates.png", plots.rates_figure(
        table, title=f"Flyaways and AC1 per chain variant ({len(study.seeds)} flights per cell, "
                     f"{study.duration_s:g} s)"), dpi=110)
    report += "\n![Flyaways and AC1 per chain variant](rates.png)\n"
    worst = analysis.worst_flight(runs)
    record = None
    if worst is not None:
        spec = next(s for s in specs if s.key == worst["key"])
        condition = condition_of(spec)
        record = fly_condition(condition, spec.seed)
        row = table[(table["variant"] == worst["variant"]) & (table["task"] == worst["task"])]
        threshold = float(row["alarm_threshold"].iloc[0]) if not row.empty else math.nan
        title = (f"Largest climb: {worst['variant']}, {worst['task']}, LOE {worst['loe_pct']:g} %, seed {spec.seed} "
                 f"({worst['max_climb_above_reference_m']:.2f} m)")
        paths["mechanism_figure"] = write_figure_atomic(out / "mechanism.png", plots.mechanism_figure(
            mechanism_series(record, condition.damaged_rotor), threshold=threshold,
            flyaway_time_s=float(worst.get("flyaway_time_s", math.nan)), title=title), dpi=110)
        report += (f"\n{title}: the chain of events, top to bottom (climb, the estimate's error, the accelerometer "
                   "against the true specific force, the damaged rotor, its AC1):\n\n"
                   "![The flight with the largest climb](mechanism.png)\n")
    paths["report"] = write_text_atomic(out / "report.md", report)
    if study.publish is not None:
        from mjcsd.report.publish import provenance, publish_page

        figures = {name: (out / f"{name}.png").read_bytes() for name in ("rates", "mechanism")
                   if (out / f"{name}.png").exists()}
        linked = report.replace("](rates.png)", "](figures/rates.png)").replace("](mechanism.png)",
                                                                               "](figures/mechanism.png)")
        paths["published"] = publish_page(linked, figures, study.publish, "flyaway.md",
                                          stamp=provenance(command=study.command))
    if worst is not None and study.worst_video:
        paths.update(_video(record, condition, spec, study))
    return paths, table


def _video(record, condition, spec, study: FlyawayStudy) -> dict[str, Path]:
    from mjcsd.flight import flight_model
    from mjcsd.studies.real_craft.run import blade_damage, signal_chain

    model = flight_model(condition.flight_config(), chain=signal_chain(condition), damage=blade_damage(condition),
                         parameters=condition.parameters())
    target = render.video_path(f"quad_flyaway_{condition.task}", {"loe": condition.loss_of_effectiveness,
                                                                 "variant": spec.params["variant"].replace(" ", "_")},
                               spec.seed)
    try:
        return {"video": render_flight(record, model, target, camera=CHASE_CAMERA, fps=study.video.fps,
                                       size=study.video.size, progress=study.video.progress,
                                       workers=study.video.workers, spectrum=study.video.spectrum or "gyro_averaged")}
    except render.RenderUnavailable as error:
        print(f"no video: {error}")
        return {}
