"""The real craft's sensing as compiled kernels: the gyro chain, the ESC telemetry, the log's resampling.

What Indiflight (Betaflight 4.4 inside, see `mjcsd.systems.indiflight`) does between the frame's
motion and the numbers INDI and the blackbox see, written as `@numba.njit(cache=True)` kernels on
flat float64 arrays so the compiled flight loop (`mjcsd.flight`) can call them, with Python
`pack_*` / `new_*_state` helpers that build those arrays from an `IndiflightProfile`.

Signatures (stable; the flight loop calls exactly these)::

    pack_gyro_chain(profile, physics_rate_hz) -> params            # float64[GYRO_PARAMS_SIZE]
    new_gyro_chain_state(params) -> state                          # float64[GYRO_STATE_SIZE]
    @njit gyro_chain_step(params, state, rates_frd, motor_hz, out) -> int
        # every physics step.  rates_frd float64[3]: the frame's body rates [rad/s] (FRD) at the
        #   end of the step; motor_hz float64[4]: the low-passed motor frequencies [Hz] the RPM
        #   notches centre on (telemetry_step's motor_hz_out).
        # returns 1 when a filter iteration ran (at the filter rate, 2 kHz) and `out` was
        #   written, else 0 (out untouched).  out float64[GYRO_OUT_SIZE = 9] [rad/s]:
        #   out[0:3] the gyro as averaged and clipped (Betaflight's downsampled gyroADC),
        #   out[3:6] after the RPM notches (gyroADCafterRpm: INDI differentiates this one),
        #   out[6:9] after the gyro low-pass (gyroADCf: the rate loop's error uses this one).
    pack_telemetry(profile) -> params                              # float64[TELEMETRY_PARAMS_SIZE]
    new_telemetry_state(params) -> state                           # float64[TELEMETRY_STATE_SIZE]
    @njit telemetry_step(params, state, rotor_speeds, unit_normals, uniforms, omega_out, motor_hz_out) -> int
        # once per motor frame (the INDI rate, 2 kHz), before the filter iteration's
        #   gyro_chain_step.  rotor_speeds float64[4] true [rad/s]; unit_normals float64[4]
        #   standard normals (period jitter); uniforms float64[4] in [0, 1) (a frame is lost when
        #   its uniform < the dropout probability; the value is then held).
        # omega_out float64[TELEMETRY_OUT_SIZE = 8] [rad/s]: [0:4] the decoded telemetry
        #   (Indiflight's omega, logged as omegaUnfiltered), [4:8] its INDI 15 Hz synchronous
        #   low-pass clipped at 0 (omega_fs, logged as omega); motor_hz_out float64[4] [Hz]:
        #   the RPM filter's 150 Hz PT1 of the telemetry motor frequency.
        # returns the number of frames lost this call (0..4).
    resample_log(values, in_rate_hz, out_rate_hz, method, *, timestamps_s=None) -> np.ndarray
    log_rotor_speeds(omega_out_rows, profile) -> np.ndarray        # the blackbox's rounding/choice
    indi_sync_lowpass(profile) -> (b0, b1, b2, a1, a2)             # for pack_indi(rate_filter=...)
    gyro_chain_response(profile, f_hz, motor_hz, physics_rate_hz) -> dict   # per-stage responses
    rate_loop_stages(profile, f_hz, motor_hz, physics_rate_hz) -> dict      # phase budget stages
    measure_gyro_paths(profile, f_hz, motor_hz, physics_rate_hz) -> dict    # kernels on a sine

Feeding INDI: Indiflight's rate error uses out[6:9] (gyroADCf) while its angular-acceleration
feedback differentiates out[3:6] (gyroADCafterRpm) and then applies the 15 Hz synchronous
low-pass (`indi_sync_lowpass`).  A controller with one body-rate input has to pick one: out[3:6]
keeps the INDI path as the firmware has it (the P term then misses the gyro low-pass, ~1.6 ms of
lag at low frequency), out[6:9] adds the gyro low-pass's lag to the INDI path.  The rotor
speeds INDI feeds back are omega_out[0:4] (it filters them itself), the blackbox's omega is
omega_out[4:8].

Firmware behaviour modelled (sources: ``tudelft/indiflight`` ``src/main/sensors/gyro.c``,
``gyro_filter_impl.c``, ``src/main/fc/core.c``, ``src/main/flight/rpm_filter.c``,
``src/main/drivers/dshot.c``, ``src/main/flight/indi.c``; see `IndiflightProfile`):
- every physics step: the optional soft mount (a resonance between frame and IMU; mechanical,
  so run at the physics rate);
- every gyro sample (8 kHz; every physics step when physics runs at 8 kHz): clip to the full
  scale, add to the downsampling sum;
- every `pid_process_denom`-th gyro sample, the filter task at 2 kHz: the mean of the samples,
  then per axis the RPM notch bank (harmonic-major, 4 motors each, DF1 with crossfade weight),
  then the gyro low-pass (PT1 / PT2 / PT3 / biquad); then the RPM filter's update: a fixed
  number of notches (6 of 12 at 2 kHz) recomputed round-robin from the motor frequencies,
  centre h x f clamped to [min Hz, 0.48 fs], weight (centre - min) / fade below min + fade,
  times the harmonic weight.  Filtering happens at 2 kHz, *after* averaging — not at 8 kHz.
- the inner loop runs pid_process_denom / 2 gyro samples after the filter task (250 us at
  8 kHz; ``innerLoopReady``): the flight loop decides when INDI reads `out`.
- telemetry: the period model of `mjcsd.maths.dshot.esc_reported_speeds` (9-bit
  mantissa, 3-bit exponent; the one implementation `EscTelemetry` also uses), then the
  firmware's decoding to eRPM / 100 with integer rounding, (600000 + p/2) / p, and
  x 100 / 60 / pole pairs to Hz (x 2 pi to rad/s); lost frames hold the last value.

Start-up: the firmware starts its filters at zero on the ground; a simulated flight starts in
the air, so the first filter iteration handed a positive motor frequency computes every notch
from the motor frequencies (until then the notches are off: weight 0, as the firmware
initialises them, and the round robin runs as usual), and the first telemetry call takes every
frame and settles both telemetry low-passes at the decoded value (steady state, as the INDI
kernel settles its own filters).

The rate loop's phase analysis built on `gyro_chain_response` is `mjcsd.systems.rate_loop_phase`
(re-exported at the end of this module).

Caching.  numba keys a cached kernel on its own file only, so the kernels that compile in another
file's (the filters of `mjcsd.maths.filters`, the telemetry encoding of `mjcsd.maths.dshot`) are
closures over the digest of those files (`_CALLEE_DIGEST`): a change there recompiles them
(`mjcsd.control.indi_kernel`, "Caching").
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mjcsd.maths import dshot, filters
from mjcsd.maths._jit import source_digest
from mjcsd.maths.dshot import esc_reported_speeds
from mjcsd.systems.indiflight import RESAMPLE_METHODS, IndiflightProfile

# The files whose kernels the gyro chain and the telemetry compile in ("Caching").
_CALLEE_MODULES = (filters, dshot)
_CALLEE_DIGEST = source_digest(*_CALLEE_MODULES)

MOTORS = 4
AXES = 3
MAX_HARMONICS = 3
GYRO_OUT_SIZE = 9
TELEMETRY_OUT_SIZE = 8

# ---- gyro-chain params layout
G_GYRO_DIVIDER = 0  # physics steps per gyro sample
G_FILTER_DIVIDER = 1  # gyro samples per filter iteration (pid_process_denom)
G_CLIP = 2  # gyro full scale [rad/s]
G_MOUNT_ON = 3
G_MOUNT = 4  # 5: soft-mount section at the physics rate
G_HARMONICS = 9
G_Q = 10
G_MIN_HZ = 11
G_MAX_HZ = 12
G_FADE_HZ = 13
G_FILTER_RATE = 14  # [Hz]
G_UPDATES = 15  # notches recomputed per filter iteration
G_WEIGHTS = 16  # 3 harmonic weights
G_LPF_KIND = 19  # 0 off, 1 PT-n, 2 biquad
G_LPF_ORDER = 20
G_LPF_K = 21
G_LPF_SECTION = 22  # 5
GYRO_PARAMS_SIZE = 27

# ---- gyro-chain state layout
S_PHYS_COUNT = 0
S_SAMPLE_COUNT = 1
S_STARTED = 2
S_MOTOR_INDEX = 3
S_HARMONIC_INDEX = 4
S_MOUNT = 5  # 3 axes x 2 (DF2T)
S_SUM = S_MOUNT + 2 * AXES  # 3
S_NOTCH_COEF = S_SUM + AXES  # [motor][harmonic] x 5, shared by the three axes
S_NOTCH_WEIGHT = S_NOTCH_COEF + 5 * MOTORS * MAX_HARMONICS  # [motor][harmonic]
S_NOTCH_STATE = S_NOTCH_WEIGHT + MOTORS * MAX_HARMONICS  # [axis][motor][harmonic] x 4 (DF1)
S_LPF_STATE = S_NOTCH_STATE + 4 * AXES * MOTORS * MAX_HARMONICS  # [axis] x 3
GYRO_STATE_SIZE = S_LPF_STATE + 3 * AXES

# ---- telemetry params layout
T_SCALE = 0  # 2 pi 1e6 / pole pairs: speed [rad/s] x electrical period [us]
T_JITTER = 1  # [us]
T_QUANTISE = 2
T_DROPOUT = 3
T_ERPM_TO_RAD = 4  # rad/s per telemetry unit (100 eRPM)
T_ERPM_TO_HZ = 5  # Hz per telemetry unit
T_ROUND_ERPM = 6  # 1: the firmware's integer eRPM / 100 decoding
T_PT1_K = 7  # RPM filter's telemetry low-pass gain at the filter rate
T_SYNC = 8  # 5: INDI's synchronous low-pass section at the INDI rate
TELEMETRY_PARAMS_SIZE = 13

# ---- telemetry state layout
TS_STARTED = 0
TS_ERPM = 1  # 4 held telemetry values [100 eRPM]
TS_PT1 = 5  # 4 motor-frequency low-pass states [Hz]
TS_SYNC = 9  # 4 x 2 (DF2T)
TS_SCRATCH = 17  # 4
TELEMETRY_STATE_SIZE = 21


def _check_profile(profile) -> IndiflightProfile:
    if not isinstance(profile, IndiflightProfile):
        raise ValueError(f"profile must be an IndiflightProfile, got {type(profile).__name__}")
    return profile


def gyro_sample_plan(profile: IndiflightProfile, physics_rate_hz: float) -> tuple[int, int, float]:
    """(physics steps per gyro sample, gyro samples per filter iteration, gyro sample rate [Hz]).

    Physics at or above the gyro rate: the gyro samples every k-th step (k = physics / gyro rate,
    a whole number).  Physics below it (e.g. 4 kHz): the gyro samples every step and the number
    averaged per filter iteration shrinks so the filters still run at the INDI rate.
    """
    _check_profile(profile)
    if not (isinstance(physics_rate_hz, (int, float)) and math.isfinite(physics_rate_hz) and physics_rate_hz > 0):
        raise ValueError(f"physics_rate_hz must be a positive number, got {physics_rate_hz!r}")
    if physics_rate_hz >= profile.gyro_rate_hz:
        divider = physics_rate_hz / profile.gyro_rate_hz
        sample_rate = profile.gyro_rate_hz
    else:
        divider = 1.0
        sample_rate = float(physics_rate_hz)
    per_filter = sample_rate / profile.filter_rate_hz
    if abs(divider - round(divider)) > 1e-9 or abs(per_filter - round(per_filter)) > 1e-9 or round(per_filter) < 1:
        raise ValueError(f"physics_rate_hz {physics_rate_hz!r} must be a whole multiple of the gyro rate "
                         f"{profile.gyro_rate_hz!r} Hz, or of the filter rate {profile.filter_rate_hz!r} Hz below it")
    if profile.soft_mount is not None and profile.soft_mount.natural_hz >= 0.5 * physics_rate_hz:
        raise ValueError(f"soft_mount.natural_hz {profile.soft_mount.natural_hz!r} Hz must be below the Nyquist "
                         f"frequency {0.5 * physics_rate_hz!r} Hz of the physics rate")
    return int(round(divider)), int(round(per_filter)), sample_rate


def pack_gyro_chain(profile: IndiflightProfile, physics_rate_hz: float) -> np.ndarray:
    """The gyro chain's parameters for `gyro_chain_step`, physics at `physics_rate_hz` [Hz]."""
    divider, per_filter, _ = gyro_sample_plan(profile, physics_rate_hz)
    fs = profile.filter_rate_hz
    p = np.zeros(GYRO_PARAMS_SIZE)
    p[G_GYRO_DIVIDER] = divider
    p[G_FILTER_DIVIDER] = per_filter
    p[G_CLIP] = profile.gyro_range_rad_s
    if profile.soft_mount is not None:
        p[G_MOUNT_ON] = 1.0
        p[G_MOUNT:G_MOUNT + 5] = filters.soft_mount_resonance(
            profile.soft_mount.natural_hz, profile.soft_mount.damping, physics_rate_hz)
    p[G_HARMONICS] = profile.rpm_filter_harmonics
    p[G_Q] = profile.rpm_filter_q
    p[G_MIN_HZ] = profile.rpm_filter_min_hz
    p[G_MAX_HZ] = profile.rpm_filter_max_hz
    p[G_FADE_HZ] = profile.rpm_filter_fade_range_hz
    p[G_FILTER_RATE] = fs
    p[G_UPDATES] = profile.notch_updates_per_iteration
    p[G_WEIGHTS:G_WEIGHTS + 3] = profile.rpm_filter_weights
    if profile.gyro_lpf1_hz:
        if profile.gyro_lpf1_type == "biquad":
            p[G_LPF_KIND] = 2.0
            p[G_LPF_SECTION:G_LPF_SECTION + 5] = filters.biquad_lowpass(profile.gyro_lpf1_hz, fs)
        else:
            order = {"pt1": 1, "pt2": 2, "pt3": 3}[profile.gyro_lpf1_type]
            p[G_LPF_KIND] = 1.0
            p[G_LPF_ORDER] = order
            p[G_LPF_K] = filters.pt_lowpass(profile.gyro_lpf1_hz, fs, order)[0, 0]
    return p


