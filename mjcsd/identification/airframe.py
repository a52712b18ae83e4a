"""Identify a quadrotor's airframe from its flight logs: thrust coefficient, motor model, control effectiveness.

Three regressions on `FlightSignals` (body FRD, rad/s, m/s^2), each one least-squares problem with
Newey-West standard errors (`mjcsd.identification.regression`), each filtering both of its sides
with the same zero-phase low-pass (`mjcsd.identification.signals.lowpass`, default 20 Hz):

1. Thrust coefficient k [N s^2].  Thrust is k omega^2 per rotor along the body's -z, so the
   specific force along the thrust axis is s = (k / m) sum_i omega_i^2.  The thrust axis u is
   measured, not assumed: the mean specific-force direction in hover (so a tilted or rotated
   accelerometer still gives k, and its tilt is reported).  In hover (every body rate below
   0.5 rad/s, the total omega^2 within 15 % of its median, tilt below 15 deg) s is regressed on
   sum omega^2 through the origin: the slope is k / m, and k follows from the mass (a stated input,
   never fitted: the accelerometer sees k / m only).  Beside it: the same with an intercept (an
   accelerometer bias along u) over all level flight (body rates below 1 rad/s), and the
   gravity balance k = m g / mean(sum omega^2) in hover, which needs no accelerometer at all.
2. Motor model, per rotor: omega + tau omega-dot = w0 + a d + b sqrt(d), d the ESC input in
   [0, 1].  This is the form the Indiflight firmware itself fits in flight (its RLS states
   motor_i_rls_x are a, b, w0, tau), so the two can be compared number for number; from it,
   idle speed w0, top speed w_max = w0 + a + b and the input nonlinearity k_ESC = a / (a + b)
   (omega / w_max is linear in d for k_ESC = 1, in sqrt(d) for 0).  omega is the measured rotor speed
   (the ESC's telemetry), omega-dot its derivative after the low-pass; a pure delay of the
   command (the ESC's and the telemetry's latency together) is scanned over whole samples and
   the one with the smallest residual kept.  Standard errors of w_max and k_ESC by the delta method.
3. Control effectiveness (INDI's G1 and G2), per body axis: Omega-dot = G1 omega^2 + G2 omega-dot
   + c, 4 + 4 + 1 coefficients, on all in-flight samples (the learning phase's excitation and the
   position-held flight).  Omega-dot is the derivative of the low-passed gyro; omega^2 and
   omega-dot the low-passed squared rotor speeds and the derivative of the low-passed rotor
   speeds.  The gyroscopic terms (I_y - I_z) q r / I_x etc. are left out and land in the residual:
   the inertia they need is among the numbers being checked, and with the three rate products as
   free regressors (measured on LOG00230, LOG00259, LOG00269) pitch R^2 rose from 0.80-0.91 to
   0.83-0.96 and the G1 entries moved by about their interval or less, while the products'
   coefficients matched no rigid-body inertia ratio (the pitch row's largest was q r's, ~ -1,
   where the rigid body has p r's (I_z - I_x) / I_y = +0.21): something unmodelled, not the
   gyroscopic term, so no regressor is added for it.  A relative delay of the rotor speeds
   against the gyro is scanned as for the motor.

`frame_check` reads the rotor layout off G1's signs (FRD: a rotor at +y makes negative roll, a
rotor at +x positive pitch), and `validate` predicts each of the three on a flight not used to
identify them (R^2 and NRMSE; the motor model by simulating it from the commands, not one step
ahead).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from mjcsd.identification.regression import LeastSquaresFit, least_squares, normal_quantile, nrmse, r_squared
from mjcsd.identification.signals import DEFAULT_CUTOFF_HZ, FlightSignals, derivative, in_flight_mask, lowpass

__all__ = ["AirframeIdentification", "Estimate", "MotorEstimate", "ThrustEstimate", "EffectivenessEstimate",
           "frame_check", "identify", "identify_effectiveness", "identify_motors", "identify_thrust",
           "simulate_rotor_speed", "thrust_axis_tilt_deg", "validate", "ALIGNED_SENSOR_TILT_DEG", "GRAVITY", "AXES"]

GRAVITY = 9.81  # [m/s^2], the value the project's models use
AXES = ("p", "q", "r")
HOVER_RATE_LIMIT = 0.5  # [rad/s] every filtered body rate below this counts as hover
LEVEL_RATE_LIMIT = 1.0  # [rad/s] ... and below this as level flight (the with-intercept thrust fit)
HOVER_THRUST_BAND = 0.15  # total omega^2 within this fraction of its in-flight median
HOVER_TILT_LIMIT_DEG = 15.0
# Delays are scanned in quarter samples (0.5 ms at 500 Hz): a whole-sample grid biases tau by up
# to half a sample, since a delay and a lag trade against each other in the fit.
MOTOR_DELAYS = tuple(0.25 * i for i in range(0, 33))  # [samples] command delay, 0..16 ms at 500 Hz
ROTOR_DELAYS = tuple(0.25 * i for i in range(-12, 25))  # [samples] rotor-speed delay against the gyro, -6..12 ms


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A number with its standard error; `interval` gives the normal confidence interval."""

    value: float
    standard_error: float

    def interval(self, level: float = 0.95) -> tuple[float, float]:
        z = normal_quantile(level)
        return (self.value - z * self.standard_error, self.value + z * self.standard_error)

    def as_dict(self, level: float = 0.95) -> dict:
        lo, hi = self.interval(level)
        return {"value": self.value, "se": self.standard_error, "ci_low": lo, "ci_high": hi}


