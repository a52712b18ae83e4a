"""The early-warning study's runs: what one quadrotor flight or cart-pole episode of the study is
(fault, task, in-loop monitor, safe mode), the study's stated defaults, and the codec between a
run and the sweep's `RunSpec` (`mjcsd.sweep.spec_params` / `from_spec_params`).

MuJoCo-free, and free of pandas and matplotlib (a sweep worker imports this).

The choices, with their reasons (docs/early-warning.md says the same at more length):

- **Airframe limit.** With the project's default top rotor speed (2200 rad/s) no flight loses
  control even at 90 % LOE: INDI re-allocates around a weak rotor as long as it does not
  saturate.  A warning study needs losses, so its default airframe is the regime in which the
  paper's loss-of-control statements hold (hover keeps control, the lemniscate loses it at high
  LOE): `DEFAULT_OMEGA_MAX` = 1950 rad/s with the lemniscate's "5 m/s" read as the mean path
  speed (README, "Quadrotor under INDI with loss of effectiveness").  Both are flags and every
  run records them.
- **Rotor speeds measured exactly** (`exact_rotor_speeds`), as the paper's simulation does
  (Section III-B-2 puts noise on attitude, velocity and rates only); a flag.
- **Faults that grow**, on the paper's damaged rotor 3: a *ramp* of lambda from 1 at
  `ramp_start_s` down to `floor` at ``ramp_start_s + ramp_s`` (then held; 2 s and 5 s), and a *step* to
  `floor` at a time drawn uniformly from `step_window_s` by the run's seed (a stream of its own,
  `step_time`, so the draw never touches the flight's noise).  Floors 0.2 and 0.1 are the
  paper's 80 and 90 % LOE.
- **Healthy runs** of every task, in two disjoint seed sets: `CALIBRATION` runs set the alarm
  threshold, `EVALUATION` runs measure the false-alarm rate; the faulty runs use the evaluation
  seeds.
- **Window rules** from the paper: quadrotor D 3 / W 24 at 250 Hz (Section III-B-3), cart-pole
  D 4 / W 32 on u_act logged at the 100 Hz simulation rate (Section III-A).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

import numpy as np

from mjcsd.studies.quadrotor.config import (AC1_WINDOW, DAMAGED_ROTOR, DETREND_WINDOW, FlightConfig)
from mjcsd.sweep import RunSpec, from_spec_params, grid, spec_params
from mjcsd.trajectories import TRAJECTORY_NAMES

QUAD_TASKS = ("hover", "lemniscate", "spiral")
SAFE_MODE_TASKS = ("lemniscate", "spiral")  # the issue's: where the ramping fault loses control
FAULTS = ("none", "ramp", "step")
CALIBRATION, EVALUATION = "calibration", "evaluation"
ROLES = (CALIBRATION, EVALUATION)

# The regime in which losses occur at all (module docstring); [rad/s] and the lemniscate's reading.
DEFAULT_OMEGA_MAX = 1950.0
DEFAULT_SPEED_READING = "mean"
DEFAULT_FLOORS = (0.2, 0.1)  # lambda after the fault: the paper's 80 and 90 % LOE
# [s] Longer than the other quadrotor studies' 20 s: a weak rotor's yaw-torque deficit spins the
# craft up over time, and in 20 s flights the ramp to 80 % LOE never loses control (measured: the
# lemniscate loses it at ~21 s with the 5 s ramp, the spiral at 90 % LOE at ~17 s).
DEFAULT_DURATION_S = 30.0
DEFAULT_RAMP_START_S = 2.0  # inside the trajectories' 3 s ramp-in; AC1's warm-up is 0.1 s
DEFAULT_RAMP_S = 5.0  # lambda 1 -> floor over 5 s, then held for the rest of the flight
DEFAULT_STEP_WINDOW_S = (2.0, 12.0)  # the step's time, uniform in this window, drawn by the seed
STEP_TIME_STREAM = 0x57E9  # spawn key of the step-time draw (a stream apart from the flight's noise)

QUAD_RATE_HZ = 250.0  # the monitored rotor speeds' rate (the control rate)
QUAD_DETREND, QUAD_WINDOW = DETREND_WINDOW, AC1_WINDOW  # D 3 / W 24 (Section III-B-3)

# The alarm rule and its calibration (docs/early-warning.md).
DEFAULT_CONSECUTIVE = 5  # k: samples in a row above the threshold (20 ms at 250 Hz, 50 ms at 100 Hz)
DEFAULT_FALSE_ALARMS_PER_HOUR = 1.0
DEFAULT_MIN_LEAD_S = 1.0  # a warning that leaves less time than this is counted apart
# Seeds: evaluation runs per faulty / healthy condition, calibration runs per task.
DEFAULT_SEEDS = 25
# Healthy runs per task and system, calibration (`DEFAULT_CALIBRATION_SEEDS`) and evaluation
# (`DEFAULT_HEALTHY_SEEDS`).  Sized so that the default target of 1 false alarm per hour is
# resolvable: at least 3 / target = 3 h of healthy operation in each set (`RESOLVING_EVENTS`).
# With fewer hours the target allows no onset, the threshold is the largest excursion the
# healthy data reached, and a rate of 1/h cannot be told from 0 or from 3/h (measured: with
# 60 cart-pole episodes, 0.33 h, the threshold was the maximum of 60 and gave 28.8 false
# alarms per hour on new seeds).  Quadrotor: 120 x 3 tasks x 30 s = 3 h; cart-pole: 540 x 20 s
# = 3 h.  Cost: a 30 s compiled flight with its scores ~0.2 CPU-s, a 20 s episode ~0.3 CPU-s.
DEFAULT_CALIBRATION_SEEDS = {"quadrotor": 120, "cartpole": 540}
DEFAULT_HEALTHY_SEEDS = {"quadrotor": 120, "cartpole": 540}
RESOLVING_EVENTS = 3.0  # healthy hours x target >= this: the target is resolvable (rule of three)
# The offline sweep over k: each k gets its own threshold from the same calibration runs.
DEFAULT_K_VALUES = (1, 5, 25, 100)

# Safe mode (warnkernel's `SafeMode`): on alarm the reference's time runs at this fraction.
DEFAULT_SAFE_SPEED_FRACTION = 0.3
DEFAULT_SAFE_TRANSITION_S = 0.5
# Which score the in-loop monitor watches in the safe-mode runs (a name of `run.MONITOR_CHANNELS`).
DEFAULT_SAFE_MONITOR = "ac1_max"


def _finite(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def check_floor(floor: float, name: str = "floor") -> float:
    """lambda after a fault: in (0, 1] (1 is no fault; 0, a rotor that gives nothing, is excluded)."""
    value = _finite(floor, name)
    if not 0.0 < value <= 1.0:
        raise ValueError(f"{name} (lambda after the fault) must be in (0, 1], got {floor!r}")
    return value


def check_consecutive(consecutive: int) -> int:
    if isinstance(consecutive, bool) or int(consecutive) != consecutive or consecutive < 1:
        raise ValueError(f"consecutive (k) must be an integer >= 1, got {consecutive!r}")
    return int(consecutive)


def check_false_alarm_rate(rate: float) -> float:
    value = _finite(rate, "false_alarms_per_hour")
    if value <= 0:
        raise ValueError(f"false_alarms_per_hour must be > 0, got {rate!r}")
    return value


@dataclasses.dataclass(frozen=True)
class MonitorSpec:
    """The in-loop alarm: ``channel`` ("max" or a rotor index 0..3) of the streaming AC1 (D, W)
    above `threshold` for `consecutive` samples in a row (`mjcsd.indicators.AlarmRule`)."""

    threshold: float
    consecutive: int = DEFAULT_CONSECUTIVE
    channel: str | int = "max"
    detrend_window: int = QUAD_DETREND
    window: int = QUAD_WINDOW

    def __post_init__(self) -> None:
        _finite(self.threshold, "threshold")
        check_consecutive(self.consecutive)
        if not (self.channel == "max" or (isinstance(self.channel, int) and not isinstance(self.channel, bool)
                                          and self.channel >= 0)):
            raise ValueError(f"channel must be 'max' or a channel index >= 0, got {self.channel!r}")
        for name in ("detrend_window", "window"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")


@dataclasses.dataclass(frozen=True)
class QuadWarningFlight:
    """One flight of the study, but its seed.

    task: "hover", "lemniscate" or "spiral".  fault: "none", "ramp" or "step" (module docstring);
    `floor` is lambda after the fault (1 for "none").  `role`: "calibration" or "evaluation" (which
    seed set; a calibration run is healthy).  `monitor`: the in-loop alarm (None: none; the offline
    analysis recomputes every score from the log either way); `safe_speed_fraction`: on alarm the
    reference's time runs at this fraction of real time (None: no safe mode; needs a monitor).
    """

    task: str = "lemniscate"
    fault: str = "none"
    floor: float = 1.0
    role: str = EVALUATION
    damaged_rotor: int = DAMAGED_ROTOR
    ramp_start_s: float = DEFAULT_RAMP_START_S
    ramp_s: float = DEFAULT_RAMP_S
    step_window_s: tuple[float, float] = DEFAULT_STEP_WINDOW_S
    omega_max: float = DEFAULT_OMEGA_MAX
    speed_reading: str = DEFAULT_SPEED_READING
    exact_rotor_speeds: bool = True
    duration_s: float = DEFAULT_DURATION_S
    monitor: MonitorSpec | None = None
    safe_speed_fraction: float | None = None
    safe_transition_s: float = DEFAULT_SAFE_TRANSITION_S

    def __post_init__(self) -> None:
        if self.task not in TRAJECTORY_NAMES:
            raise ValueError(f"unknown task {self.task!r}; choose one of {', '.join(QUAD_TASKS)}")
        if self.fault not in FAULTS:
            raise ValueError(f"unknown fault {self.fault!r}; choose one of {', '.join(FAULTS)}")
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {', '.join(ROLES)}, got {self.role!r}")
        object.__setattr__(self, "floor", check_floor(self.floor))
        if self.fault == "none" and self.floor != 1.0:
            raise ValueError(f"a healthy flight has floor 1, got {self.floor!r}")
        if self.role == CALIBRATION and self.fault != "none":
            raise ValueError("calibration flights are healthy (fault 'none')")
        duration = _finite(self.duration_s, "duration_s")
        if duration <= 0:
            raise ValueError(f"duration_s must be positive, got {self.duration_s!r}")
        start, ramp = _finite(self.ramp_start_s, "ramp_start_s"), _finite(self.ramp_s, "ramp_s")
        if not 0 <= start < duration:
            raise ValueError(f"ramp_start_s must be in [0, {duration:g}) s, got {self.ramp_start_s!r}")
        if ramp < 0:
            raise ValueError(f"ramp_s must be >= 0, got {self.ramp_s!r}")
        window = tuple(_finite(v, "step_window_s") for v in self.step_window_s)
        if len(window) != 2 or not 0 <= window[0] <= window[1] < duration:
            raise ValueError(f"step_window_s must be two times 0 <= a <= b < {duration:g} s, "
                             f"got {self.step_window_s!r}")
        object.__setattr__(self, "step_window_s", window)
        if _finite(self.omega_max, "omega_max") <= 0:
            raise ValueError(f"omega_max must be a positive number of rad/s, got {self.omega_max!r}")
        if self.monitor is not None and not isinstance(self.monitor, MonitorSpec):
            raise ValueError(f"monitor must be a MonitorSpec or None, got {type(self.monitor).__name__}")
        if self.safe_speed_fraction is not None:
            fraction = _finite(self.safe_speed_fraction, "safe_speed_fraction")
            if not 0.0 <= fraction < 1.0:
                raise ValueError(f"safe_speed_fraction must be in [0, 1), got {self.safe_speed_fraction!r}")
            if self.monitor is None:
                raise ValueError("a safe mode needs a monitor (it acts on the monitor's alarm)")
        if _finite(self.safe_transition_s, "safe_transition_s") < 0:
            raise ValueError(f"safe_transition_s must be >= 0, got {self.safe_transition_s!r}")

    # ---- the fault
    def fault_start_s(self, seed: int) -> float | None:
        """When the fault starts [s]: the ramp's start, the seed's step time, or None (healthy)."""
        if self.fault == "none":
            return None
        if self.fault == "ramp":
            return float(self.ramp_start_s)
        return step_time(seed, self.step_window_s)

    def flight_config(self, seed: int) -> FlightConfig:
        """The `FlightConfig` this run flies with `seed` (the step's time depends on the seed)."""
        loss = 1.0 - self.floor
        start = self.fault_start_s(seed)
        options: dict[str, Any] = {}
        if self.fault == "ramp" and self.ramp_s > 0:
            options["fault_ramp_s"] = float(self.ramp_s)
        return FlightConfig(trajectory=self.task, loss_of_effectiveness=loss, damaged_rotor=self.damaged_rotor,
                            duration_s=self.duration_s, fault_start_s=0.0 if start is None else start,
                            omega_max=self.omega_max, speed_reading=self.speed_reading,
                            esc_telemetry=not self.exact_rotor_speeds, **options)

    def effectiveness_at(self, t: np.ndarray, seed: int) -> np.ndarray:
        """lambda of the damaged rotor at times `t` [s] (the fault as flown)."""
        t = np.asarray(t, dtype=float)
        start = self.fault_start_s(seed)
        if start is None:
            return np.ones_like(t)
        if self.fault == "ramp" and self.ramp_s > 0:
            progress = np.clip((t - start) / self.ramp_s, 0.0, 1.0)
        else:
            progress = (t >= start).astype(float)
        return 1.0 - (1.0 - self.floor) * progress

    @property
    def name(self) -> str:
        name = f"quad_{self.task}_{self.fault}"
        if self.fault != "none":
            name += f"_lambda{self.floor:g}"
        if self.role == CALIBRATION:
            name += "_calibration"
        if self.safe_speed_fraction is not None:
            name += f"_safe{self.safe_speed_fraction:g}"
        elif self.monitor is not None:
            name += "_monitored"
        if self.monitor is not None:
            name += f"_{self.monitor.channel}_k{self.monitor.consecutive}_h{self.monitor.threshold!r}"
        return name

    def describe(self) -> dict[str, Any]:
        """Flat, JSON-ready conditions (added to every run's summary)."""
        return {"system": "quadrotor", "task": self.task, "fault": self.fault, "floor": self.floor,
                "fault_level": self.floor,
                "loe_pct": round(100.0 * (1.0 - self.floor), 6), "role": self.role, "rotor": self.damaged_rotor,
                "omega_max": self.omega_max, "speed_reading": self.speed_reading if self.task == "lemniscate" else None,
                "exact_rotor_speeds": self.exact_rotor_speeds, "duration_s": self.duration_s,
                "ramp_s": self.ramp_s if self.fault == "ramp" else None,
                "monitored": self.monitor is not None,
                "safe_mode": self.safe_speed_fraction is not None,
                "safe_speed_fraction": self.safe_speed_fraction}


def step_time(seed: int, window: tuple[float, float]) -> float:
    """The step fault's time [s] for `seed`: uniform in `window`, from a stream of its own (spawn
    key `STEP_TIME_STREAM` of the seed's `SeedSequence`), so it never shifts the flight's noise."""
    low, high = float(window[0]), float(window[1])
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(STEP_TIME_STREAM,)))
    return low if high == low else float(rng.uniform(low, high))


