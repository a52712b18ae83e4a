"""One identification of a craft: identify on named flights, validate on the rest, replay every
flight through each model (`run`, which returns an `IdentificationRun`; no files).  Its report
and files are `mjcsd.identification.report`."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from mjcsd.identification import airframe as af
from mjcsd.identification.replay import ReplayResult, replay
from mjcsd.identification.signals import FlightSignals, in_flight_mask


@dataclasses.dataclass(frozen=True)
class IdentificationRun:
    identification: af.AirframeIdentification
    identified_on: tuple[str, ...]
    held_out: tuple[str, ...]
    per_flight: tuple[dict, ...]  # each flight identified alone (summary numbers)
    validation: tuple[dict, ...]  # af.validate on each held-out flight
    replays: tuple[ReplayResult, ...]
    firmware_estimates: dict  # flight -> (4, 4) last in-flight RLS a, b, w0, tau per rotor
    firmware_effectiveness: dict  # flight -> (3, 8) last in-flight RLS G1 | G2 rows p, q, r
    frame_checks: dict  # flight -> af.frame_check of that flight alone
    references: dict  # airframe name -> QuadrotorParameters
    seconds_per_flight: tuple[float, ...]  # CPU time to identify each flight alone [s]
    sensitivity: tuple[dict, ...] = ()  # the pooled identification again at half and twice the cut-off
    tau_without_delay_s: tuple[float, ...] = ()  # per rotor, the motor fit with the delay held at zero


def _last_in_flight(flight: FlightSignals, values):
    """The firmware's estimate at the flight's last in-flight sample (its RLS has converged by then)."""
    if values is None:
        return None
    flying = np.nonzero(in_flight_mask(flight))[0]
    return values[flying[-1]] if flying.size else None


def run(flights: dict[str, FlightSignals], identify_on, *, mass_kg: float, mass_source: str, models: dict,
        references: dict, cutoff_hz: float = af.DEFAULT_CUTOFF_HZ) -> IdentificationRun:
    """Identify on the flights named in `identify_on`, validate on the others, replay all of them
    through every model in `models` (name -> compiled MuJoCo model).  `references`: airframe name
    -> parameters, for the comparison tables."""
    identify_on = tuple(identify_on)
    unknown = [name for name in identify_on if name not in flights]
    if unknown:
        raise ValueError(f"no flight named {unknown[0]!r}; the flights are {', '.join(flights)}")
    if not identify_on:
        raise ValueError("name at least one flight to identify on")
    held_out = tuple(name for name in flights if name not in identify_on)
    identification = af.identify([flights[n] for n in identify_on], mass_kg, mass_source, cutoff_hz=cutoff_hz)
    per_flight, seconds, frames = [], [], {}
    for name, flight in flights.items():
        start = time.process_time()
        alone = af.identify_thrust(flight, mass_kg, mass_source, cutoff_hz=cutoff_hz)
        motors = af.identify_motors(flight, cutoff_hz=cutoff_hz)
        tilt = af.thrust_axis_tilt_deg(flight, cutoff_hz)
        row = {"flight": name, "sensor_frame": flight.sensor_frame, "thrust_axis_tilt_deg": tilt,
               "k": alone.thrust_coefficient.value, "k_se": alone.thrust_coefficient.standard_error,
               "k_gravity_balance": alone.gravity_balance, "hover_specific_force": alone.hover_specific_force,
               "hover_rotor_speed": math.sqrt(alone.hover_sum_omega2 / 4.0),
               **{f"tau_{m.rotor}_ms": 1e3 * m.tau_s.value for m in motors},
               **{f"tau_{m.rotor}_se_ms": 1e3 * m.tau_s.standard_error for m in motors}}
        if tilt <= af.ALIGNED_SENSOR_TILT_DEG:
            effectiveness = af.identify_effectiveness(flight, cutoff_hz=cutoff_hz)
            frames[name] = af.frame_check(effectiveness)
            g1 = effectiveness.g1
            row.update({"g1_roll": float(np.mean(np.abs(g1[0]))), "g1_pitch": float(np.mean(np.abs(g1[1]))),
                        "g1_yaw": float(np.mean(np.abs(g1[2]))), "g2_yaw": float(np.mean(np.abs(effectiveness.g2[2]))),
                        "layout": " ".join(frames[name]["positions"])})
        seconds.append(time.process_time() - start)
        per_flight.append(row)
    validation = tuple(af.validate(identification, flights[name]) for name in held_out)
    undelayed = af.identify_motors([flights[n] for n in identify_on], cutoff_hz=cutoff_hz, delays=(0.0,))
    sensitivity = []
    for cutoff in (cutoff_hz / 2.0, cutoff_hz, 2.0 * cutoff_hz):
        again = identification if cutoff == cutoff_hz else af.identify(
            [flights[n] for n in identify_on], mass_kg, mass_source, cutoff_hz=cutoff)
        g1, g2 = np.abs(again.effectiveness.g1), np.abs(again.effectiveness.g2)
        sensitivity.append({"cutoff_hz": cutoff, "k": again.thrust.thrust_coefficient.value,
                            "tau_ms": [1e3 * m.tau_s.value for m in again.motors],
                            "g1_rows": g1.mean(axis=1).tolist(), "g2_yaw": float(g2[2].mean())})
    replays = tuple(replay(model, flight, model_name=model_name, cutoff_hz=cutoff_hz)
                    for name, flight in flights.items() for model_name, model in models.items())
    firmware = {name: _last_in_flight(flight, flight.motor_estimates) for name, flight in flights.items()}
    firmware_g = {name: _last_in_flight(flight, flight.effectiveness_estimates) for name, flight in flights.items()}
    return IdentificationRun(identification=identification, identified_on=identify_on, held_out=held_out,
                             per_flight=tuple(per_flight), validation=validation, replays=replays,
                             firmware_estimates={k: v for k, v in firmware.items() if v is not None},
                             firmware_effectiveness={k: v for k, v in firmware_g.items() if v is not None},
                             frame_checks=frames, references=dict(references), seconds_per_flight=tuple(seconds),
                             sensitivity=tuple(sensitivity),
                             tau_without_delay_s=tuple(m.tau_s.value for m in undelayed))