def _tilt_deg(attitude: np.ndarray) -> np.ndarray:
    """Angle [deg] between body z and NED down for quaternions (n, 4), body -> NED."""
    w, x, y, z = attitude.T
    r33 = 1.0 - 2.0 * (x * x + y * y)
    return np.degrees(np.arccos(np.clip(r33, -1.0, 1.0)))


def thrust_axis_tilt_deg(flight: FlightSignals, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> float:
    """Angle [deg] between the flight's measured thrust axis (the mean in-flight specific-force
    direction) and body -z: ~0 for an accelerometer aligned with the body, large for a rotated one."""
    flying = in_flight_mask(flight)
    if flying.sum() < 50:
        raise ValueError(f"{flight.name}: fewer than 50 in-flight samples")
    mean = lowpass(flight.specific_force, flight.sample_rate_hz, cutoff_hz)[flying].mean(axis=0)
    return math.degrees(math.acos(max(-1.0, min(1.0, -mean[2] / np.linalg.norm(mean)))))


ALIGNED_SENSOR_TILT_DEG = 20.0  # a thrust axis further than this from body -z: the sensor is not body-aligned


def _as_signals(flights) -> list[FlightSignals]:
    flights = [flights] if isinstance(flights, FlightSignals) else list(flights)
    if not flights or not all(isinstance(f, FlightSignals) for f in flights):
        raise ValueError("need one or more FlightSignals")
    return flights


# --------------------------------------------------------------------------- thrust

@dataclasses.dataclass(frozen=True)
class ThrustEstimate:
    """k from the accelerometer and rotor speeds; see the module docstring (1)."""

    thrust_coefficient: Estimate  # k [N s^2], hover, through the origin
    k_over_m: Estimate  # [m / (kg s^0)] = [1/ (kg) N s^2] slope of s on sum omega^2
    mass_kg: float
    mass_source: str
    with_intercept: Estimate  # k [N s^2], level flight, with an accelerometer bias
    bias: Estimate  # [m/s^2] that bias along the thrust axis
    gravity_balance: float  # k [N s^2] = m g / mean(sum omega^2) in hover
    hover_specific_force: float  # [m/s^2] mean s in hover (g if the craft neither climbs nor sinks)
    hover_sum_omega2: float  # [rad^2/s^2] mean sum omega^2 in hover
    thrust_axis: tuple[tuple[str, tuple[float, float, float]], ...]  # per flight: u in the sensor frame
    hover_samples: int
    fit: LeastSquaresFit
    hover_height_m: float = float("nan")  # median height above the motion-capture origin in hover [m]

    def axis_tilt_deg(self) -> dict[str, float]:
        """Angle [deg] between each flight's measured thrust axis and the body's -z."""
        return {name: math.degrees(math.acos(max(-1.0, min(1.0, -axis[2])))) for name, axis in self.thrust_axis}


def _thrust_design(flight: FlightSignals, cutoff_hz: float):
    fs = flight.sample_rate_hz
    flying = in_flight_mask(flight)
    force = lowpass(flight.specific_force, fs, cutoff_hz)
    sum_w2 = lowpass(np.sum(flight.rotor_speed ** 2, axis=1), fs, cutoff_hz)
    rates = np.abs(lowpass(flight.body_rates, fs, cutoff_hz)).max(axis=1)
    level = flying & (rates < LEVEL_RATE_LIMIT)
    if level.sum() < 50:
        raise ValueError(f"{flight.name}: fewer than 50 level in-flight samples, cannot identify thrust")
    median = np.median(sum_w2[level])
    hover = level & (rates < HOVER_RATE_LIMIT) & (np.abs(sum_w2 / median - 1.0) < HOVER_THRUST_BAND) \
        & (_tilt_deg(flight.attitude) < HOVER_TILT_LIMIT_DEG)
    if hover.sum() < 50:
        raise ValueError(f"{flight.name}: fewer than 50 hover samples, cannot identify thrust")
    mean_force = force[hover].mean(axis=0)
    axis = mean_force / np.linalg.norm(mean_force)  # direction of f: body -z for an aligned sensor
    along = force @ axis  # s: specific force along the thrust axis, positive
    return along, sum_w2, hover, level, tuple(float(v) for v in axis)


def identify_thrust(flights, mass_kg: float, mass_source: str, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                    gravity: float = GRAVITY) -> ThrustEstimate:
    """k from one or more flights, the mass given (with where it comes from)."""
    if not (math.isfinite(mass_kg) and mass_kg > 0):
        raise ValueError(f"mass_kg must be positive, got {mass_kg!r}")
    flights = _as_signals(flights)
    s_h, w_h, s_l, w_l, axes, heights = [], [], [], [], [], []
    for flight in flights:
        along, sum_w2, hover, level, axis = _thrust_design(flight, cutoff_hz)
        if flight.position is not None:
            heights.append(-flight.position[hover, 2])
        s_h.append(along[hover]); w_h.append(sum_w2[hover])
        s_l.append(along[level]); w_l.append(sum_w2[level])
        axes.append((flight.name, axis))
    s_h, w_h, s_l, w_l = map(np.concatenate, (s_h, w_h, s_l, w_l))
    fit = least_squares(w_h[:, None], s_h, ("k_over_m",))
    slope = Estimate(fit.coefficient("k_over_m"), fit.standard_error("k_over_m"))
    biased = least_squares(np.column_stack([w_l, np.ones_like(w_l)]), s_l, ("k_over_m", "bias"))
    return ThrustEstimate(
        thrust_coefficient=Estimate(mass_kg * slope.value, mass_kg * slope.standard_error), k_over_m=slope,
        mass_kg=float(mass_kg), mass_source=mass_source,
        with_intercept=Estimate(mass_kg * biased.coefficient("k_over_m"), mass_kg * biased.standard_error("k_over_m")),
        bias=Estimate(biased.coefficient("bias"), biased.standard_error("bias")),
        gravity_balance=float(mass_kg * gravity / np.mean(w_h)), hover_specific_force=float(np.mean(s_h)),
        hover_sum_omega2=float(np.mean(w_h)), thrust_axis=tuple(axes), hover_samples=int(s_h.size), fit=fit,
        hover_height_m=float(np.median(np.concatenate(heights))) if heights else float("nan"))


# --------------------------------------------------------------------------- motors

@dataclasses.dataclass(frozen=True)
class MotorEstimate:
    """One rotor's first-order model omega + tau omega-dot = w0 + a d + b sqrt(d)."""

    rotor: int  # 1..4 (log index + 1)
    tau_s: Estimate
    idle: Estimate  # w0 [rad/s]
    a: Estimate  # [rad/s]
    b: Estimate  # [rad/s]
    top_speed: Estimate  # w0 + a + b [rad/s]
    nonlinearity: Estimate  # k_ESC = a / (a + b)
    delay_samples: float
    delay_s: float
    fit: LeastSquaresFit

    def coefficients(self) -> dict[str, float]:
        return {"a": self.a.value, "b": self.b.value, "w0": self.idle.value, "tau": self.tau_s.value}


MOTOR_NAMES = ("a", "b", "w0", "tau")


def _shift(x: np.ndarray, delay: float) -> np.ndarray:
    """x delayed by `delay` samples, x(t - delay), linearly interpolated between samples; the end
    values are held where the shift runs off the record (negative `delay`: advanced)."""
    if delay == 0:
        return x
    index = np.arange(x.shape[0], dtype=float) - delay
    return np.interp(index, np.arange(x.shape[0], dtype=float), x)


def _motor_filtered(flight: FlightSignals, rotor: int, cutoff_hz: float):
    """Low-passed command terms d, sqrt(d) and speed omega of `rotor`, and omega's derivative."""
    fs = flight.sample_rate_hz
    d = np.clip(flight.motor_command[:, rotor], 0.0, 1.0)
    omega = lowpass(flight.rotor_speed[:, rotor], fs, cutoff_hz)
    return lowpass(d, fs, cutoff_hz), lowpass(np.sqrt(d), fs, cutoff_hz), omega, derivative(omega, fs)


def _motor_design(filtered, delay: int):
    # Delaying after filtering is the same as before (the filter is time-invariant) but for the
    # first `delay` samples, which the in-flight mask leaves out anyway.
    d, root, omega, omega_dot = filtered
    X = np.column_stack([_shift(d, delay), _shift(root, delay), np.ones_like(d), -omega_dot])
    return X, omega


def _delta_method(fit: LeastSquaresFit, gradient: np.ndarray) -> float:
    return float(math.sqrt(max(gradient @ fit.covariance @ gradient, 0.0)))


def identify_motors(flights, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                    delays: Sequence[int] = MOTOR_DELAYS) -> tuple[MotorEstimate, ...]:
    """The motor model of each rotor from one or more flights (in-flight samples only)."""
    flights = _as_signals(flights)
    masks = [in_flight_mask(f) for f in flights]
    if any(m.sum() < 50 for m in masks):
        raise ValueError("every flight needs at least 50 in-flight samples to identify the motors")
    rate = flights[0].sample_rate_hz
    out = []
    for rotor in range(4):
        best = None
        filtered = [_motor_filtered(f, rotor, cutoff_hz) for f in flights]
        for delay in delays:
            parts = [_motor_design(f, delay) for f in filtered]
            X = np.concatenate([p[0][m] for p, m in zip(parts, masks)])
            y = np.concatenate([p[1][m] for p, m in zip(parts, masks)])
            score = float(np.sum((y - X @ np.linalg.lstsq(X, y, rcond=None)[0]) ** 2))
            if best is None or score < best[0]:
                best = (score, delay, X, y)
        _, delay, X, y = best
        fit = least_squares(X, y, MOTOR_NAMES)
        a, b, w0, tau = fit.coefficients
        se = fit.standard_errors
        top = a + b + w0
        lam = a / (a + b)
        out.append(MotorEstimate(
            rotor=rotor + 1, tau_s=Estimate(tau, se[3]), idle=Estimate(w0, se[2]), a=Estimate(a, se[0]),
            b=Estimate(b, se[1]), top_speed=Estimate(top, _delta_method(fit, np.array([1.0, 1.0, 1.0, 0.0]))),
            nonlinearity=Estimate(lam, _delta_method(fit, np.array([b, -a, 0.0, 0.0]) / (a + b) ** 2)),
            delay_samples=float(delay), delay_s=delay / rate, fit=fit))
    return tuple(out)


def simulate_rotor_speed(flight: FlightSignals, rotor: int, coefficients: dict[str, float], delay_samples: float) -> np.ndarray:
    """Rotor speed [rad/s] of `rotor` (0..3) simulated from the flight's commands with the motor
    model `coefficients` (a, b, w0, tau), starting at the measured speed; the command is held
    between samples, so each step is the first-order lag's exact response to it."""
    d = np.clip(_shift(flight.motor_command[:, rotor], delay_samples), 0.0, 1.0)
    steady = coefficients["w0"] + coefficients["a"] * d + coefficients["b"] * np.sqrt(d)
    tau = coefficients["tau"]
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"tau must be positive, got {tau!r}")
    decay = math.exp(-1.0 / (flight.sample_rate_hz * tau))
    omega = np.empty(flight.n)
    omega[0] = flight.rotor_speed[0, rotor]
    for t in range(1, flight.n):
        omega[t] = steady[t - 1] + (omega[t - 1] - steady[t - 1]) * decay
    return omega


