"""The vibration study's conditions: the grid's constants, `VibrationCondition` (one flight,
which fills in a `FlightConfig` with its plant options) and the sweep specs.

MuJoCo-free, and free of pandas and matplotlib.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

from mjcsd.studies.quadrotor.config import DAMAGED_ROTOR, DEFAULT_DURATION_S, FlightConfig
from mjcsd.maths.sampling import aliased_frequency  # noqa: F401  (also imported from here by the studies)
from mjcsd.sweep import RunSpec, from_spec_params, grid, spec_params
from mjcsd.systems.quadrotor import PHYSICS_RATE_WITH_VIBRATION_HZ, BladeImbalance, GyroFilter
from mjcsd.parameters.quadrotor import CONTROL_RATE_HZ, QuadrotorParameters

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




@dataclasses.dataclass(frozen=True)
class VibrationCondition:
    """The conditions of one flight of the vibration study (everything but the seed).

    `loss_of_effectiveness` is 1 - lambda of `damaged_rotor`, in [0, 1); `imbalance_scale`
    (>= 0) multiplies the default blade imbalance mass m_u of `BladeImbalance` on the same
    rotor (0: none); `gyro_filter` turns on the plant's `GyroFilter` with cut-off
    `gyro_cutoff_hz` [Hz]; `esc_telemetry` True measures the rotor speeds through the
    plant's DShot ESC telemetry model, the default False exactly (the paper's simulation
    setting, Section III-B-2, as `FlightConfig`).
    """

    trajectory: str = "hover"
    loss_of_effectiveness: float = 0.0
    imbalance_scale: float = 1.0
    gyro_filter: bool = False
    damaged_rotor: int = DAMAGED_ROTOR
    duration_s: float = DEFAULT_DURATION_S
    gyro_cutoff_hz: float = GyroFilter().cutoff_hz
    physics_rate_hz: float = PHYSICS_RATE_HZ
    esc_telemetry: bool = False  # Section III-B-2, as FlightConfig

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
        """The quadrotor study's `FlightConfig` of this flight, its plant options (blade imbalance,
        gyro filter, physics rate) filled in (its task is replaced for "lemniscate_flight", see
        `build_vibration_flight`)."""
        trajectory = "lemniscate" if self.trajectory == "lemniscate_flight" else self.trajectory
        config = FlightConfig(trajectory=trajectory, loss_of_effectiveness=self.loss_of_effectiveness,
                              damaged_rotor=self.damaged_rotor, duration_s=self.duration_s,
                              esc_telemetry=self.esc_telemetry)  # checks LOE, rotor and duration first
        return dataclasses.replace(config, vibration=self.blade_imbalance(), gyro_filter=self.gyro_filter_setting(),
                                   physics_rate_hz=self.physics_rate_hz)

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
                    conditions.append((condition_name(condition), {"vibration_flight": spec_params(condition)}))
    return grid(conditions, list(seeds))


def condition_from_spec(spec: RunSpec) -> VibrationCondition:
    """The `VibrationCondition` of a run of `vibration_specs`."""
    return from_spec_params(VibrationCondition, spec.params["vibration_flight"])
