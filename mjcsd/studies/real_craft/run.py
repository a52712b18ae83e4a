"""Fly one condition of the real-craft study and reduce the flight to its summary.

`fly_condition` builds the damage (`mjcsd.systems.blade_damage.BladeDamage`, from the condition's
LOE), the chain (the real craft's `IndiflightProfile`, or None for the paper's) and flies the
compiled flight loop (`mjcsd.flight.fly_compiled`).  `flight_measures` computes, from the flight's
log, what the table needs: the indicator at both of the paper's settings (250 Hz / D 3 / W 24 and
500 Hz / D 6 / W 48) wherever the chain's signal allows it, rotor saturation, the largest climb
above the reference (flyaways) and the rotor-speed power where the damaged rotor's lines land.
`run_spec` is the picklable sweep entry; it imports neither matplotlib nor the report.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from mjcsd import indicators
from mjcsd.episode import EpisodeRecord
from mjcsd.studies.quadrotor.config import LOSS_OF_CONTROL
from mjcsd.studies.quadrotor.run import flight_summary
from mjcsd.studies.real_craft.config import (FLYAWAY_CLIMB_M, INDICATOR_250HZ, INDICATOR_500HZ, PAPER_CHAIN,
                                             RealCraftCondition, condition_from_spec)
from mjcsd.studies.vibration.config import VIBRATION_BAND_HZ, aliased_frequency
from mjcsd.studies.vibration.run import band_rms
from mjcsd.sweep import RunResult, RunSpec
from mjcsd.systems.quadrotor import PHYSICS_RATE_WITH_VIBRATION_HZ as PAPER_CHAIN_PHYSICS_RATE_HZ

if TYPE_CHECKING:
    import pandas as pd

# Which damage terms each variant switches on (keyword arguments of `BladeDamage`).  The 2P/3P
# lines scale the 1P terms they ride on, so they cannot fly alone: "harmonics" is the
# aerodynamic 1P terms with their 2P/3P lines, to be read against "aero".
_TERMS = {
    "mass": {"mass": True, "aerodynamic": False, "ripple": False},
    "aero": {"mass": False, "aerodynamic": True, "ripple": False},
    "harmonics": {"mass": False, "aerodynamic": True, "ripple": False},
    "ripple": {"mass": False, "aerodynamic": False, "ripple": True},
    "all": {"mass": True, "aerodynamic": True, "ripple": True},
}
_WITH_HARMONICS = ("harmonics", "all")


def blade_damage(condition: RealCraftCondition):
    """The condition's cut blade with the variant's terms switched on, or None ("none")."""
    if condition.damage == "none":
        return None
    from mjcsd.systems.blade_damage import BladeDamage

    harmonics = condition.harmonic_fractions if condition.damage in _WITH_HARMONICS else (0.0, 0.0)
    return BladeDamage.from_loss_of_effectiveness(condition.loss_of_effectiveness, rotor=condition.damaged_rotor,
                                                  harmonics=tuple(harmonics), **_TERMS[condition.damage])


def signal_chain(condition: RealCraftCondition):
    """The real craft's chain profile, or None for the paper's chain."""
    if condition.chain == PAPER_CHAIN:
        return None
    from mjcsd.systems.indiflight import IndiflightProfile, SoftMount

    options = dict(condition.chain_options)
    if options.get("soft_mount") is not None:
        options["soft_mount"] = SoftMount(*options["soft_mount"])
    if "estimator" in options:  # by name (`ESTIMATORS`: plain data in the run's parameters)
        options["estimator"] = estimator_config(options["estimator"])
    if "accelerometer_range_g" in options:  # the chip's full scale, the rest of it as published
        from mjcsd.systems.indiflight import Accelerometer

        options["accelerometer"] = Accelerometer(range_g=float(options.pop("accelerometer_range_g")))
    return IndiflightProfile(resampling=condition.resampling, **options)


ESTIMATORS = ("mocap", "ekf", "ekf-2024")


def estimator_config(name: str):
    """The estimator named `name`: "mocap" (noisy point samples, the default), "ekf" (the firmware's
    Kalman filter with its default measurement variance, which the real logs support) or "ekf-2024"
    (its variances in TU Delft's September 2024 CLI diff); `mjcsd.systems.indiflight.EstimatorConfig`."""
    from mjcsd.systems.indiflight import CINERAT_2024_ESTIMATOR, EstimatorConfig

    configs = {"mocap": EstimatorConfig(), "ekf": EstimatorConfig(kind="ekf"), "ekf-2024": CINERAT_2024_ESTIMATOR}
    if name not in configs:
        raise ValueError(f"unknown estimator {name!r}; choose one of {', '.join(ESTIMATORS)}")
    return configs[name]


def fly_condition(condition: RealCraftCondition, seed: int) -> EpisodeRecord:
    """Fly one flight; the record's metadata carries the condition (`RealCraftCondition.describe`)."""
    from mjcsd.flight import fly_compiled

    # Every paper-chain flight steps its physics at 4 kHz, damaged or not, so that the variants
    # differ by their loads alone, not by the integration step (as in the vibration study); the
    # real chain's physics runs at its gyro rate (8 kHz) whatever the damage.
    physics = PAPER_CHAIN_PHYSICS_RATE_HZ if condition.chain == PAPER_CHAIN else None
    record = fly_compiled(condition.flight_config(), seed, chain=signal_chain(condition),
                          damage=blade_damage(condition), trajectory=condition.trajectory(),
                          physics_rate_hz=physics, parameters=condition.parameters())
    record.metadata.update(condition.describe())
    return record


def _rate(record: EpisodeRecord, key: str, default: float) -> float:
    return float(record.metadata.get(key) or default)


def _median_ac1(signal: np.ndarray, detrend: int, window: int) -> list[float]:
    """Median AC1 per column over the flight (NaN where the flight is shorter than one window)."""
    signal = np.asarray(signal, dtype=float).reshape(len(signal), -1)
    if len(signal) < detrend - 1 + window:
        return [math.nan] * signal.shape[1]
    ac1 = indicators.resilience_indicator(signal, detrend, window)
    return [float(indicators.median_ac1(column)) if np.isfinite(column).any() else math.nan for column in ac1.T]


def indicator_signals(record: EpisodeRecord, condition: RealCraftCondition) -> dict[float, np.ndarray]:
    """The measured rotor speeds at each rate the paper's indicators use, where the chain has them.

    The paper's chain samples at 250 Hz: its monitored signal is the 250 Hz signal, and it has
    no 500 Hz one.  The real chain's monitored signal is its 1 kHz log resampled to 500 Hz; its
    250 Hz signal is the same log resampled to 250 Hz by the same method.
    """
    if condition.chain == PAPER_CHAIN:
        return {INDICATOR_250HZ[0]: record.monitored}
    from mjcsd.systems.sensing import resample_log

    log_rate = _rate(record, "log_rate_hz", 1000.0)
    measured = record.log["rotor_speeds_measured"]
    return {INDICATOR_500HZ[0]: record.monitored,
            INDICATOR_250HZ[0]: resample_log(measured, log_rate, INDICATOR_250HZ[0], condition.resampling)}


def other_blackbox_signal(record: EpisodeRecord, condition: RealCraftCondition) -> tuple[str, np.ndarray]:
    """The real chain's other logged rotor speed at 500 Hz: the blackbox has both ``omega`` (the
    INDI-filtered telemetry) and ``omegaUnfiltered`` (the raw telemetry), and the paper does not
    say which its AC1 used; the record monitors the profile's `logged_rotor_speed`."""
    import dataclasses

    from mjcsd.systems.sensing import log_rotor_speeds, resample_log

    profile = signal_chain(condition)
    other = "omega_unfiltered" if profile.logged_rotor_speed == "omega" else "omega"
    rows = np.hstack([record.log["rotor_speeds_telemetry"], record.log["rotor_speeds_indi_filtered"]])
    logged = log_rotor_speeds(rows, dataclasses.replace(profile, logged_rotor_speed=other))
    return other, resample_log(logged, _rate(record, "log_rate_hz", 1000.0), INDICATOR_500HZ[0], condition.resampling)


def flight_measures(record: EpisodeRecord, condition: RealCraftCondition) -> dict[str, Any]:
    """The study's per-flight numbers (module docstring); keys are documented in `analysis`."""
    out: dict[str, Any] = {}
    signals = indicator_signals(record, condition)
    for rate, detrend, window in (INDICATOR_250HZ, INDICATOR_500HZ):
        values = (_median_ac1(signals[rate], detrend, window) if rate in signals else [math.nan] * 4)
        for j, value in enumerate(values, start=1):
            out[f"ac1_{rate:g}hz_rotor{j}"] = value
        out[f"ac1_{rate:g}hz_max_rotor"] = max(values) if all(math.isfinite(v) for v in values) else math.nan
    # The same indicator on the blackbox's other rotor-speed field (real chain only): columns
    # ``ac1_500hz_omega_rotorN`` and ``ac1_500hz_omega_unfiltered_rotorN`` name the field.
    if condition.chain != PAPER_CHAIN:
        other, signal = other_blackbox_signal(record, condition)
        out["logged_rotor_speed"], out["other_rotor_speed"] = signal_chain(condition).logged_rotor_speed, other
        fields = {other: signal, out["logged_rotor_speed"]: signals[INDICATOR_500HZ[0]]}
        for field, values in fields.items():
            for j, value in enumerate(_median_ac1(values, *INDICATOR_500HZ[1:]), start=1):
                out[f"ac1_500hz_{field}_rotor{j}"] = value
    commands = record.log.get("rotor_commands")
    parameters = condition.parameters()
    limits = condition.flight_config().rotor_limits(parameters)  # the airframe's own, or the chosen ones
    omega_max = float(record.metadata.get("omega_max") or limits.omega_max)
    omega_min = limits.omega_min
    if commands is not None and len(commands):
        rotor = condition.damaged_rotor - 1
        high, low = commands >= omega_max * (1 - 1e-12), commands <= omega_min * (1 + 1e-12)
        out["any_rotor_saturated_pct"] = 100.0 * float(np.mean(np.any(high | low, axis=1)))
        out["damaged_rotor_saturated_pct"] = 100.0 * float(np.mean(high[:, rotor] | low[:, rotor]))
    else:
        out["any_rotor_saturated_pct"] = out["damaged_rotor_saturated_pct"] = math.nan
    position, reference = record.log.get("position_ned"), record.log.get("reference_position_ned")
    if position is not None and len(position):
        climb = float(np.max(reference[:, 2] - position[:, 2]))  # NED: above the reference is -z
        out["max_climb_above_reference_m"] = climb
        out["flyaway"] = bool(climb > FLYAWAY_CLIMB_M)
    else:
        out["max_climb_above_reference_m"], out["flyaway"] = math.nan, False
    # Where the damaged rotor's lines land: its median true speed over the flight (the trim with a
    # weak rotor is not simply omega_hover / sqrt(lambda): yaw balance moves it too).
    speeds = record.log.get("rotor_speeds")
    finite = speeds[np.all(np.isfinite(speeds), axis=1), condition.damaged_rotor - 1] if speeds is not None else []
    hover_speed = (float(np.median(finite)) if len(finite)
                   else parameters.hover_rotor_speed() / math.sqrt(1.0 - condition.loss_of_effectiveness))
    frequency = hover_speed / (2.0 * math.pi)
    out["damaged_rotor_frequency_hz"] = frequency
    # The paper's reading of the LOE (Section IV): from the change of the damaged rotor's hover speed,
    # 1 - (omega_healthy / omega_damaged)^2, omega_healthy the airframe's healthy hover speed.  Yaw
    # balance keeps the damaged rotor below omega_healthy / sqrt(lambda), so the reading is low.
    out["median_rotor_speed_rad_s"] = (float(np.median(speeds[np.all(np.isfinite(speeds), axis=1)]))
                                       if speeds is not None and len(finite) else math.nan)
    if len(finite):
        out["damaged_rotor_median_speed_rad_s"] = hover_speed
        out["loe_from_hover_speed_pct"] = 100.0 * (1.0 - (parameters.hover_rotor_speed() / hover_speed) ** 2)
    else:
        out["damaged_rotor_median_speed_rad_s"] = out["loe_from_hover_speed_pct"] = math.nan
    for rate in (INDICATOR_250HZ[0], INDICATOR_500HZ[0]):
        out[f"aliased_1p_at_{rate:g}hz"] = aliased_frequency(frequency, rate)
        signal = signals.get(rate)
        finite = None if signal is None else signal[np.all(np.isfinite(signal), axis=1)]
        out[f"rms_above_band_{rate:g}hz_damaged"] = (
            band_rms(finite[:, condition.damaged_rotor - 1], rate, VIBRATION_BAND_HZ) if finite is not None else math.nan)
    out.update(accelerometer_measures(record, condition))
    out["loc"] = record.outcome == LOSS_OF_CONTROL
    return out


def accelerometer_measures(record: EpisodeRecord, condition: RealCraftCondition) -> dict[str, Any]:
    """The real chain's accelerometer over the flight (NaN on the paper's chain, which has none):
    ``acc_clip_pct``, the share of logged readings (1 kHz point samples of the 8 kHz reading) with
    an axis at the 16-bit limit; ``acc_z_mean_m_s2``, the mean z reading (``accADCafterRpm``, FLU, in
    m/s^2); ``acc_z_bias_m_s2``, that mean minus the mean true specific force at the IMU (what the
    chain adds: clipping's rectification, quantisation, noise)."""
    names = ("acc_clip_pct", "acc_z_mean_m_s2", "acc_z_bias_m_s2")
    acc, true = record.log.get("acc_unfiltered"), record.log.get("specific_force")
    if condition.chain == PAPER_CHAIN or acc is None or not len(acc):
        return dict.fromkeys(names, math.nan)
    from mjcsd.systems.accelerometer import STANDARD_GRAVITY
    from mjcsd.systems.indiflight import Accelerometer

    chip = signal_chain(condition).accelerometer
    assert isinstance(chip, Accelerometer)
    clipped = (acc >= chip.max_count) | (acc <= chip.min_count)
    after = record.log["acc_after_rpm"][:, 2] * (STANDARD_GRAVITY / chip.counts_per_g)
    return {"acc_clip_pct": 100.0 * float(np.mean(np.any(clipped, axis=1))),
            "acc_z_mean_m_s2": float(np.mean(after)),
            "acc_z_bias_m_s2": float(np.mean(after) - np.mean(true[:, 2]))}


def flight_timeseries(record: EpisodeRecord, condition: RealCraftCondition) -> pd.DataFrame:
    """The damaged rotor's measured speed at the log rate and at each indicator rate (for spectra)."""
    rotor = condition.damaged_rotor - 1
    columns: dict[str, np.ndarray] = {}
    for rate, signal in indicator_signals(record, condition).items():
        columns[f"measured_{rate:g}hz"] = np.asarray(signal, dtype=float)[:, rotor]
    if condition.chain != PAPER_CHAIN:
        columns[f"measured_{_rate(record, 'log_rate_hz', 1000.0):g}hz"] = record.log["rotor_speeds_measured"][:, rotor]
    length = max((len(v) for v in columns.values()), default=0)
    import pandas as pd  # here: a worker that keeps no time series never needs it

    # Columns of different rates share one frame: shorter ones are padded with NaN at the end.
    return pd.DataFrame({name: np.concatenate([values, np.full(length - len(values), np.nan)])
                         for name, values in columns.items()})


def flown_summary(condition: RealCraftCondition, seed: int) -> tuple[EpisodeRecord, dict[str, Any]]:
    """One flight of `condition` and its summary: the quadrotor study's `flight_summary` (less the
    reference) with this study's `flight_measures`."""
    record = fly_condition(condition, seed)
    summary = flight_summary(record)
    summary.pop("reference", None)
    summary.update(flight_measures(record, condition))
    return record, summary


def run_spec(spec: RunSpec) -> RunResult:
    """Fly one sweep run (module level, so process pools and Dask can pickle it)."""
    condition = condition_from_spec(spec)
    record, summary = flown_summary(condition, spec.seed)
    return RunResult(summary=summary, timeseries=flight_timeseries(record, condition))
