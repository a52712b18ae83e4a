"""The vibration study as one library call: `VibrationStudy` (typed options) -> the runs in a
store -> table, summary, figure (and videos)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from mjcsd import render
from mjcsd.io import write_csv_atomic, write_figure_atomic, write_text_atomic
from mjcsd.plots import vibration as vibration_plots
from mjcsd.studies.quadrotor.config import AC1_WINDOW, DETREND_WINDOW
from mjcsd.studies.quadrotor.outputs import VideoOptions, render_flights
from mjcsd.studies.vibration.analysis import vibration_report, vibration_table
from mjcsd.studies.vibration.config import VibrationCondition, condition_from_spec, diagonal_rotor, vibration_specs
from mjcsd.studies.vibration.run import fly_condition, run_vibration_spec
from mjcsd.sweep import RunSpec, raise_for_errors, run_sweep


@dataclasses.dataclass(frozen=True)
class VibrationStudy:
    """What one vibration study flies and where it writes.

    `out`: the store and output folder; `seeds`: the seeds of every condition; the grid is
    `trajectories` x `gyro_filters` (False/True) x `losses` (fractions of the damaged rotor's
    thrust) x `scales` (of the default blade imbalance); `base` every other setting; `sweep` the
    keyword arguments of `mjcsd.sweep.run_sweep` (jobs, backend, dask_address, progress);
    `video` the videos of the first seeds.
    """

    out: Path
    seeds: Sequence[int]
    trajectories: Sequence[str]
    losses: Sequence[float]
    scales: Sequence[float]
    gyro_filters: Sequence[bool]
    base: VibrationCondition = VibrationCondition()
    sweep: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    video: VideoOptions = VideoOptions()

    def specs(self, seeds: Sequence[int] | None = None) -> list[RunSpec]:
        """The study's runs (of `seeds`, default the study's own; the study protocol,
        `mjcsd.studies.protocol.Study`)."""
        return vibration_specs(self.trajectories, self.losses, self.scales, self.gyro_filters,
                               self.seeds if seeds is None else seeds, base=self.base)

    # The rest of the study protocol (`mjcsd.studies.protocol.Study`).
    def run_function(self) -> Callable[[RunSpec], Any]:
        return run_vibration_spec

    def table(self, runs: pd.DataFrame) -> pd.DataFrame:
        return vibration_table(runs)

    def report(self, table: pd.DataFrame, runs: pd.DataFrame) -> str:
        return vibration_report(table)


def run_study(study: VibrationStudy, *, run_spec: Callable[[RunSpec], Any] = run_vibration_spec,
              sweep_runner: Callable[..., Any] = run_sweep) -> tuple[dict[str, Path], pd.DataFrame]:
    """Fly the grid into the store `study.out`, write the table, the summary, the figure (and
    videos of the first `study.video.seeds` seeds); returns the paths and the table.
    `run_spec` flies one run (default `run_vibration_spec`; any picklable function of a `RunSpec`) and
    `sweep_runner` runs them all (default `mjcsd.sweep.run_sweep`, whose signature it has)."""
    out = Path(study.out)
    seeds = list(study.seeds)
    runs = sweep_runner(run_spec, study.specs(), out, keep_timeseries=False,
                     **{**study.sweep, "name": "quad_vibration"})
    raise_for_errors(runs)  # a table over runs that raised would count them as missing
    table = study.table(runs)
    paths = {"table": write_csv_atomic(out / "table.csv", table),
             "runs": write_csv_atomic(out / "runs.csv", runs),
             "summary": write_text_atomic(out / "summary.md", study.report(table, runs))}
    rotor = study.base.damaged_rotor
    figure = vibration_plots.ac1_against_imbalance_figure(
        table, damaged_rotor=rotor, healthy_rotor=diagonal_rotor(rotor),
        title=f"Median AC1 of the measured rotor speeds against blade imbalance (D = {DETREND_WINDOW}, "
              f"W = {AC1_WINDOW}; {len(seeds)} seed{'s' if len(seeds) > 1 else ''} per point, "
              f"{study.base.duration_s:g} s flights)")
    paths["figure"] = write_figure_atomic(out / "ac1_vs_imbalance.png", figure, dpi=120)
    video_seeds = seeds[: study.video.seeds]
    if video_seeds:
        paths.update(render_flights(_video_flights(study.specs(video_seeds)), study.video))
    return paths, table


def _video_flights(specs):
    """Each spec flown (compiled, `fly_condition`) with the MuJoCo model it flew, for its video."""
    from mjcsd.flight import flight_model

    for spec in specs:
        condition = condition_from_spec(spec)
        record = fly_condition(condition, spec.seed)
        model = flight_model(condition.flight_config())
        target = render.video_path(
            f"quad_vibration_{condition.trajectory}",
            {"loe": condition.loss_of_effectiveness, "rotor": condition.damaged_rotor,
             "imbalance": condition.imbalance_scale, "filter": "on" if condition.gyro_filter else "off"}, spec.seed)
        yield f"video {spec.condition} seed {spec.seed}", record, model, target
