"""The quadrotor loss-of-control studies (paper Section III-B): task, flights, LOE sweep, table.

This module is the glue between the MuJoCo quadrotor (`mjcsd.systems.quadrotor`), the cascaded
INDI flight controller (`mjcsd.control.indi`), the reference trajectories (`mjcsd.trajectories`)
and the shared closed-loop loop (`mjcsd.episode.run_episode`); the scripts in `experiments/`
only parse flags and call it.  A flight ends in one of three outcomes: ``"tracked"`` (the
nominal outcome), ``"loss_of_control"`` (the paper's criteria, `QuadrotorTask`) or
``"diverged"`` (the simulation's numerics failed; counted apart, never as a loss of control).

Choices the paper leaves open, stated here once:

- LOE is given as the fraction of thrust lost, ``loss_of_effectiveness`` = 1 - lambda (so
  ``--loe 0.2`` is lambda = 0.8, eq. loe); it scales one rotor's kappa only (eq. loe; nu is left alone), from
  `fault_start_s` on (default 0: the paper's LOE is a fixed condition of the flight).
- Flights are `DEFAULT_DURATION_S` = 20 s long: the paper gives no length; 20 s holds the 3 s
  ramp-in and two periods of the lemniscate (8.9 s with the peak-speed reading) and three turns
  of the spiral (4.7 s each).  Outcomes depend on it, because a weakened rotor's yaw-torque
  deficit spins the craft up over time (the yaw torque the weak rotor can no longer balance
  accumulates into yaw rate), so it is a flag everywhere.
- "Position error" is the distance between the true position and the reference position at the
  same instant.  The attitude criterion uses the ZYX Euler angles: with pitch in [-90, 90] deg,
  "|roll| > 90 or |pitch| > 90 deg" is the same as the body z axis pointing above the horizon
  (tilt > 90 deg), since the body z axis' down component is cos(pitch) cos(roll).
- Median AC1 of a flight is per rotor, over the finite part of its AC1 trace (after the warm-up
  of D - 1 + W - 1 samples, up to the end of the flight or its loss of control).  The sweep
  table's ``median_ac1`` is the damaged rotor's: the median, over the runs that kept control,
  of the per-run medians (as the cart-pole table counts only runs that did not escape);
  ``median_ac1_rotor1..4`` are the same for every rotor and ``median_ac1_with_loc`` takes in
  every run that did not diverge.
- The monitored rotor speeds are the plant's ESC telemetry by default (DShot period
  quantisation and jitter, `mjcsd.systems.quadrotor_parameters.EscTelemetry`); the paper's
  simulation adds noise to attitude, velocity and rates only, which `esc_telemetry=False`
  (``--exact-rotor-speeds``) reproduces.  The telemetry's noise grows as omega^2, so it lowers
  the AC1 of a fast-spinning (damaged) rotor most.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from mjcsd import cli, render
from mjcsd.control.indi import ALLOCATIONS, CascadedINDI, INDIConfig
from mjcsd.episode import DIVERGED, EpisodeRecord, IndicatorSettings, run_episode
from mjcsd.io import write_csv_atomic, write_figure_atomic, write_json_atomic
from mjcsd.plots import quadrotor as quadrotor_plots
from mjcsd.report import finite_median, format_number, markdown_table
from mjcsd.sweep import RunResult, RunSpec, grid, load_timeseries, run_sweep
from mjcsd.sweep import StoreConflict, raise_for_errors  # noqa: F401 - StoreConflict: the one class, re-exported
from mjcsd.systems.quadrotor import (CHASE_CAMERA, ROTOR_PROPS, WIDE_CAMERA, QuadrotorPlant,
                                     loss_of_effectiveness_vector)
from mjcsd.systems.quadrotor_parameters import QuadrotorParameters, QuadrotorSensing, RotorLimits
from mjcsd.systems.quadrotor_parameters import CONTROL_RATE_HZ
from mjcsd.trajectories import TRAJECTORY_NAMES, Trajectory, make_trajectory

# Section III-B-4 ("Instabilities from system faults"): the loss-of-control criteria, the
# lambda grid (LOE 0, 20, 50, 80, 90 %) and the number of noisy flights per condition.
POSITION_ERROR_LIMIT_M = 30.0
ATTITUDE_LIMIT_DEG = 90.0
EFFECTIVENESS_GRID = (1.0, 0.8, 0.5, 0.2, 0.1)
SEEDS_PER_CONDITION = 100
# Section III-B-3 ("Indicators of resilience"): D = 3 samples (F_m ~ 20 Hz at 250 Hz), W = 8 D.
DETREND_WINDOW = 3
AC1_WINDOW = 24

TRACKED = "tracked"
LOSS_OF_CONTROL = "loss_of_control"
DAMAGED_ROTOR = 3  # the aft-left rotor the paper damages (rotor order of M_c's signs, `quadrotor_parameters`)
DEFAULT_DURATION_S = 20.0  # see the module docstring
ROTOR_CHANNELS = ("rotor1", "rotor2", "rotor3", "rotor4")
ROTOR_INDICATOR = IndicatorSettings(
    detrend_window=DETREND_WINDOW, window=AC1_WINDOW, channels=ROTOR_CHANNELS)


def position_error(position: np.ndarray, reference_position: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] between true and reference positions (last axis of length 3)."""
    difference = np.asarray(position, dtype=float) - np.asarray(reference_position, dtype=float)
    return np.sqrt(np.sum(difference * difference, axis=-1))


