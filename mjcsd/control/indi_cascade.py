"""The compiled INDI's control step: `indi_step`, one pass of the cascade of
`mjcsd.control.indi.CascadedINDI.act` on flat arrays (`mjcsd.control.indi_kernel`'s module docstring
for the layouts and the equality with the Python class), with its attitude error
`_tilt_prioritised_error` and Shepperd's method `_quaternion_of_rotation`, which is
`mjcsd.maths.rotations.quaternion_from_rotation` compiled (one text for both).

The step reads `mjcsd.control.indi_packing`'s offsets and calls the kernels of
`mjcsd.control.indi_numerics`, `mjcsd.control.indi_allocation` and `mjcsd.maths.rotations`, and numba
keys a cached kernel on its own file only: `_tilt_prioritised_error` and `indi_step` are closures
over the digest of those files (`_CALLEE_DIGEST`), so that a change there recompiles them
(`mjcsd.control.indi_kernel`, "Caching").  The step's stages (`_inputs_status` to
`_store_diagnostics`) are compiled uncached: each is called only from `indi_step`, so its code lives
in that kernel's cache entry and is compiled afresh whenever `indi_step` is.  They are compiled
without numba's reference counts (`_nrt=False`): they allocate nothing (`indi_step` allocates their
working arrays) and only borrow its arrays, so a call costs no atomic increment and decrement per
array argument (bench_indi.py, 3 alternated runs: 0.41-0.48 -> 0.40-0.46 us per step in a compiled
loop against the single function; with reference counts 0.56-0.64, inlined 0.45-0.51).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mjcsd.control import indi_allocation, indi_numerics, indi_packing
from mjcsd.control.indi_allocation import allocate_least_squares_kernel, allocate_yaw_last_kernel
from mjcsd.control.indi_numerics import _biquad_settle, _biquad_step, _py_min, fused_multiply_add, hypot
from mjcsd.control.indi_packing import (ALLOCATION_YAW_LAST, FILTER_CHANNELS, MEASUREMENT_SIZE,
                                        MEASUREMENT_SIZE_WITH_ACCELEROMETER, M_BODY_RATES, M_POSITION, M_ROTATION,
                                        M_ROTOR_SPEEDS, M_SPECIFIC_FORCE, M_VELOCITY, PARAMS_SIZE, P_ALLOCATION,
                                        P_ATTITUDE_GAIN, P_FORCE_FILTER, P_GRAVITY, P_INERTIA, P_INVERSE_DT, P_MASS,
                                        P_MINUS_INVERSE_DT, P_MIN_VERTICAL_SPECIFIC_FORCE, P_POSITION_GAIN,
                                        P_RATE_FEEDFORWARD, P_RATE_FILTER, P_RATE_GAIN, P_SPECIFIC_FORCE_SOURCE,
                                        P_TAN_MAX_TILT, P_THRUST_COEFFICIENT, P_TORQUE_MATRIX, P_VELOCITY_GAIN,
                                        P_YAW_GAIN, P_YAW_RATE_GAIN, REFERENCE_SIZE, R_ACCELERATION, R_JERK,
                                        R_POSITION, R_VELOCITY, R_YAW, R_YAW_RATE, SOURCE_ACCELEROMETER,
                                        SOURCE_VELOCITY, STATE_SIZE, STATUS_BAD_LENGTH, STATUS_NONFINITE_MEASUREMENT,
                                        STATUS_NONFINITE_REFERENCE, STATUS_OK, S_ANGULAR_ACCELERATION, S_FIRST_CALL,
                                        S_FORCE_BANK, S_PREVIOUS, S_RATE_BANK, S_RATE_COMMAND, S_SPECIFIC_FORCE,
                                        S_THRUST, S_THRUST_AXIS, S_TORQUE)
from mjcsd.maths import rotations
from mjcsd.maths._jit import source_digest

# The files whose kernels and constants the step compiles in (the module docstring).
_CALLEE_MODULES = (indi_packing, indi_numerics, indi_allocation, rotations)
_CALLEE_DIGEST = source_digest(*_CALLEE_MODULES)


# Shepperd's method, written once: the Python reference `mjcsd.maths.rotations.quaternion_from_rotation`
# compiled (its cache entry is keyed on that file; the kernels that call it close over its digest).
_quaternion_of_rotation = numba.njit(cache=True)(rotations.quaternion_from_rotation)


def _build_tilt_prioritised_error(callee_digest):
    """`_tilt_prioritised_error`, a closure over `callee_digest` (the module docstring)."""

    @numba.njit(cache=True)
    def _tilt_prioritised_error(rotation, desired):
        """`mjcsd.control.indi.tilt_prioritised_error` on row-major 3 x 3 arrays: (e_x, e_y, e_yaw).

        The relative rotation R^T R_d is formed as numpy's matmul forms it through OpenBLAS (a fused
        multiply-add chain over k; `mjcsd.control.indi_kernel`'s module docstring)."""
        callee_digest  # part of numba's cache key (the module docstring)
        relative = np.empty(9)
        for i in range(3):
            for j in range(3):
                total = 0.0
                for k in range(3):
                    total = fused_multiply_add(rotation[3 * k + i], desired[3 * k + j], total)
                relative[3 * i + j] = total
        w, x, y, z = _quaternion_of_rotation(relative)
        norm = math.sqrt(w * w + z * z)
        if norm < 1e-9:  # tilt error of 180 deg: any axis in the body plane will do
            return 2.0, 0.0, 0.0
        return 2.0 * (w * x - y * z) / norm, 2.0 * (w * y + x * z) / norm, 2.0 * z / norm

    return _tilt_prioritised_error


