"""Physical parameters of the inverted pendulum on a cart (paper Section III-A-1).

Plain data with no MuJoCo or CasADi import, so that the MuJoCo plant
(`mjcsd.systems.cartpole`) and the NMPC's internal model (`mjcsd.control.nmpc`) read the
same numbers.  Every number from the paper is written here once, with its unit.
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class CartPoleParameters:
    """Cart-pole parameters; defaults are the paper's nominal values (Section III-A-1).

    theta = 0 is upright; positive theta tilts the pole towards +x.
    """

    cart_mass: float = 2.0  # M [kg]
    pole_mass: float = 0.5  # m [kg]
    pole_length: float = 0.5  # l [m], pivot to the pole's centre of mass
    pole_inertia: float = 0.005  # I [kg m^2], about the pole's centre of mass
    pole_damping: float = 0.01  # c [N m s], viscous friction at the hinge
    cart_friction: float = 0.1  # b [N s / m], viscous friction of the cart
    gravity: float = 9.81  # g [m / s^2]
    destabilizing_amplifier: float = 1.0  # d [-], scales m l g sin(theta) (Section III-A-3)
    actuator_tau: float | None = 0.0333  # tau [s] of the first-order force actuator; None: no actuator

    def __post_init__(self) -> None:
        for name in ("cart_mass", "pole_mass", "pole_length", "pole_inertia", "gravity",
                     "destabilizing_amplifier"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("pole_damping", "cart_friction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
        if self.actuator_tau is not None and not (math.isfinite(self.actuator_tau) and self.actuator_tau > 0):
            raise ValueError(f"actuator_tau must be positive or None, got {self.actuator_tau!r}")

    def replace(self, **changes) -> "CartPoleParameters":
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class CartPoleSensing:
    """White measurement noise on the state fed to the controller (Section III-A-1)."""

    sigma_x: float = 0.01  # [m]
    sigma_xdot: float = 0.001  # [m / s]
    sigma_theta: float = 0.01  # [rad]
    sigma_thetadot: float = 0.001  # [rad / s]

    def as_vector(self) -> tuple[float, float, float, float]:
        """Standard deviations in the order z = [x, xdot, theta, thetadot]."""
        return (self.sigma_x, self.sigma_xdot, self.sigma_theta, self.sigma_thetadot)


SIMULATION_RATE_HZ = 100.0  # Section III-A-1: simulation (and RK4 integration) at 100 Hz
CONTROL_HOLD_STEPS = 2  # each NMPC action is held for two simulation steps (50 Hz controller)