# --------------------------------------------------------------------------- effectiveness

@dataclasses.dataclass(frozen=True)
class EffectivenessEstimate:
    """G1 (3 x 4) [rad/s^2 per rad^2/s^2], G2 (3 x 4) [rad/s^2 per rad/s^2] and offsets c (3,) [rad/s^2]."""

    g1: np.ndarray
    g1_se: np.ndarray
    g2: np.ndarray
    g2_se: np.ndarray
    offset: np.ndarray
    offset_se: np.ndarray
    rotor_delay_samples: float
    fits: tuple[LeastSquaresFit, LeastSquaresFit, LeastSquaresFit]


EFFECTIVENESS_NAMES = tuple(f"G1_{i + 1}" for i in range(4)) + tuple(f"G2_{i + 1}" for i in range(4)) + ("c",)


def _effectiveness_filtered(flight: FlightSignals, cutoff_hz: float):
    """Low-passed omega^2, the derivative of low-passed omega, and the differentiated low-passed gyro."""
    fs = flight.sample_rate_hz
    omega = lowpass(flight.rotor_speed, fs, cutoff_hz)
    omega2 = lowpass(flight.rotor_speed ** 2, fs, cutoff_hz)
    return omega2, derivative(omega, fs), derivative(lowpass(flight.body_rates, fs, cutoff_hz), fs)


