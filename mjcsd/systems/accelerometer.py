"""The real craft's accelerometer as a compiled kernel: specific force at the IMU to the counts Indiflight logs.

What the IMU's accelerometer and Indiflight's accelerometer path (`mjcsd.systems.indiflight.
Accelerometer`, every number's source there) do between the frame's motion and the blackbox's
``accUnfiltered`` / ``accADCafterRpm`` / ``accSmooth``, written as `@numba.njit(cache=True)`
kernels on flat float64 arrays for the compiled real-chain loop (`mjcsd.flight.real_craft`),
with Python helpers that pack them from an `IndiflightProfile`.

Signatures (the flight loop calls exactly these)::

    pack_accelerometer(profile, physics_rate_hz) -> params             # float64[ACC_PARAMS_SIZE]
    new_accelerometer_state(params) -> state                           # float64[ACC_STATE_SIZE]
    @njit specific_force_flu(quaternion, qacc, gravity, out)
        # the specific force [m/s^2] at the body frame's origin, in the body frame (MuJoCo's body
        #   axes: forward, left, up, which is Betaflight's sensor frame): R^T (a - g), with a the
        #   free joint's linear acceleration qacc[0:3] (world frame), g the model's gravity and R
        #   the rotation of the unit quaternion (w, x, y, z) the acceleration was computed at.
    @njit accelerometer_step(params, state, specific_force, noise, motor_hz, out) -> int
        # every physics step.  specific_force float64[3] [m/s^2] (FLU); noise float64[3] standard
        #   normals (the chip's white noise); motor_hz float64[4] the RPM filter's low-passed
        #   motor frequencies [Hz] (only read with the accelerometer RPM filter on).
        # returns 1 when the firmware read the accelerometer (at its rate) and wrote `out`, else
        #   0.  out float64[ACC_OUT_SIZE = 9] [counts, acc_1G per g]: out[0:3] the reading
        #   (accADC after the trims, zero here: ``accUnfiltered``), out[3:6] after the RPM notches
        #   (``accADCafterRpm``; the reading when the filter is off), out[6:9] the PT2 low-pass of
        #   the latter truncated to an integer (``accADCf``, logged as ``accSmooth``).

    @njit indi_specific_force(params, out, measurement, offset)
        # what Indiflight's INDI reads (``indi.c``: ``spf = accADCafterRpm * acc_1G_rec * GRAVITYf``):
        #   out[3:6] (``accADCafterRpm``, counts, FLU) in m/s^2, turned into INDI's body FRD
        #   (y and z negated), written to measurement[offset:offset + 3].
    @njit rest_reading(params, specific_force, out)
        # the noiseless reading of a steady specific force [m/s^2] (FLU): counts, clipped; the same
        #   value after the (settled) notches and the (settled) PT2; written to out[0:9] without
        #   touching any state.  The flight loop's reading before the first physics step, so that INDI
        #   has an accelerometer value at its first step (the craft starts in the air at rest).

Stages, in the order the signal meets them:
- every physics step: the soft mount (the gyro's `SoftMount`, the same base-excitation
  transmissibility on each axis: mechanical, so at the physics rate); the chip's zero-g offset
  (`Accelerometer.offset_g`, zero by default: a calibrated chip); the chip's white noise
  (noise density x sqrt(physics rate / 2), in g); the chip's anti-alias filter (a Butterworth
  biquad at the physics rate, which stands for the chip's output rate, 8 kHz = the gyro's);
- every physics rate / `rate_hz` steps, the firmware's ``accUpdate``: the newest chip sample,
  quantised to counts (round to nearest) and clipped at the 16-bit range; the RPM notches (if
  on); the integer truncation and the PT2.

Start-up: the firmware starts on the ground with its filters at zero; a simulated flight starts
in the air at 1 g, so the first physics step settles the mount and the anti-alias filter at its
input and the first reading settles the notches and the PT2 at theirs (steady state, as the
telemetry kernel settles its low-passes).

Not modelled: the IMU's offset from the body origin (lever-arm terms; the origin is the IMU
here), the chip's sensitivity error, temperature, and the firmware's calibration trims (zero: a
calibrated craft; a constant residual offset is `offset_g`).

Caching.  numba keys a cached kernel on its own file only, so the kernels that call the filters
of `mjcsd.maths.filters` are closures over that file's digest (`_CALLEE_DIGEST`): a change there
recompiles them (`mjcsd.control.indi_kernel`, "Caching").
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mjcsd.maths import filters
from mjcsd.maths._jit import source_digest
from mjcsd.systems.indiflight import IndiflightProfile

# The files whose kernels the accelerometer's kernels compile in ("Caching").
_CALLEE_MODULES = (filters,)
_CALLEE_DIGEST = source_digest(*_CALLEE_MODULES)

STANDARD_GRAVITY = 9.80665  # [m/s^2]: one g, the unit of acc_1G (the log reader's too)
MOTORS = 4
AXES = 3
ACC_OUT_SIZE = 9

# ---- params layout
A_DIVIDER = 0  # physics steps per firmware reading
A_MOUNT_ON = 1
A_MOUNT = 2  # 5: soft-mount section at the physics rate
A_AAF_ON = 7
A_AAF = 8  # 5: anti-alias biquad at the physics rate
A_NOISE_SIGMA = 13  # [g] per physics step
A_COUNTS_PER_G = 14
A_MAX_COUNT = 15
A_MIN_COUNT = 16
A_NOTCH_ON = 17
A_Q = 18
A_MIN_HZ = 19
A_MAX_HZ = 20
A_FADE_HZ = 21
A_RATE = 22  # the firmware's accelerometer rate [Hz]
A_LPF_ON = 23
A_LPF_K = 24  # PT2 stage gain at the accelerometer rate
A_OFFSET_ON = 25
A_OFFSET = 26  # 3: the chip's zero-g offset [g] (FLU)
ACC_PARAMS_SIZE = 29

# ---- state layout
AS_PHYS_COUNT = 0
AS_STARTED = 1  # the physics-rate stages settled
AS_READ = 2  # the firmware-rate stages settled
AS_MOUNT = 3  # 3 axes x 2 (DF2T)
AS_AAF = AS_MOUNT + 2 * AXES  # 3 x 2 (DF2T)
AS_CHIP = AS_AAF + 2 * AXES  # 3: the chip's newest sample [g]
AS_NOTCH_COEF = AS_CHIP + AXES  # [motor] x 5, shared by the axes
AS_NOTCH_WEIGHT = AS_NOTCH_COEF + 5 * MOTORS  # [motor]
AS_NOTCH_STATE = AS_NOTCH_WEIGHT + MOTORS  # [axis][motor] x 4 (DF1)
AS_LPF = AS_NOTCH_STATE + 4 * AXES * MOTORS  # [axis] x 2 (PT2 stages)
ACC_STATE_SIZE = AS_LPF + 2 * AXES


def _check_profile(profile) -> IndiflightProfile:
    if not isinstance(profile, IndiflightProfile):
        raise ValueError(f"profile must be an IndiflightProfile, got {type(profile).__name__}")
    return profile


def reading_divider(profile: IndiflightProfile, physics_rate_hz: float) -> int:
    """Physics steps per firmware reading of the accelerometer (physics rate / accelerometer rate)."""
    _check_profile(profile)
    if not (isinstance(physics_rate_hz, (int, float)) and math.isfinite(physics_rate_hz) and physics_rate_hz > 0):
        raise ValueError(f"physics_rate_hz must be a positive number, got {physics_rate_hz!r}")
    rate = profile.accelerometer.rate_hz
    divider = physics_rate_hz / rate
    if abs(divider - round(divider)) > 1e-9 or round(divider) < 1:
        raise ValueError(f"physics_rate_hz {physics_rate_hz!r} must be a whole multiple of the accelerometer "
                         f"rate {rate!r} Hz")
    return int(round(divider))


def notch_ceiling_hz(profile: IndiflightProfile) -> float:
    """The accelerometer notches' highest centre: MIN(the gyro filter's ceiling, 0.48 x rate) [Hz]."""
    return min(profile.rpm_filter_max_hz, 0.48 * profile.accelerometer.rate_hz)


def pack_accelerometer(profile: IndiflightProfile, physics_rate_hz: float) -> np.ndarray:
    """The accelerometer's parameters for `accelerometer_step`, physics at `physics_rate_hz` [Hz]."""
    divider = reading_divider(profile, physics_rate_hz)
    acc = profile.accelerometer
    p = np.zeros(ACC_PARAMS_SIZE)
    p[A_DIVIDER] = divider
    if profile.soft_mount is not None:
        p[A_MOUNT_ON] = 1.0
        p[A_MOUNT:A_MOUNT + 5] = filters.soft_mount_resonance(
            profile.soft_mount.natural_hz, profile.soft_mount.damping, physics_rate_hz)
    if acc.anti_alias_hz:
        p[A_AAF_ON] = 1.0
        p[A_AAF:A_AAF + 5] = filters.biquad_lowpass(acc.anti_alias_hz, physics_rate_hz)
    p[A_NOISE_SIGMA] = acc.noise_density_g * math.sqrt(0.5 * physics_rate_hz)
    p[A_COUNTS_PER_G] = acc.counts_per_g
    p[A_MAX_COUNT] = acc.max_count
    p[A_MIN_COUNT] = acc.min_count
    if acc.rpm_filter and profile.rpm_filter_harmonics > 0:
        p[A_NOTCH_ON] = 1.0
    p[A_Q] = profile.rpm_filter_q
    p[A_MIN_HZ] = profile.rpm_filter_min_hz
    p[A_MAX_HZ] = notch_ceiling_hz(profile)
    p[A_FADE_HZ] = profile.rpm_filter_fade_range_hz
    p[A_RATE] = acc.rate_hz
    if acc.lpf_hz:
        p[A_LPF_ON] = 1.0
        p[A_LPF_K] = filters.pt_lowpass(acc.lpf_hz, acc.rate_hz, 2)[0, 0]
    if any(acc.offset_g):
        p[A_OFFSET_ON] = 1.0
        p[A_OFFSET:A_OFFSET + 3] = [float(v) for v in acc.offset_g]
    return p


