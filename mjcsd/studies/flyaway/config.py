"""What the flyaway study flies: the chain variants, Section IV's grid, the thresholds.

The question (the paper's Section IV): its real craft had "frequent flyaway events" at 21.5 % LOE
on the lemniscate and none at 14.6 %.  A cut blade shakes the craft; what carries the shaking to
the position?  The classic path is the accelerometer: clipped or rectified, it biases the specific
force that INDI's thrust loop feeds back and that the position estimate integrates.  Each variant
below is the real chain (`mjcsd.systems.indiflight.IndiflightProfile`) on TU Delft's 3-inch
airframe with one path switched, so a difference between a variant and the firmware's chain
names the path that carries it.  The variants (a one-at-a-time ablation around the firmware's
chain, not a full factorial: 2^6 chains x the grid would be 3,840 flights for six switches of
which, at the vibration the rigid twin produces, most cannot interact; the two estimators and the
project's earlier chain are added as whole levels):

- ``firmware``: the firmware's paths: INDI's thrust loop on the accelerometer (``indi.c``), the
  position and velocity from its estimator on the accelerometer with motion capture at 25 Hz
  (``ekf.c``, the firmware's default measurement variance, which the real logs support), the
  ESC command path (DShot values, the ESC's curve), the chip clipping at +-16 g, no soft mount;
- ``velocity feedback``: INDI's thrust loop on the differentiated velocity instead;
- ``mocap estimate``: noisy motion-capture point samples at the INDI rate instead of the estimate;
- ``estimator 2024``: the estimator with the measurement variances of TU Delft's September 2024
  CLI diff (0.5, 0.5, 4 m^2): a much weaker pull towards motion capture;
- ``no ESC path``: INDI's rotor-speed commands straight to the rotors;
- ``soft mount``: the IMU on a soft mount (200 Hz, damping 0.1; `SoftMount`'s middle values);
- ``no clipping``: the chip's full scale at 1000 g instead of 16 g;
- ``earlier chain``: this project's real chain before these paths (velocity feedback, motion
  capture samples, no ESC path).

The grid: hover and the 2 m / 2.5 m/s lemniscate, LOE 0, 14.6 and 21.5 % on rotor 3 by a cut
blade with every damage term (`mjcsd.studies.real_craft`'s ``all``; none at 0 %), at least 10
flights per cell.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

from mjcsd.studies.real_craft.config import (FLYAWAY_CLIMB_M, REAL_CHAIN, TASKS, RealCraftCondition, condition_params)
from mjcsd.studies.vibration.config import FLIGHT_LOSS_OF_EFFECTIVENESS
from mjcsd.sweep import RunSpec, from_spec_params, grid

AIRFRAME = "tudelft-3inch"
FLIGHTS_PER_CELL = 10
FIRMWARE = {"thrust_feedback": "accelerometer", "estimator": "ekf", "esc_command_path": True}
SOFT_MOUNT = (200.0, 0.1)  # `SoftMount`'s defaults: the middle of the typical ranges
VARIANTS: dict[str, dict[str, Any]] = {
    "firmware": FIRMWARE,
    "velocity feedback": {**FIRMWARE, "thrust_feedback": "velocity"},
    "mocap estimate": {**FIRMWARE, "estimator": "mocap"},
    "estimator 2024": {**FIRMWARE, "estimator": "ekf-2024"},
    "no ESC path": {**FIRMWARE, "esc_command_path": False},
    "soft mount": {**FIRMWARE, "soft_mount": SOFT_MOUNT},
    "no clipping": {**FIRMWARE, "accelerometer_range_g": 1000.0},
    "earlier chain": {"thrust_feedback": "velocity", "estimator": "mocap", "esc_command_path": False},
}
# Which path each variant switches, against the firmware's chain (for the report's ablation).
SWITCHED = {"velocity feedback": "INDI's thrust feedback", "mocap estimate": "the position estimate",
            "estimator 2024": "the estimate's pull to motion capture", "no ESC path": "the ESC command path",
            "soft mount": "the IMU's mount", "no clipping": "the accelerometer's clipping",
            "earlier chain": "thrust feedback, estimate and ESC path together"}
# Thresholds the run records the streaming AC1's first crossing of (the analysis calibrates one on
# the healthy flights and takes the lowest of these at or above it).
AC1_THRESHOLDS = (0.80, 0.85, 0.88, 0.90, 0.92, 0.94, 0.95, 0.96, 0.97, 0.98, 0.99)
# AC1 of the first second is not counted: the start settles (the flight starts in the air).
AC1_SETTLE_S = 1.0


def variant_condition(variant: str, task: str, loss: float, *, duration_s: float = 20.0,
                      damaged_rotor: int = 3) -> RealCraftCondition:
    """The real-craft condition of one cell: the variant's chain options, every damage term above 0 %."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose from {', '.join(VARIANTS)}")
    return RealCraftCondition(task=task, loss_of_effectiveness=float(loss), chain=REAL_CHAIN,
                              damage="all" if loss > 0 else "none", damaged_rotor=damaged_rotor,
                              duration_s=duration_s, chain_options=tuple(VARIANTS[variant].items()),
                              airframe=AIRFRAME)


@dataclasses.dataclass(frozen=True)
class FlyawayCell:
    """One cell of the grid: a variant, a task, an LOE."""

    variant: str
    task: str
    loss_of_effectiveness: float

    @property
    def name(self) -> str:
        return f"{self.variant.replace(' ', '_')}_{self.task}_loe{100 * self.loss_of_effectiveness:g}"


def cells(variants: Sequence[str] = tuple(VARIANTS), tasks: Sequence[str] = TASKS,
          losses: Sequence[float] = FLIGHT_LOSS_OF_EFFECTIVENESS) -> list[FlyawayCell]:
    for name in variants:
        if name not in VARIANTS:
            raise ValueError(f"unknown variant {name!r}; choose from {', '.join(VARIANTS)}")
    for task in tasks:
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
    found = [FlyawayCell(v, t, float(loss)) for v in variants for t in tasks for loss in losses]
    if not found:
        raise ValueError("the grid is empty")
    return found


def study_specs(grid_cells: Sequence[FlyawayCell], seeds: Sequence[int], duration_s: float) -> list[RunSpec]:
    named = [(cell.name, {"variant": cell.variant, "real_craft_flight": condition_params(
        variant_condition(cell.variant, cell.task, cell.loss_of_effectiveness, duration_s=duration_s))})
        for cell in grid_cells]
    return grid(named, list(seeds))


def condition_of(spec: RunSpec) -> RealCraftCondition:
    return from_spec_params(RealCraftCondition, spec.params["real_craft_flight"])


__all__ = ["AC1_SETTLE_S", "AC1_THRESHOLDS", "AIRFRAME", "FIRMWARE", "FLIGHTS_PER_CELL", "FLYAWAY_CLIMB_M",
           "FlyawayCell", "SWITCHED", "VARIANTS", "cells", "condition_of", "study_specs", "variant_condition"]