class QuadrotorTask:
    """Follow a reference trajectory; lose control past the paper's limits (Section III-B-4).

    Loss of control: the position error exceeds `position_error_limit_m` (the paper's 30 m) or
    |roll| or |pitch| exceeds `attitude_limit_deg` (90 deg, where the controller's attitude
    assumptions break).  `last_criterion` names which limit fired ("position_error" or
    "attitude"; both are checked, position first).
    """

    nominal_outcome = TRACKED

    def __init__(self, trajectory: Trajectory, position_error_limit_m: float = POSITION_ERROR_LIMIT_M,
                 attitude_limit_deg: float = ATTITUDE_LIMIT_DEG) -> None:
        if not (math.isfinite(position_error_limit_m) and position_error_limit_m > 0):
            raise ValueError(f"position_error_limit_m must be positive, got {position_error_limit_m!r}")
        if not (math.isfinite(attitude_limit_deg) and 0 < attitude_limit_deg <= 180):
            raise ValueError(f"attitude_limit_deg must be in (0, 180], got {attitude_limit_deg!r}")
        self.trajectory = trajectory
        self.position_error_limit_m = float(position_error_limit_m)
        self.attitude_limit_rad = math.radians(attitude_limit_deg)
        self.last_criterion: str | None = None
        # One-entry cache: the loop checks failure at t_{k+1} and asks for the reference at the
        # same t_{k+1} on the next step, so each instant is sampled once.
        self._cached_time: float | None = None
        self._cached_sample = None
        self.clear_log()

    def clear_log(self) -> None:
        """Forget the reference positions and errors logged by `failure` (one per checked step)."""
        self.reference_log: list[np.ndarray] = []
        self.error_log: list[float] = []

    def reference(self, t: float):
        if t != self._cached_time:
            self._cached_time, self._cached_sample = t, self.trajectory.sample(t)
        return self._cached_sample

    def criterion(self, position: np.ndarray, euler: np.ndarray, t: float) -> str | None:
        """Which loss-of-control limit a true state breaks at time t, or None."""
        return self._check(position, euler, self.reference(t).position)[0]

    def _check(self, position, euler, reference_position) -> tuple[str | None, float]:
        difference = np.asarray(position, dtype=float) - reference_position
        error = math.sqrt(float(difference @ difference))  # position_error, without its overhead
        if not error <= self.position_error_limit_m:  # a NaN position counts as lost too
            return "position_error", error
        if abs(float(euler[0])) > self.attitude_limit_rad or abs(float(euler[1])) > self.attitude_limit_rad:
            return "attitude", error
        return None, error

    def failure(self, plant, t: float) -> str | None:
        """Check the true state after a step; logs the reference position and the error at t."""
        reference_position = self.reference(t).position
        self.last_criterion, error = self._check(plant.position_ned, plant.euler, reference_position)
        self.reference_log.append(np.asarray(reference_position, dtype=float))
        self.error_log.append(error)
        return LOSS_OF_CONTROL if self.last_criterion else None


@dataclasses.dataclass(frozen=True)
class FlightConfig:
    """The conditions of one quadrotor flight (everything but the seed).

    `loss_of_effectiveness` is the fraction of `damaged_rotor`'s thrust lost, 1 - lambda, in
    [0, 1); rotors are numbered 1..4 (1 rear-right, 2 front-right, 3 rear-left, 4 front-left).
    `omega_max` [rad/s] overrides the plant's top rotor speed (None: `RotorLimits`' default);
    `allocation` the INDI control allocation (None: `INDIConfig`'s default).  `speed_reading`
    (lemniscate: "peak" or "mean" speed, see `mjcsd.trajectories`) and `climb_rate_m_s`
    (spiral; None: the trajectory's default) shape the reference.  `esc_telemetry` False
    measures the rotor speeds exactly instead of through the plant's DShot ESC model
    (quantised periods with timing jitter), to see what that measurement does to AC1.
    """

    trajectory: str = "hover"
    loss_of_effectiveness: float = 0.0
    damaged_rotor: int = DAMAGED_ROTOR
    duration_s: float = DEFAULT_DURATION_S
    fault_start_s: float = 0.0
    omega_max: float | None = None
    allocation: str | None = None
    speed_reading: str = "peak"
    climb_rate_m_s: float | None = None
    esc_telemetry: bool = True

    def __post_init__(self) -> None:
        if self.trajectory not in TRAJECTORY_NAMES:
            raise ValueError(f"unknown trajectory {self.trajectory!r}; choose one of {TRAJECTORY_NAMES}")
        if not (0.0 <= self.loss_of_effectiveness < 1.0):
            raise ValueError(f"loss_of_effectiveness must be in [0, 1), got {self.loss_of_effectiveness!r}")
        if self.damaged_rotor not in (1, 2, 3, 4):
            raise ValueError(f"damaged_rotor must be 1, 2, 3 or 4, got {self.damaged_rotor!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s must be positive, got {self.duration_s!r}")
        if not (math.isfinite(self.fault_start_s) and 0 <= self.fault_start_s < self.duration_s):
            raise ValueError(f"fault_start_s (--fault-start) must be >= 0 and before the end of the "
                             f"{self.duration_s:g} s flight, got {self.fault_start_s!r}")
        if self.omega_max is not None and not (math.isfinite(self.omega_max) and self.omega_max > 0):
            raise ValueError(f"omega_max must be a positive number of rad/s, got {self.omega_max!r}")

    @classmethod
    def from_effectiveness(cls, effectiveness: float, **options) -> "FlightConfig":
        """A flight whose damaged rotor keeps `effectiveness` = lambda in (0, 1] of its thrust."""
        if not (0.0 < effectiveness <= 1.0):
            raise ValueError(f"effectiveness (lambda) must be in (0, 1], got {effectiveness!r}")
        return cls(loss_of_effectiveness=1.0 - effectiveness, **options)

    @property
    def effectiveness(self) -> float:
        """lambda = 1 - LOE of the damaged rotor (eq. loe)."""
        return 1.0 - self.loss_of_effectiveness

    def effectiveness_per_rotor(self) -> tuple[float, float, float, float]:
        return loss_of_effectiveness_vector(self.loss_of_effectiveness, self.damaged_rotor)

    def rotor_limits(self) -> RotorLimits:
        limits = RotorLimits()
        return limits if self.omega_max is None else dataclasses.replace(limits, omega_max=self.omega_max)

    def make_trajectory(self) -> Trajectory:
        options: dict[str, Any] = {}
        if self.trajectory == "lemniscate":
            options["speed_reading"] = self.speed_reading
        if self.trajectory == "spiral" and self.climb_rate_m_s is not None:
            options["climb_rate_m_s"] = self.climb_rate_m_s
        return make_trajectory(self.trajectory, **options)

    def indi_config(self) -> INDIConfig:
        return INDIConfig() if self.allocation is None else INDIConfig(allocation=self.allocation)

    def describe(self) -> dict[str, Any]:
        """Flat, JSON-ready conditions (the keys the summaries and the sweep table use)."""
        return {
            "trajectory": self.trajectory,
            "loe": self.loss_of_effectiveness,
            "lambda": self.effectiveness,
            "loe_pct": round(100.0 * self.loss_of_effectiveness, 6),
            "rotor": self.damaged_rotor,
            "fault_start_s": self.fault_start_s,
            "omega_max": self.rotor_limits().omega_max,
            "allocation": self.indi_config().allocation,
            "speed_reading": self.speed_reading if self.trajectory == "lemniscate" else None,
            "climb_rate_m_s": (self.make_trajectory().describe().get("climb_rate_m_s")
                               if self.trajectory == "spiral" else None),
            "esc_telemetry": self.esc_telemetry,
        }