def new_accelerometer_state(params) -> np.ndarray:
    """A fresh accelerometer state (settled at the first input, module docstring)."""
    params = np.asarray(params, dtype=np.float64)
    if params.shape != (ACC_PARAMS_SIZE,):
        raise ValueError(f"accelerometer params must have shape ({ACC_PARAMS_SIZE},), got {params.shape}")
    return np.zeros(ACC_STATE_SIZE)


@numba.njit(cache=True)
def specific_force_flu(quaternion, qacc, gravity, out):
    """R^T (qacc[0:3] - gravity) for the unit quaternion (w, x, y, z) (module docstring) [m/s^2]."""
    w, x, y, z = quaternion[0], quaternion[1], quaternion[2], quaternion[3]
    ax = qacc[0] - gravity[0]
    ay = qacc[1] - gravity[1]
    az = qacc[2] - gravity[2]
    out[0] = (1.0 - 2.0 * (y * y + z * z)) * ax + 2.0 * (x * y + w * z) * ay + 2.0 * (x * z - w * y) * az
    out[1] = 2.0 * (x * y - w * z) * ax + (1.0 - 2.0 * (x * x + z * z)) * ay + 2.0 * (y * z + w * x) * az
    out[2] = 2.0 * (x * z + w * y) * ax + 2.0 * (y * z - w * x) * ay + (1.0 - 2.0 * (x * x + y * y)) * az


