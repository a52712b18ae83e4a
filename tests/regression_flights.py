"""The short quadrotor flights the regression tests fly, and the numbers a golden file keeps of them.

Shared by tests/test_flight_regression.py (properties by default, the golden file under
``-m slow``), tests/test_flight_kernel.py (the compiled loop against the Python path on the same
flights) and tests/regenerate_golden.py (which rewrites the golden file).  A flight is causal, so
each short flight here is the first part of the 20 s flight it was cut from.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

GOLDEN_FILE = Path(__file__).resolve().parent / "golden" / "flight_regression.json"
REGENERATE_COMMAND = ".venv/bin/python tests/regenerate_golden.py"

# (FlightConfig options, seed, duration [s], the outcome the case is built to show).  Every
# case names its rotor-speed measurement (`esc_telemetry`), so that a change of FlightConfig's
# default cannot move the flights: the golden numbers were recorded with the ESC telemetry model
# on (the default of the time) for all but one.
FLIGHTS = [
    (dict(trajectory="hover", esc_telemetry=True), 0, 2.0, "tracked"),
    (dict(trajectory="lemniscate", loss_of_effectiveness=0.2, esc_telemetry=True), 1, 2.0, "tracked"),
    # Loses control: the limit pins the weak rotor, the craft spins up and tumbles.
    (dict(trajectory="spiral", loss_of_effectiveness=0.9, omega_max=1800.0, esc_telemetry=True), 1, 8.0,
     "loss_of_control"),
    (dict(trajectory="lemniscate", loss_of_effectiveness=0.5, esc_telemetry=False), 0, 2.0, "tracked"),
    (dict(trajectory="spiral", loss_of_effectiveness=0.8, allocation="least-squares", esc_telemetry=True), 0, 2.0,
     "tracked"),
    # The fault strikes mid-flight, at 5 s.
    (dict(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=5.0, esc_telemetry=True), 0, 6.0,
     "tracked"),
]
FLIGHT_IDS = [f"{options['trajectory']}-{seed}-{i}" for i, (options, seed, *_) in enumerate(FLIGHTS)]

# Blade imbalance at 4 kHz physics, with and without the gyro filter (VibrationCondition options,
# seed, duration [s]); both track.
VIBRATION_FLIGHTS = [
    (dict(trajectory="hover", loss_of_effectiveness=0.2, imbalance_scale=1.0, gyro_filter=True, esc_telemetry=True),
     0, 0.4),
    (dict(trajectory="lemniscate", loss_of_effectiveness=0.5, imbalance_scale=2.0, gyro_filter=False,
          esc_telemetry=True), 1, 0.4),
]
VIBRATION_IDS = ["filtered", "unfiltered"]


def fly_flight(options: dict, seed: int, duration: float):
    """The record of one of `FLIGHTS` (`mjcsd.studies.quadrotor.run.fly`, the study's own path)."""
    from mjcsd.studies.quadrotor.run import fly
    from mjcsd.tasks.quadrotor import FlightConfig

    return fly(FlightConfig(duration_s=duration, **options), seed)


def fly_vibration_flight(options: dict, seed: int, duration: float):
    """The record of one of `VIBRATION_FLIGHTS` (`mjcsd.studies.vibration.run.fly_vibration`)."""
    from mjcsd.studies.vibration.config import VibrationCondition
    from mjcsd.studies.vibration.run import fly_vibration

    record, _ = fly_vibration(VibrationCondition(duration_s=duration, **options), seed)
    return record


def numbers(record) -> dict:
    """What the golden file keeps of a flight record: outcome, failure time and a few sums."""
    from mjcsd import indicators

    log = record.log
    ac1 = record.ac1[:, 2]
    return {
        "outcome": record.outcome,
        "failure_time_s": record.failure_time_s,
        "rows": len(record.time),
        "final_position": log["position_ned"][-1].tolist(),
        "final_rotor_commands": log["rotor_commands"][-1].tolist(),
        "sum_rotor_speeds_measured": float(log["rotor_speeds_measured"].sum()),
        "sum_body_rates": float(log["body_rates"].sum()),
        "sum_position_error": float(log["position_error_m"].sum()),
        "median_ac1_rotor3": float(indicators.median_ac1(ac1)) if np.isfinite(ac1).any() else None,
    }


def golden_cases() -> list[dict]:
    """Every flight as the golden file lists it: kind, id, options, seed, duration, no numbers yet."""
    cases = [dict(kind="flight", id=name, options=options, seed=seed, duration_s=duration)
             for name, (options, seed, duration, _) in zip(FLIGHT_IDS, FLIGHTS)]
    cases += [dict(kind="vibration", id=name, options=options, seed=seed, duration_s=duration)
              for name, (options, seed, duration) in zip(VIBRATION_IDS, VIBRATION_FLIGHTS)]
    return cases


def fly_case(case: dict):
    fly = fly_flight if case["kind"] == "flight" else fly_vibration_flight
    return fly(case["options"], case["seed"], case["duration_s"])


def golden_text(cases: list[dict]) -> str:
    """The golden file's text for cases carrying their ``numbers`` (floats written to round-trip)."""
    document = {
        "about": ("Numbers of short quadrotor flights recorded from the code, checked at 1e-9 relative by "
                  "tests/test_flight_regression.py (pytest -m slow). They are not physics: they pin the "
                  "behaviour. A change meant to change behaviour regenerates them with "
                  f"`{REGENERATE_COMMAND}` and says so in its commit."),
        "flights": cases,
    }
    return json.dumps(document, indent=1) + "\n"


def load_golden() -> list[dict]:
    return json.loads(GOLDEN_FILE.read_text())["flights"]