_tilt_prioritised_error = _build_tilt_prioritised_error(_CALLEE_DIGEST)


# The step's stages, in the order `indi_step` runs them (uncached, no reference counts: the module docstring).
@numba.njit(_nrt=False)
def _inputs_status(params, state, measurement, reference, command, accelerometer):
    """STATUS_BAD_LENGTH if an array has the wrong length, else STATUS_NONFINITE_MEASUREMENT /
    STATUS_NONFINITE_REFERENCE if one holds NaN or inf (the measurement checked first), else STATUS_OK."""
    if (params.size != PARAMS_SIZE or state.size != STATE_SIZE
            or measurement.size != (MEASUREMENT_SIZE_WITH_ACCELEROMETER if accelerometer else MEASUREMENT_SIZE)
            or reference.size != REFERENCE_SIZE or command.size != 4):
        return STATUS_BAD_LENGTH
    for i in range(measurement.size):
        if not math.isfinite(measurement[i]):
            return STATUS_NONFINITE_MEASUREMENT
    for i in range(REFERENCE_SIZE):
        if not math.isfinite(reference[i]):
            return STATUS_NONFINITE_REFERENCE
    return STATUS_OK


@numba.njit(_nrt=False)
def _filtered_feedback(params, state, measurement, accelerometer, stacked, rate_input, force_input, rate_output,
                       force_output):
    """The filtered feedback, synchronised: the same filter on each derivative and on omega^2.
    Differences over one step are mean derivatives over it, paired with the mean omega^2.  Fills
    `rate_output` (alpha (3) [rad/s^2], then omega^2 (4)) and `force_output` (NED acceleration (3)
    [m/s^2], or the FRD specific force with the accelerometer, then omega^2 (4)), with `stacked` (10),
    `rate_input` and `force_input` (7 each) as working arrays; on the first call the banks are first
    settled as if the craft had been steady."""
    for i in range(3):
        stacked[i] = measurement[M_BODY_RATES + i]
        stacked[3 + i] = measurement[M_VELOCITY + i]
    for i in range(4):
        stacked[6 + i] = measurement[M_ROTOR_SPEEDS + i] * measurement[M_ROTOR_SPEEDS + i]
    previous = state[S_PREVIOUS:S_PREVIOUS + 10]
    now, before = params[P_INVERSE_DT], params[P_MINUS_INVERSE_DT]
    rate_coefficients = params[P_RATE_FILTER:P_RATE_FILTER + 5]
    force_coefficients = params[P_FORCE_FILTER:P_FORCE_FILTER + 5]
    rate_bank = state[S_RATE_BANK:S_RATE_BANK + 14]
    force_bank = state[S_FORCE_BANK:S_FORCE_BANK + 14]
    if state[S_FIRST_CALL] != 0.0:  # first call: start as if the craft had been steady
        for i in range(10):
            previous[i] = stacked[i]
        zero = now + before  # the derivative weights' sum
        for i in range(3):
            rate_input[i] = stacked[i] * zero
            force_input[i] = stacked[3 + i] * zero
            if accelerometer:  # (a steady reading is the reading itself)
                force_input[i] = measurement[M_SPECIFIC_FORCE + i]
        for i in range(4):
            rate_input[3 + i] = stacked[6 + i]
            force_input[3 + i] = stacked[6 + i]
        _biquad_settle(rate_coefficients, rate_bank, rate_input)
        _biquad_settle(force_coefficients, force_bank, force_input)
        state[S_FIRST_CALL] = 0.0
    for i in range(3):
        rate_input[i] = stacked[i] * now + previous[i] * before
        force_input[i] = stacked[3 + i] * now + previous[3 + i] * before
        if accelerometer:  # the thrust loop's bank filters the accelerometer instead (Indiflight's spf_fs)
            force_input[i] = measurement[M_SPECIFIC_FORCE + i]
    for i in range(4):
        mean_u = stacked[6 + i] * 0.5 + previous[6 + i] * 0.5
        rate_input[3 + i] = mean_u
        force_input[3 + i] = mean_u
    for i in range(10):
        previous[i] = stacked[i]
    _biquad_step(rate_coefficients, rate_bank, rate_input, rate_output)
    _biquad_step(force_coefficients, force_bank, force_input, force_output)


