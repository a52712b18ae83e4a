"""The blade-vibration study: does the unmodeled shaking of a damaged propeller change the
resilience indicator and the loss-of-control rate of the quadrotor at the same loss of effectiveness?

The paper (Section IV) found the real damaged quadrotor less resilient than its simulation
"due to the vibrations that emanate from the damaged blades, which are unmodeled in the
simulator".  This study flies the simulated quadrotor with one damaged rotor over a grid of
loss of effectiveness (LOE) x blade-imbalance scale x trajectory x gyro anti-alias filter (on
or off) x seeds, and tabulates, per condition, the loss-of-control rate and the median AC1 of
every rotor's measured speed (D = 3, W = 24, the paper's Section III-B-3 indicator).

It composes the quadrotor study's pieces rather than forking them: `build_flight` builds the
flight (plant, INDI controller, task) for a `FlightConfig`; the plant is then replaced by a
`QuadrotorPlant` built with the same parameters, sensing, rotor limits, LOE, fault start and
rotor-speed telemetry as `build_flight`'s (read from the plant it built, so the two cannot
drift apart) plus `vibration=` (a `BladeImbalance` on the damaged rotor) and `gyro_filter=`;
`fly_built` flies it.  Choices, stated once:

- The imbalance scale multiplies the plant's documented default imbalance mass m_u (20 mg at
  r_u = 35 mm, `BladeImbalance`); scale 0 is no imbalance at all (``vibration=None``).
- Every flight of the study, scale 0 included, steps the physics at `PHYSICS_RATE_HZ` = 4 kHz
  (`PHYSICS_RATE_WITH_VIBRATION_HZ`), so that "with" and "without vibration" differ by the
  imbalance force only, not by the integration step (the plain sweep's 250 Hz step differs
  from 4 kHz by ~0.2 mm over 3 s; a test checks that at 250 Hz with no imbalance and no filter
  a study flight is bit-identical to the quadrotor study's own).
- The imbalance turns on with the LOE (the plant starts both at `fault_start_s`, here 0: the
  blade is cut before take-off, as in the paper's flights).
- Trajectories: "hover"; "lemniscate_flight", the paper's real flights (Section IV:
  lemniscate of Gerono of amplitude 2 m at 2.5 m/s, read as the peak speed like the quadrotor
  study's lemniscate); and the simulation study's "lemniscate" (5 m at 5 m/s) and "spiral".
- The table's median AC1 per rotor is the median, over the runs that kept control, of each
  run's median AC1 (as the LOE sweep's table); ``loc_pct`` is over the runs that did not
  diverge.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from mjcsd import cli, render
from mjcsd.episode import DIVERGED, EpisodeRecord
from mjcsd.plots import vibration as vibration_plots
from mjcsd.report import finite_median, format_number, markdown_table
from mjcsd.studies.quadrotor import (AC1_WINDOW, DAMAGED_ROTOR, DETREND_WINDOW, LOSS_OF_CONTROL,
                                     ROTOR_INDICATOR, TRACKED, Flight, FlightConfig, QuadrotorTask,
                                     build_flight, flight_summary, fly_built,
                                     render_flights)
from mjcsd.sweep import RunSpec, grid, raise_for_errors, run_sweep
from mjcsd.systems.quadrotor import (CHASE_CAMERA, PHYSICS_RATE_WITH_VIBRATION_HZ, WIDE_CAMERA,
                                     BladeImbalance, GyroFilter, QuadrotorPlant)
from mjcsd.systems.quadrotor_parameters import CONTROL_RATE_HZ, QuadrotorParameters
from mjcsd.trajectories import LemniscateOfGerono

# Section IV: the LOE of the real flights' aft-left rotor (14.5 % in the text's later lines;
# 14.6 % in its first statement and figure), and their lemniscate of Gerono, 2 m at 2.5 m/s.
FLIGHT_LOSS_OF_EFFECTIVENESS = (0.0, 0.146, 0.215)
FLIGHT_LEMNISCATE_AMPLITUDE_M = 2.0
FLIGHT_LEMNISCATE_SPEED_M_S = 2.5

IMBALANCE_SCALES = (0.0, 0.5, 1.0, 2.0)  # x the plant's default m_u (BladeImbalance)
STUDY_TRAJECTORIES = ("hover", "lemniscate_flight", "lemniscate", "spiral")
DEFAULT_TRAJECTORIES = ("hover", "lemniscate_flight")
GYRO_FILTER_MODES = {"off": (False,), "on": (True,), "both": (False, True)}
PHYSICS_RATE_HZ = PHYSICS_RATE_WITH_VIBRATION_HZ  # every study flight, see the module docstring
DEFAULT_DURATION_S = 20.0  # the quadrotor study's flight length
# 48 conditions (3 LOE x 4 scales x 2 trajectories x 2 filter settings) of 20 s flights at
# ~1.5-2.5 s each (4 kHz physics): 3 seeds take ~3-4 minutes on 2 free cores (see README).
DEFAULT_SEEDS = 3
# Body-rate power above this frequency [Hz] is where the aliased rotor line lands (176 Hz at
# hover shows at 250 - 176 = 74 Hz); the closed loop itself has little there.
VIBRATION_BAND_HZ = 50.0


def diagonal_rotor(rotor: int) -> int:
    """The rotor diagonally opposite `rotor` (same spin direction): 1 <-> 4, 2 <-> 3."""
    if rotor not in (1, 2, 3, 4):
        raise ValueError(f"rotor must be 1, 2, 3 or 4, got {rotor!r}")
    return 5 - rotor


def aliased_frequency(frequency_hz: float, sample_rate_hz: float) -> float:
    """Where a line at `frequency_hz` appears when sampled at `sample_rate_hz`: |f - k f_s|, in [0, f_s / 2]."""
    return abs(frequency_hz - sample_rate_hz * round(frequency_hz / sample_rate_hz))


@dataclasses.dataclass(frozen=True)
class VibrationCondition:
    """The conditions of one flight of the vibration study (everything but the seed).

    `loss_of_effectiveness` is 1 - lambda of `damaged_rotor`, in [0, 1); `imbalance_scale`
    (>= 0) multiplies the default blade imbalance mass m_u of `BladeImbalance` on the same
    rotor (0: none); `gyro_filter` turns on the plant's `GyroFilter` with cut-off
    `gyro_cutoff_hz` [Hz]; `esc_telemetry` False measures rotor speeds exactly.
    """

    trajectory: str = "hover"
    loss_of_effectiveness: float = 0.0
    imbalance_scale: float = 1.0
    gyro_filter: bool = False
    damaged_rotor: int = DAMAGED_ROTOR
    duration_s: float = DEFAULT_DURATION_S
    gyro_cutoff_hz: float = GyroFilter().cutoff_hz
    physics_rate_hz: float = PHYSICS_RATE_HZ
    esc_telemetry: bool = True

    def __post_init__(self) -> None:
        if self.trajectory not in STUDY_TRAJECTORIES:
            raise ValueError(f"unknown trajectory {self.trajectory!r}; choose one of {STUDY_TRAJECTORIES}")
        if not (math.isfinite(self.imbalance_scale) and self.imbalance_scale >= 0):
            raise ValueError(f"imbalance_scale must be a non-negative number, got {self.imbalance_scale!r}")
        self.flight_config()  # validates LOE, rotor and duration
        self.gyro_filter_setting()
        if self.gyro_filter:
            GyroFilter(self.gyro_cutoff_hz).coefficients(self.physics_rate_hz)  # cut-off below Nyquist

    def flight_config(self) -> FlightConfig:
        """The quadrotor study's `FlightConfig` of this flight (its task is replaced for
        "lemniscate_flight", see `build_vibration_flight`)."""
        trajectory = "lemniscate" if self.trajectory == "lemniscate_flight" else self.trajectory
        return FlightConfig(trajectory=trajectory, loss_of_effectiveness=self.loss_of_effectiveness,
                            damaged_rotor=self.damaged_rotor, duration_s=self.duration_s,
                            esc_telemetry=self.esc_telemetry)

    def blade_imbalance(self) -> BladeImbalance | None:
        """The damaged rotor's `BladeImbalance` (default m_u x scale, default r_u), None at scale 0."""
        if self.imbalance_scale == 0:
            return None
        default = BladeImbalance()
        return BladeImbalance(rotor=self.damaged_rotor, imbalance_mass_kg=default.imbalance_mass_kg * self.imbalance_scale,
                              imbalance_radius_m=default.imbalance_radius_m)

    def gyro_filter_setting(self) -> GyroFilter | None:
        return GyroFilter(cutoff_hz=self.gyro_cutoff_hz) if self.gyro_filter else None

    def describe(self) -> dict[str, Any]:
        """Flat, JSON-ready vibration conditions (added to every flight's summary)."""
        imbalance = self.blade_imbalance()
        lam = 1.0 - self.loss_of_effectiveness
        # The damaged rotor's hover speed rises to carry its share: omega ~ omega_hover / sqrt(lambda).
        hover_speed = QuadrotorParameters().hover_rotor_speed() / math.sqrt(lam)
        frequency = hover_speed / (2.0 * math.pi)
        aliased = aliased_frequency(frequency, CONTROL_RATE_HZ)
        return {
            "study_trajectory": self.trajectory,
            "imbalance_scale": self.imbalance_scale,
            "vibration": imbalance is not None,
            "imbalance_mass_kg": imbalance.imbalance_mass_kg if imbalance else 0.0,
            "imbalance_radius_m": BladeImbalance().imbalance_radius_m,
            "imbalance_kg_m": imbalance.imbalance if imbalance else 0.0,
            "imbalance_force_at_hover_n": imbalance.force_amplitude(hover_speed) if imbalance else 0.0,
            "rotor_frequency_at_hover_hz": frequency,
            "aliased_frequency_at_hover_hz": aliased,
            "aliased_line_ac1_at_hover": math.cos(2.0 * math.pi * aliased / CONTROL_RATE_HZ),
            "gyro_filter": self.gyro_filter,
            "gyro_cutoff_hz": self.gyro_cutoff_hz if self.gyro_filter else None,
            "physics_rate_hz": self.physics_rate_hz,
        }


