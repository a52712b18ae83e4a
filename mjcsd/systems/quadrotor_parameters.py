"""Physical parameters of the 3-inch quadrotor (paper Section III-B-2).

Plain data with no MuJoCo import, so that the MuJoCo plant (`mjcsd.systems.quadrotor`) and the
INDI controller's model knowledge (`mjcsd.control.indi`) read the same numbers.  Every number
from the paper is written here once, with its unit.

Frames: body x forward, y right, z down (the paper's convention); inertial north-east-down.
Rotor order follows the signs of the paper's M_c (the Betaflight order):
1 rear-right, 2 front-right, 3 rear-left, 4 front-left, at (+-b, +-b) in the body frame;
yaw-torque signs +, -, -, +.  The paper's flights damage the aft-left rotor, rotor 3.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

# Body-frame rotor positions (x forward, y right) in units of b, in rotor order 1..4.
ROTOR_LAYOUT = ((-1.0, +1.0), (+1.0, +1.0), (-1.0, -1.0), (+1.0, -1.0))
# Sign of each rotor's yaw reaction torque about body z (down), row 3 of M_c.
ROTOR_YAW_SIGN = (+1.0, -1.0, -1.0, +1.0)


@dataclasses.dataclass(frozen=True)
class QuadrotorParameters:
    """Quadrotor parameters; defaults are the paper's values (Section III-B-2)."""

    mass: float = 0.433  # m [kg]
    inertia: tuple[float, float, float] = (8.65e-4, 1.07e-3, 1.71e-3)  # I_v diagonal [kg m^2]
    arm: float = 0.077  # b [m], roll/pitch lever of each rotor
    thrust_coefficient: float = 8.72e-7  # kappa [N s^2]
    yaw_coefficient: float = 4.29e-9  # nu [N m s^2]
    motor_tau: float = 0.017  # tau_i [s], first-order rotor-speed lag
    gravity: float = 9.81  # g [m / s^2]

    def __post_init__(self) -> None:
        scalars = ("mass", "arm", "thrust_coefficient", "yaw_coefficient", "motor_tau", "gravity")
        for name in scalars:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if len(self.inertia) != 3 or not all(math.isfinite(v) and v > 0 for v in self.inertia):
            raise ValueError(f"inertia must be three positive numbers, got {self.inertia!r}")

    def replace(self, **changes) -> "QuadrotorParameters":
        return dataclasses.replace(self, **changes)

    def torque_effectiveness(self, loss_of_effectiveness: np.ndarray | None = None) -> np.ndarray:
        """The paper's M_c (3 x 4): body torques [N m] per squared rotor speed [rad^2/s^2].

        `loss_of_effectiveness` holds lambda_i in (0, 1] per rotor (eq. loe); it scales
        kappa_i only, never nu_i.
        """
        lam = np.ones(4) if loss_of_effectiveness is None else np.asarray(loss_of_effectiveness, float)
        kappa = self.thrust_coefficient * lam
        layout = np.asarray(ROTOR_LAYOUT)
        roll = -layout[:, 1] * self.arm * kappa  # row 1: -b k1, -b k2, +b k3, +b k4
        pitch = layout[:, 0] * self.arm * kappa  # row 2: -b k1, +b k2, -b k3, +b k4
        yaw = np.asarray(ROTOR_YAW_SIGN) * self.yaw_coefficient
        return np.vstack([roll, pitch, yaw])

    def hover_rotor_speed(self) -> float:
        """Rotor speed [rad/s] at which four healthy rotors carry the weight."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.thrust_coefficient))


@dataclasses.dataclass(frozen=True)
class QuadrotorSensing:
    """White measurement noise on the state fed to the controller (Section III-B-2)."""

    sigma_attitude: float = 0.01  # [rad]
    sigma_velocity: float = 0.01  # [m / s]
    sigma_rate: float = 0.009  # [rad / s]


CONTROL_RATE_HZ = 250.0  # Section III-B-2: the simulation and controller run at 250 Hz


@dataclasses.dataclass(frozen=True)
class RotorLimits:
    """Rotor-speed limits [rad/s]; not in the paper (see DESIGN.md), so chosen and justified here.

    The maximum decides the loss-of-control study: with no limit INDI never lost control in
    exploration.  The values and their justification are owned by `mjcsd.systems.quadrotor`.
    """

    omega_min: float = 200.0  # [rad/s] idle speed that keeps the ESC spinning
    omega_max: float = 2300.0  # [rad/s] loaded top speed of a 3-inch motor and prop

    def __post_init__(self) -> None:
        if not (math.isfinite(self.omega_min) and math.isfinite(self.omega_max)):
            raise ValueError("rotor-speed limits must be finite")
        if not (0.0 <= self.omega_min < self.omega_max):
            raise ValueError(
                f"need 0 <= omega_min < omega_max, got {self.omega_min!r} and {self.omega_max!r}")


@dataclasses.dataclass(frozen=True)
class QuadrotorMeasurement:
    """What the flight controller sees at one control step (noisy where the paper adds noise).

    Frames: inertial north-east-down (NED), body forward-right-down (FRD).
    """

    time: float  # [s]
    position: np.ndarray  # (3,) NED [m]
    velocity: np.ndarray  # (3,) NED [m/s]
    rotation: np.ndarray  # (3, 3) body FRD -> NED rotation matrix (the paper's R is its transpose)
    euler: np.ndarray  # (3,) roll, pitch, yaw (ZYX convention) [rad]
    body_rates: np.ndarray  # (3,) Omega = p, q, r in FRD [rad/s]
    rotor_speeds: np.ndarray  # (4,) omega_i as reported by the ESCs [rad/s]