def seed_sets(seeds: int, calibration_seeds: int, first_seed: int = 0) -> tuple[list[int], list[int]]:
    """(calibration seeds, evaluation seeds): disjoint ranges, calibration first."""
    for value, name in ((seeds, "seeds"), (calibration_seeds, "calibration_seeds"), (first_seed, "first_seed")):
        if isinstance(value, bool) or int(value) != value or value < (0 if name == "first_seed" else 1):
            raise ValueError(f"{name} must be an integer >= {0 if name == 'first_seed' else 1}, got {value!r}")
    calibration = list(range(first_seed, first_seed + calibration_seeds))
    evaluation = list(range(first_seed + calibration_seeds, first_seed + calibration_seeds + seeds))
    return calibration, evaluation


def per_system_counts(value, systems: Sequence[str], name: str) -> dict[str, int]:
    """{system: count} from one integer (every system) or a mapping with a count for each of
    `systems` (each an integer >= 1); a one-line ValueError otherwise."""
    if isinstance(value, Mapping):
        missing = [system for system in systems if system not in value]
        if missing:
            raise ValueError(f"{name} has no count for {', '.join(missing)}")
        counts = {system: value[system] for system in systems}
    else:
        counts = {system: value for system in systems}
    for system, count in counts.items():
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise ValueError(f"{name} for {system} must be an integer >= 1, got {count!r}")
    return {system: int(count) for system, count in counts.items()}


