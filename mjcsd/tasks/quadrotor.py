"""The quadrotor's task: the paper's loss-of-control criteria and limits, the outcomes, the
rotor-speed indicator it monitors, and `FlightConfig`, the conditions of one flight that both the
Python closed loop and the compiled flight loop (`mjcsd.flight`) fly.

It lives beside the plant and the controller, not in a study, so that the library's flight loops
never import a study: `mjcsd.studies.quadrotor` builds its sweeps, tables and reports on top of
it.  It imports the plant's options (`BladeImbalance`, `GyroFilter`), the controller's
configuration (`INDIConfig`) and the trajectories, so it sits one layer above them
(`mjcsd.systems` itself never imports a controller).  MuJoCo is imported only through the
plant module's own imports; no pandas, no matplotlib.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from mjcsd.control.indi import INDIConfig
from mjcsd.indicators import IndicatorSettings
from mjcsd.parameters.quadrotor import QuadrotorParameters, RotorLimits
from mjcsd.systems.quadrotor import BladeImbalance, GyroFilter, loss_of_effectiveness_vector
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