@dataclasses.dataclass
class Flight:
    """The pieces of one flight, built but not flown."""

    config: FlightConfig
    plant: QuadrotorPlant
    controller: CascadedINDI
    task: QuadrotorTask


def build_flight(config: FlightConfig, parameters: QuadrotorParameters | None = None) -> Flight:
    """The plant (with its fault), the INDI controller and the task for one flight.

    The controller is built with the nominal (healthy) parameters: INDI is not told of the
    fault, which it meets through its sensor-based increments (Section III-B-1).
    """
    parameters = parameters or QuadrotorParameters()
    limits = config.rotor_limits()
    telemetry = {} if config.esc_telemetry else {"rotor_speed_noise": None}
    plant = QuadrotorPlant(
        parameters,
        sensing=QuadrotorSensing(),
        rotor_limits=limits,
        loss_of_effectiveness=config.effectiveness_per_rotor(),
        fault_start_s=config.fault_start_s,
        **telemetry,
    )
    controller = CascadedINDI(parameters, limits, config.indi_config(), plant.control_dt)
    return Flight(config, plant, controller, QuadrotorTask(config.make_trajectory()))


def fly(config: FlightConfig, seed: int, parameters: QuadrotorParameters | None = None) -> EpisodeRecord:
    """Fly one flight and return its record, with the reference and the tracking error added.

    `record.log` gains ``reference_position_ned`` (n, 3) [m] and ``position_error_m`` (n,) at
    the record's times, and `record.metadata` the flight's conditions (`FlightConfig.describe`)
    and which loss-of-control limit fired (``loc_criterion``).

    Flown by the compiled loop (`mjcsd.flight.fly_compiled`: physics, sensing, INDI and logging
    in one numba kernel), which gives the record of the Python path
    ``fly_built(build_flight(config, parameters), seed)`` (tests/test_flight_kernel.py); where
    numba is missing, by that Python path.
    """
    from mjcsd.flight import compiled_loop_unavailable, fly_compiled

    if compiled_loop_unavailable():
        return fly_built(build_flight(config, parameters), seed)
    return fly_compiled(config, seed, parameters=parameters)


def fly_built(flight: Flight, seed: int) -> EpisodeRecord:
    """`fly` for a flight already built (its plant's `model` is then at hand for rendering)."""
    config = flight.config
    flight.task.clear_log()
    start = flight.task.reference(0.0)
    record = run_episode(
        flight.plant, flight.controller, flight.task,
        duration_s=config.duration_s, seed=seed, indicator=ROTOR_INDICATOR,
        reset_options={"position": np.asarray(start.position, dtype=float), "yaw": float(start.yaw)},
        metadata=config.describe(),
    )
    n = len(record.time)
    if n == 0:  # diverged in its first step: give every logged quantity its shape, with no rows
        record.log = {name: np.empty((0, *np.shape(value))) for name, value in flight.plant.log_row().items()}
    # `failure` ran once after every logged step, so its log lines up with the record's rows.
    record.log["reference_position_ned"] = np.asarray(flight.task.reference_log[:n], dtype=float).reshape(n, 3)
    record.log["position_error_m"] = np.asarray(flight.task.error_log[:n], dtype=float)
    record.metadata["loc_criterion"] = flight.task.last_criterion if record.outcome == LOSS_OF_CONTROL else None
    record.metadata["controller"] = flight.controller.describe()
    return record


def flight_summary(record: EpisodeRecord) -> dict[str, Any]:
    """A flat, JSON-ready summary of one flight.

    Keys include ``outcome``, ``loc_time_s`` (time of the loss of control, else None),
    ``median_ac1_rotor1..4``, ``rms_position_error_m`` and ``max_position_error_m`` (over the
    logged flight, up to its end or its failure), ``loe``, ``lambda``, ``rotor``, ``seed``,
    ``max_yaw_rate_rad_s`` and ``real_time_factor`` (simulated / wall-clock time).
    """
    summary = record.summary()
    summary.pop("controller", None)
    error = record.log.get("position_error_m", np.empty(0))
    summary["loc_time_s"] = record.failure_time_s if record.outcome == LOSS_OF_CONTROL else None
    summary["rms_position_error_m"] = float(np.sqrt(np.mean(error**2))) if len(error) else math.nan
    summary["max_position_error_m"] = float(np.max(error)) if len(error) else math.nan
    rates = record.log.get("body_rates")
    summary["max_yaw_rate_rad_s"] = float(np.max(np.abs(rates[:, 2]))) if rates is not None and len(rates) else math.nan
    euler = record.log.get("euler")
    if euler is not None and len(euler):
        # Tilt of the body z axis from the vertical: cos(tilt) = cos(roll) cos(pitch).
        cos_tilt = np.clip(np.cos(euler[:, 0]) * np.cos(euler[:, 1]), -1.0, 1.0)
        summary["max_tilt_deg"] = float(np.degrees(np.arccos(np.min(cos_tilt))))
    commands = record.log.get("rotor_commands")
    if commands is not None and len(commands):
        # The plant clips commands to the limit, so "at the limit" is an exact comparison.
        at_limit = commands[:, int(summary["rotor"]) - 1] >= summary["omega_max"]
        summary["damaged_rotor_saturated_fraction"] = float(np.mean(at_limit))
    summary["real_time_factor"] = (summary["simulated_s"] / record.wall_time_s
                                   if record.wall_time_s > 0 else math.nan)
    return summary