def build_vibration_flight(condition: VibrationCondition) -> Flight:
    """`build_flight` for the condition's `FlightConfig`, with its plant rebuilt identically plus
    the blade imbalance and the gyro filter (and, for "lemniscate_flight", the Section IV task)."""
    flight = build_flight(condition.flight_config())
    plant = flight.plant
    flight.plant = QuadrotorPlant(
        plant.parameters,
        sensing=plant.sensing,
        rotor_limits=plant.rotor_limits,
        loss_of_effectiveness=tuple(plant.loss_of_effectiveness),
        fault_start_s=plant.fault_start_s,
        rotor_speed_noise=plant.rotor_speed_noise,
        vibration=condition.blade_imbalance(),
        gyro_filter=condition.gyro_filter_setting(),
        physics_rate_hz=condition.physics_rate_hz,
    )
    if flight.plant.control_dt != plant.control_dt:
        raise RuntimeError("the rebuilt plant's control period differs from build_flight's")
    if condition.trajectory == "lemniscate_flight":
        flight.task = QuadrotorTask(LemniscateOfGerono(
            amplitude_m=FLIGHT_LEMNISCATE_AMPLITUDE_M, speed_m_s=FLIGHT_LEMNISCATE_SPEED_M_S,
            speed_reading=flight.config.speed_reading))
    return flight