def check_k_values(values: Sequence[int]) -> tuple[int, ...]:
    """The k of the offline sweep: distinct integers >= 1, sorted."""
    values = tuple(values)
    if not values:
        raise ValueError("k_values must name at least one k")
    checked = tuple(check_consecutive(value) for value in values)
    if len(set(checked)) != len(checked):
        raise ValueError(f"k_values must be distinct, got {', '.join(map(str, checked))}")
    return tuple(sorted(checked))


SPEC_KEY_QUAD = "early_warning_flight"


def _role_seeds(role: str, healthy: bool, calibration_seeds, evaluation_seeds, healthy_seeds):
    if role == CALIBRATION:
        return calibration_seeds
    return healthy_seeds if healthy and healthy_seeds is not None else evaluation_seeds


def quad_specs(flights: Sequence[QuadWarningFlight], calibration_seeds: Sequence[int],
               evaluation_seeds: Sequence[int], healthy_seeds: Sequence[int] | None = None) -> list[RunSpec]:
    """One `RunSpec` per flight x seed of its role, condition-major; healthy evaluation flights
    take `healthy_seeds` (None: `evaluation_seeds`)."""
    specs: list[RunSpec] = []
    for flight in flights:
        seeds = _role_seeds(flight.role, flight.fault == "none", calibration_seeds, evaluation_seeds, healthy_seeds)
        specs += grid([(flight.name, {SPEC_KEY_QUAD: spec_params(flight)})], list(seeds))
    names = [spec.condition for spec in specs]
    if len(set(zip(names, (s.seed for s in specs)))) != len(specs):
        raise ValueError("two flights of the study share a name")
    return specs