def new_gyro_chain_state(params) -> np.ndarray:
    """A fresh gyro-chain state (filters at rest; notches computed on the first filter iteration)."""
    params = np.asarray(params, dtype=np.float64)
    if params.shape != (GYRO_PARAMS_SIZE,):
        raise ValueError(f"gyro-chain params must have shape ({GYRO_PARAMS_SIZE},), got {params.shape}")
    return np.zeros(GYRO_STATE_SIZE)


def gyro_lowpass_sections(profile: IndiflightProfile) -> np.ndarray | None:
    """The gyro low-pass as an (n, 5) cascade at the filter rate, or None when off."""
    _check_profile(profile)
    if not profile.gyro_lpf1_hz:
        return None
    fs = profile.filter_rate_hz
    if profile.gyro_lpf1_type == "biquad":
        return filters.as_sections(filters.biquad_lowpass(profile.gyro_lpf1_hz, fs))
    return filters.pt_lowpass(profile.gyro_lpf1_hz, fs, {"pt1": 1, "pt2": 2, "pt3": 3}[profile.gyro_lpf1_type])


def notch_centre_and_weight(profile: IndiflightProfile, motor_hz: float, harmonic: int) -> tuple[float, float]:
    """Betaflight's centre [Hz] and crossfade weight of harmonic `harmonic` (1..3) at `motor_hz`."""
    _check_profile(profile)
    centre = min(max(harmonic * motor_hz, profile.rpm_filter_min_hz), profile.rpm_filter_max_hz)
    margin = centre - profile.rpm_filter_min_hz
    weight = 1.0
    if margin < profile.rpm_filter_fade_range_hz:
        weight = margin / profile.rpm_filter_fade_range_hz
    return centre, weight * profile.rpm_filter_weights[harmonic - 1]