@numba.njit(_nrt=False)
def _specific_force_command(params, measurement, reference):
    """The position and velocity loops: the desired specific force (fx, fy, fz) (NED) [m/s^2],
    tilt-limited (horizontal acceleration given up first)."""
    kp, kv = params[P_POSITION_GAIN], params[P_VELOCITY_GAIN]
    px, py, pz = measurement[M_POSITION], measurement[M_POSITION + 1], measurement[M_POSITION + 2]
    vx, vy, vz = measurement[M_VELOCITY], measurement[M_VELOCITY + 1], measurement[M_VELOCITY + 2]
    fx = reference[R_ACCELERATION] + kv * (
        reference[R_VELOCITY] + kp * (reference[R_POSITION] - px) - vx)
    fy = reference[R_ACCELERATION + 1] + kv * (
        reference[R_VELOCITY + 1] + kp * (reference[R_POSITION + 1] - py) - vy)
    fz = _py_min(reference[R_ACCELERATION + 2] + kv * (
        reference[R_VELOCITY + 2] + kp * (reference[R_POSITION + 2] - pz) - vz) - params[P_GRAVITY],
        -params[P_MIN_VERTICAL_SPECIFIC_FORCE])
    horizontal = hypot(fx, fy)
    horizontal_limit = -fz * params[P_TAN_MAX_TILT]
    if horizontal > horizontal_limit:  # tilt limit: give up horizontal acceleration first
        fx, fy = fx * horizontal_limit / horizontal, fy * horizontal_limit / horizontal
    return fx, fy, fz


@numba.njit(_nrt=False)
def _desired_attitude(reference, fx, fy, fz, desired):
    """The desired attitude: the thrust axis along -f plus the reference heading, row-major into
    `desired` (columns x, y, z); returns its z axis (zx, zy, zz) (NED) and |f| [m/s^2]."""
    force_norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    zx, zy, zz = -fx / force_norm, -fy / force_norm, -fz / force_norm  # desired body z (NED)
    hc, hs = math.cos(reference[R_YAW]), math.sin(reference[R_YAW])
    yx, yy, yz = -zz * hs, zz * hc, zx * hs - zy * hc  # desired body y = z x heading
    y_norm = math.sqrt(yx * yx + yy * yy + yz * yz)
    yx, yy, yz = yx / y_norm, yy / y_norm, yz / y_norm
    xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx  # x = y x z
    desired[0], desired[1], desired[2] = xx, yx, zx
    desired[3], desired[4], desired[5] = xy, yy, zy
    desired[6], desired[7], desired[8] = xz, yz, zz
    return zx, zy, zz, force_norm