@numba.njit(cache=True)
def _settle_df2t(coefficients, offset, state, s_offset, x):
    """A unit-DC-gain section's DF2T state at rest at input x: s2 = (b2 - a2) x, s1 = (b1 - a1) x + s2."""
    state[s_offset + 1] = (coefficients[offset + 2] - coefficients[offset + 4]) * x
    state[s_offset] = (coefficients[offset + 1] - coefficients[offset + 3]) * x + state[s_offset + 1]


def _build__update_notch(callee_digest):
    """`_update_notch`, a closure over `callee_digest` (module docstring, "Caching")."""

    @numba.njit(cache=True)
    def _update_notch(params, state, motor, motor_hz):
        """One motor's 1P notch from its frequency: centre clamped to [min, ceiling], weight faded."""
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        if not (-math.inf < motor_hz < math.inf):
            return
        centre, weight = filters.rpm_notch_centre_and_weight(motor_hz, params[A_MIN_HZ], params[A_MAX_HZ],
                                                             params[A_FADE_HZ])
        filters.biquad_notch_into(centre, params[A_RATE], params[A_Q], state, AS_NOTCH_COEF + 5 * motor)
        state[AS_NOTCH_WEIGHT + motor] = weight

    return _update_notch


_update_notch = _build__update_notch(_CALLEE_DIGEST)