def quad_flight_from_spec(spec: RunSpec) -> QuadWarningFlight:
    params = dict(spec.params[SPEC_KEY_QUAD])
    if isinstance(params.get("step_window_s"), list):
        params["step_window_s"] = tuple(params["step_window_s"])
    return from_spec_params(QuadWarningFlight, params)


def quad_flights(tasks: Sequence[str] = QUAD_TASKS, floors: Sequence[float] = DEFAULT_FLOORS,
                 faults: Sequence[str] = ("ramp", "step"), *, base: QuadWarningFlight = QuadWarningFlight()
                 ) -> list[QuadWarningFlight]:
    """The detection grid: per task, the healthy calibration and evaluation flights and every
    fault x floor (no monitor in the loop: the analysis computes every score from the log)."""
    flights = []
    for task in tasks:
        flights.append(dataclasses.replace(base, task=task, fault="none", floor=1.0, role=CALIBRATION))
        flights.append(dataclasses.replace(base, task=task, fault="none", floor=1.0, role=EVALUATION))
        for fault in faults:
            for floor in floors:
                flights.append(dataclasses.replace(base, task=task, fault=fault, floor=check_floor(floor),
                                                   role=EVALUATION))
    return flights


def safe_mode_flights(monitor: MonitorSpec, tasks: Sequence[str] = SAFE_MODE_TASKS,
                      floors: Sequence[float] = DEFAULT_FLOORS, *, speed_fraction: float = DEFAULT_SAFE_SPEED_FRACTION,
                      transition_s: float = DEFAULT_SAFE_TRANSITION_S,
                      base: QuadWarningFlight = QuadWarningFlight()) -> list[QuadWarningFlight]:
    """The safe-mode comparison: per task and floor, the ramping fault flown with the in-loop
    monitor and without (``safe_speed_fraction`` None) or with the safe mode."""
    flights = []
    for task in tasks:
        for floor in floors:
            flown = dataclasses.replace(base, task=task, fault="ramp", floor=check_floor(floor), role=EVALUATION,
                                        monitor=monitor, safe_transition_s=transition_s)
            flights.append(flown)
            flights.append(dataclasses.replace(flown, safe_speed_fraction=speed_fraction))
    return flights