def json_summary(record: EpisodeRecord) -> dict[str, Any]:
    """`flight_summary` plus ``median_ac1`` as a per-rotor mapping and the controller's settings."""
    summary = flight_summary(record)
    summary["median_ac1"] = record.median_ac1()
    summary["controller"] = record.metadata.get("controller")
    return summary


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return _json_safe(value.item())
    return value


# ---------------------------------------------------------------------------------------------
# One flight's files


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
    lines.append(f"  median AC1 (D = {DETREND_WINDOW}, W = {AC1_WINDOW}): {medians}")
    lines.append(f"  {summary['simulated_s']:.2f} s simulated in {summary['wall_time_s']:.2f} s "
                 f"({summary['real_time_factor']:.0f}x real time)")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Command lines (the scripts in experiments/ call these)




# Range of --omega-max [rad/s]: above the idle speed `RotorLimits.omega_min` (the plant needs
# omega_min < omega_max) and at most 10x the default top speed (100x its thrust: no 3-inch motor).
OMEGA_MAX_LIMIT = 10.0 * RotorLimits().omega_max
CLIMB_RATE_LIMIT_M_S = 100.0  # [m/s] a cap on --climb-rate, ~5x what a 3-inch racer climbs


def _omega_max_value(text: str) -> float:
    value = cli.positive_float(text)
    if not RotorLimits().omega_min < value <= OMEGA_MAX_LIMIT:
        raise argparse.ArgumentTypeError(
            f"must be a top rotor speed above the idle speed {RotorLimits().omega_min:g} and at most "
            f"{OMEGA_MAX_LIMIT:g} rad/s, got {text!r}")
    return value


def add_flight_arguments(parser: argparse.ArgumentParser, *, trajectories: Sequence[str]) -> None:
    """The flags that shape a flight, shared by the single-flight scripts and the sweep."""
    group = parser.add_argument_group("flight")
    group.add_argument("--rotor", type=cli.rotor_number, default=DAMAGED_ROTOR, metavar="I",
                       help=f"damaged rotor, 1 rear-right, 2 front-right, 3 rear-left, 4 front-left "
                            f"(default: {DAMAGED_ROTOR}, the paper's aft-left rotor)")
    group.add_argument("--fault-start", type=cli.non_negative_float, default=0.0, metavar="S",
                       help="time the LOE starts, in s (default: 0, a fixed condition of the whole flight, "
                            "as in the paper; a later time makes it a step fault)")
    group.add_argument("--omega-max", type=_omega_max_value, default=None, metavar="RAD_S",
                       help=f"top rotor speed in rad/s (default: {RotorLimits().omega_max:g}, "
                            f"RotorLimits' thrust-to-weight {RotorLimits().thrust_to_weight():.2f})")
    group.add_argument("--exact-rotor-speeds", action="store_true",
                       help="measure the rotor speeds exactly, as the paper's simulation does (it adds noise to "
                            "attitude, velocity and rates only); default: the plant's DShot ESC telemetry model")
    group.add_argument("--allocation", choices=ALLOCATIONS, default=None,
                       help=f"INDI control allocation (default: {INDIConfig().allocation})")
    if "lemniscate" in trajectories:
        group.add_argument("--speed-reading", choices=("peak", "mean"), default="peak",
                           help="what the lemniscate's 5 m/s means: peak or mean path speed (default: peak)")
    if "spiral" in trajectories:
        default_climb = make_trajectory("spiral").describe()["climb_rate_m_s"]
        group.add_argument("--climb-rate", type=cli.float_in(0.0, CLIMB_RATE_LIMIT_M_S), default=None, metavar="M_S",
                           help=f"the spiral's climb rate in m/s (default: {default_climb:g}; not in the paper)")


def config_from_arguments(args: argparse.Namespace, trajectory: str, loss_of_effectiveness: float) -> FlightConfig:
    return FlightConfig(
        trajectory=trajectory,
        loss_of_effectiveness=loss_of_effectiveness,
        damaged_rotor=args.rotor,
        duration_s=args.duration,
        fault_start_s=args.fault_start,
        omega_max=args.omega_max,
        allocation=args.allocation,
        speed_reading=getattr(args, "speed_reading", "peak"),
        climb_rate_m_s=getattr(args, "climb_rate", None),
        esc_telemetry=not args.exact_rotor_speeds,
    )


def single_flight_parser(trajectory: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=f"One quadrotor flight on the {trajectory} trajectory under cascaded INDI, with a "
                    f"loss of effectiveness (LOE) on one rotor (paper Section III-B).  Prints the outcome, "
                    f"the tracking error and the median AC1 per rotor; writes DIR/summary.json, "
                    f"DIR/timeseries.csv and figures, and a video in renders/ unless --no-video.")
    parser.add_argument("--loe", type=cli.fraction_open, default=0.0, metavar="F",
                        help="fraction of the damaged rotor's thrust lost, in [0, 1): 0.2 is lambda = 0.8 "
                             "(default: 0, healthy)")
    add_flight_arguments(parser, trajectories=(trajectory,))
    cli.add_common_arguments(parser, sweep=False, duration_default=DEFAULT_DURATION_S,
                             out_default=Path("results") / f"quad_{trajectory}",
                             duration_minimum_s=1.0 / CONTROL_RATE_HZ)
    render.add_video_arguments(parser, default_on=True, cameras=(CHASE_CAMERA, WIDE_CAMERA),
                               default_camera=CHASE_CAMERA)
    return parser