def rpm_notch_sections(profile: IndiflightProfile, motor_hz) -> np.ndarray:
    """The steady-state RPM notch bank of one axis, as an (n, 5) cascade at the filter rate
    (each notch already crossfaded by its weight); empty (0, 5) when the filter is off."""
    _check_profile(profile)
    motor_hz = np.asarray(motor_hz, dtype=np.float64).reshape(MOTORS)
    sections = []
    for h in range(1, profile.rpm_filter_harmonics + 1):
        if profile.rpm_filter_weights[h - 1] <= 0.0:
            continue
        for m in range(MOTORS):
            centre, weight = notch_centre_and_weight(profile, float(motor_hz[m]), h)
            notch = np.empty(5)
            filters.biquad_notch_into(centre, profile.filter_rate_hz, profile.rpm_filter_q, notch, 0)
            sections.append(filters.crossfade(notch, weight))
    return np.array(sections).reshape(-1, 5)


def gyro_chain_response(profile: IndiflightProfile, f_hz, motor_hz, physics_rate_hz: float) -> dict:
    """Per-stage complex responses of the gyro chain at `f_hz` (below the filter Nyquist frequency)
    with the notches at steady state for `motor_hz` [Hz, 4 motors]: keys "soft_mount", "average",
    "rpm_notches", "gyro_lowpass" and "total" (their product).  The output sample is dated at
    the last gyro sample averaged into it."""
    divider, per_filter, sample_rate = gyro_sample_plan(profile, physics_rate_hz)
    f = np.asarray(f_hz, dtype=np.float64)
    one = np.ones(f.shape, dtype=np.complex128)
    stages = {"soft_mount": one, "average": filters.moving_average_response(per_filter, f, sample_rate),
              "rpm_notches": one, "gyro_lowpass": one}
    if profile.soft_mount is not None:
        stages["soft_mount"] = filters.frequency_response(filters.soft_mount_resonance(
            profile.soft_mount.natural_hz, profile.soft_mount.damping, physics_rate_hz), f, physics_rate_hz)
    notches = rpm_notch_sections(profile, motor_hz)
    if notches.shape[0]:
        stages["rpm_notches"] = filters.frequency_response(notches, f, profile.filter_rate_hz)
    lowpass = gyro_lowpass_sections(profile)
    if lowpass is not None:
        stages["gyro_lowpass"] = filters.frequency_response(lowpass, f, profile.filter_rate_hz)
    total = one
    for value in stages.values():
        total = total * value
    stages["total"] = total
    return stages