def fly_vibration(condition: VibrationCondition, seed: int) -> tuple[EpisodeRecord, Flight]:
    """Fly one flight of the study; its record's metadata carries the vibration conditions."""
    flight = build_vibration_flight(condition)
    record = fly_built(flight, seed)
    record.metadata.update(condition.describe())
    if condition.trajectory == "lemniscate_flight":
        record.metadata["trajectory"] = condition.trajectory
        record.metadata["reference"] = flight.task.trajectory.describe()
    return record, flight


def band_rms(signal: np.ndarray, sample_rate_hz: float, low_hz: float) -> float:
    """RMS [signal units] of the part of `signal` (samples, channels) above `low_hz`, summed over
    channels: by Parseval, from the one-sided periodogram of the mean-removed signal."""
    values = np.asarray(signal, dtype=float)
    values = values.reshape(len(values), -1)
    n = len(values)
    if n < 4 or not np.all(np.isfinite(values)):
        return math.nan
    spectrum = np.fft.rfft(values - values.mean(axis=0), axis=0)
    frequencies = np.fft.rfftfreq(n, d=1.0 / sample_rate_hz)
    weights = np.full(len(frequencies), 2.0)
    weights[0] = 1.0
    if n % 2 == 0:
        weights[-1] = 1.0  # the Nyquist bin appears once
    band = frequencies > low_hz
    power = np.sum(weights[band, None] * np.abs(spectrum[band]) ** 2) / n**2
    return float(math.sqrt(power))