def single_flight_main(trajectory: str, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Parse flags, fly once, print the report and write the files; returns the summary."""
    parser = single_flight_parser(trajectory)
    args = cli.parse_arguments(parser, argv)
    try:
        config = config_from_arguments(args, trajectory, args.loe)
    except ValueError as error:
        parser.error(str(error))
    flight = build_flight(config)
    record = fly_built(flight, args.seed)
    paths = write_flight_outputs(record, args.out)
    summary = json_summary(record)
    print(format_flight_report(summary))
    if render.video_request(args) and len(record.time):
        target = render.video_path(f"quad_{trajectory}", _video_parameters(config), args.seed, args.video)
        try:
            paths["video"] = render_flight(record, flight.plant.model, target, camera=args.camera, fps=args.fps,
                                           size=args.size, progress=not args.quiet)
        except render.RenderUnavailable as error:
            print(f"  no video: {error}")
    for name, path in paths.items():
        print(f"  {name.replace('_', ' ')}: {path}")
    return summary


# ---------------------------------------------------------------------------------------------
# The LOE sweep (Section III-B-4): trajectory x lambda x seeds


def _flight_params(config: FlightConfig) -> dict[str, Any]:
    """A condition's JSON-ready parameters: the `FlightConfig` fields, with lambda (the grid's
    value) in place of the LOE."""
    params = dataclasses.asdict(config)
    params["effectiveness"] = round(config.effectiveness, 12)
    del params["loss_of_effectiveness"]
    if config.esc_telemetry:  # the default is left out, so stores made before the option still resume
        del params["esc_telemetry"]
    return params


def _config_from_params(params: Mapping[str, Any]) -> FlightConfig:
    fields = {name: value for name, value in params.items() if name != "effectiveness"}
    return FlightConfig.from_effectiveness(params["effectiveness"], **fields)


def _condition_name(config: FlightConfig) -> str:
    name = f"{config.trajectory}_lambda{config.effectiveness:.3g}"
    if config.omega_max is not None:
        name += f"_omegamax{config.omega_max:g}"
    if not config.esc_telemetry:
        name += "_exact"
    return name


def loe_specs(trajectories: Sequence[str], effectiveness_values: Sequence[float], seeds: Sequence[int], *,
              base: FlightConfig = FlightConfig(),
              omega_max_values: Sequence[float | None] = (None,)) -> list[RunSpec]:
    """One `RunSpec` per trajectory x lambda (x top rotor speed) x seed, condition-major.

    `base` gives every other setting (rotor, duration, fault start, allocation, ...).  The
    flight's settings sit under the parameter ``flight`` (columns ``flight.<name>`` of the
    sweep's table), apart from the summary's columns.
    """
    conditions = []
    for name in trajectories:
        for effectiveness in effectiveness_values:
            for omega_max in omega_max_values:
                config = dataclasses.replace(
                    base, trajectory=name, loss_of_effectiveness=1.0 - effectiveness,
                    omega_max=base.omega_max if omega_max is None else omega_max)
                params = _flight_params(config)
                params["effectiveness"] = effectiveness
                conditions.append((_condition_name(config), {"flight": params}))
    return grid(conditions, list(seeds))


# What the sweep keeps of a flight's time series (figure 5 and later looks).
TIMESERIES_COLUMNS = ("position_ned", "reference_position_ned", "euler", "rotor_speeds_measured")


def run_flight_spec(spec: RunSpec) -> RunResult:
    """Fly one sweep run (module level, so process pools and Dask can pickle it)."""
    params = spec.params["flight"]
    record = fly(_config_from_params(params), spec.seed)
    summary = flight_summary(record)
    summary["lambda"] = params["effectiveness"]  # the grid's value (1 - LOE can differ in the last bit)
    columns: dict[str, np.ndarray] = {"time": record.time}
    for name in TIMESERIES_COLUMNS:
        for j in range(record.log[name].shape[1]):
            columns[f"{name}_{j}"] = record.log[name][:, j]
    for j, channel in enumerate(ROTOR_CHANNELS):
        columns[f"ac1_{channel}"] = record.ac1[:, j]
    return RunResult(summary, pd.DataFrame(columns))


def loe_table(runs: pd.DataFrame, keys: Sequence[str] = ("trajectory", "lambda")) -> pd.DataFrame:
    """One row per condition: counts, loss-of-control rate and median AC1 (module docstring).

    ``loc_pct`` is the share of the runs that did not diverge (the paper's N) that lost
    control; ``median_ac1`` is the damaged rotor's over the runs that kept control.  Runs whose
    code raised (sweep outcome "error") are counted in ``n_errors`` and left out of the rest.
    """
    rows = []
    errors = runs.groupby(list(keys), sort=False)["outcome"].apply(lambda o: int((o == "error").sum()))
    runs = runs[runs["outcome"] != "error"]
    for values, group in runs.groupby(list(keys), sort=False):
        values = values if isinstance(values, tuple) else (values,)
        row: dict[str, Any] = dict(zip(keys, values))
        lam = float(row.get("lambda", group["lambda"].iloc[0]))
        rotor = int(group["rotor"].iloc[0])
        diverged = group["outcome"] == DIVERGED
        lost = group["outcome"] == LOSS_OF_CONTROL
        tracked = group["outcome"] == TRACKED
        completed = int((~diverged).sum())
        row.update({
            "loe_pct": round(100.0 * (1.0 - lam), 6),
            "n_runs": len(group),
            "n_diverged": int(diverged.sum()),
            "n_loc": int(lost.sum()),
            "loc_pct": 100.0 * lost.sum() / completed if completed else math.nan,
            "median_ac1": finite_median(group.loc[tracked, f"median_ac1_rotor{rotor}"]),
            "median_ac1_with_loc": finite_median(group.loc[~diverged, f"median_ac1_rotor{rotor}"]),
        })
        for j in (1, 2, 3, 4):
            row[f"median_ac1_rotor{j}"] = finite_median(group.loc[tracked, f"median_ac1_rotor{j}"])
        row["mean_loc_time_s"] = float(group.loc[lost, "loc_time_s"].mean()) if lost.any() else math.nan
        row["median_rms_position_error_m"] = finite_median(group.loc[tracked, "rms_position_error_m"])
        row["median_max_yaw_rate_rad_s"] = finite_median(group.loc[~diverged, "max_yaw_rate_rad_s"])
        if "damaged_rotor_saturated_fraction" in group:
            row["median_damaged_rotor_saturated_pct"] = 100.0 * finite_median(
                group.loc[~diverged, "damaged_rotor_saturated_fraction"])
        row["n_errors"] = int(errors.get(values if len(values) > 1 else values[0], 0))
        row.update({"rotor": rotor, "omega_max": group["omega_max"].iloc[0],
                    "allocation": group["allocation"].iloc[0], "duration_s": group["duration_s"].iloc[0]})
        rows.append(row)
    table = pd.DataFrame(rows)
    lead = ["trajectory", "lambda", "loe_pct", "n_runs", "n_diverged", "loc_pct", "median_ac1"]
    return table[lead + [c for c in table.columns if c not in lead]]


def hover_ac1_trend(runs: pd.DataFrame, rotor: int | None = None) -> dict[str, Any]:
    """Does hover AC1 rise with LOE?  Spearman's rank correlation between LOE and each tracked
    hover run's median AC1 of `rotor` (default: the damaged one); runs are independent, so its
    p-value holds."""
    hover = runs[(runs["trajectory"] == "hover") & (runs["outcome"] == TRACKED)]
    if hover.empty:
        return {"rho": math.nan, "p_value": math.nan, "n": 0}
    rotor = int(hover["rotor"].iloc[0]) if rotor is None else rotor
    ac1 = hover[f"median_ac1_rotor{rotor}"].to_numpy(float)
    loe = 1.0 - hover["lambda"].to_numpy(float)
    finite = np.isfinite(ac1)
    if finite.sum() < 3 or len(np.unique(loe[finite])) < 2 or len(np.unique(ac1[finite])) < 2:
        return {"rho": math.nan, "p_value": math.nan, "n": int(finite.sum())}
    from scipy import stats  # here, not at the top: it alone doubles the scripts' start-up time

    result = stats.spearmanr(loe[finite], ac1[finite])
    return {"rho": float(result.statistic), "p_value": float(result.pvalue), "n": int(finite.sum())}


def _fmt(value, digits: int = 3) -> str:
    return format_number(value, digits, whole_from=1000)


def _loc_at(table: pd.DataFrame, trajectory: str, lam: float) -> float | None:
    rows = table[(table["trajectory"] == trajectory) & np.isclose(table["lambda"], lam)]
    return None if rows.empty else float(rows["loc_pct"].iloc[0])


def paper_comparison(table: pd.DataFrame, runs: pd.DataFrame) -> str:
    """A Markdown report: the paper's statements (Section III-B-4) beside what this sweep got."""
    def verdict(ok: bool | None) -> str:
        return "not run" if ok is None else ("yes" if ok else "no")

    lines = ["# Quadrotor LOE sweep against the paper (Section III-B-4)", ""]
    hover = table[table["trajectory"] == "hover"].sort_values("lambda", ascending=False)
    hover_ok = None if hover.empty else bool((hover["loc_pct"] == 0).all())
    hover_text = ", ".join(f"{r.loe_pct:g} %: {_fmt(r.loc_pct)} %" for r in hover.itertuples()) or "not run"
    rows = [("Hover holds at every LOE", "LOC 0 % at every LOE", f"LOC {hover_text}", verdict(hover_ok))]
    for statement, trajectory, lam in (
            ("The lemniscate loses control in every run at 80 % LOE", "lemniscate", 0.2),
            ("The lemniscate loses control in every run at 90 % LOE", "lemniscate", 0.1),
            ("The spiral loses control in every run at 90 % LOE", "spiral", 0.1)):
        loc = _loc_at(table, trajectory, lam)
        rows.append((statement, "LOC 100 %", f"LOC {_fmt(loc)} %" if loc is not None else "not run",
                     verdict(None if loc is None else loc == 100.0)))
    trend = hover_ac1_trend(runs)
    medians = ", ".join(f"{r.loe_pct:g} %: {_fmt(r.median_ac1)}" for r in hover.itertuples()) or "not run"
    rising = None if not math.isfinite(trend["rho"]) else bool(trend["rho"] > 0 and trend["p_value"] < 0.05)
    rows.append(("Hover AC1 rises with LOE", "rising (figure 6)",
                 f"median AC1 of the damaged rotor {medians}; Spearman rho {_fmt(trend['rho'])} "
                 f"(p = {_fmt(trend['p_value'], 2)}, n = {trend['n']})", verdict(rising)))
    lines += ["| paper's statement | paper | this simulator | agrees |", "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    if not hover.empty:
        per_rotor = []
        for j in (1, 2, 3, 4):
            rotor_trend = hover_ac1_trend(runs, rotor=j)
            medians = ", ".join(f"{_fmt(r[f'median_ac1_rotor{j}'])}" for _, r in hover.iterrows())
            per_rotor.append(f"rotor {j}: {medians} (rho {_fmt(rotor_trend['rho'])}, "
                             f"p = {_fmt(rotor_trend['p_value'], 2)})")
        lines += ["", "Hover median AC1 per rotor, LOE " + ", ".join(f"{v:g}" for v in hover["loe_pct"])
                  + " %: " + "; ".join(per_rotor) + "."]
    first = table.iloc[0] if len(table) else None
    if first is not None:
        lines += ["", f"Conditions: damaged rotor {first['rotor']}, top rotor speed {first['omega_max']:g} rad/s, "
                      f"allocation {first['allocation']}, {first['duration_s']:g} s flights, "
                      f"D = {DETREND_WINDOW}, W = {AC1_WINDOW} ({ROTOR_INDICATOR.estimator} AC1). "
                      "LOC % is over the runs that did not diverge; median AC1 over the runs that kept control."]
    columns = ["trajectory", "lambda", "loe_pct", "n_runs", "n_diverged", "loc_pct", "median_ac1",
               "mean_loc_time_s", "median_max_yaw_rate_rad_s"]
    if "median_damaged_rotor_saturated_pct" in table:
        columns.append("median_damaged_rotor_saturated_pct")
    lines += ["", "## All conditions", "", markdown_table(table, columns), ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# The sweep's figures and files


def omega_max_comparison(study_table: pd.DataFrame) -> str:
    """A Markdown table: for each top rotor speed, which of the paper's loss-of-control
    statements hold (over the lambdas the study flew; "not run" where it flew no such case)."""
    def holds(rows: pd.DataFrame, trajectory: str, lam: float | None, value: float) -> str:
        rows = rows[rows["trajectory"] == trajectory]
        if lam is not None:
            rows = rows[np.isclose(rows["lambda"], lam)]
        if rows.empty:
            return "not run"
        return "yes" if bool((rows["loc_pct"] == value).all()) else "no"

    lines = ["# Loss of control against the top rotor speed", "",
             "Does each statement of the paper (Section III-B-4) hold at this rotor limit?  "
             "(hover: over every LOE the study flew.)", "",
             "| omega_max [rad/s] | T/W | hover holds | lemniscate LOC 100 % at 80 % LOE | "
             "lemniscate LOC 100 % at 90 % LOE | spiral LOC 100 % at 90 % LOE | all four |",
             "|---|---|---|---|---|---|---|"]
    hover_speed = QuadrotorParameters().hover_rotor_speed()
    for omega_max, rows in study_table.groupby("omega_max"):
        verdicts = [holds(rows, "hover", None, 0.0), holds(rows, "lemniscate", 0.2, 100.0),
                    holds(rows, "lemniscate", 0.1, 100.0), holds(rows, "spiral", 0.1, 100.0)]
        every = "yes" if all(v == "yes" for v in verdicts) else ("no" if "no" in verdicts else "not run")
        lines.append(f"| {omega_max:g} | {(omega_max / hover_speed) ** 2:.2f} | " + " | ".join(verdicts)
                     + f" | {every} |")
    columns = ["trajectory", "lambda", "loe_pct", "omega_max", "n_runs", "n_diverged", "loc_pct",
               "mean_loc_time_s", "median_max_yaw_rate_rad_s"]
    return "\n".join(lines + ["", "## All conditions", "", markdown_table(study_table, columns), ""])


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
                       "counts": f"N = {len(completed)} of {len(group)}, LOC {_fmt(loc_pct)} %, {len(paths)} shown",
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


def _effectiveness_value(text: str) -> float:
    value = cli.positive_float(text)
    if value > 1.0:
        raise argparse.ArgumentTypeError(f"lambda must be in (0, 1], got {text!r}")
    return value


# [rad/s]: T/W 1.85 .. 5.5 around the default 2200 (3.97); the yaw-balanced capacity with one
# rotor at lambda, T/W (1 + 3 lambda) / 4, meets the trajectories' peak demand (~1.14) between
# them for lambda = 0.5 .. 0.1 (`RotorLimits.thrust_capacity`).
OMEGA_MAX_STUDY_DEFAULT = (1500.0, 1700.0, 1850.0, 2000.0, 2200.0, 2600.0)
OMEGA_MAX_STUDY_LAMBDAS = (0.5, 0.2, 0.1)


def sweep_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="The paper's quadrotor LOE study (Section III-B-4): trajectories x lambda x seeds under "
                    "cascaded INDI.  Writes DIR/table.csv, DIR/comparison.md (the paper's statements beside "
                    "ours), the paper's figures 5 and 6 as PNG, and the per-run store DIR/runs/ (resumable).")
    parser.add_argument("--trajectories", type=cli.choice_list(TRAJECTORY_NAMES), default=list(TRAJECTORY_NAMES),
                        metavar="NAMES", help=f"comma-separated, or 'all' (default: {','.join(TRAJECTORY_NAMES)})")
    parser.add_argument("--lambdas", type=cli.comma_list(_effectiveness_value), default=list(EFFECTIVENESS_GRID),
                        metavar="L", help="thrust effectiveness lambda of the damaged rotor, in (0, 1] "
                                          f"(default: the paper's {','.join(f'{v:g}' for v in EFFECTIVENESS_GRID)})")
    add_flight_arguments(parser, trajectories=TRAJECTORY_NAMES)
    parser.add_argument("--timeseries-seeds", type=cli.int_in(0, cli.MAX_SEEDS), default=5, metavar="K",
                        help="keep the time series of the first K seeds of each condition (figure 5; default: 5)")
    parser.add_argument("--omega-max-study", type=cli.comma_list(_omega_max_value), nargs="?", default=None,
                        const=list(OMEGA_MAX_STUDY_DEFAULT), metavar="RAD_S",
                        help="also sweep the top rotor speed over these values (default values when given "
                             f"without: {','.join(f'{v:g}' for v in OMEGA_MAX_STUDY_DEFAULT)}) with "
                             "--omega-max-seeds seeds, and plot the loss-of-control rate against it")
    parser.add_argument("--omega-max-seeds", type=cli.int_in(1, cli.MAX_SEEDS), default=10, metavar="N",
                        help="seeds per condition of the --omega-max-study (default: 10)")
    parser.add_argument("--omega-max-lambdas", type=cli.comma_list(_effectiveness_value),
                        default=list(OMEGA_MAX_STUDY_LAMBDAS), metavar="L",
                        help="lambdas of the --omega-max-study (default: "
                             f"{','.join(f'{v:g}' for v in OMEGA_MAX_STUDY_LAMBDAS)}, where the limit matters)")
    cli.add_common_arguments(parser, sweep=True, seeds_default=SEEDS_PER_CONDITION,
                             duration_default=DEFAULT_DURATION_S, out_default=Path("results") / "quad_loe_sweep",
                             duration_minimum_s=1.0 / CONTROL_RATE_HZ)
    render.add_video_arguments(parser, default_on=False, cameras=(CHASE_CAMERA, WIDE_CAMERA),
                               default_camera=CHASE_CAMERA)
    return parser


def _base_config(args: argparse.Namespace) -> FlightConfig:
    return config_from_arguments(args, "hover", 0.0)


def _sweep(specs: Sequence[RunSpec], store: Path, args: argparse.Namespace, timeseries_seeds: int) -> pd.DataFrame:
    """Run `specs` in `store`, keeping the time series of the first `timeseries_seeds` seeds of each
    condition only (the store reruns a run whose asked-for series is missing, so two calls)."""
    seeds = sorted({spec.seed for spec in specs})
    kept = set(seeds[:timeseries_seeds])
    options = {**cli.sweep_options(args), "name": store.name}
    frames = []
    for keep, part in ((True, [s for s in specs if s.seed in kept]), (False, [s for s in specs if s.seed not in kept])):
        if part:
            frames.append(run_sweep(run_flight_spec, part, store, keep_timeseries=keep, **options))
    order = {spec.key: k for k, spec in enumerate(specs)}
    runs = pd.concat(frames, ignore_index=True)
    raise_for_errors(runs)  # a table over runs that raised would count them as missing
    return runs.sort_values("key", key=lambda keys: keys.map(order)).reset_index(drop=True)


def _stored_timeseries(store: Path, row) -> pd.DataFrame | None:
    try:
        return load_timeseries(store, row["key"])
    except ValueError:
        return None


def run_loe_sweep(args: argparse.Namespace) -> tuple[dict[str, Path], pd.DataFrame]:
    """Fly the sweep the flags ask for and write its files; returns their paths and the table.

    The store is `args.out` itself (``runs/``, ``timeseries/``, ``sweep.json``; resumable); the
    ``--omega-max-study`` has its own, ``omega_max_study/``.
    """
    out = Path(args.out)
    seeds = cli.seeds_from_arguments(args)
    base = _base_config(args)
    runs = _sweep(loe_specs(args.trajectories, args.lambdas, seeds, base=base), out, args, args.timeseries_seeds)
    table = loe_table(runs)
    paths = {"table": cli.write_csv_atomic(out / "table.csv", table),
             "runs": cli.write_csv_atomic(out / "runs.csv", runs),
             "comparison": cli.write_text_atomic(out / "comparison.md", paper_comparison(table, runs))}
    figure = spiral_figure(runs, lambda row: _stored_timeseries(out, row))
    if figure is not None:
        paths["figure 5"] = cli.write_figure_atomic(out / "fig5_spiral_trajectories.png", figure, dpi=120)
    figure = hover_ac1_figure(runs)
    if figure is not None:
        paths["figure 6"] = cli.write_figure_atomic(out / "fig6_hover_ac1.png", figure, dpi=120)
    if args.omega_max_study:
        study_store = out / "omega_max_study"
        study_seeds = seeds[: args.omega_max_seeds]
        specs = loe_specs(args.trajectories, args.omega_max_lambdas, study_seeds, base=base,
                          omega_max_values=args.omega_max_study)
        study_table = loe_table(_sweep(specs, study_store, args, 0), keys=("trajectory", "lambda", "omega_max"))
        paths["omega max table"] = cli.write_csv_atomic(out / "omega_max_table.csv", study_table)
        paths["omega max comparison"] = cli.write_text_atomic(out / "omega_max_comparison.md",
                                                             omega_max_comparison(study_table))
        paths["omega max figure"] = cli.write_figure_atomic(
            out / "fig_loc_vs_omega_max.png", quadrotor_plots.loss_of_control_vs_rotor_limit_figure(
                study_table, hover_rotor_speed=QuadrotorParameters().hover_rotor_speed(), title=f"Loss of control against the top rotor speed ({len(study_seeds)} seeds per point, "
                                   f"{base.duration_s:g} s flights)"), dpi=120)
    video_seeds = render.video_seeds(args, seeds)
    if video_seeds:
        paths.update(render_flights(_sweep_video_flights(loe_specs(args.trajectories, args.lambdas, video_seeds,
                                                                   base=base)), args))
    return paths, table


def _sweep_video_flights(specs):
    for spec in specs:
        config = _config_from_params(spec.params["flight"])
        flight = build_flight(config)
        record = fly_built(flight, spec.seed)
        target = render.video_path(f"quad_loe_sweep_{config.trajectory}", _video_parameters(config), spec.seed)
        yield f"video {spec.condition} seed {spec.seed}", record, flight.plant.model, target


def sweep_main(argv: Sequence[str] | None = None):
    parser = sweep_parser()
    args = cli.parse_arguments(parser, argv)
    try:
        _base_config(args)
    except ValueError as error:
        parser.error(str(error))
    with cli.sweep_errors(parser):
        paths, table = run_loe_sweep(args)
    columns = ["trajectory", "lambda", "loe_pct", "n_runs", "n_diverged", "loc_pct", "median_ac1"]
    print(markdown_table(table, columns))
    for name, path in paths.items():
        print(f"{name.replace('_', ' ')}: {path}")
    return table


# ---------------------------------------------------------------------------------------------
# Videos (mjcsd.render): replayed after the flight


def _ned_to_world(points: np.ndarray) -> np.ndarray:
    """NED [m] -> MuJoCo world (x north, y west, z up), the plant's convention."""
    return np.asarray(points, dtype=float) * np.array([1.0, -1.0, -1.0])


def render_flight(record: EpisodeRecord, model, path, *, camera: str = CHASE_CAMERA, **options) -> Path:
    """An MP4 of the flight: the reference path, the path flown so far, the damaged rotor's disc
    coloured by its loss, and the live AC1 panel."""
    rotor = int(record.metadata["rotor"])
    decorations = render.SceneDecorations(
        reference_path=_ned_to_world(record.log["reference_position_ned"]),
        trail=_ned_to_world(record.log["position_ned"]),
        geom_rgba={ROTOR_PROPS[rotor - 1]: render.effectiveness_rgba(float(record.metadata["lambda"]))})
    fault = f"LOE {record.metadata['loe_pct']:g} % on rotor {rotor}"
    if record.metadata.get("fault_start_s"):
        fault += f" from {record.metadata['fault_start_s']:g} s"
    return render.render_episode(record, model, path, camera=camera, fault=fault,
                                 title=f"{record.metadata['trajectory']}, seed {record.seed}",
                                 decorations=decorations, **options)


def render_flights(flights, args: argparse.Namespace) -> dict[str, Path]:
    """Render each (label, record, model, path) of `flights` with the video flags of `args`
    (`--camera`, `--fps`, `--size`, `--quiet`); returns {label: path}.  `flights` is consumed
    lazily, so where GL is missing the first failure says why once and nothing more is flown."""
    paths = {}
    for label, record, model, target in flights:
        try:
            paths[label] = render_flight(record, model, target, camera=args.camera or CHASE_CAMERA,
                                         fps=args.fps, size=args.size, progress=not args.quiet)
        except render.RenderUnavailable as error:
            print(f"no videos: {error}")
            break
    return paths


def _video_parameters(config: FlightConfig) -> dict[str, Any]:
    parameters: dict[str, Any] = {"loe": config.loss_of_effectiveness, "rotor": config.damaged_rotor}
    if config.fault_start_s:
        parameters["faultstart"] = config.fault_start_s
    if config.omega_max is not None:
        parameters["omegamax"] = config.omega_max
    if config.allocation is not None:
        parameters["alloc"] = config.allocation
    if config.trajectory == "lemniscate" and config.speed_reading != "peak":
        parameters["speed"] = config.speed_reading
    return parameters