@numba.njit(_nrt=False)
def _rate_command(params, reference, desired, force_norm, error_x, error_y, error_yaw):
    """The attitude loop: the body-rate command (rate_x, rate_y, rate_z) [rad/s] for the attitude
    error, with the jerk feedforward where it is on (`desired` and |f| from `_desired_attitude`)."""
    rate_x = params[P_ATTITUDE_GAIN] * error_x
    rate_y = params[P_ATTITUDE_GAIN] * error_y
    rate_z = params[P_YAW_GAIN] * error_yaw + reference[R_YAW_RATE]
    if params[P_RATE_FEEDFORWARD] != 0.0:
        # d/dt(thrust axis) from the reference jerk: b3-dot = -(j - (j.b3) b3) / |f|, and
        # b3-dot = q b1 - p b2 in terms of body rates.
        xx, yx, zx = desired[0], desired[1], desired[2]
        xy, yy, zy = desired[3], desired[4], desired[5]
        xz, yz, zz = desired[6], desired[7], desired[8]
        jx, jy, jz = reference[R_JERK], reference[R_JERK + 1], reference[R_JERK + 2]
        along = jx * zx + jy * zy + jz * zz
        ax = -(jx - along * zx) / force_norm
        ay = -(jy - along * zy) / force_norm
        az = -(jz - along * zz) / force_norm
        rate_x -= ax * yx + ay * yy + az * yz
        rate_y += ax * xx + ay * xy + az * xz
    return rate_x, rate_y, rate_z


@numba.njit(_nrt=False)
def _torque_demand(params, measurement, rate_x, rate_y, rate_z, rate_output, demand):
    """The rate loop (INDI): torque = M_c u_f + I_v (alpha_c - alpha_f) into `demand[1:4]` [N m]."""
    p, q, r = measurement[M_BODY_RATES], measurement[M_BODY_RATES + 1], measurement[M_BODY_RATES + 2]
    angular_acceleration_command = (params[P_RATE_GAIN] * (rate_x - p),
                                    params[P_RATE_GAIN] * (rate_y - q),
                                    params[P_YAW_RATE_GAIN] * (rate_z - r))
    for axis in range(3):
        model_torque = 0.0
        for rotor in range(4):
            model_torque += params[P_TORQUE_MATRIX + 4 * axis + rotor] * rate_output[3 + rotor]
        demand[1 + axis] = model_torque + params[P_INERTIA + axis] * (
            angular_acceleration_command[axis] - rate_output[axis])


@numba.njit(_nrt=False)
def _thrust_demand(params, rotation, fx, fy, fz, force_output, accelerometer, demand):
    """The thrust loop (INDI on the specific force along -b3): the thrust [N] into `demand[0]`;
    returns the measured specific force [m/s^2] it used."""
    bx, by, bz = rotation[2], rotation[5], rotation[8]  # body z axis in NED
    specific_force_desired = -(fx * bx + fy * by + fz * bz)
    filtered_u = 0.0
    for rotor in range(4):
        filtered_u += force_output[3 + rotor]
    thrust_model = params[P_THRUST_COEFFICIENT] * filtered_u / params[P_MASS]
    if params[P_SPECIFIC_FORCE_SOURCE] == SOURCE_VELOCITY:
        specific_force_measured = -(force_output[0] * bx + force_output[1] * by
                                    + (force_output[2] - params[P_GRAVITY]) * bz)
    elif accelerometer:  # Indiflight's dv[2]: the filtered accelerometer's body z (FRD: up is -z)
        specific_force_measured = -force_output[2]
    else:
        specific_force_measured = thrust_model
    demand[0] = params[P_MASS] * (thrust_model + specific_force_desired - specific_force_measured)
    return specific_force_measured


