"""Cascaded INDI flight controller for the quadrotor (the paper's Section III-B-1 controller).

The architecture of Smeur, de Croon and Chu (2018), "Cascaded incremental nonlinear dynamic
inversion for MAV disturbance rejection", which the paper adopts: position, velocity and attitude
are controlled by a cascade of proportional(-derivative) loops, and the inner angular-rate and
thrust loop by incremental nonlinear dynamic inversion (INDI) on the *measured* rotor speeds and
a filtered angular acceleration.  The rotor commands go through an allocation that respects the
rotor-speed limits and gives up yaw before roll, pitch and thrust.  It runs at 250 Hz
(`CONTROL_RATE_HZ`).  Its model knowledge is the *nominal* airframe (kappa, nu, b, I_v, m) and it
knows nothing of a fault: a weakened rotor is compensated only through the incremental feedback.
Numpy only (never MuJoCo).  Frames: inertial NED, body FRD; rotor order as in
`mjcsd.parameters.quadrotor`.

The loops, outermost first (symbols: p position, v velocity, R body->NED rotation, b3 = R e_z the
body z axis in NED, Omega body rates, omega rotor speeds, u = omega^2):

1. Position and velocity (PD as a P-P cascade): v_c = v_ref + K_p (p_ref - p);
   a_c = a_ref + K_v (v_c - v).  Desired specific force f_c = a_c - g e_z, tilted at most
   `max_tilt_deg` from vertical (horizontal acceleration is given up before vertical).
2. Attitude: the desired body z axis is -f_c / |f_c|, the heading the reference yaw.  The error
   is split tilt-first (Brescianini, Hehn, D'Andrea 2013, "Nonlinear quadrocopter attitude
   control"): a spinning craft (yaw given up) keeps full tilt control.  Rate references
   Omega_c = 2 K_att sin(error / 2) about the error axes, plus a feed-forward from the reference
   jerk (the rate the desired thrust axis turns at).
3. Rate loop (INDI): alpha_c = K_rate (Omega_c - Omega);
   torque_c = M_c(nominal) u_f + I_v (alpha_c - alpha_f), with alpha_f the filtered derivative of
   the measured body rates and u_f the same filter on the measured omega^2 (synchronised, as
   Smeur et al. do, so the filter delay cancels in the increment).
4. Thrust loop (INDI on specific force): there is no accelerometer in `QuadrotorMeasurement`,
   so the measured specific force is the filtered finite difference of the measured NED velocity
   minus gravity, projected on -b3; c_c = kappa sum(u_f) / m + (c_desired - c_measured), with
   c_desired = -f_c . b3.  This rejects a thrust loss without knowing it.
   `specific_force_source="rotor-model"` replaces the measured specific force by the nominal
   thrust model, which is plain NDI in thrust (no rejection of a loss of effectiveness).
   `thrust_feedback="accelerometer"` (a constructor argument, for a chain that has an
   accelerometer: the real craft's, `mjcsd.flight.real_craft`) takes the measured specific force
   from the measurement's accelerometer instead, as Indiflight does (``indi.c``: ``spf`` =
   ``accADCafterRpm`` x g / ``acc_1G``, through the synchronous low-pass into ``dv[2]``): the
   body FRD specific force `measurement.specific_force` goes through the thrust loop's filter in
   place of the velocity derivative, and c_measured is minus its filtered z component.
5. Allocation of (thrust, roll, pitch, yaw torque) to u in [omega_min^2, omega_max^2]:
   "yaw-last" (default) meets roll and pitch torque first (scaled down together only if even
   they do not fit), then thrust as far as the remaining room allows (using the yaw direction
   if it must: with a rotor pinned, extra thrust comes from the rotors of the other yaw sense),
   then as much yaw torque as is left; "least-squares" is an unprioritised bounded least-squares fit of all four channels,
   each scaled by its full authority, for comparison.

The paper's rotor-local model has no rotor-inertia (spin-up) reaction torque, so the G2 term of
rotor-speed INDI is zero for this plant and left out.

Defaults and why: rate gain 25 /s against the 17 ms motor lag (closed-loop damping ~0.75 for a
first-order actuator in the INDI loop); attitude 8 /s, velocity 3 /s, position 1 /s (each loop
~3x slower than the one inside it).  Angular-acceleration and rotor-speed feedback filter:
second-order Butterworth at 20 Hz (below the 125 Hz Nyquist; the paper's indicator band also
places the controller's useful range below ~20-25 Hz).  Specific-force filter: second-order
Butterworth at 5 Hz, because differentiating the velocity (noise 0.01 m/s at 250 Hz) amplifies
noise steeply with bandwidth: measured at hover, 0.06 m/s^2 rms specific force (4.5 rad/s rms on
each rotor command) at 5 Hz, against 0.4 m/s^2 (24 rad/s) at 20 Hz.  This noise reaches the
rotor speeds the resilience indicator watches, so the cutoff is a parameter worth varying.  Max tilt
60 deg: inside the 90 deg the paper's loss-of-control criterion calls the design's assumption,
and above the ~49 deg the fastest (mean-speed) lemniscate needs.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import operator

import numpy as np

from mjcsd.maths.biquad import BiquadBank, butterworth_bilinear
from mjcsd.maths.rotations import quaternion_from_rotation
from mjcsd.parameters.quadrotor import (CONTROL_RATE_HZ, QuadrotorMeasurement,
                                                QuadrotorParameters, RotorLimits)

ALLOCATIONS = ("yaw-last", "least-squares")
_SHAPE = operator.attrgetter("shape")  # array -> its shape, called from C by map()
SPECIFIC_FORCE_SOURCES = ("velocity", "rotor-model")
THRUST_FEEDBACKS = ("velocity", "accelerometer")  # where the thrust loop's measured specific force comes from


class NonFiniteMeasurement(ValueError, FloatingPointError):
    """A measurement held NaN or inf.

    A ValueError for library callers; also a FloatingPointError, which `mjcsd.episode` records
    as the outcome "diverged" (the plant's numerics failed) rather than crashing the run.
    """


@dataclasses.dataclass(frozen=True)
class INDIConfig:
    """Gains, filters and allocation of `CascadedINDI` (reasons in the module docstring)."""

    position_gain: float = 1.0  # K_p [1/s]: position error -> velocity correction
    velocity_gain: float = 3.0  # K_v [1/s]: velocity error -> acceleration
    attitude_gain: float = 8.0  # K_att [1/s]: tilt error -> roll/pitch rate reference
    yaw_gain: float = 3.0  # [1/s]: heading error -> yaw rate reference
    rate_gain: float = 25.0  # K_rate [1/s]: roll/pitch rate error -> angular acceleration
    yaw_rate_gain: float = 10.0  # [1/s]: yaw rate error -> yaw angular acceleration
    angular_acceleration_cutoff_hz: float = 20.0  # rate-loop filter (body-rate derivative, omega^2)
    specific_force_cutoff_hz: float = 5.0  # thrust-loop filter (velocity derivative, omega^2)
    specific_force_source: str = "velocity"  # or "rotor-model" (NDI thrust)
    allocation: str = "yaw-last"  # or "least-squares"
    max_tilt_deg: float = 60.0  # [deg] largest commanded tilt of the thrust axis from vertical
    min_vertical_specific_force: float = 1.0  # [m/s^2] thrust never commanded below this upward
    rate_feedforward: bool = True  # feed the reference jerk forward as a tilt-rate reference

    def __post_init__(self) -> None:
        positive = ("position_gain", "velocity_gain", "attitude_gain", "yaw_gain", "rate_gain",
                    "yaw_rate_gain", "angular_acceleration_cutoff_hz", "specific_force_cutoff_hz",
                    "min_vertical_specific_force")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not (0.0 < self.max_tilt_deg < 90.0):
            raise ValueError(f"max_tilt_deg must be in (0, 90), got {self.max_tilt_deg!r}")
        if self.allocation not in ALLOCATIONS:
            raise ValueError(f"allocation must be one of {ALLOCATIONS}, got {self.allocation!r}")
        if self.specific_force_source not in SPECIFIC_FORCE_SOURCES:
            raise ValueError(f"specific_force_source must be one of {SPECIFIC_FORCE_SOURCES}, "
                             f"got {self.specific_force_source!r}")


def check_controller_arguments(parameters, rotor_limits, config, control_dt, thrust_feedback) -> str:
    """The INDI controller's arguments checked (the Python cascade's and `indi_packing.pack_indi`'s):
    ValueError naming the first wrong one; returns `thrust_feedback` (one of `THRUST_FEEDBACKS`,
    fitting `config`)."""
    if not isinstance(parameters, QuadrotorParameters):
        raise ValueError("parameters must be a QuadrotorParameters")
    if not isinstance(rotor_limits, RotorLimits):
        raise ValueError("rotor_limits must be a RotorLimits")
    if not isinstance(config, INDIConfig):
        raise ValueError("config must be an INDIConfig")
    if not (math.isfinite(control_dt) and control_dt > 0):
        raise ValueError(f"control_dt must be a positive number of seconds, got {control_dt!r}")
    if not (isinstance(thrust_feedback, str) and thrust_feedback in THRUST_FEEDBACKS):
        raise ValueError(f"thrust_feedback must be one of {', '.join(THRUST_FEEDBACKS)}, got {thrust_feedback!r}")
    if thrust_feedback == "accelerometer" and config.specific_force_source != "velocity":
        raise ValueError(f"thrust_feedback 'accelerometer' replaces the velocity derivative; it cannot be combined "
                         f"with specific_force_source {config.specific_force_source!r}")
    return thrust_feedback


def accelerometer_specific_force(measurement) -> np.ndarray:
    """The measurement's accelerometer specific force, body FRD [m/s^2], shape (3,) (ValueError if absent)."""
    value = getattr(measurement, "specific_force", None)
    if value is None:
        raise ValueError("thrust_feedback 'accelerometer' needs measurement.specific_force (the chain has no "
                         "accelerometer)")
    value = np.asarray(value, dtype=float)
    if value.shape != (3,):
        raise ValueError(f"measurement.specific_force must have shape (3,), got {value.shape}")
    return value


def butterworth_lowpass(cutoff_hz: float, sample_rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Second-order Butterworth low-pass (b, a), bilinear transform with pre-warping.

    The same design as `scipy.signal.butter(2, cutoff_hz, fs=sample_rate_hz)`, computed by
    `mjcsd.maths.biquad.butterworth_bilinear` (so the controller needs no scipy).
    """
    if not (0.0 < cutoff_hz < 0.5 * sample_rate_hz):
        raise ValueError(f"filter cutoff {cutoff_hz!r} Hz must lie in (0, Nyquist = "
                         f"{0.5 * sample_rate_hz} Hz)")
    b0, b1, b2, a1, a2 = butterworth_bilinear(cutoff_hz, sample_rate_hz)
    return np.array([b0, b1, b2]), np.array([1.0, a1, a2])


def _Biquad(b, a, channels: int) -> BiquadBank:
    """The controller's filter bank from (b, a) arrays: a `mjcsd.maths.biquad.BiquadBank`.
    (Kept under this name for tests/test_flight_regression.py, which imports it.)"""
    return BiquadBank((b[0], b[1], b[2], a[1], a[2]), channels)


def tilt_prioritised_error(rotation: np.ndarray, desired_rotation: np.ndarray
                           ) -> tuple[float, float, float]:
    """Attitude error split tilt-first (Brescianini et al. 2013), in the current body frame.

    Returns (e_x, e_y, e_z): e_x, e_y = 2 sin(tilt/2) times the unit tilt axis, which turns the
    body z axis onto the desired one, and e_z = 2 sin(yaw error / 2) of the remaining rotation
    about the (then aligned) body z axis.  For small errors these are the error angles [rad].
    """
    w, x, y, z = quaternion_from_rotation((rotation.T @ desired_rotation).ravel().tolist())
    norm = math.sqrt(w * w + z * z)
    if norm < 1e-9:  # tilt error of 180 deg: any axis in the body plane will do
        return 2.0, 0.0, 0.0
    tilt_x = 2.0 * (w * x - y * z) / norm
    tilt_y = 2.0 * (w * y + x * z) / norm
    yaw = 2.0 * z / norm  # w >= 0 already, so this is the shorter way round
    return tilt_x, tilt_y, yaw


class CascadedINDI:
    """Cascaded PD + INDI quadrotor flight controller (module docstring); one call per 250 Hz step.

    `parameters` is the *nominal* airframe the controller believes in; `rotor_limits` bound the
    commands.  `act` returns rotor-speed commands omega_cmd [rad/s], shape (4,), always within
    [omega_min, omega_max].
    """

    def __init__(self, parameters: QuadrotorParameters, rotor_limits: RotorLimits,
                 config: INDIConfig = INDIConfig(), control_dt: float = 1.0 / CONTROL_RATE_HZ, *,
                 thrust_feedback: str = "velocity"):
        self.thrust_feedback = check_controller_arguments(parameters, rotor_limits, config, control_dt,
                                                          thrust_feedback)
        self.parameters = parameters
        self.rotor_limits = rotor_limits
        self.config = config
        self.control_dt = float(control_dt)
        sample_rate = 1.0 / self.control_dt

        self._mass = parameters.mass
        self._gravity = parameters.gravity
        self._inertia_list = [float(v) for v in parameters.inertia]
        self._kappa = parameters.thrust_coefficient
        # Nominal effectiveness of u = omega^2: rows thrust [N], roll, pitch, yaw torque [N m].
        self._torque_matrix = parameters.torque_effectiveness()
        self._effectiveness = np.vstack([np.full(4, self._kappa), self._torque_matrix])
        self._inverse = np.linalg.inv(self._effectiveness)
        # The nominal G (equal kappa, equal nu) has a uniform thrust column in its inverse and a
        # yaw column of equal magnitude with the yaw signs: the yaw-last allocation relies on it.
        self._collective_per_newton = float(self._inverse[0, 0])
        self._yaw_per_newton_metre = float(abs(self._inverse[0, 3]))
        self._yaw_signs = [1.0 if v > 0 else -1.0 for v in self._inverse[:, 3]]
        if not (np.allclose(self._inverse[:, 0], self._collective_per_newton)
                and np.allclose(self._inverse[:, 3], self._yaw_per_newton_metre
                                * np.array(self._yaw_signs))):
            raise ValueError("the nominal effectiveness must be the symmetric quad-X layout")
        self._yaw_plus = [i for i, sign in enumerate(self._yaw_signs) if sign > 0]
        self._yaw_minus = [i for i, sign in enumerate(self._yaw_signs) if sign < 0]
        self._roll_pitch_lists = [tuple(row) for row in self._inverse[:, 1:3].tolist()]
        self._u_min = rotor_limits.omega_min**2
        self._u_max = rotor_limits.omega_max**2
        # Least-squares allocation: each channel scaled by its full authority, so a unit
        # residual means "the whole range of that channel".
        authority = np.abs(self._effectiveness).sum(axis=1) * (self._u_max - self._u_min)
        self._ls_weights_list = (1.0 / authority).tolist()
        weighted = self._effectiveness / authority[:, None]
        normal = weighted.T @ weighted
        self._ls_columns = self._effectiveness.T.tolist()
        self._ls_normal = normal.tolist()
        self._ls_free_inverses = {
            free: np.linalg.inv(normal[np.ix_(free, free)]).tolist()
            for free in itertools.chain.from_iterable(
                itertools.combinations(range(4), k) for k in range(1, 5))}

        # Two banks of filters, 7 channels each: the rate loop's (body-rate derivative, omega^2) at
        # the angular-acceleration cutoff and the thrust loop's (velocity derivative, omega^2) at
        # the specific-force cutoff.  Differences over one step are mean derivatives over it; pair
        # them with the mean of omega^2 over the same step so the filtered derivative and omega^2
        # stay in step.
        self._rate_filter_ba = butterworth_lowpass(config.angular_acceleration_cutoff_hz, sample_rate)
        self._force_filter_ba = butterworth_lowpass(config.specific_force_cutoff_hz, sample_rate)
        self._inverse_dt = 1.0 / self.control_dt
        self._minus_inverse_dt = -1.0 / self.control_dt
        self._tan_max_tilt = math.tan(math.radians(config.max_tilt_deg))
        self._torque_rows = self._torque_matrix.tolist()
        self._inverse_rows = self._inverse.tolist()
        self.reset()

    def reset(self) -> None:
        """Forget all history (filters, previous samples); the next call starts afresh."""
        self._rate_filter = _Biquad(*self._rate_filter_ba, channels=7)
        self._force_filter = _Biquad(*self._force_filter_ba, channels=7)
        self._previous = None  # last (rates, velocity, omega^2), one list of 10 floats
        self.last = {}  # diagnostics of the latest call: thrust, torque, rate command, ...

    # --- input checks -------------------------------------------------------------------------
    # The measurement's and the reference's vectors, in the order `act` reads them.
    _INPUTS = (("measurement.position", (3,)), ("measurement.velocity", (3,)),
               ("measurement.rotation", (3, 3)), ("measurement.body_rates", (3,)),
               ("measurement.rotor_speeds", (4,)), ("reference.position", (3,)),
               ("reference.velocity", (3,)), ("reference.acceleration", (3,)), ("reference.jerk", (3,)))
    _INPUT_SHAPES = [shape for _, shape in _INPUTS]
    _INPUT_DTYPES = (float,) * len(_INPUTS)

    @classmethod
    def _checked(cls, values) -> list[np.ndarray]:
        """The `_INPUTS` as float arrays; ValueError naming the first one of the wrong shape."""
        # (map runs the loop in C: no comprehension frame, which costs as much as the calls.)
        arrays = list(map(np.asarray, values, cls._INPUT_DTYPES))
        if list(map(_SHAPE, arrays)) != cls._INPUT_SHAPES:
            for (name, shape), array in zip(cls._INPUTS, arrays):
                if array.shape != shape:
                    raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
        return arrays

    @staticmethod
    def _check_finite(arrays: list[np.ndarray], measurement, reference) -> None:
        """Raise if any input is NaN or inf: `NonFiniteMeasurement` for the measurement first."""
        if not all(np.isfinite(array).all() for array in arrays[:5]):
            raise NonFiniteMeasurement(f"measurement at t={measurement.time!r} holds NaN or inf")
        if not (all(np.isfinite(array).all() for array in arrays[5:]) and math.isfinite(reference.yaw)
                and math.isfinite(reference.yaw_rate)):
            raise ValueError("reference holds NaN or inf")

    def act(self, measurement: QuadrotorMeasurement, reference, t: float) -> np.ndarray:
        """Rotor-speed commands [rad/s], shape (4,), for one control step.

        `reference` is a `mjcsd.trajectories.TrajectorySample` (NED position, velocity,
        acceleration, jerk; yaw, yaw rate).  The attitude is read from `measurement.rotation`
        (`euler` is not used).  On the first call after `reset` the filters start settled at
        that measurement, as if the craft had been steady there.  The controller is
        time-invariant: `t` [s] is part of the controller protocol and not used.  Raises
        ValueError for wrongly shaped input and `NonFiniteMeasurement` (a ValueError) if the
        measurement holds NaN or inf.
        """
        # The Python reference of the compiled kernel (`indi_kernel.indi_step`): one cascade pass in
        # the kernel's order, in named steps, so the two can be read side by side and compared to
        # the bit.  All the arithmetic is on Python floats (cheaper than numpy on 3-vectors); only
        # the rotation stays an array, for the matrix product in `tilt_prioritised_error`.
        arrays, (position, velocity, rotation, rates, omega, reference_position, reference_velocity,
                 reference_acceleration, reference_jerk) = self._checked_lists(measurement, reference)
        accelerometer = self.thrust_feedback == "accelerometer"
        if accelerometer:
            sx, sy, sz = accelerometer_specific_force(measurement).tolist()  # body FRD [m/s^2]
            if not math.isfinite(sx + sy + sz):
                raise NonFiniteMeasurement(f"measurement at t={measurement.time!r} holds NaN or inf")

        # --- filtered feedback, synchronised: the same filter on each derivative and on omega^2
        alpha, u_rate_loop, acceleration, u_thrust_loop = self._filtered_feedback(
            rates, velocity, omega, (sx, sy, sz) if accelerometer else None)
        # --- position and velocity loops -> desired specific force (NED)
        fx, fy, fz, force_norm = self._desired_specific_force(position, velocity, reference_position,
                                                              reference_velocity, reference_acceleration)
        # --- desired attitude (thrust axis plus reference heading) -> body-rate reference
        rate_x, rate_y, rate_z, (zx, zy, zz) = self._rate_reference(arrays[2], (fx, fy, fz), force_norm, reference,
                                                                    reference_jerk)
        # --- rate loop (INDI): torque = M_c u_f + I_v (alpha_c - alpha_f)
        torque = self._rate_loop_torque(rates, (rate_x, rate_y, rate_z), alpha, u_rate_loop)

        # --- thrust loop (INDI on specific force along -b3)
        bx, by, bz = rotation[0][2], rotation[1][2], rotation[2][2]  # body z axis in NED
        specific_force_desired = -(fx * bx + fy * by + fz * bz)
        thrust_model, specific_force_measured = self._measured_specific_force(rotation, acceleration, u_thrust_loop,
                                                                              accelerometer)
        thrust = self._mass * (thrust_model + specific_force_desired - specific_force_measured)

        if self.config.allocation == "yaw-last":
            u = self._allocate_yaw_last(thrust, torque)
        else:
            u = self._allocate_least_squares(thrust, torque)
        command = np.array(list(map(math.sqrt, u)))  # u >= u_min >= 0 (or NaN): never negative
        self.last = {"thrust": thrust, "torque": torque, "rate_command": (rate_x, rate_y, rate_z),
                     "angular_acceleration": alpha,
                     "specific_force": specific_force_measured, "thrust_axis": (zx, zy, zz)}
        return command

    # --- the cascade's steps (`act`) ----------------------------------------------------------
    def _checked_lists(self, measurement: QuadrotorMeasurement, reference):
        """The inputs as checked arrays (`_checked`) and as Python lists, in `act`'s order; one sum
        finds any NaN or inf (a finite sum has finite terms), and only when it is not finite (or
        overflows) are the inputs checked one by one (`NonFiniteMeasurement`)."""
        arrays = self._checked((measurement.position, measurement.velocity, measurement.rotation,
                                measurement.body_rates, measurement.rotor_speeds, reference.position,
                                reference.velocity, reference.acceleration, reference.jerk))
        lists = tuple(map(np.ndarray.tolist, arrays))
        position, velocity, rotation, rates, omega, reference_position, reference_velocity, \
            reference_acceleration, reference_jerk = lists
        total = sum(position + velocity + rotation[0] + rotation[1] + rotation[2] + rates + omega
                    + reference_position + reference_velocity + reference_acceleration + reference_jerk)
        if not math.isfinite(total + reference.yaw + reference.yaw_rate):
            self._check_finite(arrays, measurement, reference)
        return arrays, lists

    def _desired_specific_force(self, position, velocity, reference_position, reference_velocity,
                                reference_acceleration):
        """The position and velocity loops' desired specific force (NED) [m/s^2], limited to the
        smallest upward force and the largest tilt, and its norm."""
        config = self.config
        px, py, pz = position
        vx, vy, vz = velocity
        rpx, rpy, rpz = reference_position
        rvx, rvy, rvz = reference_velocity
        rax, ray, raz = reference_acceleration
        kp, kv = config.position_gain, config.velocity_gain
        fx = rax + kv * (rvx + kp * (rpx - px) - vx)
        fy = ray + kv * (rvy + kp * (rpy - py) - vy)
        fz = min(raz + kv * (rvz + kp * (rpz - pz) - vz) - self._gravity,
                 -config.min_vertical_specific_force)
        horizontal = math.hypot(fx, fy)
        horizontal_limit = -fz * self._tan_max_tilt
        if horizontal > horizontal_limit:
            fx, fy = fx * horizontal_limit / horizontal, fy * horizontal_limit / horizontal
        return fx, fy, fz, math.sqrt(fx * fx + fy * fy + fz * fz)

    def _rate_reference(self, rotation, force, force_norm, reference, reference_jerk):
        """The body-rate reference (FRD) [rad/s] from the desired attitude (the thrust axis along
        -`force`, the reference heading) against `rotation`, with the jerk feed-forward where
        configured; and the desired thrust axis (NED)."""
        config = self.config
        fx, fy, fz = force
        zx, zy, zz = -fx / force_norm, -fy / force_norm, -fz / force_norm  # desired body z (NED)
        hc, hs = math.cos(reference.yaw), math.sin(reference.yaw)
        yx, yy, yz = -zz * hs, zz * hc, zx * hs - zy * hc  # desired body y = z x heading
        y_norm = math.sqrt(yx * yx + yy * yy + yz * yz)
        yx, yy, yz = yx / y_norm, yy / y_norm, yz / y_norm
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx  # x = y x z
        desired_rotation = np.array((xx, yx, zx, xy, yy, zy, xz, yz, zz)).reshape(3, 3)
        error_x, error_y, error_yaw = tilt_prioritised_error(rotation, desired_rotation)
        rate_x = config.attitude_gain * error_x
        rate_y = config.attitude_gain * error_y
        rate_z = config.yaw_gain * error_yaw + float(reference.yaw_rate)
        if config.rate_feedforward:
            # d/dt(thrust axis) from the reference jerk: b3-dot = -(j - (j.b3) b3) / |f|, and
            # b3-dot = q b1 - p b2 in terms of body rates.
            jx, jy, jz = reference_jerk
            along = jx * zx + jy * zy + jz * zz
            ax = -(jx - along * zx) / force_norm
            ay = -(jy - along * zy) / force_norm
            az = -(jz - along * zz) / force_norm
            rate_x -= ax * yx + ay * yy + az * yz
            rate_y += ax * xx + ay * xy + az * xz
        return rate_x, rate_y, rate_z, (zx, zy, zz)

    # --- allocation ---------------------------------------------------------------------------
    def _filtered_feedback(self, rates, velocity, omega, accelerometer=None):
        """One step of the synchronised filters (`act`'s first stage, shared with the rate-mode
        controller of `mjcsd.envs.inner_loop`): the same filter on each derivative and on omega^2.

        `rates`, `velocity`, `omega`: lists of floats; `accelerometer`: the measured specific force
        in body FRD (sx, sy, sz) for accelerometer thrust feedback, else None (the velocity
        derivative).  Returns ((alpha_x, alpha_y, alpha_z), the rate loop's filtered omega^2 (4),
        (the thrust loop's three filtered inputs), its filtered omega^2 (4)).  On the first call
        after `reset` the filters start settled, as if the craft had been steady.
        """
        # (Written out per component: a comprehension costs twice the arithmetic on 3 or 4 numbers.)
        p, q, r = rates
        vx, vy, vz = velocity
        w1, w2, w3, w4 = omega
        stacked = (p, q, r, vx, vy, vz, w1 * w1, w2 * w2, w3 * w3, w4 * w4)
        if self._previous is None:  # first call: start as if the craft had been steady
            self._previous = stacked
            zero = self._inverse_dt + self._minus_inverse_dt  # the derivative weights' sum
            steady = [v * zero for v in stacked[:6]] + list(stacked[6:])  # zero derivatives
            self._rate_filter.settle(steady[0:3] + steady[6:10])
            self._force_filter.settle(list(accelerometer) + steady[6:10] if accelerometer is not None
                                      else steady[3:10])
        now, before = self._inverse_dt, self._minus_inverse_dt
        pp, pq, pr, pvx, pvy, pvz, pu1, pu2, pu3, pu4 = self._previous
        u1, u2, u3, u4 = stacked[6:]
        mean_u = (u1 * 0.5 + pu1 * 0.5, u2 * 0.5 + pu2 * 0.5, u3 * 0.5 + pu3 * 0.5, u4 * 0.5 + pu4 * 0.5)
        self._previous = stacked
        alpha_x, alpha_y, alpha_z, *u_rate_loop = self._rate_filter(
            (p * now + pp * before, q * now + pq * before, r * now + pr * before, *mean_u))
        if accelerometer is not None:  # the thrust loop's filter on the accelerometer (Indiflight's spf_fs), body FRD
            acceleration_x, acceleration_y, acceleration_z, *u_thrust_loop = self._force_filter(
                (*accelerometer, *mean_u))
        else:
            acceleration_x, acceleration_y, acceleration_z, *u_thrust_loop = self._force_filter(
                (vx * now + pvx * before, vy * now + pvy * before, vz * now + pvz * before, *mean_u))  # NED [m/s^2]
        return (alpha_x, alpha_y, alpha_z), u_rate_loop, (acceleration_x, acceleration_y, acceleration_z), u_thrust_loop

    def _rate_loop_torque(self, rates, rate_command, alpha, u_rate_loop):
        """The rate loop (INDI): torque = M_c u_f + I_v (alpha_c - alpha_f), for the body rates
        `rates`, the commanded rates and `_filtered_feedback`'s alpha and omega^2."""
        config = self.config
        p, q, r = rates
        rate_x, rate_y, rate_z = rate_command
        alpha_x, alpha_y, alpha_z = alpha
        ix, iy, iz = self._inertia_list
        (g11, g12, g13, g14), (g21, g22, g23, g24), (g31, g32, g33, g34) = self._torque_rows
        f1, f2, f3, f4 = u_rate_loop
        # (sum() of the products, as before: from Python 3.12 on sum() of floats is compensated,
        # so an explicit a + b + c would not round the same there.)
        return (
            sum((g11 * f1, g12 * f2, g13 * f3, g14 * f4)) + ix * (config.rate_gain * (rate_x - p) - alpha_x),
            sum((g21 * f1, g22 * f2, g23 * f3, g24 * f4)) + iy * (config.rate_gain * (rate_y - q) - alpha_y),
            sum((g31 * f1, g32 * f2, g33 * f3, g34 * f4)) + iz * (config.yaw_rate_gain * (rate_z - r) - alpha_z),
        )

    def _measured_specific_force(self, rotation, acceleration, u_thrust_loop, accelerometer: bool = False):
        """The thrust loop's (model, measured) specific force along -b3 [m/s^2]: the model from the
        filtered omega^2; the measurement from the filtered accelerometer (Indiflight's dv[2]), the
        filtered velocity derivative, or the model itself (`config.specific_force_source`)."""
        acceleration_x, acceleration_y, acceleration_z = acceleration
        thrust_model = self._kappa * sum(u_thrust_loop) / self._mass
        if accelerometer:  # Indiflight's dv[2]: the filtered body z (FRD: up is -z)
            return thrust_model, -acceleration_z
        if self.config.specific_force_source == "velocity":
            bx, by, bz = rotation[0][2], rotation[1][2], rotation[2][2]  # body z axis in NED
            return thrust_model, -(acceleration_x * bx + acceleration_y * by + (acceleration_z - self._gravity) * bz)
        return thrust_model, thrust_model

    def allocate_yaw_last(self, thrust: float, torque) -> np.ndarray:
        """u = omega^2 [rad^2/s^2] (4,) for thrust [N] and torque (roll, pitch, yaw) [N m]; see
        `_allocate_yaw_last`."""
        return np.array(self._allocate_yaw_last(thrust, torque))

    def _allocate_yaw_last(self, thrust: float, torque) -> list[float]:
        """u = omega^2 [rad^2/s^2] (4,) for thrust [N] and torque (roll, pitch, yaw) [N m].

        Priorities: roll and pitch torque first (scaled down together, keeping their ratio, only
        if they alone do not fit), then thrust, then yaw torque.  Thrust may use the yaw
        direction to get there: with a rotor pinned at its limit, more thrust comes from the
        rotors of the other yaw sense, so yaw is given up before thrust.  Exact G^-1 [T, tau]
        whenever that fits in the limits.

        With the nominal (symmetric) G, u_i = rp_i + X + s_i Y, with rp the roll/pitch part, X
        the collective (uniform in u) and Y the yaw part along the yaw signs s_i.  Bounds on u
        give, pairwise, closed forms: roll/pitch fits iff the spread of rp within each yaw group
        is at most the range R = u_max - u_min and the sums rp_i + rp_j over rotor pairs of
        opposite yaw sense spread by at most 2 R; X fits iff
        u_min - min(rp_i + rp_j) / 2 <= X <= u_max - max(rp_i + rp_j) / 2; Y is then an interval.
        """
        u_min, u_max = self._u_min, self._u_max
        roll, pitch, yaw = float(torque[0]), float(torque[1]), float(torque[2])
        exact = [a * thrust + b * roll + c * pitch + d * yaw for a, b, c, d in self._inverse_rows]
        if min(exact) >= u_min and max(exact) <= u_max:
            return exact
        span = u_max - u_min
        rp = [r * roll + p * pitch for r, p in self._roll_pitch_lists]
        plus, minus = self._yaw_plus, self._yaw_minus
        sums = [rp[i] + rp[j] for i in plus for j in minus]
        needed = max(abs(rp[plus[0]] - rp[plus[1]]) / span, abs(rp[minus[0]] - rp[minus[1]]) / span,
                     (max(sums) - min(sums)) / (2.0 * span))
        if needed > 1.0:
            rp = [v / needed for v in rp]
            sums = [v / needed for v in sums]
        collective = min(max(self._collective_per_newton * thrust, u_min - 0.5 * min(sums)),
                         u_max - 0.5 * max(sums))
        yaw_low = max(max(u_min - rp[i] - collective for i in plus),
                      max(rp[j] + collective - u_max for j in minus))
        yaw_high = min(min(u_max - rp[i] - collective for i in plus),
                       min(rp[j] + collective - u_min for j in minus))
        yaw_part = min(max(self._yaw_per_newton_metre * yaw, yaw_low), yaw_high)
        u = [rp[i] + collective + sign * yaw_part for i, sign in enumerate(self._yaw_signs)]
        return [min(max(value, u_min), u_max) for value in u]  # clip: round-off only

    def allocate_least_squares(self, thrust: float, torque: np.ndarray) -> np.ndarray:
        """u = omega^2 [rad^2/s^2] (4,), bounded least squares; see `_allocate_least_squares`."""
        return np.array(self._allocate_least_squares(thrust, torque))

    def _allocate_least_squares(self, thrust: float, torque) -> list[float]:
        """u = omega^2 minimising the authority-weighted residual of all four channels, bounded.

        No priorities: when the demand does not fit, every channel gives a little.  Solved by a
        bounded-variable least-squares active-set iteration (Stark and Parker, 1995) on the four
        rotors; exact G^-1 [T, tau] when it fits.
        """
        demand = (float(thrust), float(torque[0]), float(torque[1]), float(torque[2]))
        u_min, u_max = self._u_min, self._u_max
        x = [sum(g * d for g, d in zip(row, demand)) for row in self._inverse_rows]
        if min(x) >= u_min and max(x) <= u_max:
            return x
        # Normal equations of the weighted problem: N = A^T A, c = A^T b; the inverse of N
        # restricted to every subset of free rotors is precomputed (`_ls_free_inverses`).
        normal = self._ls_normal
        c = [sum(g_ki * w_k * w_k * d_k for g_ki, w_k, d_k in zip(column, self._ls_weights_list, demand))
             for column in self._ls_columns]
        x = [min(max(v, u_min), u_max) for v in x]  # feasible start, every variable free
        bound = [False] * 4
        for _ in range(20):
            free = [i for i in range(4) if not bound[i]]
            if free:
                # Unconstrained optimum over the free variables, the bound ones held.
                rhs = [c[i] - sum(normal[i][j] * x[j] for j in range(4) if bound[j]) for i in free]
                inverse = self._ls_free_inverses[tuple(free)]
                target = [sum(m * r for m, r in zip(row, rhs)) for row in inverse]
                if min(target) < u_min or max(target) > u_max:
                    # Step from x towards the target until the first variable meets a bound.
                    fraction, hit, hit_value = 1.0, None, None
                    for i, goal in zip(free, target):
                        if goal > u_max or goal < u_min:
                            edge = u_max if goal > u_max else u_min
                            limit = (edge - x[i]) / (goal - x[i])
                            if hit is None or limit < fraction:
                                fraction, hit, hit_value = limit, i, edge
                    for i, goal in zip(free, target):
                        x[i] += fraction * (goal - x[i])
                    x[hit] = hit_value
                    bound[hit] = True
                    continue
                for i, goal in zip(free, target):
                    x[i] = goal
            # KKT: a variable stays at its bound while the cost gradient presses it outwards;
            # release the one the gradient pulls inside most strongly.
            gradient = [sum(n * v for n, v in zip(row, x)) - ci for row, ci in zip(normal, c)]
            tolerance = 1e-12 * (1.0 + max(abs(g) for g in gradient))
            release, strongest = None, -tolerance
            for i in range(4):
                if bound[i]:
                    pressing = gradient[i] if x[i] <= u_min else -gradient[i]  # < 0: pulled inside
                    if pressing < strongest:
                        release, strongest = i, pressing
            if release is None:
                break
            bound[release] = False
        return [min(max(v, u_min), u_max) for v in x]

    def describe(self) -> dict:
        """The controller's settings (for run metadata)."""
        return {"controller": "cascaded-indi", "control_dt": self.control_dt,
                "rotor_limits": dataclasses.asdict(self.rotor_limits),
                "nominal_parameters": self.parameters.describe(),
                **dataclasses.asdict(self.config),
                **({} if self.thrust_feedback == "velocity" else {"thrust_feedback": self.thrust_feedback})}