# ---------------------------------------------------------------------------------------------
# Cart-pole: d or M drifting during the episode (mjcsd.parameters.cartpole_drift.ParameterDrift)

CARTPOLE_RATE_HZ = 100.0  # u_act is logged at the 100 Hz simulation rate (Section III-A-1)
CARTPOLE_DETREND, CARTPOLE_WINDOW = 4, 32  # the paper's cart-pole windows (mjcsd.systems.cartpole.CARTPOLE_INDICATOR)
CARTPOLE_TASK = "balance"
CARTPOLE_DRIFTS = ("destabilizing_amplifier", "cart_mass")
CARTPOLE_FAULT_NAMES = {"none": "none", "destabilizing_amplifier": "drift_d", "cart_mass": "drift_M"}
# Which drifts cross instability (measured on 20 seeds of 20 s with the nominal NMPC model): d
# must reach ~5.3 before the pole escapes (d 1 -> 3 or 4 never escapes), and a cart lightened
# from 2 kg towards 0.3 or 0.1 kg escapes.  So the defaults drift d 1 -> 6 and M 2 -> 0.1 kg,
# from 2 s over 15 s, in 20 s episodes.
DEFAULT_CARTPOLE_FINAL = {"destabilizing_amplifier": 6.0, "cart_mass": 0.1}
DEFAULT_CARTPOLE_DRIFT_START_S = 2.0
DEFAULT_CARTPOLE_DRIFT_S = 15.0
DEFAULT_CARTPOLE_DURATION_S = 20.0
# Safe-mode actions on alarm (mjcsd.control.cartpole_safe_mode): the NMPC switches to a weight set.
# "firm": R and S a tenth of the paper's (larger, quicker moves); "gentle": ten times the paper's.
CARTPOLE_ACTIONS = ("firm", "gentle")
DEFAULT_CARTPOLE_ACTION = "firm"
SPEC_KEY_CARTPOLE = "early_warning_episode"