def _effectiveness_design(filtered, delay: int):
    omega2, omega_dot, rate_dot = filtered
    shifted = [np.column_stack([_shift(x[:, i], delay) for i in range(4)]) for x in (omega2, omega_dot)]
    X = np.column_stack(shifted + [np.ones(omega2.shape[0])])
    return X, rate_dot


def identify_effectiveness(flights, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                           delays: Sequence[int] = ROTOR_DELAYS) -> EffectivenessEstimate:
    """G1, G2 and the offsets from one or more flights (in-flight samples)."""
    flights = _as_signals(flights)
    masks = [in_flight_mask(f) for f in flights]
    if any(m.sum() < 50 for m in masks):
        raise ValueError("every flight needs at least 50 in-flight samples to identify the effectiveness")
    best = None
    filtered = [_effectiveness_filtered(f, cutoff_hz) for f in flights]
    for delay in delays:
        parts = [_effectiveness_design(f, delay) for f in filtered]
        X = np.concatenate([p[0][m] for p, m in zip(parts, masks)])
        Y = np.concatenate([p[1][m] for p, m in zip(parts, masks)])
        beta = np.linalg.lstsq(X, Y, rcond=None)[0]
        # Residual relative to each axis's variance, summed: no axis dominates by its units.
        score = float(np.sum(np.var(Y - X @ beta, axis=0) / np.var(Y, axis=0)))
        if best is None or score < best[0]:
            best = (score, delay, X, Y)
    _, delay, X, Y = best
    fits = tuple(least_squares(X, Y[:, j], EFFECTIVENESS_NAMES) for j in range(3))
    coefficients = np.array([f.coefficients for f in fits])
    errors = np.array([f.standard_errors for f in fits])
    return EffectivenessEstimate(g1=coefficients[:, :4], g1_se=errors[:, :4], g2=coefficients[:, 4:8],
                                 g2_se=errors[:, 4:8], offset=coefficients[:, 8], offset_se=errors[:, 8],
                                 rotor_delay_samples=float(delay), fits=fits)