def _build__update_notch(callee_digest):
    """`_update_notch`, a closure over `callee_digest` (module docstring, "Caching")."""

    @numba.njit(cache=True)
    def _update_notch(params, state, motor, harmonic, motor_hz):
        """Betaflight's rpmFilterUpdate for one notch (the same coefficients serve all three axes).

        A non-finite motor frequency (a diverged flight) leaves the notch as it was, so the gyro
        chain itself stays finite.
        """
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        if not (-math.inf < motor_hz < math.inf):
            return
        centre, weight = filters.rpm_notch_centre_and_weight((harmonic + 1) * motor_hz, params[G_MIN_HZ],
                                                             params[G_MAX_HZ], params[G_FADE_HZ])
        weight *= params[G_WEIGHTS + harmonic]
        index = motor * MAX_HARMONICS + harmonic
        filters.biquad_notch_into(centre, params[G_FILTER_RATE], params[G_Q], state, S_NOTCH_COEF + 5 * index)
        state[S_NOTCH_WEIGHT + index] = weight

    return _update_notch


_update_notch = _build__update_notch(_CALLEE_DIGEST)


def _build_gyro_chain_step(callee_digest):
    """`gyro_chain_step`, a closure over `callee_digest` (module docstring, "Caching")."""

    @numba.njit(cache=True)
    def gyro_chain_step(params, state, rates_frd, motor_hz, out):
        """One physics step of the gyro chain; returns 1 when a filter iteration wrote `out` (module docstring)."""
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        # soft mount (mechanical: every physics step)
        mounted0 = rates_frd[0]
        mounted1 = rates_frd[1]
        mounted2 = rates_frd[2]
        if params[G_MOUNT_ON] != 0.0:
            mounted0 = filters.biquad_df2t_apply(params, G_MOUNT, state, S_MOUNT, mounted0)
            mounted1 = filters.biquad_df2t_apply(params, G_MOUNT, state, S_MOUNT + 2, mounted1)
            mounted2 = filters.biquad_df2t_apply(params, G_MOUNT, state, S_MOUNT + 4, mounted2)
        state[S_PHYS_COUNT] += 1.0
        if state[S_PHYS_COUNT] < params[G_GYRO_DIVIDER]:
            return 0
        state[S_PHYS_COUNT] = 0.0
        # gyro sample: full-scale clip, then the downsampling sum
        clip = params[G_CLIP]
        for axis in range(AXES):
            value = mounted0 if axis == 0 else (mounted1 if axis == 1 else mounted2)
            if value > clip:
                value = clip
            elif value < -clip:
                value = -clip
            state[S_SUM + axis] += value
        state[S_SAMPLE_COUNT] += 1.0
        if state[S_SAMPLE_COUNT] < params[G_FILTER_DIVIDER]:
            return 0
        # filter iteration (the INDI rate)
        harmonics = int(params[G_HARMONICS])
        if state[S_STARTED] == 0.0 and (motor_hz[0] > 0.0 or motor_hz[1] > 0.0 or motor_hz[2] > 0.0
                                        or motor_hz[3] > 0.0):
            for motor in range(MOTORS):
                for harmonic in range(harmonics):
                    _update_notch(params, state, motor, harmonic, motor_hz[motor])
            state[S_STARTED] = 1.0
        count = state[S_SAMPLE_COUNT]
        lpf_kind = params[G_LPF_KIND]
        lpf_order = int(params[G_LPF_ORDER])
        lpf_k = params[G_LPF_K]
        for axis in range(AXES):
            value = state[S_SUM + axis] / count
            state[S_SUM + axis] = 0.0
            out[axis] = value
            for harmonic in range(harmonics):
                if params[G_WEIGHTS + harmonic] <= 0.0:
                    continue
                for motor in range(MOTORS):
                    index = motor * MAX_HARMONICS + harmonic
                    value = filters.biquad_df1_weighted_apply(
                        state, S_NOTCH_COEF + 5 * index, state[S_NOTCH_WEIGHT + index], state,
                        S_NOTCH_STATE + 4 * (axis * MOTORS * MAX_HARMONICS + index), value)
            out[3 + axis] = value
            if lpf_kind == 1.0:
                for stage in range(lpf_order):
                    value = filters.pt1_apply(lpf_k, state, S_LPF_STATE + 3 * axis + stage, value)
            elif lpf_kind == 2.0:
                value = filters.biquad_df2t_apply(params, G_LPF_SECTION, state, S_LPF_STATE + 3 * axis, value)
            out[6 + axis] = value
        state[S_SAMPLE_COUNT] = 0.0
        # RPM filter update: a fixed number of notches per iteration, round robin
        if harmonics > 0:
            motor = int(state[S_MOTOR_INDEX])
            harmonic = int(state[S_HARMONIC_INDEX])
            for _ in range(int(params[G_UPDATES])):
                if params[G_WEIGHTS + harmonic] > 0.0:
                    _update_notch(params, state, motor, harmonic, motor_hz[motor])
                harmonic += 1
                if harmonic == harmonics:
                    harmonic = 0
                    motor = (motor + 1) % MOTORS
            state[S_MOTOR_INDEX] = motor
            state[S_HARMONIC_INDEX] = harmonic
        return 1

    return gyro_chain_step


