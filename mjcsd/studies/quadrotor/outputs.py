"""A flight's files and pictures: its time series, figures, printed report and video, and the
LOE sweep's figures 5 and 6."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from mjcsd import render
from mjcsd.episode import DIVERGED, EpisodeRecord
from mjcsd.io import write_csv_atomic, write_figure_atomic, write_json_atomic
from mjcsd.plots import quadrotor as quadrotor_plots
from mjcsd.report import format_number
from mjcsd.studies.quadrotor.config import (AC1_WINDOW, DETREND_WINDOW, LOSS_OF_CONTROL, ROTOR_INDICATOR, TRACKED,
                                            rotor_speed_reading)
from mjcsd.studies.quadrotor.run import json_summary
from mjcsd.systems.quadrotor import CHASE_CAMERA, ROTOR_PROPS
from mjcsd.parameters.quadrotor import RotorLimits

def flight_frame(record: EpisodeRecord):
    """The flight's time series as a DataFrame (true state, reference, error, rotor speeds, AC1).

    A flight that diverged in its first step has no rows: an empty frame (`EpisodeRecord.frame`
    cannot reshape zero-row vectors).
    """
    return record.frame() if len(record.time) else pd.DataFrame({"time": record.time})


def flight_title(summary: Mapping[str, Any]) -> str:
    outcome = summary["outcome"]
    if summary.get("failure_time_s") is not None:
        outcome += f" at {summary['failure_time_s']:.2f} s"
    return (f"{summary['trajectory']}, LOE {summary['loe_pct']:g} % on rotor {summary['rotor']}, "
            f"seed {summary['seed']}: {outcome}")


def write_flight_outputs(record: EpisodeRecord, out_dir) -> dict[str, Path]:
    """Write ``summary.json``, ``timeseries.csv``, ``trajectory.png`` and ``rotor_speeds.png``."""
    out = Path(out_dir)
    summary = json_summary(record)
    paths = {
        "summary": write_json_atomic(out / "summary.json", summary),
        "timeseries": write_csv_atomic(out / "timeseries.csv", flight_frame(record)),
    }
    title = flight_title(summary)
    paths["trajectory_figure"] = write_figure_atomic(out / "trajectory.png", quadrotor_plots.flight_path_figure(
        record.time, record.log["position_ned"], record.log["reference_position_ned"], title=title,
        loss_of_control_time_s=summary["loc_time_s"]), dpi=120)
    limits = (RotorLimits().omega_min, summary["omega_max"])
    paths["rotor_speeds_figure"] = write_figure_atomic(out / "rotor_speeds.png", quadrotor_plots.rotor_speeds_figure(
        record.time, record.monitored, record.ac1, damaged_rotor=summary["rotor"], omega_limits=limits,
        indicator_label=f"AC1 (D = {DETREND_WINDOW}, W = {AC1_WINDOW}, {ROTOR_INDICATOR.estimator})",
        title=title), dpi=120)
    return paths


def format_flight_report(summary: Mapping[str, Any]) -> str:
    """The lines a single-flight script prints: outcome, tracking error, median AC1 per rotor."""
    lines = [flight_title(summary)]
    if summary.get("loc_criterion"):
        lines.append(f"  loss of control by {summary['loc_criterion'].replace('_', ' ')}")
    lines.append(f"  position error: rms {summary['rms_position_error_m']:.3f} m, "
                 f"max {summary['max_position_error_m']:.3f} m; max |yaw rate| "
                 f"{summary['max_yaw_rate_rad_s']:.2f} rad/s")
    medians = ", ".join(f"rotor {j}: {summary.get(f'median_ac1_rotor{j}', math.nan):.3f}" for j in (1, 2, 3, 4))
    lines.append(f"  median AC1 (D = {DETREND_WINDOW}, W = {AC1_WINDOW}): {medians}; "
                 f"{rotor_speed_reading(summary.get('esc_telemetry'))}")
    lines.append(f"  {summary['simulated_s']:.2f} s simulated in {summary['wall_time_s']:.2f} s "
                 f"({summary['real_time_factor']:.0f}x real time)")
    return "\n".join(lines)


def spiral_figure(runs: pd.DataFrame, load_timeseries, *, trajectory: str = "spiral"):
    """The paper's figure 5 from the kept time series: flown paths per LOE, with N (runs that did
    not diverge) and the loss-of-control rate.  `load_timeseries(row)` returns a run's frame or
    None.  Returns None when the sweep flew no such trajectory."""
    subset = runs[runs["trajectory"] == trajectory]
    if subset.empty:
        return None
    panels = []
    for lam, group in sorted(subset.groupby("lambda"), key=lambda item: -item[0]):
        completed = group[group["outcome"] != DIVERGED]
        lost = (completed["outcome"] == LOSS_OF_CONTROL).sum()
        paths, reference = [], np.empty((0, 3))
        for _, row in group.sort_values("seed").iterrows():
            frame = load_timeseries(row)
            if frame is None:
                continue
            paths.append(frame[[f"position_ned_{j}" for j in range(3)]].to_numpy())
            if len(frame) > len(reference):
                reference = frame[[f"reference_position_ned_{j}" for j in range(3)]].to_numpy()
        loc_pct = 100.0 * lost / len(completed) if len(completed) else math.nan
        panels.append({"label": f"LOE {100 * (1 - lam):.0f} % (lambda = {lam:g})",
                       "counts": f"N = {len(completed)} of {len(group)}, LOC {format_number(loc_pct, whole_from=1000)} %, {len(paths)} shown",
                       "reference": reference, "paths": paths})
    return quadrotor_plots.spiral_trajectories_figure(
        panels, title=f"{trajectory} flights per loss of effectiveness of rotor {int(subset['rotor'].iloc[0])}")


def hover_ac1_figure(runs: pd.DataFrame):
    """The paper's figure 6: per-run median AC1 of every rotor in tracked hover flights, per LOE."""
    hover = runs[(runs["trajectory"] == "hover") & (runs["outcome"] == TRACKED)]
    if hover.empty:
        return None
    groups = sorted(hover.groupby("lambda"), key=lambda item: -item[0])
    return quadrotor_plots.hover_ac1_figure(
        [round(100 * (1 - lam), 6) for lam, _ in groups],
        [group[[f"median_ac1_rotor{j}" for j in (1, 2, 3, 4)]].to_numpy(float) for _, group in groups],
        damaged_rotor=int(hover["rotor"].iloc[0]),
        title=f"Hover: median AC1 of the measured rotor speeds per flight (D = {DETREND_WINDOW}, W = {AC1_WINDOW})")