@dataclasses.dataclass(frozen=True)
class CartPoleWarningEpisode:
    """One cart-pole episode of the study, but its seed.

    drift: "none", "destabilizing_amplifier" (d) or "cart_mass" (M [kg]); the parameter moves
    linearly from its nominal value (d 1, M 2 kg) at `drift_start_s` to `final_value` over
    `drift_s`, then stays (the NMPC's model stays nominal: the drift is a fault).  `role`, `monitor`
    as `QuadWarningFlight` (the monitor's windows are the cart-pole's D 4 / W 32); `safe_action`:
    what the controller does on alarm (None: nothing; one of `CARTPOLE_ACTIONS`).
    """

    drift: str = "none"
    final_value: float | None = None
    role: str = EVALUATION
    drift_start_s: float = DEFAULT_CARTPOLE_DRIFT_START_S
    drift_s: float = DEFAULT_CARTPOLE_DRIFT_S
    duration_s: float = DEFAULT_CARTPOLE_DURATION_S
    monitor: MonitorSpec | None = None
    safe_action: str | None = None

    def __post_init__(self) -> None:
        if self.drift not in ("none", *CARTPOLE_DRIFTS):
            raise ValueError(f"unknown drift {self.drift!r}; choose none or one of {', '.join(CARTPOLE_DRIFTS)}")
        if self.role not in ROLES:
            raise ValueError(f"role must be one of {', '.join(ROLES)}, got {self.role!r}")
        if self.drift == "none":
            if self.final_value is not None:
                raise ValueError("a healthy episode has no final_value")
        else:
            value = _finite(self.final_value, "final_value") if self.final_value is not None else math.nan
            if not value > 0:
                raise ValueError(f"the drift's final_value must be a positive number, got {self.final_value!r}")
            object.__setattr__(self, "final_value", value)
        if self.role == CALIBRATION and self.drift != "none":
            raise ValueError("calibration episodes are healthy (drift 'none')")
        duration = _finite(self.duration_s, "duration_s")
        if duration <= 0:
            raise ValueError(f"duration_s must be positive, got {self.duration_s!r}")
        if not 0 <= _finite(self.drift_start_s, "drift_start_s") < duration:
            raise ValueError(f"drift_start_s must be in [0, {duration:g}) s, got {self.drift_start_s!r}")
        if _finite(self.drift_s, "drift_s") < 0:
            raise ValueError(f"drift_s must be >= 0, got {self.drift_s!r}")
        if self.monitor is not None and not isinstance(self.monitor, MonitorSpec):
            raise ValueError(f"monitor must be a MonitorSpec or None, got {type(self.monitor).__name__}")
        if self.safe_action is not None:
            if self.safe_action not in CARTPOLE_ACTIONS:
                raise ValueError(f"unknown safe action {self.safe_action!r}; "
                                 f"choose one of {', '.join(CARTPOLE_ACTIONS)}")
            if self.monitor is None:
                raise ValueError("a safe action needs a monitor (it acts on the monitor's alarm)")

    @property
    def fault(self) -> str:
        return CARTPOLE_FAULT_NAMES[self.drift]

    def parameter_drift(self):
        """The plant's `ParameterDrift`, or None for a healthy episode."""
        if self.drift == "none":
            return None
        from mjcsd.parameters.cartpole_drift import ParameterDrift

        return ParameterDrift(self.drift, float(self.final_value), start_s=float(self.drift_start_s),
                              duration_s=float(self.drift_s))

    def fault_start_s(self) -> float | None:
        return None if self.drift == "none" else float(self.drift_start_s)

    @property
    def name(self) -> str:
        name = f"cartpole_{self.fault}"
        if self.drift != "none":
            name += f"_to{self.final_value:g}"
        if self.role == CALIBRATION:
            name += "_calibration"
        if self.safe_action is not None:
            name += f"_safe_{self.safe_action}"
        elif self.monitor is not None:
            name += "_monitored"
        if self.monitor is not None:
            name += f"_k{self.monitor.consecutive}_h{self.monitor.threshold!r}"
        return name

    def describe(self) -> dict[str, Any]:
        return {"system": "cartpole", "task": CARTPOLE_TASK, "fault": self.fault,
                "fault_level": math.nan if self.final_value is None else self.final_value, "role": self.role,
                "drift_parameter": None if self.drift == "none" else self.drift,
                "drift_start_s": self.drift_start_s, "drift_s": self.drift_s, "duration_s": self.duration_s,
                "monitored": self.monitor is not None, "safe_mode": self.safe_action is not None,
                "safe_action": self.safe_action}