gyro_chain_step = _build_gyro_chain_step(_CALLEE_DIGEST)


# ---------------------------------------------------------------------------------- telemetry


def pack_telemetry(profile: IndiflightProfile) -> np.ndarray:
    """The telemetry parameters for `telemetry_step` (called at the INDI rate)."""
    _check_profile(profile)
    pairs = profile.pole_pairs
    p = np.zeros(TELEMETRY_PARAMS_SIZE)
    p[T_SCALE] = 2.0 * math.pi * 1e6 / pairs
    p[T_JITTER] = profile.telemetry_period_jitter_us
    p[T_QUANTISE] = 1.0 if profile.telemetry_quantise else 0.0
    p[T_DROPOUT] = profile.telemetry_dropout_probability
    p[T_ERPM_TO_HZ] = profile.ERPM_PER_LSB / 60.0 / pairs
    p[T_ERPM_TO_RAD] = p[T_ERPM_TO_HZ] * 2.0 * math.pi
    p[T_ROUND_ERPM] = 1.0
    p[T_PT1_K] = filters.pt1_gain(profile.rpm_filter_lpf_hz, profile.filter_rate_hz)
    p[T_SYNC:T_SYNC + 5] = indi_sync_lowpass(profile)
    return p


def new_telemetry_state(params) -> np.ndarray:
    """A fresh telemetry state (the first call takes every frame and settles the low-passes)."""
    params = np.asarray(params, dtype=np.float64)
    if params.shape != (TELEMETRY_PARAMS_SIZE,):
        raise ValueError(f"telemetry params must have shape ({TELEMETRY_PARAMS_SIZE},), got {params.shape}")
    return np.zeros(TELEMETRY_STATE_SIZE)


