"""Physical parameters of the 3-inch quadrotor (paper Section III-B-2).

Plain data with no MuJoCo import, so that the MuJoCo plant (`mjcsd.systems.quadrotor`) and the
INDI controller's model knowledge (`mjcsd.control.indi`) read the same numbers.  Every number
from the paper is written here once, with its unit.

Frames: body x forward, y right, z down (the paper's convention); inertial north-east-down.
Rotor order follows the signs of the paper's M_c (the Betaflight order):
1 rear-right, 2 front-right, 3 rear-left, 4 front-left, at (+-b, +-b) in the body frame;
yaw-torque signs +, -, -, +.  The paper's flights damage the aft-left rotor, rotor 3.

`QuadrotorParameters` describes any quad-X airframe in that rotor order: its defaults are the
paper's craft, and the optional fields (rotor positions, yaw moment per thrust, per-rotor yaw
signs, idle and top rotor speeds, the ESC's input nonlinearity) let another craft be written
down without touching the paper's numbers (`mjcsd.parameters.airframes` holds TU Delft's 3-inch
craft).  Left at their defaults, every derived quantity is computed exactly as before, to the bit.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

# Body-frame rotor positions (x forward, y right) in units of b, in rotor order 1..4.
ROTOR_LAYOUT = ((-1.0, +1.0), (+1.0, +1.0), (-1.0, -1.0), (+1.0, -1.0))
# Sign of each rotor's yaw reaction torque about body z (down), row 3 of M_c.
ROTOR_YAW_SIGN = (+1.0, -1.0, -1.0, +1.0)


@dataclasses.dataclass(frozen=True)
class QuadrotorParameters:
    """Quadrotor parameters; defaults are the paper's values (Section III-B-2).

    The airframe fields after `gravity` are not in the paper and default to its craft:
    `rotor_positions` ((x, y) per rotor in body FRD [m], rotor order 1..4; None: (+-arm, +-arm)
    as `ROTOR_LAYOUT`), `yaw_moment_per_thrust` (CM [m]: yaw reaction torque = CM x thrust, the
    model of Indiflight's tools, in place of the paper's nu; give exactly one of it and
    `yaw_coefficient`), `rotor_yaw_signs` (sign of each rotor's yaw reaction about body z-down,
    which fixes its spin: a rotor turns against its reaction), `idle_rotor_speed` and
    `max_rotor_speed` [rad/s] (the craft's own limits; None: `RotorLimits`' chosen ones) and
    `esc_nonlinearity` (k of T / T_max = k u^2 + (1 - k) u, u the normalised motor command in
    [0, 1]; None: not modelled).  `name` labels the airframe in records and tables.
    """

    mass: float = 0.433  # m [kg]
    inertia: tuple[float, float, float] = (8.65e-4, 1.07e-3, 1.71e-3)  # I_v diagonal [kg m^2]
    arm: float = 0.077  # b [m], roll/pitch lever of each rotor
    thrust_coefficient: float = 8.72e-7  # kappa [N s^2]
    yaw_coefficient: float | None = 4.29e-9  # nu [N m s^2]
    motor_tau: float = 0.017  # tau_i [s], first-order rotor-speed lag
    gravity: float = 9.81  # g [m / s^2]
    # --- not in the paper (see the class docstring); the defaults are its craft
    rotor_positions: tuple[tuple[float, float], ...] | None = None  # (x, y) FRD [m] per rotor
    yaw_moment_per_thrust: float | None = None  # CM [m]
    rotor_yaw_signs: tuple[float, float, float, float] = ROTOR_YAW_SIGN
    idle_rotor_speed: float | None = None  # [rad/s]
    max_rotor_speed: float | None = None  # [rad/s]
    esc_nonlinearity: float | None = None  # k_ESC [-]
    name: str = "paper"

    def __post_init__(self) -> None:
        scalars = ("mass", "arm", "thrust_coefficient", "motor_tau", "gravity")
        for name in scalars:
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if len(self.inertia) != 3 or not all(math.isfinite(v) and v > 0 for v in self.inertia):
            raise ValueError(f"inertia must be three positive numbers, got {self.inertia!r}")
        if (self.yaw_coefficient is None) == (self.yaw_moment_per_thrust is None):
            raise ValueError("give exactly one of yaw_coefficient (nu) and yaw_moment_per_thrust (CM), got "
                             f"{self.yaw_coefficient!r} and {self.yaw_moment_per_thrust!r}")
        for name in ("yaw_coefficient", "yaw_moment_per_thrust", "idle_rotor_speed", "max_rotor_speed"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, numbers.Real) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number or None, got {value!r}")
        if self.idle_rotor_speed is not None and self.max_rotor_speed is not None \
                and not self.idle_rotor_speed < self.max_rotor_speed:
            raise ValueError(f"idle_rotor_speed {self.idle_rotor_speed!r} must be below max_rotor_speed "
                             f"{self.max_rotor_speed!r}")
        if self.esc_nonlinearity is not None and not (
                isinstance(self.esc_nonlinearity, numbers.Real) and 0.0 <= self.esc_nonlinearity <= 1.0):
            raise ValueError(f"esc_nonlinearity must be in [0, 1] or None, got {self.esc_nonlinearity!r}")
        signs = tuple(self.rotor_yaw_signs)
        if len(signs) != 4 or sorted(signs) != [-1.0, -1.0, 1.0, 1.0]:
            raise ValueError(f"rotor_yaw_signs must be two +1 and two -1 in rotor order, got {self.rotor_yaw_signs!r}")
        object.__setattr__(self, "rotor_yaw_signs", tuple(float(v) for v in signs))
        if self.rotor_positions is not None:
            positions = tuple(tuple(float(v) for v in p) for p in self.rotor_positions)
            if len(positions) != 4 or any(len(p) != 2 or not all(math.isfinite(v) for v in p) for p in positions):
                raise ValueError(f"rotor_positions must be four (x, y) pairs in metres, got {self.rotor_positions!r}")
            # Rotor order is the Betaflight order: each rotor in its quadrant of the layout.
            for (x, y), (sx, sy) in zip(positions, ROTOR_LAYOUT):
                if not (x * sx > 0 and y * sy > 0):
                    raise ValueError(f"rotor_positions must follow the rotor order 1 rear-right, 2 front-right, "
                                     f"3 rear-left, 4 front-left (FRD), got {self.rotor_positions!r}")
            object.__setattr__(self, "rotor_positions", positions)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")

    def replace(self, **changes) -> "QuadrotorParameters":
        return dataclasses.replace(self, **changes)

    def describe(self) -> dict:
        """The fields as a JSON-ready dict, leaving out the airframe fields not in the paper while
        they hold their defaults (so the paper's craft is described as it always was)."""
        described = dataclasses.asdict(self)
        for name in _AIRFRAME_FIELDS:
            if getattr(self, name) == _AIRFRAME_DEFAULTS[name]:
                del described[name]
        return described

    def rotor_positions_frd(self) -> np.ndarray:
        """(4, 2) rotor positions (x forward, y right) [m] in rotor order."""
        if self.rotor_positions is None:
            return np.asarray(ROTOR_LAYOUT) * self.arm
        return np.asarray(self.rotor_positions, dtype=float)

    def yaw_torque_coefficient(self) -> float:
        """nu [N m s^2]: the yaw reaction torque per squared rotor speed of a healthy rotor
        (the paper's nu, or CM kappa for an airframe given by its yaw moment per thrust)."""
        if self.yaw_coefficient is not None:
            return self.yaw_coefficient
        return self.yaw_moment_per_thrust * self.thrust_coefficient

    def torque_effectiveness(self, loss_of_effectiveness: np.ndarray | None = None) -> np.ndarray:
        """The paper's M_c (3 x 4): body torques [N m] per squared rotor speed [rad^2/s^2].

        `loss_of_effectiveness` holds lambda_i in (0, 1] per rotor (eq. loe); it scales
        kappa_i only, never nu_i (for a CM airframe too: the same fault model on every craft).
        Row 1 is -y_i kappa_i, row 2 x_i kappa_i (FRD positions), row 3 s_i nu.
        """
        lam = np.ones(4) if loss_of_effectiveness is None else np.asarray(loss_of_effectiveness, float)
        kappa = self.thrust_coefficient * lam
        if self.rotor_positions is None:  # the paper's square layout, computed as it always was
            layout = np.asarray(ROTOR_LAYOUT)
            roll = -layout[:, 1] * self.arm * kappa  # row 1: -b k1, -b k2, +b k3, +b k4
            pitch = layout[:, 0] * self.arm * kappa  # row 2: -b k1, +b k2, -b k3, +b k4
        else:
            positions = self.rotor_positions_frd()
            roll = -positions[:, 1] * kappa
            pitch = positions[:, 0] * kappa
        yaw = np.asarray(self.rotor_yaw_signs) * self.yaw_torque_coefficient()
        return np.vstack([roll, pitch, yaw])

    def hover_rotor_speed(self) -> float:
        """Rotor speed [rad/s] at which four healthy rotors carry the weight."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.thrust_coefficient))

    def spin_signs(self) -> np.ndarray:
        """Spin direction of each rotor about body z-up (+1 counter-clockwise seen from above).

        The air's drag torque opposes a rotor's spin, so the reaction on the body (sign s_i
        about z-down) points against it: the rotor turns at -s_i about z-down, +s_i about z-up.
        """
        return np.asarray(self.rotor_yaw_signs, dtype=float)

    def motor_command(self, rotor_speed) -> np.ndarray:
        """The normalised motor command u in [0, 1] that holds `rotor_speed` [rad/s] in steady state.

        The ESC maps u to a steady speed omega_0 + (omega_max - omega_0) sqrt(k u^2 + (1 - k) u)
        (omega_0 the idle speed at u = 0, k the input nonlinearity `esc_nonlinearity`: thrust
        above idle, T / T_max = k u^2 + (1 - k) u, as TU Delft's genGMc.py and its motor RLS
        write it); solved here for u >= 0, speeds clipped to [idle, max].  Needs the idle and
        top speeds and the nonlinearity.
        """
        if self.max_rotor_speed is None or self.esc_nonlinearity is None or self.idle_rotor_speed is None:
            raise ValueError(f"airframe {self.name!r} has no idle and top speed and esc_nonlinearity: "
                             "no motor-command model")
        k = self.esc_nonlinearity
        span = self.max_rotor_speed - self.idle_rotor_speed
        fraction = np.clip((np.asarray(rotor_speed, dtype=float) - self.idle_rotor_speed) / span, 0.0, 1.0) ** 2
        if k == 0.0:
            return fraction
        return (-(1.0 - k) + np.sqrt((1.0 - k) ** 2 + 4.0 * k * fraction)) / (2.0 * k)

    def steady_rotor_speed(self, motor_command) -> np.ndarray:
        """The steady rotor speed [rad/s] of a normalised motor command u (the inverse of `motor_command`)."""
        if self.max_rotor_speed is None or self.esc_nonlinearity is None or self.idle_rotor_speed is None:
            raise ValueError(f"airframe {self.name!r} has no motor-command model")
        u = np.asarray(motor_command, dtype=float)
        k = self.esc_nonlinearity
        return self.idle_rotor_speed + (self.max_rotor_speed - self.idle_rotor_speed) * np.sqrt(
            k * u * u + (1.0 - k) * u)


# The fields added for airframes other than the paper's (`QuadrotorParameters.describe`).
_AIRFRAME_FIELDS = ("rotor_positions", "yaw_moment_per_thrust", "rotor_yaw_signs", "idle_rotor_speed",
                    "max_rotor_speed", "esc_nonlinearity", "name")
_AIRFRAME_DEFAULTS = {field.name: field.default for field in dataclasses.fields(QuadrotorParameters)
                      if field.name in _AIRFRAME_FIELDS}


@dataclasses.dataclass(frozen=True)
class QuadrotorSensing:
    """White measurement noise on the state fed to the controller (Section III-B-2)."""

    sigma_attitude: float = 0.01  # [rad], on each ZYX Euler angle
    sigma_velocity: float = 0.01  # [m / s], on each NED velocity component
    sigma_rate: float = 0.009  # [rad / s], on each FRD body rate
    # The paper states no position noise; 0 keeps its setting (motion capture is precise).
    sigma_position: float = 0.0  # [m], on each NED position component

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{field.name} must be a non-negative finite number, got {value!r}")


@dataclasses.dataclass(frozen=True)
class EscTelemetry:
    """Rotor-speed measurement as reported by an ESC over bidirectional DShot (not in the paper).

    The real craft's rotor speeds come from the ESCs through bidirectional DShot (Section IV-A).
    The ESC times one electrical revolution and sends its period in microseconds as a 9-bit
    mantissa and a 3-bit exponent (period = mantissa << exponent), so the reported speed is
    quantised to 1/256..1/512 of its value (at hover, 1104 rad/s with 7 pole pairs: an 813 us
    period sent in 2 us steps, about 2.7 rad/s).  Timing jitter of the zero-crossing detection is
    modelled as white Gaussian noise on the period, `period_jitter_us` (0.5 us: half the
    protocol's 1 us resolution; a stated choice, not a measured value).
    `pole_pairs` = 7 is the 12N14P stator/magnet layout of common 3-inch motors (1404..2004).
    """

    pole_pairs: int = 7
    period_jitter_us: float = 0.5  # [us] standard deviation
    quantise: bool = True

    def __post_init__(self) -> None:
        if int(self.pole_pairs) != self.pole_pairs or self.pole_pairs < 1:
            raise ValueError(f"pole_pairs must be a positive integer, got {self.pole_pairs!r}")
        if not (math.isfinite(self.period_jitter_us) and self.period_jitter_us >= 0):
            raise ValueError(f"period_jitter_us must be >= 0, got {self.period_jitter_us!r}")

    def measure(self, rotor_speeds: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """ESC-reported rotor speeds [rad/s] for true speeds `rotor_speeds` [rad/s].

        A rotor at or below zero speed reports 0 (an ESC reports no period when stopped); the
        longest period the encoding holds, 511 << 7 us, is the slowest speed it reports.
        """
        omega = np.asarray(rotor_speeds, dtype=float)
        reported = self.reported_speeds(omega.ravel().tolist(), rng.standard_normal(omega.size).tolist())
        return np.array(reported).reshape(omega.shape)

    def reported_speeds(self, rotor_speeds: list[float], unit_noise: list[float]) -> list[float]:
        """`measure` on plain lists, with the jitter's standard-normal draws given (one per speed).

        The plant draws all of a step's noise in one call and hands the ESC its share; `measure`
        draws the same numbers from `rng` (a Generator's normals do not depend on how they are
        batched), so both give identical results for the same stream.
        """
        # The encoding is `mjcsd.maths.dshot.esc_reported_speeds`, the one implementation the
        # compiled flight loop calls too (a plain loop; numba-compiled where numba is present).
        # Imported here: this module stays free of numba (and the scipy numba imports) until used.
        from mjcsd.maths.dshot import reported_speeds

        return reported_speeds(rotor_speeds, unit_noise, self.pole_pairs, self.period_jitter_us,
                               self.quantise).tolist()

CONTROL_RATE_HZ = 250.0  # Section III-B-2: the simulation and controller run at 250 Hz


@dataclasses.dataclass(frozen=True)
class RotorLimits:
    """Rotor-speed limits [rad/s]; not in the paper, so chosen and justified here.

    The maximum decides the loss-of-control study: with no limit INDI never lost control in
    exploration.  It is set by thrust, not by motor speed: the paper's kappa is the real craft's
    effective coefficient, and what a 3-inch motor and prop can deliver is best known as static
    thrust.  Manufacturers' thrust tables for 3-inch props on 1404..1507 motors at 4S list about
    350..500 g per motor at full throttle; with four motors on this 433 g craft that is a
    thrust-to-weight ratio of 3.2..4.6.  `omega_max` = 2200 rad/s (21 krpm) gives
    T/W = (omega_max / omega_hover)^2 = (2200 / 1104)^2 = 3.97, i.e. 430 g per motor, the
    middle of that range.  (A motor-speed argument, KV x battery voltage x ~0.7 loaded, would
    allow 25..35 krpm, which with the paper's kappa would mean T/W 5..10: not a 3-inch craft.)
    `omega_min` = 300 rad/s (2.9 krpm) is Betaflight's dynamic idle range for small quads
    (2.5..4 krpm), which keeps the ESC synchronised; it is 7 % of the hover thrust per rotor.
    """

    omega_min: float = 300.0  # [rad/s] idle speed that keeps the ESC spinning
    omega_max: float = 2200.0  # [rad/s] full-throttle speed of a 3-inch motor and prop

    def __post_init__(self) -> None:
        if not (math.isfinite(self.omega_min) and math.isfinite(self.omega_max)):
            raise ValueError("rotor-speed limits must be finite")
        if not (0.0 <= self.omega_min < self.omega_max):
            raise ValueError(
                f"need 0 <= omega_min < omega_max, got {self.omega_min!r} and {self.omega_max!r}")

    def thrust_to_weight(self, parameters: QuadrotorParameters = QuadrotorParameters()) -> float:
        """Thrust-to-weight ratio of four healthy rotors at `omega_max`: (omega_max / omega_hover)^2."""
        return (self.omega_max / parameters.hover_rotor_speed()) ** 2

    def thrust_capacity(self, effectiveness: float,
                        parameters: QuadrotorParameters = QuadrotorParameters(),
                        yaw_balanced: bool = True) -> float:
        """Most thrust, over the weight, with one rotor at lambda = `effectiveness` and no net torque.

        In closed form: with rotor 3 weak, roll and pitch balance give u1 = u4 and u2 = lambda u3
        (u = omega^2); yaw balance (equal nu) adds u1 = (1 + lambda) u3 / 2, so the thrust is
        kappa u3 (1 + 3 lambda), at most T/W (1 + 3 lambda) / 4 of the weight; without
        yaw balance u1 = u3 = u_max and it is T/W (1 + lambda) / 2.  The same for any weak rotor.
        """
        if not (math.isfinite(effectiveness) and 0.0 < effectiveness <= 1.0):
            raise ValueError(f"effectiveness must be in (0, 1], got {effectiveness!r}")
        share = (1.0 + 3.0 * effectiveness) / 4.0 if yaw_balanced else (1.0 + effectiveness) / 2.0
        return self.thrust_to_weight(parameters) * share

    @classmethod
    def of_airframe(cls, parameters: QuadrotorParameters = QuadrotorParameters()) -> "RotorLimits":
        """The airframe's own idle and top speeds where it has them, else the chosen defaults above
        (the paper's craft has none: `RotorLimits()`)."""
        default = cls()
        return cls(omega_min=default.omega_min if parameters.idle_rotor_speed is None else parameters.idle_rotor_speed,
                   omega_max=default.omega_max if parameters.max_rotor_speed is None else parameters.max_rotor_speed)

    @classmethod
    def from_thrust_to_weight(cls, thrust_to_weight: float, omega_min: float = 300.0,
                              parameters: QuadrotorParameters = QuadrotorParameters()) -> "RotorLimits":
        """Limits whose `omega_max` gives the thrust-to-weight ratio `thrust_to_weight`."""
        if not (math.isfinite(thrust_to_weight) and thrust_to_weight > 0):
            raise ValueError(f"thrust_to_weight must be positive, got {thrust_to_weight!r}")
        return cls(omega_min=omega_min,
                   omega_max=parameters.hover_rotor_speed() * math.sqrt(thrust_to_weight))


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
    # (3,) the accelerometer's specific force, body FRD [m/s^2], where the chain has one (INDI's
    # thrust_feedback "accelerometer"); None otherwise
    specific_force: np.ndarray | None = None
