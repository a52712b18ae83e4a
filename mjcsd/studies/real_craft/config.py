"""Conditions of the real-craft study: which flight, on which signal chain, with which damage terms.

One `RealCraftCondition` is everything about a flight but its seed.  The grid the study flies by
default is the paper's Section IV: hover and the 2 m / 2.5 m/s lemniscate of Gerono, loss of
effectiveness (LOE) 0, 14.6 and 21.5 % on the aft-left rotor (rotor 3), five flights each, crossed
with the simulation chain (the paper's Section III-B chain, or the real craft's flight-controller
chain) and the damage terms of a cut blade, one at a time and together.

The damage variants (`DAMAGE_VARIANTS`) all start from the same cut blade: the cut fraction that
gives the condition's LOE through the propeller model (`BladeDamage.from_loss_of_effectiveness`),
so every variant loses the same thrust and differs only in which of the cut blade's other effects
shake the craft:

- ``none``: the thrust loss alone (the paper's simulation, Section III-B-4);
- ``mass``: plus the rotating mass imbalance of the missing tip;
- ``aero``: plus the once-per-revolution hub moment of the missing lift;
- ``harmonics``: the aerodynamic 1P terms plus their 2P and 3P lines (the lines scale the 1P
  terms they ride on, so they cannot fly alone; read this variant against ``aero``);
- ``ripple``: plus the forward-flight thrust ripple (scaled by the advance ratio);
- ``all``: every term together.

At 0 % LOE there is no cut, so only ``none`` is flown there (the other variants are the same
flight).  The paper's chain measures the rotor speeds exactly, as its simulation does (Section
III-B-2 puts noise on attitude, velocity and rates only); the real chain reports them through its
DShot telemetry model.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

from mjcsd.studies.quadrotor.config import DAMAGED_ROTOR, DEFAULT_DURATION_S, FlightConfig
# Section IV's real flights (LOE of the aft-left rotor, their 2 m / 2.5 m/s lemniscate): one copy, the vibration study's.
from mjcsd.studies.vibration.config import (FLIGHT_LEMNISCATE_AMPLITUDE_M, FLIGHT_LEMNISCATE_SPEED_M_S,
                                            FLIGHT_LOSS_OF_EFFECTIVENESS)
from mjcsd.sweep import RunSpec, from_spec_params, grid, spec_params
from mjcsd.trajectories import LemniscateOfGerono, Trajectory, hover

FLIGHTS_PER_CONDITION = 5  # Section IV: five flights per LOE and task

TASKS = ("hover", "lemniscate_flight")
PAPER_CHAIN = "paper"
REAL_CHAIN = "indiflight-3inch"
CHAINS = (PAPER_CHAIN, REAL_CHAIN)
DAMAGE_VARIANTS = ("none", "mass", "aero", "harmonics", "ripple", "all")
# The airframes (`mjcsd.parameters.airframes`): the paper's simulated craft and TU Delft's 3-inch craft.
PAPER_AIRFRAME = "paper"
AIRFRAMES = (PAPER_AIRFRAME, "tudelft-3inch")
# How the real chain's 1 kHz log becomes its 500 Hz indicator signal (the paper: "recorded at
# 1000 Hz and resampled to a constant 500 Hz", method not given).
RESAMPLINGS = ("decimate", "average", "interpolate")
# 2P and 3P amplitudes as fractions of the 1P line.  No source read fixes them for a cut 3-inch
# propeller (docs/blade-damage.md); 0.3 is the top of the range offered there, so the variants
# that carry them show the most these lines can do within it.
HARMONIC_FRACTIONS = (0.3, 0.3)

# The indicator settings of the two chains (paper Sections III-B-3 and IV-A): D samples of
# moving-average detrending and a W-sample AC1 window at the monitored signal's rate.
INDICATOR_250HZ = (250.0, 3, 24)
INDICATOR_500HZ = (500.0, 6, 48)

# "Flyaway" (Section IV: uncontrolled ascending flight): the craft more than this far above its
# reference altitude at some point of the flight.  A stated threshold, not the paper's (it gives
# none); the table also carries the largest climb itself.
FLYAWAY_CLIMB_M = 2.0


@dataclasses.dataclass(frozen=True)
class RealCraftCondition:
    """One flight of the study, but its seed.

    task: "hover" or "lemniscate_flight" (Section IV's 2 m / 2.5 m/s lemniscate of Gerono, read
        as the peak speed like the other quadrotor studies).
    loss_of_effectiveness: 1 - lambda of `damaged_rotor`, in [0, 1).
    chain: "paper" (250 Hz point samples, exact rotor speeds) or "indiflight-3inch" (the real
        flight controller's chain, `mjcsd.systems.indiflight`).
    damage: one of `DAMAGE_VARIANTS` (module docstring).
    resampling: how the real chain's 1 kHz log becomes the 500 Hz signal AC1 is computed on
        ("decimate", "average", "interpolate"; the paper does not say which); ignored by the
        paper chain.
    harmonic_fractions: (h2, h3), the 2P and 3P lines as fractions of 1P in the variants that
        carry them ("harmonics", "all").
    chain_options: overrides of the real chain's `IndiflightProfile` fields, as (name, value)
        pairs (e.g. ``(("rpm_filter_harmonics", 0),)`` turns the RPM notches off, ``soft_mount``
        takes (natural Hz, damping)); empty: the profile as published.  Ignored by the paper chain.
    airframe: "paper" (the paper's craft, Section III-B-2) or "tudelft-3inch" (TU Delft's 3-inch
        craft, `mjcsd.parameters.airframes`), flown by either chain.  Left out of the run's
        parameters while "paper", so stores made before the factor existed still resume.
    """

    task: str = "hover"
    loss_of_effectiveness: float = 0.0
    chain: str = PAPER_CHAIN
    damage: str = "none"
    damaged_rotor: int = DAMAGED_ROTOR
    duration_s: float = DEFAULT_DURATION_S
    resampling: str = "decimate"
    harmonic_fractions: tuple[float, float] = HARMONIC_FRACTIONS
    chain_options: tuple[tuple[str, Any], ...] = ()
    airframe: str = PAPER_AIRFRAME

    def __post_init__(self) -> None:
        if self.airframe not in AIRFRAMES:
            raise ValueError(f"unknown airframe {self.airframe!r}; choose one of {', '.join(AIRFRAMES)}")
        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r}; choose one of {', '.join(TASKS)}")
        if self.chain not in CHAINS:
            raise ValueError(f"unknown chain {self.chain!r}; choose one of {', '.join(CHAINS)}")
        if self.damage not in DAMAGE_VARIANTS:
            raise ValueError(f"unknown damage variant {self.damage!r}; choose one of {', '.join(DAMAGE_VARIANTS)}")
        if self.resampling not in RESAMPLINGS:
            raise ValueError(f"unknown resampling {self.resampling!r}; choose one of {', '.join(RESAMPLINGS)}")
        if self.loss_of_effectiveness == 0.0 and self.damage != "none":
            raise ValueError("a damage variant other than 'none' needs a loss of effectiveness above 0 "
                             "(no cut, no damage)")
        fractions = self.harmonic_fractions
        if (len(fractions) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0
                                           for v in fractions)):
            raise ValueError(f"harmonic_fractions must be two non-negative numbers, got {fractions!r}")
        object.__setattr__(self, "harmonic_fractions", (float(fractions[0]), float(fractions[1])))
        options = tuple((str(name), tuple(value) if isinstance(value, list) else value)
                        for name, value in (self.chain_options.items() if isinstance(self.chain_options, dict)
                                            else self.chain_options))
        if len({name for name, _ in options}) != len(options):
            raise ValueError(f"chain_options names a field twice: {options!r}")
        object.__setattr__(self, "chain_options", tuple(sorted(options)))
        self.flight_config()  # validates LOE, rotor and duration

    def flight_config(self) -> FlightConfig:
        """The quadrotor study's `FlightConfig` (its trajectory is replaced by `trajectory()`)."""
        return FlightConfig(trajectory="hover" if self.task == "hover" else "lemniscate",
                            loss_of_effectiveness=self.loss_of_effectiveness, damaged_rotor=self.damaged_rotor,
                            duration_s=self.duration_s, esc_telemetry=self.chain != PAPER_CHAIN)

    def trajectory(self) -> Trajectory:
        if self.task == "hover":
            return hover()
        return LemniscateOfGerono(amplitude_m=FLIGHT_LEMNISCATE_AMPLITUDE_M, speed_m_s=FLIGHT_LEMNISCATE_SPEED_M_S)

    @property
    def name(self) -> str:
        return (f"{self.task}_loe{100 * self.loss_of_effectiveness:g}_{self.chain}_{self.damage}"
                + ("" if self.chain == PAPER_CHAIN or self.resampling == "decimate" else f"_{self.resampling}")
                + ("" if self.airframe == PAPER_AIRFRAME else f"_{self.airframe}"))

    def parameters(self):
        """The airframe's `QuadrotorParameters`."""
        from mjcsd.parameters.airframes import airframe

        return airframe(self.airframe)

    def describe(self) -> dict[str, Any]:
        """Flat, JSON-ready conditions (added to every flight's summary)."""
        return {"task": self.task, "airframe": self.airframe, "chain": self.chain, "damage": self.damage,
                "loe_pct": round(100.0 * self.loss_of_effectiveness, 6), "resampling": self.resampling,
                "harmonic_2p": self.harmonic_fractions[0], "harmonic_3p": self.harmonic_fractions[1],
                "chain_options": ",".join(f"{name}={value}" for name, value in self.chain_options) or None}


def study_conditions(tasks: Sequence[str] = TASKS, losses: Sequence[float] = FLIGHT_LOSS_OF_EFFECTIVENESS,
                     chains: Sequence[str] = CHAINS, damages: Sequence[str] = DAMAGE_VARIANTS, *,
                     base: RealCraftCondition = RealCraftCondition(),
                     airframes: Sequence[str] = (PAPER_AIRFRAME,)) -> list[RealCraftCondition]:
    """Every task x airframe x chain x LOE x damage variant, condition-major; at 0 % LOE only "none"."""
    conditions = []
    for task in tasks:
        for airframe in airframes:
            for chain in chains:
                for loss in losses:
                    for damage in damages:
                        if float(loss) == 0.0 and damage != "none":
                            continue
                        conditions.append(dataclasses.replace(base, task=task, chain=chain, damage=damage,
                                                              loss_of_effectiveness=float(loss), airframe=airframe))
    if not conditions:
        raise ValueError("the grid is empty: at 0 % LOE only the damage variant 'none' is flown")
    return conditions


def condition_params(condition: RealCraftCondition) -> dict:
    """A condition's run parameters: every field, the airframe only where it is not the paper's
    (so the stores made before the airframe was a factor still resume)."""
    return spec_params(condition, omit_defaults=("airframe",))


def study_specs(conditions: Sequence[RealCraftCondition], seeds: Sequence[int]) -> list[RunSpec]:
    """One `RunSpec` per condition x seed; every field of the condition sits in its parameters."""
    named = [(condition.name, {"real_craft_flight": condition_params(condition)}) for condition in conditions]
    return grid(named, list(seeds))


def condition_from_spec(spec: RunSpec) -> RealCraftCondition:
    return from_spec_params(RealCraftCondition, spec.params["real_craft_flight"])


def rotor_frequency_hz(omega_rad_s: float) -> float:
    return omega_rad_s / (2.0 * math.pi)