def vibration_summary(record: EpisodeRecord) -> dict[str, Any]:
    """`flight_summary` plus the spread of each rotor's measured speed (``rotor_speed_std_rotorN``
    [rad/s]), its RMS above `VIBRATION_BAND_HZ` (``rotor_speed_rms_above_band_rotorN`` [rad/s]) and
    the true body rates' RMS there (``body_rate_rms_above_band`` [rad/s]): sampled at the control
    rate, that band is where the rotor line has aliased."""
    summary = flight_summary(record)
    summary.pop("reference", None)
    speeds = record.monitored
    for j in range(speeds.shape[1]):
        column = speeds[:, j]
        column = column[np.isfinite(column)]
        summary[f"rotor_speed_std_rotor{j + 1}"] = float(np.std(column)) if len(column) > 1 else math.nan
    for j in range(speeds.shape[1]):
        finite = speeds[np.all(np.isfinite(speeds), axis=1)]
        summary[f"rotor_speed_rms_above_band_rotor{j + 1}"] = band_rms(finite[:, j], CONTROL_RATE_HZ, VIBRATION_BAND_HZ)
    summary["body_rate_rms_above_band"] = band_rms(record.log["body_rates"], CONTROL_RATE_HZ, VIBRATION_BAND_HZ)
    summary["vibration_band_hz"] = VIBRATION_BAND_HZ
    return summary


def run_vibration_spec(spec: RunSpec) -> dict[str, Any]:
    """Fly one sweep run (module level, so process pools and Dask can pickle it)."""
    condition = VibrationCondition(**spec.params["vibration_flight"])
    record, _ = fly_vibration(condition, spec.seed)
    return vibration_summary(record)


def condition_name(condition: VibrationCondition) -> str:
    return (f"{condition.trajectory}_loe{100 * condition.loss_of_effectiveness:g}"
            f"_imbalance{condition.imbalance_scale:g}_filter{'on' if condition.gyro_filter else 'off'}")


def vibration_specs(trajectories: Sequence[str], losses: Sequence[float], scales: Sequence[float],
                    gyro_filters: Sequence[bool], seeds: Sequence[int], *,
                    base: VibrationCondition = VibrationCondition()) -> list[RunSpec]:
    """One `RunSpec` per trajectory x gyro filter x LOE x imbalance scale x seed, condition-major.

    `base` gives the other settings (rotor, duration, cut-off, physics rate, telemetry); every
    field sits in the spec's parameters (``vibration_flight``), so a store never mixes settings.
    """
    conditions = []
    for trajectory in trajectories:
        for filtered in gyro_filters:
            for loss in losses:
                for scale in scales:
                    condition = dataclasses.replace(base, trajectory=trajectory, loss_of_effectiveness=float(loss),
                                                    imbalance_scale=float(scale), gyro_filter=bool(filtered))
                    conditions.append((condition_name(condition), {"vibration_flight": dataclasses.asdict(condition)}))
    return grid(conditions, list(seeds))


CONDITION_KEYS = ("study_trajectory", "gyro_filter", "loe_pct", "imbalance_scale")


