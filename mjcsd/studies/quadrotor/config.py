"""The quadrotor LOE study's conditions: the paper's constants, `FlightConfig` (one flight's
conditions, plant options included) and its codec to and from the sweep's `RunSpec` parameters.

MuJoCo-free, and free of pandas and matplotlib.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

from mjcsd.control.indi import INDIConfig
from mjcsd.episode import IndicatorSettings
from mjcsd.sweep import RunSpec, from_spec_params, grid, spec_params
from mjcsd.systems.quadrotor import BladeImbalance, GyroFilter, loss_of_effectiveness_vector
from mjcsd.parameters.quadrotor import QuadrotorParameters, RotorLimits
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
DAMAGED_ROTOR = 3  # the aft-left rotor the paper damages (rotor order of M_c's signs, `mjcsd.parameters.quadrotor`)
DEFAULT_DURATION_S = 20.0  # see the module docstring
ROTOR_CHANNELS = ("rotor1", "rotor2", "rotor3", "rotor4")
ROTOR_INDICATOR = IndicatorSettings(
    detrend_window=DETREND_WINDOW, window=AC1_WINDOW, channels=ROTOR_CHANNELS)


@dataclasses.dataclass(frozen=True)
class FlightConfig:
    """The conditions of one quadrotor flight (everything but the seed).

    `loss_of_effectiveness` is the fraction of `damaged_rotor`'s thrust lost, 1 - lambda, in
    [0, 1); rotors are numbered 1..4 (1 rear-right, 2 front-right, 3 rear-left, 4 front-left).
    `omega_max` [rad/s] overrides the plant's top rotor speed (None: `RotorLimits`' default);
    `allocation` the INDI control allocation (None: `INDIConfig`'s default).  `speed_reading`
    (lemniscate: "peak" or "mean" speed, see `mjcsd.trajectories`) and `climb_rate_m_s`
    (spiral; None: the trajectory's default) shape the reference.  `esc_telemetry` True
    measures the rotor speeds through the plant's DShot ESC model (quantised periods with
    timing jitter), to see what that measurement does to AC1; the default, False, measures
    them exactly, as the paper's simulation does (Section III-B-2 adds noise to attitude,
    velocity and body rates only).

    `fault_ramp_s` [s] makes the fault grow: the damaged rotor's LOE rises linearly from 0 at
    `fault_start_s` to `loss_of_effectiveness` at `fault_start_s + fault_ramp_s` (a ramp that
    ends after the flight is cut off with it); 0 (default) is the step of the paper, the whole
    LOE at `fault_start_s`.

    The plant's options: `vibration` a `BladeImbalance` (the cut blade's rotating mass
    imbalance, from `fault_start_s` on; None: none), `gyro_filter` a `GyroFilter` (the
    anti-alias low-pass of the measured body rates at the physics rate; None: none) and
    `physics_rate_hz` the MuJoCo step rate, a multiple of the 250 Hz control rate (None: the
    plant's default, 250 Hz, or `PHYSICS_RATE_WITH_VIBRATION_HZ` with a vibration or a filter).
    """

    trajectory: str = "hover"
    loss_of_effectiveness: float = 0.0
    damaged_rotor: int = DAMAGED_ROTOR
    duration_s: float = DEFAULT_DURATION_S
    fault_start_s: float = 0.0
    fault_ramp_s: float = 0.0
    omega_max: float | None = None
    allocation: str | None = None
    speed_reading: str = "peak"
    climb_rate_m_s: float | None = None
    esc_telemetry: bool = False  # Section III-B-2: rotor speeds measured exactly
    vibration: BladeImbalance | None = None
    gyro_filter: GyroFilter | None = None
    physics_rate_hz: float | None = None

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
        if not (math.isfinite(self.fault_ramp_s) and self.fault_ramp_s >= 0):
            raise ValueError(f"fault_ramp_s must be a finite number of seconds >= 0, got {self.fault_ramp_s!r}")
        if self.omega_max is not None and not (math.isfinite(self.omega_max) and self.omega_max > 0):
            raise ValueError(f"omega_max must be a positive number of rad/s, got {self.omega_max!r}")
        if not isinstance(self.esc_telemetry, bool):
            raise ValueError(f"esc_telemetry must be True or False, got {self.esc_telemetry!r}")
        if self.vibration is not None and not isinstance(self.vibration, BladeImbalance):
            raise ValueError(f"vibration must be a BladeImbalance or None, got {type(self.vibration).__name__}")
        if self.gyro_filter is not None and not isinstance(self.gyro_filter, GyroFilter):
            raise ValueError(f"gyro_filter must be a GyroFilter or None, got {type(self.gyro_filter).__name__}")
        if self.physics_rate_hz is not None and not (math.isfinite(self.physics_rate_hz) and self.physics_rate_hz > 0):
            raise ValueError(f"physics_rate_hz must be a positive number of Hz or None, got {self.physics_rate_hz!r}")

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

    def rotor_limits(self, parameters: QuadrotorParameters | None = None) -> RotorLimits:
        """The limits the flight flies with: the airframe's own idle and top speeds where it has
        them (`RotorLimits.of_airframe`; the paper's craft has none, so `RotorLimits()`), the top
        one replaced by `omega_max` where set."""
        limits = RotorLimits() if parameters is None else RotorLimits.of_airframe(parameters)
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
            "fault_ramp_s": self.fault_ramp_s,
            "omega_max": self.rotor_limits().omega_max,
            "allocation": self.indi_config().allocation,
            "speed_reading": self.speed_reading if self.trajectory == "lemniscate" else None,
            "climb_rate_m_s": (self.make_trajectory().describe().get("climb_rate_m_s")
                               if self.trajectory == "spiral" else None),
            "esc_telemetry": self.esc_telemetry,
        }


def rotor_speed_reading(esc_telemetry: Any) -> str:
    """`FlightConfig.esc_telemetry` in words, for the reports (anything but a bool: not recorded)."""
    if isinstance(esc_telemetry, str) or esc_telemetry not in (True, False):  # None, or NaN from a table
        return "rotor-speed measurement not recorded"
    return ("rotor speeds through the DShot ESC telemetry model (not the paper's setting)" if esc_telemetry
            else "rotor speeds measured exactly (the paper's Section III-B-2)")


def _flight_params(config: FlightConfig) -> dict[str, Any]:
    """A condition's JSON-ready parameters: the `FlightConfig` fields (`mjcsd.sweep.spec_params`),
    with lambda (the grid's value) in place of the LOE; the defaults of the options added later
    are left out, so stores made before them still resume.

    ``esc_telemetry`` keeps the encoding it had before its default became False: it is left
    out when True (the old default) and written when False, and `_config_from_params` reads
    its absence as True.  So a store's keys mean what they meant when it was made (a flight
    with telemetry never resumes as an exact one, nor the reverse), and old stores of either
    setting still resume.
    """
    params = spec_params(config, omit_defaults=("fault_ramp_s", *_PLANT_OPTIONS))
    if config.esc_telemetry == _TELEMETRY_WHEN_OMITTED:
        del params["esc_telemetry"]
    params["effectiveness"] = round(config.effectiveness, 12)
    del params["loss_of_effectiveness"]
    return params


_PLANT_OPTIONS = ("vibration", "gyro_filter", "physics_rate_hz")
_TELEMETRY_WHEN_OMITTED = True  # what a store's parameters without "esc_telemetry" meant (the old default)


def _config_from_params(params: Mapping[str, Any]) -> FlightConfig:
    """`_flight_params` read back (`mjcsd.sweep.from_spec_params`)."""
    effectiveness = params["effectiveness"]
    if not (0.0 < effectiveness <= 1.0):
        raise ValueError(f"effectiveness (lambda) must be in (0, 1], got {effectiveness!r}")
    fields = {name: value for name, value in params.items() if name != "effectiveness"}
    fields.setdefault("esc_telemetry", _TELEMETRY_WHEN_OMITTED)
    return dataclasses.replace(from_spec_params(FlightConfig, fields), loss_of_effectiveness=1.0 - effectiveness)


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



# [rad/s]: T/W 1.85 .. 5.5 around the default 2200 (3.97); the yaw-balanced capacity with one
# rotor at lambda, T/W (1 + 3 lambda) / 4, meets the trajectories' peak demand (~1.14) between
# them for lambda = 0.5 .. 0.1 (`RotorLimits.thrust_capacity`).
OMEGA_MAX_STUDY_DEFAULT = (1500.0, 1700.0, 1850.0, 2000.0, 2200.0, 2600.0)
OMEGA_MAX_STUDY_LAMBDAS = (0.5, 0.2, 0.1)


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
    if config.esc_telemetry:
        parameters["esc"] = 1
    return parameters