def _build_accelerometer_step(callee_digest):
    """`accelerometer_step`, a closure over `callee_digest` (module docstring, "Caching")."""

    @numba.njit(cache=True)
    def accelerometer_step(params, state, specific_force, noise, motor_hz, out):
        """One physics step of the accelerometer; returns 1 when the firmware read it into `out` (module docstring)."""
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        sigma = params[A_NOISE_SIGMA]
        started = state[AS_STARTED] != 0.0
        for axis in range(AXES):
            value = specific_force[axis] / STANDARD_GRAVITY
            if params[A_MOUNT_ON] != 0.0:
                if not started:
                    _settle_df2t(params, A_MOUNT, state, AS_MOUNT + 2 * axis, value)
                value = filters.biquad_df2t_apply(params, A_MOUNT, state, AS_MOUNT + 2 * axis, value)
            if params[A_OFFSET_ON] != 0.0:  # the chip's zero-g offset (electronic: after the mount)
                value = value + params[A_OFFSET + axis]
            if params[A_AAF_ON] != 0.0:
                if not started:  # at rest at the noiseless input
                    _settle_df2t(params, A_AAF, state, AS_AAF + 2 * axis, value)
                value = filters.biquad_df2t_apply(params, A_AAF, state, AS_AAF + 2 * axis, value + sigma * noise[axis])
            else:
                value = value + sigma * noise[axis]
            state[AS_CHIP + axis] = value
        state[AS_STARTED] = 1.0
        state[AS_PHYS_COUNT] += 1.0
        if state[AS_PHYS_COUNT] < params[A_DIVIDER]:
            return 0
        state[AS_PHYS_COUNT] = 0.0
        # the firmware reads the chip's newest sample: counts, 16-bit range
        first = state[AS_READ] == 0.0
        notch = params[A_NOTCH_ON] != 0.0
        if notch:
            for motor in range(MOTORS):
                _update_notch(params, state, motor, motor_hz[motor])
        for axis in range(AXES):
            counts = math.floor(state[AS_CHIP + axis] * params[A_COUNTS_PER_G] + 0.5)
            if counts > params[A_MAX_COUNT]:
                counts = params[A_MAX_COUNT]
            elif counts < params[A_MIN_COUNT]:
                counts = params[A_MIN_COUNT]
            out[axis] = counts
            value = counts
            if notch:
                for motor in range(MOTORS):
                    s = AS_NOTCH_STATE + 4 * (axis * MOTORS + motor)
                    if first:  # at rest at the first reading (unit DC gain)
                        state[s] = value
                        state[s + 1] = value
                        state[s + 2] = value
                        state[s + 3] = value
                    value = filters.biquad_df1_weighted_apply(state, AS_NOTCH_COEF + 5 * motor,
                                                              state[AS_NOTCH_WEIGHT + motor], state, s, value)
            out[3 + axis] = value
            whole = float(math.trunc(value))  # the firmware's ``const int16_t val``
            if params[A_LPF_ON] != 0.0:
                if first:
                    state[AS_LPF + 2 * axis] = whole
                    state[AS_LPF + 2 * axis + 1] = whole
                k = params[A_LPF_K]
                whole = filters.pt1_apply(k, state, AS_LPF + 2 * axis, whole)
                whole = filters.pt1_apply(k, state, AS_LPF + 2 * axis + 1, whole)
            out[6 + axis] = whole
        state[AS_READ] = 1.0
        return 1

    return accelerometer_step