# Betaflight / Indiflight motor order and positions in FRD: 1 rear-right, 2 front-right,
# 3 rear-left, 4 front-left (x forward, y right).
BETAFLIGHT_POSITIONS = ("rear-right", "front-right", "rear-left", "front-left")


def frame_check(effectiveness: EffectivenessEstimate, *, level: float = 0.95) -> dict:
    """Rotor positions read off G1's signs, against the Betaflight order, and the yaw-torque signs.

    A rotor's thrust -T z at (x, y) gives a roll moment -y T and a pitch moment +x T (FRD), so
    sign(G1_q) is the side of x and -sign(G1_p) the side of y; a sign counts only where the
    coefficient's confidence interval excludes zero.  The roll-to-pitch lever ratio
    |G1_p| I_x / (|G1_q| I_y) needs the inertia; without it the plain ratio |G1_p| / |G1_q| is
    reported: (l_y / I_x) / (l_x / I_y).
    """
    z = normal_quantile(level)
    g1, se = effectiveness.g1, effectiveness.g1_se
    sure = np.abs(g1) > z * se
    positions = []
    for i in range(4):
        if not (sure[0, i] and sure[1, i]):
            positions.append("undetermined")
            continue
        fore = "front" if g1[1, i] > 0 else "rear"
        side = "right" if g1[0, i] < 0 else "left"
        positions.append(f"{fore}-{side}")
    yaw_signs = [("+" if g1[2, i] > 0 else "-") if sure[2, i] else "?" for i in range(4)]
    roll = float(np.mean(np.abs(g1[0])))
    pitch = float(np.mean(np.abs(g1[1])))
    return {"positions": positions, "betaflight_order": list(BETAFLIGHT_POSITIONS),
            "matches_betaflight_order": positions == list(BETAFLIGHT_POSITIONS),
            "yaw_torque_signs": yaw_signs, "roll_over_pitch_effectiveness": roll / pitch}


