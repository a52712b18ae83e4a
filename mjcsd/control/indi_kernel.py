"""The cascaded INDI controller as one compiled kernel on flat float64 arrays.

`indi_step` is `mjcsd.control.indi.CascadedINDI.act` written as plain loops and compiled with
numba (`cache=True`, so a second process loads it instead of compiling again), for flight loops
that run the controller from compiled code.  The controller, its loops and the reasons for its
defaults are described in `mjcsd.control.indi`, which stays the readable reference this kernel
is tested against (tests/test_indi_kernel.py): same measurements and references in, same rotor
commands out, over sequences of calls whose filters carry state.

Three pieces:

- `pack_indi(parameters, rotor_limits, config, control_dt)` turns the controller's settings and
  everything derived from them once (the effectiveness inverse, the least-squares normal matrix
  and its inverses on every set of free rotors, the two filters' coefficients) into one float64
  vector, laid out by the `P_*` offsets below.
- `new_indi_state(params)` is a fresh controller memory (`S_*` offsets): the previous sample,
  the two 7-channel biquad banks, a first-call flag (the next call settles both banks at its
  measurement, as `CascadedINDI.act` does after `reset`), and the latest call's diagnostics.
- `indi_step(params, state, measurement, reference, command)` runs one control step:
  `measurement` float64[22] = NED position (3) [m], NED velocity (3) [m/s], the body FRD -> NED
  rotation row-major (9), FRD body rates (3) [rad/s], measured rotor speeds (4) [rad/s];
  with accelerometer thrust feedback (`pack_indi(thrust_feedback="accelerometer")`) float64[25],
  the same followed by the accelerometer's specific force in body FRD [m/s^2] (`M_SPECIFIC_FORCE`),
  which then replaces the velocity derivative in the thrust loop's filter bank;
  `reference` float64[14] = NED position, velocity, acceleration, jerk (3 each), yaw [rad], yaw
  rate [rad/s]; `command` float64[4] receives the rotor-speed commands [rad/s].  It returns
  `STATUS_OK` (0), `STATUS_NONFINITE_MEASUREMENT` (1), `STATUS_NONFINITE_REFERENCE` (2) or
  `STATUS_BAD_LENGTH` (3, an array of the wrong length); on any status but 0 neither `state` nor
  `command` is touched.

`CompiledINDI` wraps the three with the interface of `CascadedINDI` (constructor, `reset`, `act`,
`describe`, `control_dt`, `last`, the two allocations), so it drops into
`mjcsd.episode.run_episode`.  `rate_filter` / `force_filter` replace the Butterworth designs by
any unit-DC-gain biquad (b0, b1, b2, a1, a2), a0 = 1 (the real craft's chain brings its own
synchronous low-pass).

Equality with the Python class.  Each operation is the one `CascadedINDI` does, in its order
(Python 3.11's `sum()` of floats is a plain left-to-right addition from 0, so a loop from 0.0
rounds the same; Python's `min`/`max` keep the first of equal values, and so do `_py_min` /
`_py_max`).  Two of its operations are not plain IEEE arithmetic and are matched as follows:

- `rotation.T @ desired_rotation` (the attitude error) is numpy's matmul, which hands a 3 x 3
  product to OpenBLAS's dgemm, whose kernel on the development machine (x86-64 with AVX-512 and
  FMA, numpy 2.4's OpenBLAS 0.3.31) forms each element as a fused multiply-add chain over
  k = 0, 1, 2 from 0: measured bit-equal on 20,000 random rotation pairs, where a plain
  multiply-then-add loop differed in 97 % of them.  The kernel does the same with
  `fused_multiply_add`.  A BLAS that sums otherwise makes the two differ in the last bits.
- `math.hypot` (the horizontal force in the tilt limit) is CPython's own, nearly always correctly
  rounded algorithm in Python, and the C library's `hypot` in numba; those two differ in the last
  bit for about 0.6 % of arguments (measured, 6 million random pairs), which made 16 of 24,000
  random tilt-limited calls differ by up to 4e-15.  The kernel uses `hypot` below instead:
  sqrt(x^2 + y^2) with Borges' fused-multiply-add correction (C. F. Borges, "An improved
  algorithm for hypot(a, b)", arXiv:1904.09481, 2019, the "fused" variant), correctly rounded
  in all but rare cases by Borges' analysis, and equal to Python's on all of those 6 million
  pairs and the tests' special values.

Everything else (sqrt, sin, cos, the divisions) is correctly rounded or the same C library call
on both sides, and numba does not contract multiply-adds without fastmath (not used).  Measured
on the development machine: bit-equal to the Python class on every random call and closed-loop
flight of the tests (the tests' tolerance is 1e-12 relative).  From Python 3.12 on `sum()` of
floats is compensated, so the Python class itself rounds its four-term sums differently there.

Caching.  Every kernel here is `numba.njit(cache=True)`: the first process compiles (a few
seconds) and writes the machine code beside this file (or to numba's user cache directory), and
later processes load it (a fraction of a second).  numba keys a cached function on its own file
(its stamp), its own bytecode and the values it closes over, not on the functions it calls: a
cached kernel that calls another file's kernel (or reads another file's constants) keeps its old
copy of them when that file changes, and so does any caller compiled anew that links it in.  Each
kernel that calls into another file is therefore a closure over the digest of that file
(`mjcsd.maths._jit.source_digest`): `_tilt_prioritised_error` and `indi_step` over
`mjcsd.maths.rotations`, whose `quaternion_from_rotation` is compiled as `_quaternion_of_rotation`
(Shepperd's method, written once).  For callers in other modules `KERNEL_MODULES` lists every file
whose code `indi_step` compiles in, and `KERNEL_SOURCE_DIGEST` is their digest: a caller built as a
closure that references it is recompiled whenever any of them changes::

    def _build_loop(kernel_digest):
        @numba.njit(cache=True)
        def loop(...):
            kernel_digest  # part of numba's cache key
            ... indi_step(...) ...
        return loop
    loop = _build_loop(indi_kernel.KERNEL_SOURCE_DIGEST)

Without numba installed this module raises ImportError saying so; `mjcsd.control.indi` (the
Python reference) does not need it.

Length: over 600 lines because it holds the compiled cascade, its two allocations and the packing of
their flat layouts together; splitting them would spread one layout over several files.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys

import numpy as np

try:
    import llvmlite.ir
    import numba
    from numba import types as _numba_types
    from numba.extending import intrinsic as _intrinsic
except ImportError as error:  # pragma: no cover - numba is a dependency of the package
    raise ImportError(
        "mjcsd.control.indi_kernel needs numba (pip install numba); the reference controller "
        "mjcsd.control.indi.CascadedINDI works without it") from error

from mjcsd.control.indi import (INDIConfig, NonFiniteMeasurement, accelerometer_specific_force,
                                butterworth_lowpass, check_thrust_feedback)
from mjcsd.maths import rotations
from mjcsd.maths._jit import source_digest
from mjcsd.parameters.quadrotor import (CONTROL_RATE_HZ, QuadrotorParameters,
                                                RotorLimits)

# The files whose kernels and constants `indi_step` compiles in, and their digest ("Caching").
KERNEL_MODULES = (sys.modules[__name__], rotations)
KERNEL_SOURCE_DIGEST = source_digest(*KERNEL_MODULES)
# The digest of the other files the kernels here call (`_quaternion_of_rotation` is compiled from
# `mjcsd.maths.rotations`), which the kernels that call them close over ("Caching").
_CALLEE_DIGEST = source_digest(rotations)


class _Layout:
    """Consecutive named slices of a flat array: `field(n)` returns the next offset."""

    def __init__(self) -> None:
        self.size = 0

    def field(self, length: int = 1) -> int:
        offset = self.size
        self.size += length
        return offset


# --- params: the controller's settings and what is derived from them once --------------------
_params = _Layout()
P_INVERSE_DT = _params.field()  # 1 / control_dt [1/s]
P_MINUS_INVERSE_DT = _params.field()  # -1 / control_dt [1/s] (the backward difference's weight)
P_POSITION_GAIN = _params.field()  # K_p [1/s]
P_VELOCITY_GAIN = _params.field()  # K_v [1/s]
P_ATTITUDE_GAIN = _params.field()  # K_att [1/s]
P_YAW_GAIN = _params.field()  # [1/s]
P_RATE_GAIN = _params.field()  # K_rate [1/s]
P_YAW_RATE_GAIN = _params.field()  # [1/s]
P_MIN_VERTICAL_SPECIFIC_FORCE = _params.field()  # [m/s^2]
P_TAN_MAX_TILT = _params.field()  # tan(max_tilt_deg)
P_RATE_FEEDFORWARD = _params.field()  # 1.0 on, 0.0 off
P_SPECIFIC_FORCE_SOURCE = _params.field()  # SOURCE_VELOCITY, SOURCE_ROTOR_MODEL or SOURCE_ACCELEROMETER
P_ALLOCATION = _params.field()  # ALLOCATION_YAW_LAST or ALLOCATION_LEAST_SQUARES
P_MASS = _params.field()  # m [kg]
P_GRAVITY = _params.field()  # g [m/s^2]
P_THRUST_COEFFICIENT = _params.field()  # kappa [N s^2]
P_INERTIA = _params.field(3)  # I_v diagonal [kg m^2]
P_TORQUE_MATRIX = _params.field(12)  # M_c (3 x 4, row-major) [N m s^2]
P_INVERSE = _params.field(16)  # G^-1 (4 x 4, row-major; columns thrust, roll, pitch, yaw)
P_COLLECTIVE_PER_NEWTON = _params.field()  # G^-1[0, 0] [s^-2 / N]
P_YAW_PER_NEWTON_METRE = _params.field()  # |G^-1[0, 3]| [s^-2 / (N m)]
P_YAW_SIGNS = _params.field(4)  # sign of G^-1[:, 3] per rotor (+1.0 or -1.0)
P_YAW_PLUS = _params.field(2)  # rotor indices (as floats) of yaw sign +1, ascending
P_YAW_MINUS = _params.field(2)  # rotor indices of yaw sign -1, ascending
P_U_MIN = _params.field()  # omega_min^2 [rad^2/s^2]
P_U_MAX = _params.field()  # omega_max^2 [rad^2/s^2]
P_LS_WEIGHTS = _params.field(4)  # 1 / authority per channel (thrust, roll, pitch, yaw)
P_LS_COLUMNS = _params.field(16)  # G transposed (row i: rotor i's column of G), row-major
P_LS_NORMAL = _params.field(16)  # normal matrix of the weighted problem (4 x 4, row-major)
# Inverse of the normal matrix restricted to each set of free rotors, a k x k block stored at
# P_LS_FREE_INVERSES + 16 * mask (mask = sum of 1 << i over the free rotors i, ascending order),
# row r, column c at + 4 r + c.  Mask 0 (no free rotor) is unused.
P_LS_FREE_INVERSES = _params.field(16 * 16)
P_RATE_FILTER = _params.field(5)  # b0, b1, b2, a1, a2 of the rate-loop filter
P_FORCE_FILTER = _params.field(5)  # b0, b1, b2, a1, a2 of the thrust-loop filter
PARAMS_SIZE = _params.size

SOURCE_VELOCITY, SOURCE_ROTOR_MODEL, SOURCE_ACCELEROMETER = 0.0, 1.0, 2.0
ALLOCATION_YAW_LAST, ALLOCATION_LEAST_SQUARES = 0.0, 1.0

# --- state: the controller's memory and the latest call's diagnostics -------------------------
_state = _Layout()
S_FIRST_CALL = _state.field()  # 1.0 until the first call (which settles the filters), then 0.0
S_PREVIOUS = _state.field(10)  # previous body rates (3), NED velocity (3), omega^2 (4)
S_RATE_BANK = _state.field(14)  # rate-loop biquads: s1 of 7 channels, then s2 of 7
S_FORCE_BANK = _state.field(14)  # thrust-loop biquads: s1, then s2
S_THRUST = _state.field()  # thrust demand [N]
S_TORQUE = _state.field(3)  # torque demand (roll, pitch, yaw) [N m]
S_RATE_COMMAND = _state.field(3)  # body-rate reference [rad/s]
S_ANGULAR_ACCELERATION = _state.field(3)  # filtered angular acceleration [rad/s^2]
S_SPECIFIC_FORCE = _state.field()  # measured specific force along -b3 [m/s^2]
S_THRUST_AXIS = _state.field(3)  # desired body z axis in NED
STATE_SIZE = _state.size

FILTER_CHANNELS = 7  # per bank: three derivatives, then the four rotors' mean omega^2

# --- measurement and reference vectors ---------------------------------------------------------
M_POSITION, M_VELOCITY, M_ROTATION, M_BODY_RATES, M_ROTOR_SPEEDS = 0, 3, 6, 15, 18
MEASUREMENT_SIZE = 22
# With accelerometer thrust feedback (`pack_indi(thrust_feedback="accelerometer")`) the measurement
# is longer: the accelerometer's specific force in body FRD [m/s^2] follows the rotor speeds.
M_SPECIFIC_FORCE = 22
MEASUREMENT_SIZE_WITH_ACCELEROMETER = 25
R_POSITION, R_VELOCITY, R_ACCELERATION, R_JERK, R_YAW, R_YAW_RATE = 0, 3, 6, 9, 12, 13
REFERENCE_SIZE = 14

STATUS_OK = 0
STATUS_NONFINITE_MEASUREMENT = 1
STATUS_NONFINITE_REFERENCE = 2
STATUS_BAD_LENGTH = 3

LEAST_SQUARES_ITERATIONS = 20  # the active-set iteration's cap, as in `CascadedINDI`


# --- packing (Python) --------------------------------------------------------------------------
def _filter_coefficients(filter_override, cutoff_hz: float, sample_rate_hz: float,
                         name: str) -> list[float]:
    """(b0, b1, b2, a1, a2): the override, checked, or the Butterworth design at `cutoff_hz`."""
    if filter_override is None:
        b, a = butterworth_lowpass(cutoff_hz, sample_rate_hz)
        # The same float conversions `CascadedINDI`'s filters make.
        return [float(b[0]), float(b[1]), float(b[2]), float(a[1]), float(a[2])]
    try:
        values = [float(v) for v in filter_override]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be five numbers (b0, b1, b2, a1, a2), got {filter_override!r}"
                         ) from None
    if len(values) != 5 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name} must be five finite numbers (b0, b1, b2, a1, a2), "
                         f"got {filter_override!r}")
    b0, b1, b2, a1, a2 = values
    # Poles inside the unit circle (the stability triangle of z^2 + a1 z + a2).
    if not (abs(a2) < 1.0 and abs(a1) < 1.0 + a2):
        raise ValueError(f"{name} must be a stable biquad (|a2| < 1, |a1| < 1 + a2), got {values!r}")
    # Unit DC gain: the first call settles the filter with output = input, and the INDI increment
    # compares filtered omega^2 with the filtered derivative on the same scale.
    dc_gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
    if not abs(dc_gain - 1.0) <= 1e-9:
        raise ValueError(f"{name} must have unit DC gain, got {dc_gain!r}")
    return values


def pack_indi(parameters: QuadrotorParameters, rotor_limits: RotorLimits,
              config: INDIConfig = INDIConfig(), control_dt: float = 1.0 / CONTROL_RATE_HZ, *,
              rate_filter=None, force_filter=None, thrust_feedback: str = "velocity") -> np.ndarray:
    """The controller's settings as the flat float64 `params` vector of `indi_step` (`P_*`).

    The derived quantities are computed with the same numpy expressions as `CascadedINDI`, so the
    two hold the same bits.  `rate_filter` / `force_filter`: optional (b0, b1, b2, a1, a2), a0 = 1,
    replacing the second-order Butterworth at `config.angular_acceleration_cutoff_hz` /
    `config.specific_force_cutoff_hz`; they must be stable and of unit DC gain.
    `thrust_feedback`: "velocity" (the velocity derivative, `config.specific_force_source`) or
    "accelerometer" (the measurement's specific force, `M_SPECIFIC_FORCE`: `indi.check_thrust_feedback`).
    """
    # Long on purpose: one flat layout written field by field in offset order, so the layout reads
    # as one list beside its named offsets.
    if not isinstance(parameters, QuadrotorParameters):
        raise ValueError("parameters must be a QuadrotorParameters")
    if not isinstance(rotor_limits, RotorLimits):
        raise ValueError("rotor_limits must be a RotorLimits")
    if not isinstance(config, INDIConfig):
        raise ValueError("config must be an INDIConfig")
    if not (math.isfinite(control_dt) and control_dt > 0):
        raise ValueError(f"control_dt must be a positive number of seconds, got {control_dt!r}")
    check_thrust_feedback(thrust_feedback, config)
    control_dt = float(control_dt)
    sample_rate = 1.0 / control_dt
    params = np.zeros(PARAMS_SIZE)

    torque_matrix = parameters.torque_effectiveness()
    effectiveness = np.vstack([np.full(4, parameters.thrust_coefficient), torque_matrix])
    inverse = np.linalg.inv(effectiveness)
    collective_per_newton = float(inverse[0, 0])
    yaw_per_newton_metre = float(abs(inverse[0, 3]))
    yaw_signs = [1.0 if v > 0 else -1.0 for v in inverse[:, 3]]
    if not (np.allclose(inverse[:, 0], collective_per_newton)
            and np.allclose(inverse[:, 3], yaw_per_newton_metre * np.array(yaw_signs))):
        raise ValueError("the nominal effectiveness must be the symmetric quad-X layout")
    yaw_plus = [i for i, sign in enumerate(yaw_signs) if sign > 0]
    yaw_minus = [i for i, sign in enumerate(yaw_signs) if sign < 0]
    if len(yaw_plus) != 2:
        raise ValueError("the nominal effectiveness must have two rotors of each yaw sense")
    u_min = rotor_limits.omega_min**2
    u_max = rotor_limits.omega_max**2
    authority = np.abs(effectiveness).sum(axis=1) * (u_max - u_min)
    weighted = effectiveness / authority[:, None]
    normal = weighted.T @ weighted

    params[P_INVERSE_DT] = 1.0 / control_dt
    params[P_MINUS_INVERSE_DT] = -1.0 / control_dt
    params[P_POSITION_GAIN] = config.position_gain
    params[P_VELOCITY_GAIN] = config.velocity_gain
    params[P_ATTITUDE_GAIN] = config.attitude_gain
    params[P_YAW_GAIN] = config.yaw_gain
    params[P_RATE_GAIN] = config.rate_gain
    params[P_YAW_RATE_GAIN] = config.yaw_rate_gain
    params[P_MIN_VERTICAL_SPECIFIC_FORCE] = config.min_vertical_specific_force
    params[P_TAN_MAX_TILT] = math.tan(math.radians(config.max_tilt_deg))
    params[P_RATE_FEEDFORWARD] = 1.0 if config.rate_feedforward else 0.0
    params[P_SPECIFIC_FORCE_SOURCE] = (SOURCE_ACCELEROMETER if thrust_feedback == "accelerometer"
                                       else SOURCE_VELOCITY if config.specific_force_source == "velocity"
                                       else SOURCE_ROTOR_MODEL)
    params[P_ALLOCATION] = (ALLOCATION_YAW_LAST if config.allocation == "yaw-last"
                            else ALLOCATION_LEAST_SQUARES)
    params[P_MASS] = parameters.mass
    params[P_GRAVITY] = parameters.gravity
    params[P_THRUST_COEFFICIENT] = parameters.thrust_coefficient
    params[P_INERTIA:P_INERTIA + 3] = [float(v) for v in parameters.inertia]
    params[P_TORQUE_MATRIX:P_TORQUE_MATRIX + 12] = torque_matrix.ravel()
    params[P_INVERSE:P_INVERSE + 16] = inverse.ravel()
    params[P_COLLECTIVE_PER_NEWTON] = collective_per_newton
    params[P_YAW_PER_NEWTON_METRE] = yaw_per_newton_metre
    params[P_YAW_SIGNS:P_YAW_SIGNS + 4] = yaw_signs
    params[P_YAW_PLUS:P_YAW_PLUS + 2] = yaw_plus
    params[P_YAW_MINUS:P_YAW_MINUS + 2] = yaw_minus
    params[P_U_MIN] = u_min
    params[P_U_MAX] = u_max
    params[P_LS_WEIGHTS:P_LS_WEIGHTS + 4] = 1.0 / authority
    params[P_LS_COLUMNS:P_LS_COLUMNS + 16] = effectiveness.T.ravel()
    params[P_LS_NORMAL:P_LS_NORMAL + 16] = normal.ravel()
    for k in range(1, 5):
        for free in itertools.combinations(range(4), k):
            block = np.linalg.inv(normal[np.ix_(free, free)])
            start = P_LS_FREE_INVERSES + 16 * sum(1 << i for i in free)
            for r in range(k):
                params[start + 4 * r:start + 4 * r + k] = block[r]
    params[P_RATE_FILTER:P_RATE_FILTER + 5] = _filter_coefficients(
        rate_filter, config.angular_acceleration_cutoff_hz, sample_rate, "rate_filter")
    params[P_FORCE_FILTER:P_FORCE_FILTER + 5] = _filter_coefficients(
        force_filter, config.specific_force_cutoff_hz, sample_rate, "force_filter")
    return params


def new_indi_state(params: np.ndarray) -> np.ndarray:
    """A fresh controller memory for `params`: the next `indi_step` settles its filters."""
    params = np.asarray(params)
    if params.shape != (PARAMS_SIZE,):
        raise ValueError(f"params must have shape ({PARAMS_SIZE},) (from pack_indi), got {params.shape}")
    state = np.zeros(STATE_SIZE)
    state[S_FIRST_CALL] = 1.0
    return state


# --- compiled pieces -----------------------------------------------------------------------------
@_intrinsic
def fused_multiply_add(typingctx, a, b, c):
    """a * b + c with one rounding (LLVM's llvm.fma.f64: the FMA instruction, or libm's fma),
    callable from compiled code only."""
    if not all(isinstance(v, _numba_types.Float) for v in (a, b, c)):
        return None
    signature = _numba_types.float64(_numba_types.float64, _numba_types.float64,
                                     _numba_types.float64)

    def codegen(context, builder, sig, args):  # (numba casts the arguments to float64 first)
        double = llvmlite.ir.DoubleType()
        function = builder.module.declare_intrinsic(
            "llvm.fma", [double], fnty=llvmlite.ir.FunctionType(double, [double, double, double]))
        return builder.call(function, args)

    return signature, codegen


_fused_multiply_add = fused_multiply_add  # the name mjcsd.flight.kernel imports


@numba.njit(cache=True)
def hypot(x, y):
    """sqrt(x^2 + y^2), without overflow and (nearly always) correctly rounded: Python's
    `math.hypot` to the bit in the tests (Borges 2019, module docstring).

    The root of fma(x, x, y^2), then one Newton-like step h - (h^2 - x^2 - y^2) / (2 h) with the
    residual formed exactly by fused multiply-adds; the arguments are first scaled by a power of
    two (exact) to put the larger in [0.5, 1).  inf if either is infinite, else NaN if either is.
    """
    x, y = abs(x), abs(y)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if x < y:
        x, y = y, x
    if y == 0.0:
        return x
    unscale = 1.0
    if x < 1e-300:  # so tiny that 1 / x would overflow: bring it up first (exactly)
        x, y, unscale = x * 2.0**600, y * 2.0**600, 2.0**-600
    scale = math.ldexp(1.0, -math.frexp(x)[1])
    x, y = x * scale, y * scale
    h = math.sqrt(fused_multiply_add(x, x, y * y))
    h_squared, x_squared = h * h, x * x
    residual = (fused_multiply_add(-y, y, h_squared - x_squared) + fused_multiply_add(h, h, -h_squared)
                - fused_multiply_add(x, x, -x_squared))  # h^2 - x^2 - y^2
    return (h - residual / (2.0 * h)) / scale * unscale


@numba.njit(cache=True)
def _py_min(a, b):
    """Python's min(a, b): `a` unless `b < a` (so NaN handling and ties are the same)."""
    return b if b < a else a


@numba.njit(cache=True)
def _py_max(a, b):
    """Python's max(a, b): `a` unless `b > a`."""
    return b if b > a else a


@numba.njit(cache=True)
def _min_of(values, n):
    """Python's min(values[:n])."""
    smallest = values[0]
    for i in range(1, n):
        smallest = _py_min(smallest, values[i])
    return smallest


@numba.njit(cache=True)
def _max_of(values, n):
    """Python's max(values[:n])."""
    largest = values[0]
    for i in range(1, n):
        largest = _py_max(largest, values[i])
    return largest


@numba.njit(cache=True)
def _biquad_settle(coefficients, bank, x):
    """Steady state of unit-DC-gain biquads at the constant inputs `x` (output = x).

    `coefficients` = (b0, b1, b2, a1, a2); `bank` holds s1 of each channel, then s2."""
    b1, b2, a1, a2 = coefficients[1], coefficients[2], coefficients[3], coefficients[4]
    n = x.size
    for i in range(n):
        bank[n + i] = (b2 - a2) * x[i]
        bank[i] = (b1 - a1) * x[i] + bank[n + i]


@numba.njit(cache=True)
def _biquad_step(coefficients, bank, x, y):
    """One sample of each channel through its biquad (transposed direct form II): y from x."""
    b0, b1, b2 = coefficients[0], coefficients[1], coefficients[2]
    a1, a2 = coefficients[3], coefficients[4]
    n = x.size
    for i in range(n):
        v = x[i]
        out = b0 * v + bank[i]
        bank[i] = b1 * v - a1 * out + bank[n + i]
        bank[n + i] = b2 * v - a2 * out
        y[i] = out


# Shepperd's method, written once: the Python reference `mjcsd.maths.rotations.quaternion_from_rotation`
# compiled (its cache entry is keyed on that file; the kernels that call it close over its digest).
_quaternion_of_rotation = numba.njit(cache=True)(rotations.quaternion_from_rotation)


def _build_tilt_prioritised_error(callee_digest):
    """`_tilt_prioritised_error`, a closure over `callee_digest` ("Caching")."""

    @numba.njit(cache=True)
    def _tilt_prioritised_error(rotation, desired):
        """`mjcsd.control.indi.tilt_prioritised_error` on row-major 3 x 3 arrays: (e_x, e_y, e_yaw).

        The relative rotation R^T R_d is formed as numpy's matmul forms it through OpenBLAS (a fused
        multiply-add chain over k; module docstring)."""
        callee_digest  # part of numba's cache key ("Caching")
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


@numba.njit(cache=True)
def allocate_yaw_last_kernel(params, demand, u):
    """`CascadedINDI.allocate_yaw_last` into `u` (4) [rad^2/s^2] for `demand` = (thrust [N],
    roll, pitch, yaw torque [N m]): roll and pitch first, then thrust, then yaw."""
    u_min, u_max = params[P_U_MIN], params[P_U_MAX]
    thrust, roll, pitch, yaw = demand[0], demand[1], demand[2], demand[3]
    inverse = params[P_INVERSE:P_INVERSE + 16]
    for i in range(4):
        u[i] = (inverse[4 * i] * thrust + inverse[4 * i + 1] * roll + inverse[4 * i + 2] * pitch
                + inverse[4 * i + 3] * yaw)
    if _min_of(u, 4) >= u_min and _max_of(u, 4) <= u_max:
        return
    span = u_max - u_min
    rp = np.empty(4)  # the roll/pitch part of each rotor
    for i in range(4):
        rp[i] = inverse[4 * i + 1] * roll + inverse[4 * i + 2] * pitch
    plus0, plus1 = int(params[P_YAW_PLUS]), int(params[P_YAW_PLUS + 1])
    minus0, minus1 = int(params[P_YAW_MINUS]), int(params[P_YAW_MINUS + 1])
    # rp_i + rp_j over the rotor pairs of opposite yaw sense, in the Python class' order.
    sums = np.array([rp[plus0] + rp[minus0], rp[plus0] + rp[minus1],
                     rp[plus1] + rp[minus0], rp[plus1] + rp[minus1]])
    needed = _py_max(_py_max(abs(rp[plus0] - rp[plus1]) / span, abs(rp[minus0] - rp[minus1]) / span),
                     (_max_of(sums, 4) - _min_of(sums, 4)) / (2.0 * span))
    if needed > 1.0:  # roll and pitch alone do not fit: scale both down together
        for i in range(4):
            rp[i] = rp[i] / needed
            sums[i] = sums[i] / needed
    collective = _py_min(_py_max(params[P_COLLECTIVE_PER_NEWTON] * thrust,
                                 u_min - 0.5 * _min_of(sums, 4)),
                         u_max - 0.5 * _max_of(sums, 4))
    yaw_low = _py_max(_py_max(u_min - rp[plus0] - collective, u_min - rp[plus1] - collective),
                      _py_max(rp[minus0] + collective - u_max, rp[minus1] + collective - u_max))
    yaw_high = _py_min(_py_min(u_max - rp[plus0] - collective, u_max - rp[plus1] - collective),
                       _py_min(rp[minus0] + collective - u_min, rp[minus1] + collective - u_min))
    yaw_part = _py_min(_py_max(params[P_YAW_PER_NEWTON_METRE] * yaw, yaw_low), yaw_high)
    for i in range(4):
        value = rp[i] + collective + params[P_YAW_SIGNS + i] * yaw_part
        u[i] = _py_min(_py_max(value, u_min), u_max)  # clip: round-off only


@numba.njit(cache=True)
def allocate_least_squares_kernel(params, demand, u):
    """`CascadedINDI.allocate_least_squares` into `u` (4) [rad^2/s^2]: the authority-weighted
    bounded least-squares fit of all four channels (active set, Stark and Parker 1995)."""
    # Long on purpose: one active-set iteration kept in one numba function (a split costs calls
    # inside the loop) that mirrors `CascadedINDI._allocate_least_squares` line for line.
    u_min, u_max = params[P_U_MIN], params[P_U_MAX]
    inverse = params[P_INVERSE:P_INVERSE + 16]
    normal = params[P_LS_NORMAL:P_LS_NORMAL + 16]
    x = u  # the iterate lives in the output
    for i in range(4):
        total = 0.0
        for k in range(4):
            total += inverse[4 * i + k] * demand[k]
        x[i] = total
    if _min_of(x, 4) >= u_min and _max_of(x, 4) <= u_max:
        return
    c = np.empty(4)  # A^T b of the weighted problem
    for i in range(4):
        total = 0.0
        for k in range(4):
            weight = params[P_LS_WEIGHTS + k]
            total += params[P_LS_COLUMNS + 4 * i + k] * weight * weight * demand[k]
        c[i] = total
    for i in range(4):
        x[i] = _py_min(_py_max(x[i], u_min), u_max)  # feasible start, every variable free
    bound = np.zeros(4, dtype=np.bool_)
    free = np.empty(4, dtype=np.int64)
    rhs = np.empty(4)
    target = np.empty(4)
    gradient = np.empty(4)
    for _ in range(LEAST_SQUARES_ITERATIONS):
        n_free, mask = 0, 0
        for i in range(4):
            if not bound[i]:
                free[n_free] = i
                n_free += 1
                mask += 1 << i
        if n_free > 0:
            # Unconstrained optimum over the free variables, the bound ones held.
            for r in range(n_free):
                i = free[r]
                held = 0.0
                for j in range(4):
                    if bound[j]:
                        held += normal[4 * i + j] * x[j]
                rhs[r] = c[i] - held
            block = P_LS_FREE_INVERSES + 16 * mask
            for r in range(n_free):
                total = 0.0
                for k in range(n_free):
                    total += params[block + 4 * r + k] * rhs[k]
                target[r] = total
            if _min_of(target, n_free) < u_min or _max_of(target, n_free) > u_max:
                # Step from x towards the target until the first variable meets a bound.
                fraction, hit, hit_value = 1.0, -1, 0.0
                for r in range(n_free):
                    i, goal = free[r], target[r]
                    if goal > u_max or goal < u_min:
                        edge = u_max if goal > u_max else u_min
                        limit = (edge - x[i]) / (goal - x[i])
                        if hit < 0 or limit < fraction:
                            fraction, hit, hit_value = limit, i, edge
                if hit < 0:  # only with NaN targets (the Python class raises there)
                    break
                for r in range(n_free):
                    i = free[r]
                    x[i] += fraction * (target[r] - x[i])
                x[hit] = hit_value
                bound[hit] = True
                continue
            for r in range(n_free):
                x[free[r]] = target[r]
        # KKT: a variable stays at its bound while the cost gradient presses it outwards;
        # release the one the gradient pulls inside most strongly.
        for i in range(4):
            total = 0.0
            for j in range(4):
                total += normal[4 * i + j] * x[j]
            gradient[i] = total - c[i]
        largest = abs(gradient[0])
        for i in range(1, 4):
            largest = _py_max(largest, abs(gradient[i]))
        tolerance = 1e-12 * (1.0 + largest)
        release, strongest = -1, -tolerance
        for i in range(4):
            if bound[i]:
                pressing = gradient[i] if x[i] <= u_min else -gradient[i]  # < 0: pulled inside
                if pressing < strongest:
                    release, strongest = i, pressing
        if release < 0:
            break
        bound[release] = False
    for i in range(4):
        x[i] = _py_min(_py_max(x[i], u_min), u_max)


def _build_indi_step(callee_digest):
    """`indi_step`, a closure over `callee_digest` ("Caching")."""

    @numba.njit(cache=True)
    def indi_step(params, state, measurement, reference, command):
        """One control step of the cascaded INDI (module docstring for the array layouts).

        Returns STATUS_OK and writes the rotor-speed commands [rad/s] into `command`; or, touching
        neither `state` nor `command`, STATUS_NONFINITE_MEASUREMENT / STATUS_NONFINITE_REFERENCE
        (NaN or inf, the measurement checked first) or STATUS_BAD_LENGTH.
        """
        callee_digest  # part of numba's cache key ("Caching")
        # Long on purpose: the whole cascade of `CascadedINDI.act` in one compiled function, in the same
        # order, so it can be checked against it to the bit; its stages are marked.
        accelerometer = params.size == PARAMS_SIZE and params[P_SPECIFIC_FORCE_SOURCE] == SOURCE_ACCELEROMETER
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
        gravity = params[P_GRAVITY]
        rotation = measurement[M_ROTATION:M_ROTATION + 9]
        p, q, r = measurement[M_BODY_RATES], measurement[M_BODY_RATES + 1], measurement[M_BODY_RATES + 2]
        vx, vy, vz = measurement[M_VELOCITY], measurement[M_VELOCITY + 1], measurement[M_VELOCITY + 2]

        # --- filtered feedback, synchronised: the same filter on each derivative and on omega^2.
        # Differences over one step are mean derivatives over it, paired with the mean omega^2.
        stacked = np.empty(10)  # body rates, NED velocity, omega^2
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
        rate_input = np.empty(FILTER_CHANNELS)
        force_input = np.empty(FILTER_CHANNELS)
        if state[S_FIRST_CALL] != 0.0:  # first call: start as if the craft had been steady
            previous[:] = stacked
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
        previous[:] = stacked
        rate_output = np.empty(FILTER_CHANNELS)  # alpha (3) [rad/s^2], then omega^2 (4)
        force_output = np.empty(FILTER_CHANNELS)  # NED acceleration (3) [m/s^2] (or FRD specific force), omega^2 (4)
        _biquad_step(rate_coefficients, rate_bank, rate_input, rate_output)
        _biquad_step(force_coefficients, force_bank, force_input, force_output)

        # --- position and velocity loops -> desired specific force (NED)
        kp, kv = params[P_POSITION_GAIN], params[P_VELOCITY_GAIN]
        px, py, pz = measurement[M_POSITION], measurement[M_POSITION + 1], measurement[M_POSITION + 2]
        fx = reference[R_ACCELERATION] + kv * (
            reference[R_VELOCITY] + kp * (reference[R_POSITION] - px) - vx)
        fy = reference[R_ACCELERATION + 1] + kv * (
            reference[R_VELOCITY + 1] + kp * (reference[R_POSITION + 1] - py) - vy)
        fz = _py_min(reference[R_ACCELERATION + 2] + kv * (
            reference[R_VELOCITY + 2] + kp * (reference[R_POSITION + 2] - pz) - vz) - gravity,
            -params[P_MIN_VERTICAL_SPECIFIC_FORCE])
        horizontal = hypot(fx, fy)
        horizontal_limit = -fz * params[P_TAN_MAX_TILT]
        if horizontal > horizontal_limit:  # tilt limit: give up horizontal acceleration first
            fx, fy = fx * horizontal_limit / horizontal, fy * horizontal_limit / horizontal
        force_norm = math.sqrt(fx * fx + fy * fy + fz * fz)

        # --- desired attitude: thrust axis plus reference heading
        zx, zy, zz = -fx / force_norm, -fy / force_norm, -fz / force_norm  # desired body z (NED)
        hc, hs = math.cos(reference[R_YAW]), math.sin(reference[R_YAW])
        yx, yy, yz = -zz * hs, zz * hc, zx * hs - zy * hc  # desired body y = z x heading
        y_norm = math.sqrt(yx * yx + yy * yy + yz * yz)
        yx, yy, yz = yx / y_norm, yy / y_norm, yz / y_norm
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx  # x = y x z
        desired = np.array([xx, yx, zx, xy, yy, zy, xz, yz, zz])  # row-major, columns x, y, z
        error_x, error_y, error_yaw = _tilt_prioritised_error(rotation, desired)
        rate_x = params[P_ATTITUDE_GAIN] * error_x
        rate_y = params[P_ATTITUDE_GAIN] * error_y
        rate_z = params[P_YAW_GAIN] * error_yaw + reference[R_YAW_RATE]
        if params[P_RATE_FEEDFORWARD] != 0.0:
            # d/dt(thrust axis) from the reference jerk: b3-dot = -(j - (j.b3) b3) / |f|, and
            # b3-dot = q b1 - p b2 in terms of body rates.
            jx, jy, jz = reference[R_JERK], reference[R_JERK + 1], reference[R_JERK + 2]
            along = jx * zx + jy * zy + jz * zz
            ax = -(jx - along * zx) / force_norm
            ay = -(jy - along * zy) / force_norm
            az = -(jz - along * zz) / force_norm
            rate_x -= ax * yx + ay * yy + az * yz
            rate_y += ax * xx + ay * xy + az * xz

        # --- rate loop (INDI): torque = M_c u_f + I_v (alpha_c - alpha_f)
        angular_acceleration_command = (params[P_RATE_GAIN] * (rate_x - p),
                                        params[P_RATE_GAIN] * (rate_y - q),
                                        params[P_YAW_RATE_GAIN] * (rate_z - r))
        demand = np.empty(4)  # thrust [N], roll, pitch, yaw torque [N m]
        for axis in range(3):
            model_torque = 0.0
            for rotor in range(4):
                model_torque += params[P_TORQUE_MATRIX + 4 * axis + rotor] * rate_output[3 + rotor]
            demand[1 + axis] = model_torque + params[P_INERTIA + axis] * (
                angular_acceleration_command[axis] - rate_output[axis])

        # --- thrust loop (INDI on specific force along -b3)
        bx, by, bz = rotation[2], rotation[5], rotation[8]  # body z axis in NED
        specific_force_desired = -(fx * bx + fy * by + fz * bz)
        filtered_u = 0.0
        for rotor in range(4):
            filtered_u += force_output[3 + rotor]
        thrust_model = params[P_THRUST_COEFFICIENT] * filtered_u / params[P_MASS]
        if params[P_SPECIFIC_FORCE_SOURCE] == SOURCE_VELOCITY:
            specific_force_measured = -(force_output[0] * bx + force_output[1] * by
                                        + (force_output[2] - gravity) * bz)
        elif accelerometer:  # Indiflight's dv[2]: the filtered accelerometer's body z (FRD: up is -z)
            specific_force_measured = -force_output[2]
        else:
            specific_force_measured = thrust_model
        demand[0] = params[P_MASS] * (thrust_model + specific_force_desired - specific_force_measured)

        if params[P_ALLOCATION] == ALLOCATION_YAW_LAST:
            allocate_yaw_last_kernel(params, demand, command)
        else:
            allocate_least_squares_kernel(params, demand, command)
        for rotor in range(4):
            command[rotor] = math.sqrt(command[rotor])  # u >= u_min >= 0: never negative

        state[S_THRUST] = demand[0]
        state[S_TORQUE:S_TORQUE + 3] = demand[1:4]
        state[S_RATE_COMMAND] = rate_x
        state[S_RATE_COMMAND + 1] = rate_y
        state[S_RATE_COMMAND + 2] = rate_z
        state[S_ANGULAR_ACCELERATION:S_ANGULAR_ACCELERATION + 3] = rate_output[0:3]
        state[S_SPECIFIC_FORCE] = specific_force_measured
        state[S_THRUST_AXIS] = zx
        state[S_THRUST_AXIS + 1] = zy
        state[S_THRUST_AXIS + 2] = zz
        return STATUS_OK

    return indi_step


indi_step = _build_indi_step(_CALLEE_DIGEST)


# --- the drop-in controller ----------------------------------------------------------------------
class CompiledINDI:
    """`CascadedINDI` on the compiled kernel: the same constructor, `reset`, `act`, `describe`,
    `control_dt`, `last` and allocations, and the same commands (module docstring).

    `rate_filter` / `force_filter` optionally replace the Butterworth filters (see `pack_indi`).
    The packed `params` and the controller memory `state` are public, for code that calls
    `indi_step` itself.
    """

    # The measurement's and the reference's vectors, in kernel order, named as `CascadedINDI`
    # names them in its errors.
    _INPUTS = (("measurement.position", (3,)), ("measurement.velocity", (3,)),
               ("measurement.rotation", (3, 3)), ("measurement.body_rates", (3,)),
               ("measurement.rotor_speeds", (4,)), ("reference.position", (3,)),
               ("reference.velocity", (3,)), ("reference.acceleration", (3,)), ("reference.jerk", (3,)))

    def __init__(self, parameters: QuadrotorParameters, rotor_limits: RotorLimits,
                 config: INDIConfig = INDIConfig(), control_dt: float = 1.0 / CONTROL_RATE_HZ, *,
                 rate_filter=None, force_filter=None, thrust_feedback: str = "velocity"):
        self.params = pack_indi(parameters, rotor_limits, config, control_dt,
                                rate_filter=rate_filter, force_filter=force_filter,
                                thrust_feedback=thrust_feedback)
        self.thrust_feedback = thrust_feedback
        self.parameters = parameters
        self.rotor_limits = rotor_limits
        self.config = config
        self.control_dt = float(control_dt)
        self._filter_overrides = {
            name: [float(v) for v in value] for name, value
            in (("rate_filter", rate_filter), ("force_filter", force_filter)) if value is not None}
        self._measurement = np.empty(MEASUREMENT_SIZE_WITH_ACCELEROMETER if thrust_feedback == "accelerometer"
                                     else MEASUREMENT_SIZE)
        self._reference = np.empty(REFERENCE_SIZE)
        self.reset()

    def reset(self) -> None:
        """Forget all history (filters, previous samples); the next call starts afresh."""
        self.state = new_indi_state(self.params)

    @property
    def last(self) -> dict:
        """Diagnostics of the latest call (as `CascadedINDI.last`); {} before the first."""
        state = self.state
        if state[S_FIRST_CALL] != 0.0:
            return {}
        values = state.tolist()
        return {"thrust": values[S_THRUST],
                "torque": tuple(values[S_TORQUE:S_TORQUE + 3]),
                "rate_command": tuple(values[S_RATE_COMMAND:S_RATE_COMMAND + 3]),
                "angular_acceleration": tuple(values[S_ANGULAR_ACCELERATION:S_ANGULAR_ACCELERATION + 3]),
                "specific_force": values[S_SPECIFIC_FORCE],
                "thrust_axis": tuple(values[S_THRUST_AXIS:S_THRUST_AXIS + 3])}

    _SHAPES = [shape for _, shape in _INPUTS]
    _DTYPES = (float,) * len(_INPUTS)

    def _pack_inputs(self, measurement, reference) -> None:
        """Copy the measurement and reference into the kernel's vectors; ValueError naming the
        first input of the wrong shape."""
        arrays = list(map(np.asarray, (
            measurement.position, measurement.velocity, measurement.rotation,
            measurement.body_rates, measurement.rotor_speeds, reference.position,
            reference.velocity, reference.acceleration, reference.jerk), self._DTYPES))
        if [array.shape for array in arrays] != self._SHAPES:
            for (name, shape), array in zip(self._INPUTS, arrays):
                if array.shape != shape:
                    raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
        position, velocity, rotation, rates, omega, *reference_vectors = arrays
        # In the M_* and R_* order (one C call each, cheaper than a slice assignment per input).
        if self.thrust_feedback == "accelerometer":
            specific_force = accelerometer_specific_force(measurement)
            np.concatenate((position, velocity, rotation.ravel(), rates, omega, specific_force),
                           out=self._measurement)
        else:
            np.concatenate((position, velocity, rotation.ravel(), rates, omega), out=self._measurement)
        np.concatenate(reference_vectors, out=self._reference[:R_YAW])
        self._reference[R_YAW] = reference.yaw
        self._reference[R_YAW_RATE] = reference.yaw_rate

    def act(self, measurement, reference, t: float) -> np.ndarray:
        """Rotor-speed commands [rad/s], shape (4,), for one control step (`CascadedINDI.act`).

        Raises ValueError for wrongly shaped input or a reference holding NaN or inf, and
        `NonFiniteMeasurement` (a ValueError) if the measurement holds NaN or inf.
        """
        self._pack_inputs(measurement, reference)
        command = np.empty(4)
        status = indi_step(self.params, self.state, self._measurement, self._reference, command)
        if status != STATUS_OK:
            if status == STATUS_NONFINITE_MEASUREMENT:
                raise NonFiniteMeasurement(f"measurement at t={measurement.time!r} holds NaN or inf")
            if status == STATUS_NONFINITE_REFERENCE:
                raise ValueError("reference holds NaN or inf")
            raise ValueError(f"indi_step returned status {status}")  # pragma: no cover
        return command

    def _demand(self, thrust, torque) -> np.ndarray:
        torque = np.asarray(torque, dtype=float)
        if torque.shape != (3,):
            raise ValueError(f"torque must have shape (3,), got {torque.shape}")
        return np.array([float(thrust), torque[0], torque[1], torque[2]])

    def allocate_yaw_last(self, thrust: float, torque) -> np.ndarray:
        """u = omega^2 [rad^2/s^2] (4,) for thrust [N] and torque (roll, pitch, yaw) [N m]:
        `CascadedINDI.allocate_yaw_last`."""
        u = np.empty(4)
        allocate_yaw_last_kernel(self.params, self._demand(thrust, torque), u)
        return u

    def allocate_least_squares(self, thrust: float, torque) -> np.ndarray:
        """u = omega^2 [rad^2/s^2] (4,), bounded least squares: `CascadedINDI.allocate_least_squares`."""
        u = np.empty(4)
        allocate_least_squares_kernel(self.params, self._demand(thrust, torque), u)
        return u

    def describe(self) -> dict:
        """The controller's settings (for run metadata): `CascadedINDI.describe`'s, plus the
        implementation and any filter overrides."""
        return {"controller": "cascaded-indi", "implementation": "compiled",
                "control_dt": self.control_dt,
                "rotor_limits": dataclasses.asdict(self.rotor_limits),
                "nominal_parameters": self.parameters.describe(),
                **dataclasses.asdict(self.config), **self._filter_overrides,
                **({} if self.thrust_feedback == "velocity" else {"thrust_feedback": self.thrust_feedback})}