@numba.njit(_nrt=False)
def _store_diagnostics(state, demand, rate_x, rate_y, rate_z, rate_output, specific_force_measured, zx, zy, zz):
    """The call's diagnostics into `state` (S_THRUST .. S_THRUST_AXIS: `CompiledINDI.last`)."""
    state[S_THRUST] = demand[0]
    for i in range(3):
        state[S_TORQUE + i] = demand[1 + i]
    state[S_RATE_COMMAND] = rate_x
    state[S_RATE_COMMAND + 1] = rate_y
    state[S_RATE_COMMAND + 2] = rate_z
    for i in range(3):
        state[S_ANGULAR_ACCELERATION + i] = rate_output[i]
    state[S_SPECIFIC_FORCE] = specific_force_measured
    state[S_THRUST_AXIS] = zx
    state[S_THRUST_AXIS + 1] = zy
    state[S_THRUST_AXIS + 2] = zz


def _build_indi_step(callee_digest):
    """`indi_step`, a closure over `callee_digest` (the module docstring)."""

    @numba.njit(cache=True)
    def indi_step(params, state, measurement, reference, command):
        """One control step of the cascaded INDI (`mjcsd.control.indi_kernel`'s module docstring
        for the array layouts): `CascadedINDI.act`'s stages, in its order and with its operations,
        so that the two agree to the bit.

        Returns STATUS_OK and writes the rotor-speed commands [rad/s] into `command`; or, touching
        neither `state` nor `command`, STATUS_NONFINITE_MEASUREMENT / STATUS_NONFINITE_REFERENCE
        (NaN or inf, the measurement checked first) or STATUS_BAD_LENGTH.
        """
        callee_digest  # part of numba's cache key (the module docstring)
        accelerometer = params.size == PARAMS_SIZE and params[P_SPECIFIC_FORCE_SOURCE] == SOURCE_ACCELEROMETER
        status = _inputs_status(params, state, measurement, reference, command, accelerometer)
        if status != STATUS_OK:
            return status
        rotation = measurement[M_ROTATION:M_ROTATION + 9]
        stacked = np.empty(10)  # body rates, NED velocity, omega^2
        rate_input = np.empty(FILTER_CHANNELS)
        force_input = np.empty(FILTER_CHANNELS)
        rate_output = np.empty(FILTER_CHANNELS)  # alpha (3) [rad/s^2], then omega^2 (4)
        force_output = np.empty(FILTER_CHANNELS)  # NED acceleration (3) [m/s^2] (or FRD specific force), omega^2 (4)
        _filtered_feedback(params, state, measurement, accelerometer, stacked, rate_input, force_input, rate_output,
                           force_output)
        fx, fy, fz = _specific_force_command(params, measurement, reference)
        desired = np.empty(9)  # the desired attitude, row-major
        zx, zy, zz, force_norm = _desired_attitude(reference, fx, fy, fz, desired)
        error_x, error_y, error_yaw = _tilt_prioritised_error(rotation, desired)
        rate_x, rate_y, rate_z = _rate_command(params, reference, desired, force_norm, error_x, error_y, error_yaw)
        demand = np.empty(4)  # thrust [N], roll, pitch, yaw torque [N m]
        _torque_demand(params, measurement, rate_x, rate_y, rate_z, rate_output, demand)
        specific_force_measured = _thrust_demand(params, rotation, fx, fy, fz, force_output, accelerometer, demand)
        if params[P_ALLOCATION] == ALLOCATION_YAW_LAST:
            allocate_yaw_last_kernel(params, demand, command)
        else:
            allocate_least_squares_kernel(params, demand, command)
        for rotor in range(4):
            command[rotor] = math.sqrt(command[rotor])  # u >= u_min >= 0: never negative
        _store_diagnostics(state, demand, rate_x, rate_y, rate_z, rate_output, specific_force_measured, zx, zy, zz)
        return STATUS_OK

    return indi_step


indi_step = _build_indi_step(_CALLEE_DIGEST)