def indi_sync_lowpass(profile: IndiflightProfile) -> tuple[float, float, float, float, float]:
    """INDI's synchronous low-pass (2nd-order Butterworth biquad at the INDI rate) as
    (b0, b1, b2, a1, a2), the form `mjcsd.control.indi_kernel.pack_indi(rate_filter=...)` takes."""
    _check_profile(profile)
    return tuple(float(v) for v in filters.biquad_lowpass(profile.indi_sync_lowpass_hz, profile.indi_rate_hz))


@numba.njit(cache=True)
def decode_erpm(period_us):
    """The firmware's eRPM / 100 from a period [us]: (600000 + p/2) / p rounded down (dshot.c)."""
    return math.floor((600000.0 + 0.5 * period_us) / period_us)


def _build_telemetry_step(callee_digest):
    """`telemetry_step`, a closure over `callee_digest` (module docstring, "Caching")."""

    @numba.njit(cache=True)
    def telemetry_step(params, state, rotor_speeds, unit_normals, uniforms, omega_out, motor_hz_out):
        """One motor frame of bidirectional-DShot telemetry; returns the frames lost (module docstring)."""
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        scratch = state[TS_SCRATCH:TS_SCRATCH + MOTORS]
        esc_reported_speeds(rotor_speeds, unit_normals, params[T_SCALE], params[T_JITTER],
                            params[T_QUANTISE] != 0.0, scratch)
        started = state[TS_STARTED] != 0.0
        lost = 0
        for motor in range(MOTORS):
            if started and uniforms[motor] < params[T_DROPOUT]:
                lost += 1  # an invalid frame: the last value stays
            else:
                reported = scratch[motor]
                if reported > 0.0 and reported < math.inf:
                    if params[T_ROUND_ERPM] != 0.0:
                        state[TS_ERPM + motor] = decode_erpm(params[T_SCALE] / reported)
                    else:
                        state[TS_ERPM + motor] = reported / params[T_ERPM_TO_RAD]
                elif reported > 0.0 or reported != reported:  # inf / NaN passed on
                    state[TS_ERPM + motor] = reported
                else:
                    state[TS_ERPM + motor] = 0.0
            omega = state[TS_ERPM + motor] * params[T_ERPM_TO_RAD]
            hz = state[TS_ERPM + motor] * params[T_ERPM_TO_HZ]
            if not started:
                # steady state at the first value (unit DC gain: y = x, so s2 = (b2 - a2) x and
                # s1 = (b1 - a1) x + s2)
                state[TS_PT1 + motor] = hz
                state[TS_SYNC + 2 * motor + 1] = (params[T_SYNC + 2] - params[T_SYNC + 4]) * omega
                state[TS_SYNC + 2 * motor] = ((params[T_SYNC + 1] - params[T_SYNC + 3]) * omega
                                              + state[TS_SYNC + 2 * motor + 1])
            motor_hz_out[motor] = filters.pt1_apply(params[T_PT1_K], state, TS_PT1 + motor, hz)
            filtered = filters.biquad_df2t_apply(params, T_SYNC, state, TS_SYNC + 2 * motor, omega)
            omega_out[motor] = omega
            omega_out[MOTORS + motor] = filtered if filtered > 0.0 else 0.0
        state[TS_STARTED] = 1.0
        return lost

    return telemetry_step


