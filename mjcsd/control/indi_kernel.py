"""The cascaded INDI controller as one compiled kernel on flat float64 arrays.

`indi_step` is `mjcsd.control.indi.CascadedINDI.act` written as plain loops and compiled with
numba (`cache=True`, so a second process loads it instead of compiling again), for flight loops
that run the controller from compiled code.  The controller, its loops and the reasons for its
defaults are described in `mjcsd.control.indi`, which stays the readable reference this kernel
is tested against (tests/test_indi_kernel.py): same measurements and references in, same rotor
commands out, over sequences of calls whose filters carry state.

Three pieces, each in its own module and re-exported here:

- `pack_indi(parameters, rotor_limits, config, control_dt)` turns the controller's settings and
  everything derived from them once (the effectiveness inverse, the least-squares normal matrix
  and its inverses on every set of free rotors, the two filters' coefficients) into one float64
  vector, laid out by the `P_*` offsets (`mjcsd.control.indi_packing`, with the other layouts).
- `new_indi_state(params)` is a fresh controller memory (`S_*` offsets): the previous sample,
  the two 7-channel biquad banks, a first-call flag (the next call settles both banks at its
  measurement, as `CascadedINDI.act` does after `reset`), and the latest call's diagnostics.
- `indi_step(params, state, measurement, reference, command)` (`mjcsd.control.indi_cascade`, which
  calls the allocations of `mjcsd.control.indi_allocation` and the numerics of
  `mjcsd.control.indi_numerics`) runs one control step:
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
  random tilt-limited calls differ by up to 4e-15.  The kernel uses its own `hypot` instead
  (`mjcsd.control.indi_numerics`): sqrt(x^2 + y^2) with Borges' fused-multiply-add correction
  (C. F. Borges, "An improved algorithm for hypot(a, b)", arXiv:1904.09481, 2019, the "fused"
  variant), correctly rounded in all but rare cases by Borges' analysis, and equal to Python's on
  all of those 6 million pairs and the tests' special values.

Everything else (sqrt, sin, cos, the divisions) is correctly rounded or the same C library call
on both sides, and numba does not contract multiply-adds without fastmath (not used).  Measured
on the development machine: bit-equal to the Python class on every random call and closed-loop
flight of the tests (the tests' tolerance is 1e-12 relative).  From Python 3.12 on `sum()` of
floats is compensated, so the Python class itself rounds its four-term sums differently there.

Caching.  Every kernel is `numba.njit(cache=True)`: the first process compiles (a few seconds)
and writes the machine code beside its file (or to numba's user cache directory), and later
processes load it (a fraction of a second).  numba keys a cached function on its own file (its
stamp), its own bytecode and the values it closes over, not on the functions it calls: a cached
kernel that calls another file's kernel (or compiles in another file's constants, such as the
`P_*` offsets) keeps its old copy of them when that file changes, and so does any caller compiled
anew that links it in.  Each kernel that calls into another file is therefore a closure over the
digest of those files (`mjcsd.maths._jit.source_digest`): the allocations over
`indi_packing` and `indi_numerics`, `_tilt_prioritised_error` and `indi_step` over those, over
`indi_allocation` and over `mjcsd.maths.rotations`, whose `quaternion_from_rotation` is compiled as
`_quaternion_of_rotation` (Shepperd's method, written once); `indi_numerics` calls only its own
kernels.  For callers in other modules `KERNEL_MODULES` lists every file whose code `indi_step`
compiles in, and `KERNEL_SOURCE_DIGEST` is their digest: a caller built as a closure that
references it is recompiled whenever any of them changes::

    def _build_loop(kernel_digest):
        @numba.njit(cache=True)
        def loop(...):
            kernel_digest  # part of numba's cache key
            ... indi_step(...) ...
        return loop
    loop = _build_loop(indi_kernel.KERNEL_SOURCE_DIGEST)

Without numba installed this module raises ImportError saying so; `mjcsd.control.indi` (the
Python reference) and `mjcsd.control.indi_packing` do not need it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

try:
    import numba  # noqa: F401
except ImportError as error:  # pragma: no cover - numba is a dependency of the package
    raise ImportError(
        "mjcsd.control.indi_kernel needs numba (pip install numba); the reference controller "
        "mjcsd.control.indi.CascadedINDI works without it") from error

from mjcsd.control import indi_allocation, indi_cascade, indi_numerics, indi_packing
from mjcsd.control.indi import INDIConfig, NonFiniteMeasurement, accelerometer_specific_force
from mjcsd.control.indi_allocation import allocate_least_squares_kernel, allocate_yaw_last_kernel
from mjcsd.control.indi_cascade import _quaternion_of_rotation, _tilt_prioritised_error, indi_step  # noqa: F401
from mjcsd.control.indi_numerics import fused_multiply_add, hypot  # noqa: F401
from mjcsd.control.indi_packing import (ALLOCATION_LEAST_SQUARES, ALLOCATION_YAW_LAST, FILTER_CHANNELS,
                                        LEAST_SQUARES_ITERATIONS, MEASUREMENT_SIZE,
                                        MEASUREMENT_SIZE_WITH_ACCELEROMETER, M_BODY_RATES, M_POSITION, M_ROTATION,
                                        M_ROTOR_SPEEDS, M_SPECIFIC_FORCE, M_VELOCITY, PARAMS_SIZE, P_ALLOCATION,
                                        P_ATTITUDE_GAIN, P_COLLECTIVE_PER_NEWTON, P_FORCE_FILTER, P_GRAVITY,
                                        P_INERTIA, P_INVERSE, P_INVERSE_DT, P_LS_COLUMNS, P_LS_FREE_INVERSES,
                                        P_LS_NORMAL, P_LS_WEIGHTS, P_MASS, P_MINUS_INVERSE_DT,
                                        P_MIN_VERTICAL_SPECIFIC_FORCE, P_POSITION_GAIN, P_RATE_FEEDFORWARD,
                                        P_RATE_FILTER, P_RATE_GAIN, P_SPECIFIC_FORCE_SOURCE, P_TAN_MAX_TILT,
                                        P_THRUST_COEFFICIENT, P_TORQUE_MATRIX, P_U_MAX, P_U_MIN, P_VELOCITY_GAIN,
                                        P_YAW_GAIN, P_YAW_MINUS, P_YAW_PER_NEWTON_METRE, P_YAW_PLUS, P_YAW_RATE_GAIN,
                                        P_YAW_SIGNS, REFERENCE_SIZE, R_ACCELERATION, R_JERK, R_POSITION, R_VELOCITY,
                                        R_YAW, R_YAW_RATE, SOURCE_ACCELEROMETER, SOURCE_ROTOR_MODEL, SOURCE_VELOCITY,
                                        STATE_SIZE, STATUS_BAD_LENGTH, STATUS_NONFINITE_MEASUREMENT,
                                        STATUS_NONFINITE_REFERENCE, STATUS_OK, S_ANGULAR_ACCELERATION, S_FIRST_CALL,
                                        S_FORCE_BANK, S_PREVIOUS, S_RATE_BANK, S_RATE_COMMAND, S_SPECIFIC_FORCE,
                                        S_THRUST, S_THRUST_AXIS, S_TORQUE, new_indi_state, pack_indi)  # noqa: F401
from mjcsd.maths import rotations
from mjcsd.maths._jit import source_digest
from mjcsd.parameters.quadrotor import CONTROL_RATE_HZ, QuadrotorParameters, RotorLimits

# The files whose kernels and constants `indi_step` compiles in, and their digest ("Caching").
KERNEL_MODULES = (indi_packing, indi_numerics, indi_allocation, indi_cascade, rotations)
KERNEL_SOURCE_DIGEST = source_digest(*KERNEL_MODULES)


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