accelerometer_step = _build_accelerometer_step(_CALLEE_DIGEST)


@numba.njit(cache=True)
def indi_specific_force(params, out, measurement, offset):
    """INDI's specific force [m/s^2], body FRD, from the reading's ``accADCafterRpm`` (module docstring)."""
    reciprocal = 1.0 / params[A_COUNTS_PER_G]  # the firmware's acc_1G_rec
    measurement[offset] = out[3] * reciprocal * STANDARD_GRAVITY
    measurement[offset + 1] = -(out[4] * reciprocal * STANDARD_GRAVITY)
    measurement[offset + 2] = -(out[5] * reciprocal * STANDARD_GRAVITY)


@numba.njit(cache=True)
def rest_reading(params, specific_force, out):
    """The noiseless reading of a steady `specific_force` [m/s^2] (FLU) into out[0:9] (module docstring)."""
    for axis in range(AXES):
        value = specific_force[axis] / STANDARD_GRAVITY
        if params[A_OFFSET_ON] != 0.0:
            value = value + params[A_OFFSET + axis]
        counts = math.floor(value * params[A_COUNTS_PER_G] + 0.5)
        if counts > params[A_MAX_COUNT]:
            counts = params[A_MAX_COUNT]
        elif counts < params[A_MIN_COUNT]:
            counts = params[A_MIN_COUNT]
        out[axis] = counts
        out[3 + axis] = counts
        out[6 + axis] = float(math.trunc(counts))


def accelerometer_response(profile: IndiflightProfile, f_hz, physics_rate_hz: float) -> dict:
    """Complex responses of the linear stages at `f_hz` [Hz]: "soft_mount" and "anti_alias" at the
    physics rate, "lowpass" (the PT2) at the accelerometer rate, and "total" (their product; the
    quantisation, the clip and the point sampling are not in it)."""
    reading_divider(profile, physics_rate_hz)
    f = np.asarray(f_hz, dtype=np.float64)
    one = np.ones(f.shape, dtype=np.complex128)
    acc = profile.accelerometer
    stages = {"soft_mount": one, "anti_alias": one, "lowpass": one}
    if profile.soft_mount is not None:
        stages["soft_mount"] = filters.frequency_response(filters.soft_mount_resonance(
            profile.soft_mount.natural_hz, profile.soft_mount.damping, physics_rate_hz), f, physics_rate_hz)
    if acc.anti_alias_hz:
        stages["anti_alias"] = filters.frequency_response(filters.biquad_lowpass(acc.anti_alias_hz, physics_rate_hz),
                                                          f, physics_rate_hz)
    if acc.lpf_hz:
        stages["lowpass"] = filters.frequency_response(filters.pt_lowpass(acc.lpf_hz, acc.rate_hz, 2), f, acc.rate_hz)
    stages["total"] = stages["soft_mount"] * stages["anti_alias"] * stages["lowpass"]
    return stages