telemetry_step = _build_telemetry_step(_CALLEE_DIGEST)


# -------------------------------------------------------------------------------------- log


def log_rotor_speeds(omega_out_rows, profile: IndiflightProfile) -> np.ndarray:
    """The rotor speeds the blackbox writes, from rows of `telemetry_step`'s omega_out (n, 8):
    the profile's `logged_rotor_speed` ("omega": columns 4:8, "omega_unfiltered": 0:4), rounded
    to whole rad/s when `log_round_rad_s` (blackbox.c ``lrintf``: half to even)."""
    _check_profile(profile)
    rows = np.asarray(omega_out_rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != TELEMETRY_OUT_SIZE:
        raise ValueError(f"omega_out_rows must have shape (n, {TELEMETRY_OUT_SIZE}), got {rows.shape}")
    speeds = rows[:, MOTORS:] if profile.logged_rotor_speed == "omega" else rows[:, :MOTORS]
    return np.rint(speeds) if profile.log_round_rad_s else speeds.copy()


def resample_log(values, in_rate_hz: float, out_rate_hz: float, method: str, *, timestamps_s=None) -> np.ndarray:
    """A log sampled at `in_rate_hz` [Hz] (time along axis 0) resampled to `out_rate_hz` [Hz].

    - "decimate": every r-th sample from the first, r = in / out a whole number (plain
      downsampling, no anti-alias filter: what the blackbox does when it logs every N-th loop);
    - "average": the mean of each block of r samples (a partial last block is dropped);
    - "interpolate": linear interpolation at t = t0 + k / out_rate for t <= the last sample time,
      on the sample times `timestamps_s` [s] if given (an irregular real log), else k / in_rate.
      On a regular log with a whole ratio this equals "decimate".
    """
    if method not in RESAMPLE_METHODS:
        raise ValueError(f"unknown resampling method {method!r}; known: {', '.join(RESAMPLE_METHODS)}")
    for name, rate in (("in_rate_hz", in_rate_hz), ("out_rate_hz", out_rate_hz)):
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise ValueError(f"{name} must be a positive number, got {rate!r}")
    if out_rate_hz > in_rate_hz:
        raise ValueError(f"out_rate_hz {out_rate_hz!r} must not exceed in_rate_hz {in_rate_hz!r}")
    data = np.asarray(values, dtype=np.float64)
    if data.ndim not in (1, 2) or data.shape[0] < 1:
        raise ValueError(f"values must be a non-empty 1-D or 2-D array (time first), got shape {data.shape}")
    if method != "interpolate":
        if timestamps_s is not None:
            raise ValueError(f"timestamps_s is only used by 'interpolate', not {method!r}")
        step = in_rate_hz / out_rate_hz
        if abs(step - round(step)) > 1e-9:
            raise ValueError(f"{method!r} needs in_rate_hz / out_rate_hz to be a whole number, got {step!r}")
        r = int(round(step))
        if method == "decimate":
            return data[::r].copy()
        blocks = data.shape[0] // r
        if blocks < 1:
            raise ValueError(f"'average' needs at least {r} samples, got {data.shape[0]}")
        return data[:blocks * r].reshape((blocks, r) + data.shape[1:]).mean(axis=1)
    if timestamps_s is None:
        t = np.arange(data.shape[0]) / in_rate_hz
    else:
        t = np.asarray(timestamps_s, dtype=np.float64)
        if t.shape != (data.shape[0],) or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError("timestamps_s must be finite, strictly increasing and one per sample")
    count = int(math.floor((t[-1] - t[0]) * out_rate_hz + 1e-9)) + 1
    t_out = t[0] + np.arange(count) / out_rate_hz
    if data.ndim == 1:
        return np.interp(t_out, t, data)
    return np.column_stack([np.interp(t_out, t, data[:, j]) for j in range(data.shape[1])])


# The rate-loop phase analysis lives in its own module; its names stay importable from here.
from mjcsd.systems.rate_loop_phase import (INDI_PATH, PAPER_PATH, RATE_ERROR_PATH,  # noqa: E402, F401
                                           measure_gyro_paths, path_response, rate_loop_stages)
