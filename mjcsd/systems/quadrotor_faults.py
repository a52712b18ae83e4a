"""The quadrotor's faults as the plant and the compiled loop apply them: a blade's rotating mass
imbalance (`BladeImbalance`), the loss of thrust effectiveness lambda per rotor
(`loss_of_effectiveness_vector`, eq. loe) and its linear growth in time (`ramped_effectiveness`,
which `mjcsd.flight.kernel` compiles: one text for both, so this file is in the flight loops'
source digests).  Re-exported by `mjcsd.systems.quadrotor`, where they have always been.
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class BladeImbalance:
    """Rotating imbalance of a damaged propeller: in-plane force m_u r_u omega^2 at the rotor.

    The force turns with the rotor angle phi_i (phi_i-dot = omega_i, in the rotor's spin
    direction, which is opposite to its yaw reaction torque) and acts at the propeller hub
    (site rotorN_hub, 12 mm above the centre of mass), so besides shaking the craft sideways
    it rocks it in roll and pitch and twists it in yaw at the rotor frequency.  Default: a 3-inch tri-blade
    polycarbonate prop with 3 mm cut off one blade tip: tip chord ~8 mm x thickness ~0.6 mm x
    3 mm x 1.2 g/cm^3 = 17 mg, rounded to 20 mg, missing at ~35 mm from the hub, so
    m_u r_u = 7e-7 kg m; at hover (1104 rad/s) that is 0.85 N, 20 % of the weight, at 176 Hz.
    `rotor` is 1..4; the paper's flights damage rotor 3 (aft left).
    """

    rotor: int = 3
    imbalance_mass_kg: float = 20e-6  # m_u [kg]
    imbalance_radius_m: float = 0.035  # r_u [m]

    def __post_init__(self) -> None:
        if self.rotor not in (1, 2, 3, 4):
            raise ValueError(f"rotor must be 1..4, got {self.rotor!r}")
        for name in ("imbalance_mass_kg", "imbalance_radius_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")

    @property
    def imbalance(self) -> float:
        """m_u r_u [kg m]."""
        return self.imbalance_mass_kg * self.imbalance_radius_m

    def force_amplitude(self, rotor_speed: float) -> float:
        """|F| = m_u r_u omega^2 [N] at rotor speed `rotor_speed` [rad/s]."""
        return self.imbalance * rotor_speed ** 2


def loss_of_effectiveness_vector(loss: float, rotor: int) -> tuple[float, float, float, float]:
    """lambda per rotor for a fractional thrust loss `loss` (0.2 = 20 % lost) on `rotor` (1..4)."""
    if not (math.isfinite(loss) and 0.0 <= loss < 1.0):
        raise ValueError(f"loss must be in [0, 1), got {loss!r}")
    if rotor not in (1, 2, 3, 4):
        raise ValueError(f"rotor must be 1..4, got {rotor!r}")
    lambdas = [1.0, 1.0, 1.0, 1.0]
    lambdas[rotor - 1] = 1.0 - loss
    return tuple(lambdas)


def ramped_effectiveness(effectiveness: float, fault_start_s: float, fault_ramp_s: float, t: float) -> float:
    """lambda(t) of a rotor whose fault grows linearly: 1 up to `fault_start_s`, `effectiveness`
    (its lambda in (0, 1]) from `fault_start_s + fault_ramp_s` on, and in between
    1 + s (lambda - 1) with s = (t - fault_start_s) / fault_ramp_s; `fault_ramp_s` 0 is the step.

    The thrust gear `_rotor_gear` is linear in lambda, so the gears follow the same ramp.  Written
    once: the compiled loop's `mjcsd.flight.kernel.ramped_effectiveness` is this function compiled
    (the two agree to the bit); at and after the ramp's end lambda is `effectiveness` itself.
    """
    if fault_ramp_s <= 0.0:
        return effectiveness
    s = (t - fault_start_s) / fault_ramp_s
    if s >= 1.0:
        return effectiveness
    if s <= 0.0:
        return 1.0
    return 1.0 + s * (effectiveness - 1.0)