def cartpole_specs(episodes: Sequence[CartPoleWarningEpisode], calibration_seeds: Sequence[int],
                   evaluation_seeds: Sequence[int], healthy_seeds: Sequence[int] | None = None) -> list[RunSpec]:
    """As `quad_specs`, for cart-pole episodes."""
    specs: list[RunSpec] = []
    for episode in episodes:
        seeds = _role_seeds(episode.role, episode.drift == "none", calibration_seeds, evaluation_seeds,
                            healthy_seeds)
        specs += grid([(episode.name, {SPEC_KEY_CARTPOLE: spec_params(episode)})], list(seeds))
    return specs


def cartpole_episode_from_spec(spec: RunSpec) -> CartPoleWarningEpisode:
    return from_spec_params(CartPoleWarningEpisode, spec.params[SPEC_KEY_CARTPOLE])


def cartpole_episodes(drifts: Mapping[str, float] = DEFAULT_CARTPOLE_FINAL, *,
                      base: CartPoleWarningEpisode = CartPoleWarningEpisode()) -> list[CartPoleWarningEpisode]:
    """The cart-pole detection grid: healthy calibration and evaluation episodes, one per drift."""
    episodes = [dataclasses.replace(base, drift="none", final_value=None, role=CALIBRATION),
                dataclasses.replace(base, drift="none", final_value=None, role=EVALUATION)]
    for drift, final in drifts.items():
        episodes.append(dataclasses.replace(base, drift=drift, final_value=float(final), role=EVALUATION))
    return episodes


def cartpole_safe_episodes(monitor: MonitorSpec, drifts: Mapping[str, float] = DEFAULT_CARTPOLE_FINAL, *,
                           action: str = DEFAULT_CARTPOLE_ACTION,
                           base: CartPoleWarningEpisode = CartPoleWarningEpisode()) -> list[CartPoleWarningEpisode]:
    """Per drift: the episode with the in-loop monitor and no action, and with the action."""
    episodes = []
    for drift, final in drifts.items():
        monitored = dataclasses.replace(base, drift=drift, final_value=float(final), role=EVALUATION, monitor=monitor)
        episodes += [monitored, dataclasses.replace(monitored, safe_action=action)]
    return episodes