# --------------------------------------------------------------------------- together

@dataclasses.dataclass(frozen=True)
class AirframeIdentification:
    thrust: ThrustEstimate
    motors: tuple[MotorEstimate, ...]
    effectiveness: EffectivenessEstimate
    flights: tuple[str, ...]  # the flights identified on
    effectiveness_flights: tuple[str, ...]  # those of them with a body-aligned gyro (G1, G2)
    cutoff_hz: float


def identify(flights, mass_kg: float, mass_source: str, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> AirframeIdentification:
    """All three identifications on the same flights.

    G1 and G2 are body-frame quantities, so they are identified only on the flights whose
    thrust axis shows a body-aligned sensor (`thrust_axis_tilt_deg` below
    `ALIGNED_SENSOR_TILT_DEG`); k and the motors need no frame and use every flight.
    """
    flights = _as_signals(flights)
    aligned = [f for f in flights if thrust_axis_tilt_deg(f, cutoff_hz) <= ALIGNED_SENSOR_TILT_DEG]
    if not aligned:
        raise ValueError("no flight has a body-aligned accelerometer (every thrust axis is tilted more than "
                         f"{ALIGNED_SENSOR_TILT_DEG:g} deg): G1 and G2 cannot be identified in the body frame")
    return AirframeIdentification(
        thrust=identify_thrust(flights, mass_kg, mass_source, cutoff_hz=cutoff_hz),
        motors=identify_motors(flights, cutoff_hz=cutoff_hz),
        effectiveness=identify_effectiveness(aligned, cutoff_hz=cutoff_hz),
        flights=tuple(f.name for f in flights), effectiveness_flights=tuple(f.name for f in aligned),
        cutoff_hz=float(cutoff_hz))


def validate(identification: AirframeIdentification, flight: FlightSignals) -> dict:
    """R^2 and NRMSE of each identified model on `flight` (meant: one not used to identify them).

    Thrust: (k / m) sum omega^2 against the specific force along that flight's own thrust axis,
    level flight.  Motors: the model simulated from the commands against the low-passed measured
    speed, in flight.  Effectiveness: G1 omega^2 + G2 omega-dot + c against the differentiated gyro,
    in flight, per axis, NaN where the flight's sensor is not body-aligned (its gyro axes are not
    the body's).
    """
    cutoff = identification.cutoff_hz
    fs = flight.sample_rate_hz
    out: dict = {"flight": flight.name}
    along, sum_w2, _, level, _ = _thrust_design(flight, cutoff)
    predicted = identification.thrust.k_over_m.value * sum_w2
    out["thrust"] = {"r2": r_squared(along[level], predicted[level]), "nrmse": nrmse(along[level], predicted[level]),
                     "mean_measured": float(along[level].mean()), "mean_predicted": float(predicted[level].mean())}
    flying = in_flight_mask(flight)
    if flying.sum() < 50:
        raise ValueError(f"{flight.name}: fewer than 50 in-flight samples to validate on")
    motors = {}
    for m in identification.motors:
        simulated = simulate_rotor_speed(flight, m.rotor - 1, m.coefficients(), m.delay_samples)
        measured = lowpass(flight.rotor_speed[:, m.rotor - 1], fs, cutoff)
        motors[m.rotor] = {"r2": r_squared(measured[flying], simulated[flying]),
                           "nrmse": nrmse(measured[flying], simulated[flying])}
    out["motors"] = motors
    eff = identification.effectiveness
    out["sensor_aligned"] = thrust_axis_tilt_deg(flight, cutoff) <= ALIGNED_SENSOR_TILT_DEG
    if not out["sensor_aligned"]:
        out["effectiveness"] = {axis: {"r2": float("nan"), "nrmse": float("nan")} for axis in AXES}
        return out
    X, Y = _effectiveness_design(_effectiveness_filtered(flight, cutoff), eff.rotor_delay_samples)
    beta = np.column_stack([eff.g1, eff.g2, eff.offset[:, None]])
    prediction = X @ beta.T
    out["effectiveness"] = {axis: {"r2": r_squared(Y[flying, j], prediction[flying, j]),
                                   "nrmse": nrmse(Y[flying, j], prediction[flying, j])}
                            for j, axis in enumerate(AXES)}
    return out