def _ned_to_world(points: np.ndarray) -> np.ndarray:
    """NED [m] -> MuJoCo world (x north, y west, z up), the plant's convention."""
    return np.asarray(points, dtype=float) * np.array([1.0, -1.0, -1.0])


def flight_decorations(record: EpisodeRecord) -> "render.SceneDecorations":
    """The scene of a flight's video: the reference path, the path flown so far, the damaged
    rotor's disc coloured by its loss, every disc as dense as its rotor is fast."""
    rotor = int(record.metadata["rotor"])
    return render.SceneDecorations(
        reference_path=_ned_to_world(record.log["reference_position_ned"]),
        trail=_ned_to_world(record.log["position_ned"]),
        geom_rgba={ROTOR_PROPS[rotor - 1]: render.effectiveness_rgba(float(record.metadata["lambda"]))},
        rotor_geoms=ROTOR_PROPS, rotor_speeds=record.log["rotor_speeds"],
        rotor_speed_range=(0.0, float(record.metadata.get("omega_max") or RotorLimits().omega_max)))


def flight_fault(record: EpisodeRecord) -> str:
    fault = f"LOE {record.metadata['loe_pct']:g} % on rotor {int(record.metadata['rotor'])}"
    if record.metadata.get("fault_start_s"):
        fault += f" from {record.metadata['fault_start_s']:g} s"
    return fault


def flight_view(record: EpisodeRecord, model, *, camera: str = CHASE_CAMERA, spectrum: str | None = None,
                label: str | None = None) -> "render.View":
    """A flight as one view of a video: its scene (`flight_decorations`), the AC1 panel with a
    lane per rotor and the damaged one bold, and with `spectrum` (a log name, e.g. ``body_rates``
    for the gyro) the spectrogram with the damaged rotor's 1P lines."""
    rotor = int(record.metadata["rotor"])
    panels = [render.AC1Panel(layout="lanes", emphasis=rotor - 1, fault=flight_fault(record),
                              title=f"{record.metadata['trajectory']}, seed {record.seed}")]
    if spectrum is not None:
        panels.append(render.SpectrumPanel(signal=spectrum, rotor=rotor))
    return render.View(record, model, camera, flight_decorations(record), tuple(panels), label)


def render_flight(record: EpisodeRecord, model, path, *, camera: str = CHASE_CAMERA, spectrum: str | None = None,
                  **options) -> Path:
    """An MP4 of the flight (`flight_view`); `options` as `mjcsd.render.render_views` (fps, size,
    workers, ...)."""
    return render.render_views([flight_view(record, model, camera=camera, spectrum=spectrum)], path, **options)


@dataclasses.dataclass(frozen=True)
class VideoOptions:
    """Videos of a sweep's flights: the first `seeds` seeds of each condition (0: none), from
    `camera` (None: the chase camera) at `fps` frames per second and `size` (width, height)
    pixels; `progress` shows a progress bar; `workers` processes render each video's frames;
    `spectrum` a log name (e.g. ``body_rates``, the gyro) whose spectrogram is drawn under the
    AC1 panel (None: none)."""

    seeds: int = 0
    camera: str | None = None
    fps: float = render.DEFAULT_FPS
    size: tuple[int, int] = render.DEFAULT_SIZE
    progress: bool = True
    workers: int = 1
    spectrum: str | None = None


def render_flights(flights, video: VideoOptions) -> dict[str, Path]:
    """Render each (label, record, model, path) of `flights` as `video` asks; returns {label: path}.
    `flights` is consumed lazily, so where GL is missing the first failure says why once and
    nothing more is flown."""
    paths = {}
    for label, record, model, target in flights:
        try:
            paths[label] = render_flight(record, model, target, camera=video.camera or CHASE_CAMERA,
                                         fps=video.fps, size=video.size, progress=video.progress,
                                         workers=video.workers, spectrum=video.spectrum)
        except render.RenderUnavailable as error:
            print(f"no videos: {error}")
            break
    return paths
