"""The LOE sweep (Section III-B-4) as a library call: `LoeSweep` (typed options) -> the runs in
a store -> table, comparison, figures (and videos)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from mjcsd import render
from mjcsd.io import write_csv_atomic, write_figure_atomic, write_text_atomic
from mjcsd.plots import quadrotor as quadrotor_plots
from mjcsd.studies.quadrotor.analysis import loe_table, omega_max_comparison, paper_comparison
from mjcsd.studies.quadrotor.config import (OMEGA_MAX_STUDY_LAMBDAS, FlightConfig,
                                            _config_from_params, _video_parameters, loe_specs)
from mjcsd.studies.quadrotor.outputs import VideoOptions, hover_ac1_figure, render_flights, spiral_figure
from mjcsd.studies.quadrotor.run import build_flight, fly_built, run_flight_spec
from mjcsd.sweep import RunSpec, load_timeseries, raise_for_errors, run_sweep
from mjcsd.parameters.quadrotor import QuadrotorParameters


@dataclasses.dataclass(frozen=True)
class LoeSweep:
    """What one LOE sweep flies and where it writes.

    `out`: the store and output folder; `seeds`: the seeds of every condition; `trajectories` x
    `lambdas` (thrust effectiveness of the damaged rotor) the grid; `base` every other flight
    setting; `timeseries_seeds` how many of the first seeds keep their time series (figure 5);
    `omega_max_study` (top rotor speeds [rad/s], or None for no such study) with its
    `omega_max_seeds` and `omega_max_lambdas`; `sweep` the keyword arguments of
    `mjcsd.sweep.run_sweep` (jobs, backend, dask_address, progress); `video` the videos of the
    first seeds.
    """

    out: Path
    seeds: Sequence[int]
    trajectories: Sequence[str]
    lambdas: Sequence[float]
    base: FlightConfig = FlightConfig()
    timeseries_seeds: int = 5
    omega_max_study: Sequence[float] | None = None
    omega_max_seeds: int = 10
    omega_max_lambdas: Sequence[float] = OMEGA_MAX_STUDY_LAMBDAS
    sweep: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    video: VideoOptions = VideoOptions()

    # The study protocol (`mjcsd.studies.protocol.Study`).
    def specs(self) -> list[RunSpec]:
        return loe_specs(self.trajectories, self.lambdas, list(self.seeds), base=self.base)

    def run_function(self) -> Callable[[RunSpec], Any]:
        return run_flight_spec

    def table(self, runs: pd.DataFrame) -> pd.DataFrame:
        return loe_table(runs)

    def report(self, table: pd.DataFrame, runs: pd.DataFrame) -> str:
        return paper_comparison(table, runs)


def _sweep(specs: Sequence[RunSpec], store: Path, sweep_options: Mapping[str, Any], timeseries_seeds: int,
           run_spec: Callable[[RunSpec], Any], sweep_runner: Callable[..., Any] = run_sweep) -> pd.DataFrame:
    """Run `specs` in `store`, keeping the time series of the first `timeseries_seeds` seeds of each
    condition only (the store reruns a run whose asked-for series is missing, so two calls)."""
    seeds = sorted({spec.seed for spec in specs})
    kept = set(seeds[:timeseries_seeds])
    options = {**sweep_options, "name": store.name}
    frames = []
    for keep, part in ((True, [s for s in specs if s.seed in kept]), (False, [s for s in specs if s.seed not in kept])):
        if part:
            frames.append(sweep_runner(run_spec, part, store, keep_timeseries=keep, **options))
    order = {spec.key: k for k, spec in enumerate(specs)}
    runs = pd.concat(frames, ignore_index=True)
    raise_for_errors(runs)  # a table over runs that raised would count them as missing
    return runs.sort_values("key", key=lambda keys: keys.map(order)).reset_index(drop=True)


def _stored_timeseries(store: Path, row) -> pd.DataFrame | None:
    try:
        return load_timeseries(store, row["key"])
    except ValueError:
        return None


def run_loe_sweep(options: LoeSweep, *, run_spec: Callable[[RunSpec], Any] = run_flight_spec,
                  sweep_runner: Callable[..., Any] = run_sweep) -> tuple[dict[str, Path], pd.DataFrame]:
    """Fly the sweep `options` asks for and write its files; returns their paths and the table.

    `run_spec` flies one run (default `run_flight_spec`; any picklable function of a `RunSpec`);
    `sweep_runner` runs the specs (default `mjcsd.sweep.run_sweep`, whose signature it has).

    The store is `options.out` itself (``runs/``, ``timeseries/``, ``sweep.json``; resumable); the
    omega-max study has its own, ``omega_max_study/``.
    """
    out = Path(options.out)
    seeds = list(options.seeds)
    base = options.base
    runs = _sweep(options.specs(), out, options.sweep, options.timeseries_seeds, run_spec, sweep_runner)
    table = options.table(runs)
    paths = {"table": write_csv_atomic(out / "table.csv", table),
             "runs": write_csv_atomic(out / "runs.csv", runs),
             "comparison": write_text_atomic(out / "comparison.md", options.report(table, runs))}
    figure = spiral_figure(runs, lambda row: _stored_timeseries(out, row))
    if figure is not None:
        paths["figure 5"] = write_figure_atomic(out / "fig5_spiral_trajectories.png", figure, dpi=120)
    figure = hover_ac1_figure(runs)
    if figure is not None:
        paths["figure 6"] = write_figure_atomic(out / "fig6_hover_ac1.png", figure, dpi=120)
    if options.omega_max_study:
        paths.update(_omega_max_study(options, out, seeds, run_spec, sweep_runner))
    video_seeds = seeds[: options.video.seeds]
    if video_seeds:
        paths.update(render_flights(_sweep_video_flights(loe_specs(options.trajectories, options.lambdas, video_seeds,
                                                                   base=base)), options.video))
    return paths, table


def _omega_max_study(options: LoeSweep, out: Path, seeds: Sequence[int],
                     run_spec: Callable[[RunSpec], Any], sweep_runner: Callable[..., Any]) -> dict[str, Path]:
    """The loss-of-control rate against the top rotor speed, in its own store ``omega_max_study/``."""
    study_seeds = list(seeds)[: options.omega_max_seeds]
    specs = loe_specs(options.trajectories, options.omega_max_lambdas, study_seeds, base=options.base,
                      omega_max_values=options.omega_max_study)
    study_table = loe_table(_sweep(specs, out / "omega_max_study", options.sweep, 0, run_spec, sweep_runner),
                            keys=("trajectory", "lambda", "omega_max"))
    paths = {"omega max table": write_csv_atomic(out / "omega_max_table.csv", study_table),
             "omega max comparison": write_text_atomic(out / "omega_max_comparison.md",
                                                       omega_max_comparison(study_table))}
    paths["omega max figure"] = write_figure_atomic(
        out / "fig_loc_vs_omega_max.png", quadrotor_plots.loss_of_control_vs_rotor_limit_figure(
            study_table, hover_rotor_speed=QuadrotorParameters().hover_rotor_speed(),
            title=f"Loss of control against the top rotor speed ({len(study_seeds)} seeds per point, "
                  f"{options.base.duration_s:g} s flights)"), dpi=120)
    return paths


def _sweep_video_flights(specs):
    for spec in specs:
        config = _config_from_params(spec.params["flight"])
        flight = build_flight(config)
        record = fly_built(flight, spec.seed)
        target = render.video_path(f"quad_loe_sweep_{config.trajectory}", _video_parameters(config), spec.seed)
        yield f"video {spec.condition} seed {spec.seed}", record, flight.plant.model, target