def vibration_table(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per condition: counts, loss of control, median AC1 per rotor, tracking, yaw rate,
    rotor-speed spread and aliased body-rate RMS (medians over the runs that kept control, yaw
    rate over those that did not diverge); runs whose code raised are counted in ``n_errors``."""
    rows = []
    errors = runs[runs["outcome"] == "error"]
    runs = runs[runs["outcome"] != "error"]
    for values, group in runs.groupby(list(CONDITION_KEYS), sort=False):
        row: dict[str, Any] = dict(zip(CONDITION_KEYS, values))
        row["trajectory"] = row.pop("study_trajectory")
        rotor = int(group["rotor"].iloc[0])
        diverged = group["outcome"] == DIVERGED
        lost = group["outcome"] == LOSS_OF_CONTROL
        tracked = group["outcome"] == TRACKED
        completed = int((~diverged).sum())
        row.update({
            "n_runs": len(group),
            "n_diverged": int(diverged.sum()),
            "n_loc": int(lost.sum()),
            "loc_pct": 100.0 * lost.sum() / completed if completed else math.nan,
            "median_ac1_damaged": finite_median(group.loc[tracked, f"median_ac1_rotor{rotor}"]),
        })
        per_run = group.loc[tracked, f"median_ac1_rotor{rotor}"].to_numpy(float)
        per_run = per_run[np.isfinite(per_run)]
        row["min_ac1_damaged"] = float(per_run.min()) if len(per_run) else math.nan
        row["max_ac1_damaged"] = float(per_run.max()) if len(per_run) else math.nan
        for j in (1, 2, 3, 4):
            row[f"median_ac1_rotor{j}"] = finite_median(group.loc[tracked, f"median_ac1_rotor{j}"])
        row["median_rms_position_error_m"] = finite_median(group.loc[tracked, "rms_position_error_m"])
        row["median_max_yaw_rate_rad_s"] = finite_median(group.loc[~diverged, "max_yaw_rate_rad_s"])
        row["median_rotor_speed_std_damaged"] = finite_median(group.loc[tracked, f"rotor_speed_std_rotor{rotor}"])
        row["median_rotor_speed_rms_above_band_damaged"] = finite_median(
            group.loc[tracked, f"rotor_speed_rms_above_band_rotor{rotor}"])
        row["median_body_rate_rms_above_band"] = finite_median(group.loc[tracked, "body_rate_rms_above_band"])
        row["mean_loc_time_s"] = float(group.loc[lost, "loc_time_s"].mean()) if lost.any() else math.nan
        matching = errors
        for key, value in zip(CONDITION_KEYS, values):
            if key in matching:
                matching = matching[matching[key] == value]
        row["n_errors"] = len(matching)
        for name in ("rotor", "imbalance_kg_m", "imbalance_force_at_hover_n", "aliased_frequency_at_hover_hz",
                     "aliased_line_ac1_at_hover", "gyro_cutoff_hz", "physics_rate_hz", "duration_s"):
            row[name] = group[name].iloc[0]
        rows.append(row)
    lead = ["trajectory", "gyro_filter", "loe_pct", "imbalance_scale", "n_runs", "n_diverged", "loc_pct",
            "median_ac1_damaged"]
    table = pd.DataFrame(rows)
    return table[lead + [c for c in table.columns if c not in lead]]


def _baseline(rows: pd.DataFrame) -> pd.Series | None:
    zero = rows[rows["imbalance_scale"] == 0]
    return None if zero.empty else zero.iloc[0]


def vibration_report(table: pd.DataFrame) -> str:
    """A Markdown summary: per trajectory and filter setting, how vibration moves the damaged
    rotor's median AC1 and the loss-of-control rate at the same LOE; then the full table."""
    if table.empty:
        return "# Blade-vibration study\n\nNo runs.\n"
    rotor = int(table["rotor"].iloc[0])
    healthy = diagonal_rotor(rotor)
    first = table.iloc[0]
    lines = ["# Blade-vibration study", "",
             (f"Damaged rotor {rotor} (LOE and blade imbalance); healthy reference rotor {healthy} (diagonally "
             f"opposite).  Imbalance scale 1 = m_u r_u {BladeImbalance().imbalance:.2g} kg m (the plant's default: "
             f"20 mg at 35 mm).  Physics at {first['physics_rate_hz']:g} Hz for every flight, control and AC1 at "
             f"{CONTROL_RATE_HZ:g} Hz (D = {DETREND_WINDOW}, W = {AC1_WINDOW}, {ROTOR_INDICATOR.estimator}), "
             f"{first['duration_s']:g} s flights.  Median AC1 is over the runs that kept control; LOC % over "
             "those that did not diverge."), ""]
    answers = ["## Answers", ""]
    deltas: dict[tuple[str, bool], list[float]] = {}
    separations: list[bool] = []
    for (trajectory, filtered), rows in table.groupby(["trajectory", "gyro_filter"], sort=False):
        label = f"**{trajectory}, gyro filter {'on' if filtered else 'off'}**"
        parts = []
        for loe, by_loe in rows.groupby("loe_pct", sort=True):
            base = _baseline(by_loe)
            if base is None:
                parts.append(f"LOE {loe:g} %: no scale-0 baseline flown")
                continue
            shaken = by_loe[by_loe["imbalance_scale"] > 0].sort_values("imbalance_scale")
            changes = []
            for _, row in shaken.iterrows():
                delta = row["median_ac1_damaged"] - base["median_ac1_damaged"]
                deltas.setdefault((trajectory, bool(filtered)), []).append(delta)
                # Per-run ranges apart: every shaken run on one side of every unshaken one.
                separated = (row["max_ac1_damaged"] < base["min_ac1_damaged"]
                             or row["min_ac1_damaged"] > base["max_ac1_damaged"])
                separations.append(bool(separated))
                changes.append(f"x{row['imbalance_scale']:g}: {format_number(row['median_ac1_damaged'])} "
                               f"({'+' if delta >= 0 else ''}{format_number(delta, 2)}), LOC {format_number(row['loc_pct'])} %")
            parts.append(f"LOE {loe:g} %: AC1 {format_number(base['median_ac1_damaged'])} and LOC {format_number(base['loc_pct'])} % "
                         f"without vibration; " + "; ".join(changes))
        answers.append(f"- {label}: " + ". ".join(parts) + ".")
    answers.append("")
    for (trajectory, filtered), values in deltas.items():
        finite = [v for v in values if math.isfinite(v)]
        if not finite:
            continue
        direction = ("lowers" if all(v < 0 for v in finite) else "raises" if all(v > 0 for v in finite)
                     else "both raises and lowers")
        answers.append(f"- {trajectory}, filter {'on' if filtered else 'off'}: vibration {direction} the damaged "
                       f"rotor's median AC1 ({sum(v < 0 for v in finite)} of {len(finite)} conditions lower; change {format_number(min(finite), 2)} .. {format_number(max(finite), 2)} over the "
                       "LOE x imbalance grid).")
    if separations:
        answers.append(f"- In {sum(separations)} of {len(separations)} shaken conditions the per-run median AC1s "
                       "(columns `min_ac1_damaged`, `max_ac1_damaged`) do not overlap those of the same LOE without "
                       "vibration: every shaken run lies on one side of every unshaken one.")
    loc_changes = []
    for (trajectory, filtered, loe), rows in table.groupby(["trajectory", "gyro_filter", "loe_pct"], sort=False):
        base = _baseline(rows)
        if base is not None and (rows["loc_pct"] != base["loc_pct"]).any():
            loc_changes.append(f"{trajectory} filter {'on' if filtered else 'off'} LOE {loe:g} %")
    answers.append("- Loss of control at the same LOE: " + (
        "changed by vibration in " + ", ".join(loc_changes) if loc_changes
        else "unchanged by vibration in every condition flown") + ".")
    aliased = table["aliased_frequency_at_hover_hz"].astype(float)
    line_ac1 = table["aliased_line_ac1_at_hover"].astype(float)
    answers += ["", ("Why vibration moves AC1: the imbalance force turns at the damaged rotor's frequency "
                "(~176 Hz at hover, higher as LOE makes that rotor spin faster), above the 125 Hz Nyquist rate of "
                f"the 250 Hz loop, so the body rates the controller samples carry it aliased to a line at "
                f"{aliased.min():.0f}-{aliased.max():.0f} Hz (column `aliased_frequency_at_hover_hz`).  INDI feeds "
                "the measured rates back into the rotor commands, so the monitored rotor speeds gain that line "
                "(`median_rotor_speed_rms_above_band_damaged`).  A "
                "sinusoid sampled at f_s has lag-1 autocorrelation cos(2 pi f_a / f_s) whatever its amplitude "
                f"(here {line_ac1.min():.2f} to {line_ac1.max():.2f}, `aliased_line_ac1_at_hover`), and the D = 3 "
                "detrend keeps it, so the indicator becomes a variance-weighted blend of the closed loop's AC1 and "
                "a number set by the rotor speed and the loop rate, not by resilience: more imbalance, more weight "
                "on the line.  This is a finding about indicator design (AC1 on point-sampled signals of a "
                "vibrating craft reads the aliasing), not about stability.  A gyro low-pass before the sample "
                "attenuates the line (a 100 Hz second-order Butterworth passes ~31 % at 176 Hz) and so restores "
                f"part of the AC1.  `median_body_rate_rms_above_band` is the true body-rate RMS above "
                f"{VIBRATION_BAND_HZ:g} Hz (where the line lands)."), ""]
    columns = ["trajectory", "gyro_filter", "loe_pct", "imbalance_scale", "n_runs", "n_diverged", "loc_pct",
               "median_ac1_damaged", "min_ac1_damaged", "max_ac1_damaged", f"median_ac1_rotor{healthy}",
               "median_rms_position_error_m",
               "median_max_yaw_rate_rad_s", "median_rotor_speed_std_damaged", "median_rotor_speed_rms_above_band_damaged",
               "median_body_rate_rms_above_band"]
    lines += answers + ["## All conditions", "", markdown_table(table, columns), ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Command line




# At most 100x the default blade imbalance (0.85 N at hover, `BladeImbalance`): 85 N, ~20x the
# craft's weight, far past any prop that still turns.
MAX_IMBALANCE_SCALE = 100.0


def _gyro_cutoff(text: str) -> float:
    """A gyro low-pass cut-off [Hz] below the Nyquist rate of the study's physics rate (where it runs)."""
    value = cli.positive_float(text)
    if value >= PHYSICS_RATE_HZ / 2:
        raise argparse.ArgumentTypeError(f"must be below the Nyquist rate {PHYSICS_RATE_HZ / 2:g} Hz of the "
                                         f"{PHYSICS_RATE_HZ:g} Hz physics, got {text!r}")
    return value




def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Blade-vibration study: the quadrotor with one damaged rotor, flown with and without the "
                    "damaged blade's rotating imbalance, over LOE x imbalance scale x trajectory x gyro filter x "
                    "seeds.  Writes DIR/table.csv, DIR/summary.md, DIR/ac1_vs_imbalance.png and the resumable "
                    "per-run store in DIR.")
    parser.add_argument("--loe", type=cli.comma_list(cli.loss_percent), default=[100 * v for v in FLIGHT_LOSS_OF_EFFECTIVENESS],
                        metavar="PCT", help="LOE of the damaged rotor in percent, comma-separated (default: the paper's "
                        "real flights, " + ",".join(f"{100 * v:g}" for v in FLIGHT_LOSS_OF_EFFECTIVENESS) + ")")
    parser.add_argument("--imbalance-scale", type=cli.comma_list(cli.float_in(0.0, MAX_IMBALANCE_SCALE)),
                        default=list(IMBALANCE_SCALES),
                        metavar="S", help="blade imbalance as multiples of the plant's default m_u r_u = "
                        f"{BladeImbalance().imbalance:.2g} kg m (0: none; default: "
                        + ",".join(f"{v:g}" for v in IMBALANCE_SCALES) + ")")
    parser.add_argument("--trajectories", type=cli.choice_list(STUDY_TRAJECTORIES), default=list(DEFAULT_TRAJECTORIES),
                        metavar="NAMES", help=f"comma-separated of {','.join(STUDY_TRAJECTORIES)} "
                        "(lemniscate_flight: Section IV's 2 m at 2.5 m/s; lemniscate: Section III-B's 5 m at 5 m/s; "
                        f"default: {','.join(DEFAULT_TRAJECTORIES)})")
    parser.add_argument("--gyro-filter", choices=tuple(GYRO_FILTER_MODES), default="both",
                        help="the plant's anti-alias gyro low-pass: off, on, or both (default: both)")
    parser.add_argument("--gyro-cutoff", type=_gyro_cutoff, default=GyroFilter().cutoff_hz, metavar="HZ",
                        help=f"gyro filter cut-off in Hz (default: {GyroFilter().cutoff_hz:g})")
    parser.add_argument("--rotor", type=cli.rotor_number, default=DAMAGED_ROTOR, metavar="I",
                        help=f"damaged rotor 1-4 (default: {DAMAGED_ROTOR}, the paper's aft-left rotor)")
    parser.add_argument("--exact-rotor-speeds", action="store_true",
                        help="measure rotor speeds exactly instead of through the DShot ESC telemetry model")
    cli.add_common_arguments(parser, sweep=True, seeds_default=DEFAULT_SEEDS, duration_default=DEFAULT_DURATION_S,
                             out_default=Path("results") / "quad_vibration",
                             duration_minimum_s=1.0 / CONTROL_RATE_HZ)
    render.add_video_arguments(parser, default_on=False, cameras=(CHASE_CAMERA, WIDE_CAMERA),
                               default_camera=CHASE_CAMERA)
    return parser


def _base_condition(args: argparse.Namespace) -> VibrationCondition:
    return VibrationCondition(damaged_rotor=args.rotor, duration_s=args.duration, gyro_cutoff_hz=args.gyro_cutoff,
                              esc_telemetry=not args.exact_rotor_speeds, gyro_filter=args.gyro_filter != "off")


def _specs(args: argparse.Namespace, seeds: Sequence[int]) -> list[RunSpec]:
    return vibration_specs(args.trajectories, [v / 100.0 for v in args.loe], args.imbalance_scale,
                           GYRO_FILTER_MODES[args.gyro_filter], seeds, base=_base_condition(args))


def run_study(args: argparse.Namespace) -> tuple[dict[str, Path], pd.DataFrame]:
    """Fly the grid the flags ask for into the store `args.out`, write the table, the summary, the
    figure (and videos of the first `--video-seeds` seeds); returns the paths and the table."""
    out = Path(args.out)
    seeds = cli.seeds_from_arguments(args)
    runs = run_sweep(run_vibration_spec, _specs(args, seeds), out, keep_timeseries=False,
                     **{**cli.sweep_options(args), "name": "quad_vibration"})
    raise_for_errors(runs)  # a table over runs that raised would count them as missing
    table = vibration_table(runs)
    paths = {"table": cli.write_csv_atomic(out / "table.csv", table),
             "runs": cli.write_csv_atomic(out / "runs.csv", runs),
             "summary": cli.write_text_atomic(out / "summary.md", vibration_report(table))}
    rotor = args.rotor
    figure = vibration_plots.ac1_against_imbalance_figure(
        table, damaged_rotor=rotor, healthy_rotor=diagonal_rotor(rotor),
        title=f"Median AC1 of the measured rotor speeds against blade imbalance (D = {DETREND_WINDOW}, "
              f"W = {AC1_WINDOW}; {len(seeds)} seed{'s' if len(seeds) > 1 else ''} per point, {args.duration:g} s flights)")
    paths["figure"] = cli.write_figure_atomic(out / "ac1_vs_imbalance.png", figure, dpi=120)
    video_seeds = render.video_seeds(args, seeds)
    if video_seeds:
        paths.update(render_flights(_video_flights(_specs(args, video_seeds)), args))
    return paths, table


def _video_flights(specs):
    for spec in specs:
        condition = VibrationCondition(**spec.params["vibration_flight"])
        record, flight = fly_vibration(condition, spec.seed)
        target = render.video_path(
            f"quad_vibration_{condition.trajectory}",
            {"loe": condition.loss_of_effectiveness, "rotor": condition.damaged_rotor,
             "imbalance": condition.imbalance_scale, "filter": "on" if condition.gyro_filter else "off"}, spec.seed)
        yield f"video {spec.condition} seed {spec.seed}", record, flight.plant.model, target


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    arguments = parser()
    args = cli.parse_arguments(arguments, argv)
    try:
        _specs(args, [0])
    except ValueError as error:
        arguments.error(str(error))
    with cli.sweep_errors(arguments):
        paths, table = run_study(args)
    columns = ["trajectory", "gyro_filter", "loe_pct", "imbalance_scale", "n_runs", "n_diverged", "loc_pct",
               "median_ac1_damaged", f"median_ac1_rotor{diagonal_rotor(args.rotor)}"]
    print(markdown_table(table, columns))
    for name, path in paths.items():
        print(f"{name}: {path}")
    return table
