"""`CompiledQuadrotorPlant`: the package's `QuadrotorPlant` whose control step is one compiled call.

The same plant (its MuJoCo model and `MjData`, its reset, its fault schedule, its measurement
chain and every public attribute), with `step` done by `mjcsd.envs.kernels`-style numba code
that calls the compiled flight loop's plant kernels (`mjcsd.flight.kernel`: clipping, the fault's
gears, the rotor response, `mj_step`, the closed-form rotor speeds and angles, the numerics
check) and then the plant's measurement chain, the same operations in the same order as
`QuadrotorPlant.step` and `QuadrotorPlant._measure` (tests/test_envs_kernels.py steps the two
side by side and compares every log row and measurement to the bit).  For plants without
vibration and without physics-rate sensing stages (`eligible`): the envs' plants unless a blade
is cut, which keep the Python plant.

Differences that change no number: the step's standard normals are drawn from the plant's
generator in blocks of `NOISE_BLOCK` steps (a Generator's normals do not depend on how they are
batched, so the measurements are the same; the generator itself ends up further along), and the
`QuadrotorMeasurement` of a step (`observe()`) and the true-state tuple of `log_row` are built
when first asked for, from the kernel's numbers.  A step whose numerics fail measures in Python
(`QuadrotorPlant`'s own stages, on the same normals), so even a diverged plant reports what the
Python one would.

Caching: the kernels that call another file's kernels (`_chain`, `plant_step`, `fused_step`,
`fused_indi_step`) are closures over `CALLEE_DIGEST`, the digest of those files, so that numba's
cache, keyed on this file alone, does not keep a stale copy when `mjcsd.flight.kernel` changes.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from mjcsd.control import indi_kernel
from mjcsd.envs import kernels
from mjcsd.flight import kernel as fk
from mjcsd.flight import paper_sensing
from mjcsd.flight import plant_step as plant_step_kernels
from mjcsd.envs.kernels import indicator_push
from mjcsd.flight._mujoco import mj_step
from mjcsd.flight.paper_sensing import esc_reported_speeds, rotation_from_euler
from mjcsd.maths import dshot
from mjcsd.maths._jit import NUMBA_AVAILABLE, numba
from mjcsd.maths.rotations import euler_from_quaternion, flipped_quaternion, rotation_entries
from mjcsd.parameters.quadrotor import QuadrotorMeasurement
from mjcsd.systems import quadrotor_faults
from mjcsd.systems.quadrotor import QuadrotorPlant, _rotor_gear
from mjcsd.systems.quadrotor_sensing import EscTelemetryStage, WhiteNoiseStage

NOISE_BLOCK = 256  # control steps of standard normals drawn at once

# the int state `flags`
P_FAULT = 0
P_OK = 1
P_ESC = 2
P_QUANTISE = 3
P_SUBSTEPS = 4
P_SIZE = 5
# the float settings: the flight kernel's S_* (N_SETTINGS), then
X_LAMBDAS = fk.N_SETTINGS  # lambda per rotor in force over the present period (4)
X_SIZE = X_LAMBDAS + 4
# the output `out`: the reading after the chain (16), the rotation of the measured angles (9), the
# true state (12), scratch (8)
O_ROTATION = 16
O_TRUE = 25
O_SCRATCH = 37
O_SIZE = 45


# The digest of the modules whose kernels this file's kernels call: numba keys a cached kernel on
# its own file only, so each kernel that calls another file's is a closure over this digest, and a
# change there recompiles it (`mjcsd.flight.kernel`, "Caching").
CALLEE_DIGEST = fk.source_digest(fk, plant_step_kernels, quadrotor_faults, paper_sensing, dshot, kernels,
                                 *indi_kernel.KERNEL_MODULES)


def _kernel(function):
    if not NUMBA_AVAILABLE:
        return function
    return numba.njit(cache=True, _nrt=False)(function)


def _build__chain(callee_digest):
    """`_chain`, a closure over `callee_digest` (the module docstring, "Caching")."""

    def _chain(qpos, qvel, omega, settings, flags, noise, out):
        """`QuadrotorPlant._measure` with the paper's white noise and (flags[P_ESC]) the ESC telemetry."""
        callee_digest  # part of numba's cache key (`CALLEE_DIGEST`)
        fk.true_state_of(qpos, qvel, out[O_SCRATCH:O_SIZE], out[O_TRUE:O_SCRATCH])
        for i in range(12):
            out[i] = out[O_TRUE + i]
        for i in range(4):
            out[12 + i] = omega[i]
        sp = settings[fk.S_SIGMA_POSITION]
        sv = settings[fk.S_SIGMA_VELOCITY]
        sa = settings[fk.S_SIGMA_ATTITUDE]
        sr = settings[fk.S_SIGMA_RATE]
        for i in range(3):  # WhiteNoiseStage.apply
            out[i] = out[i] + sp * noise[i]
            out[3 + i] = out[3 + i] + sv * noise[3 + i]
            out[9 + i] = out[9 + i] + sr * noise[9 + i]
        out[6] = out[6] + sa * noise[6]
        out[7] = out[7] + sa * noise[7]
        out[8] = (out[8] + sa * noise[8] + math.pi) % (2.0 * math.pi) - math.pi
        if flags[P_ESC] != 0:  # EscTelemetryStage.apply
            esc_reported_speeds(omega, noise[12:16], settings[fk.S_ESC_SCALE], settings[fk.S_ESC_JITTER],
                                flags[P_QUANTISE] != 0, out[12:16])
        rotation_from_euler(out[6], out[7], out[8], out, O_ROTATION)

    return _kernel(_chain)


_chain = _build__chain(CALLEE_DIGEST)


def _build_plant_step(callee_digest):
    """`plant_step`, a closure over `callee_digest` (the module docstring, "Caching")."""

    def plant_step(model, data, qpos, qvel, act, ctrl, warnings, gear, raw, settings, flags, ids, state, gears, noise,
                   clock, out):
        """`QuadrotorPlant.step(raw)` at the plant's time `clock` (`state` rows: rotor speeds, angles,
        commands, offsets, spin signs; `gears`: the fault's gears, the gears in force); the
        measurement with the `noise` row into `out` unless the numerics fail.  Returns whether they
        hold (`numerics_ok`)."""
        callee_digest  # part of numba's cache key (`CALLEE_DIGEST`)
        omega = state[0]
        angles = state[1]
        command = state[2]
        offset = state[3]
        was_active = flags[P_FAULT] != 0
        active = fk.start_plant_step(raw, settings, fk.FILTER, clock, was_active, omega, command, offset, ctrl, act,
                                     gear, ids[:, 0:3], ids[:, 3:5], gears[0], gears[1])
        if active and (not was_active or settings[fk.S_FAULT_RAMP] > 0.0):  # the plant's _set_gears
            for i in range(4):
                settings[X_LAMBDAS + i] = fk.ramped_effectiveness(settings[fk.S_EFFECTIVENESS + i],
                                                                  settings[fk.S_FAULT_START], settings[fk.S_FAULT_RAMP],
                                                                  clock)
        flags[P_FAULT] = 1 if active else 0
        for _ in range(flags[P_SUBSTEPS]):
            mj_step(model, data)
        fk.end_plant_step(settings, command, offset, state[4], omega, angles)
        ok = fk._plant_ok(qpos, qvel, act, omega, warnings)
        flags[P_OK] = 1 if ok else 0
        if ok:
            _chain(qpos, qvel, omega, settings, flags, noise, out)
        return ok

    return _kernel(plant_step)


plant_step = _build_plant_step(CALLEE_DIGEST)


def eligible(plant: QuadrotorPlant) -> bool:
    """Whether a plant's step can be the compiled one: numba and MuJoCo's `mj_step` bound, no
    vibration, no physics-rate stage, rotor limits, the white-noise stage first and at most the ESC
    telemetry after it, the filter actuators of the rotor response."""
    if not NUMBA_AVAILABLE or mj_step is None or plant.vibration is not None or plant._substep_stages:
        return False
    stages = plant.measurement
    if plant.rotor_limits is None or not stages or type(stages[0]) is not WhiteNoiseStage:
        return False
    return len(stages) == 1 or (len(stages) == 2 and type(stages[1]) is EscTelemetryStage)


class CompiledQuadrotorPlant(QuadrotorPlant):
    """`QuadrotorPlant` with its step compiled (module docstring); built with the same arguments."""

    def __init__(self, *args, **kwargs) -> None:
        self._compiled = False
        super().__init__(*args, **kwargs)
        if not eligible(self):
            raise ValueError("this plant's options need the Python plant (vibration, a physics-rate stage, "
                             "no rotor limits or another measurement chain)")
        model, data = self.model, self.data
        ids = np.full((4, 5), -1, dtype=np.int64)
        ids[:, 0], ids[:, 1], ids[:, 2] = self._thrust_ids, self._cross_ids, self._square_ids
        ids[:, 3:5] = model.actuator_actadr[ids[:, 1:3]]
        self._ids = ids
        self._arrays = (model._address, data._address, data.qpos, data.qvel, data.act, data.ctrl,
                        data.warning.number, model.actuator_gear)
        settings = np.zeros(X_SIZE)
        settings[fk.S_CONTROL_DT] = self.control_dt
        settings[fk.S_TAU] = self.parameters.motor_tau
        settings[fk.S_DECAY] = self._decay
        settings[fk.S_ONE_MINUS_DECAY] = self._one_minus_decay
        settings[fk.S_THRUST_COEFFICIENT] = self.parameters.thrust_coefficient
        sensing = self.measurement[0].sensing
        settings[fk.S_SIGMA_POSITION] = sensing.sigma_position
        settings[fk.S_SIGMA_VELOCITY] = sensing.sigma_velocity
        settings[fk.S_SIGMA_ATTITUDE] = sensing.sigma_attitude
        settings[fk.S_SIGMA_RATE] = sensing.sigma_rate
        self._settings = settings
        self._flags = np.zeros(P_SIZE, dtype=np.int64)
        self._flags[P_SUBSTEPS] = self.substeps
        self._state = np.zeros((5, 4))
        self._gears = np.zeros((2, 4, 6))
        self._out = np.zeros(O_SIZE)
        self._compiled = True
        self.reset(self._rng)

    # ----------------------------------------------------------------- the state the kernel keeps

    @property
    def _fault_active(self):
        value = self.__dict__.get("_fault_active_python")
        if not self._compiled or value is None:  # (None: a reset under way)
            return value
        return bool(self._flags[P_FAULT])

    @_fault_active.setter
    def _fault_active(self, value) -> None:
        self.__dict__["_fault_active_python"] = value
        if self._compiled and value is not None:
            self._flags[P_FAULT] = 1 if value else 0

    @property
    def _lambdas_now(self) -> tuple:
        if not self._compiled:
            return self.__dict__["_lambdas_python"]
        return tuple(self._settings[X_LAMBDAS:X_LAMBDAS + 4].tolist())

    @_lambdas_now.setter
    def _lambdas_now(self, value) -> None:
        self.__dict__["_lambdas_python"] = tuple(value)
        if self._compiled:
            self._settings[X_LAMBDAS:X_LAMBDAS + 4] = [float(v) for v in value]

    @property
    def _measurement(self) -> QuadrotorMeasurement:
        measurement = self.__dict__.get("_measurement_python")
        if measurement is None:  # after a compiled step: built from the kernel's numbers
            values = self._out[0:O_TRUE].copy()
            measurement = QuadrotorMeasurement(
                time=self.time, position=values[0:3], velocity=values[3:6], euler=values[6:9],
                body_rates=values[9:12], rotor_speeds=values[12:16], rotation=values[16:25].reshape(3, 3))
            self.__dict__["_measurement_python"] = measurement
        return measurement

    @_measurement.setter
    def _measurement(self, value) -> None:
        self.__dict__["_measurement_python"] = value

    @property
    def _true_state(self) -> tuple:
        state = self.__dict__.get("_true_state_python")
        if state is None:
            state = tuple(self._out[O_TRUE:O_SCRATCH].tolist())
            self.__dict__["_true_state_python"] = state
        return state

    @_true_state.setter
    def _true_state(self, value) -> None:
        self.__dict__["_true_state_python"] = value

    # ----------------------------------------------------------------- episode interface

    def reset(self, rng: np.random.Generator, *, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> None:
        super().reset(rng, position=position, yaw=yaw)  # (the Python reset and first measurement)
        if not self._compiled:
            return
        settings = self._settings
        settings[fk.S_OMEGA_MIN] = self.rotor_limits.omega_min
        settings[fk.S_OMEGA_MAX] = self.rotor_limits.omega_max
        settings[fk.S_FAULT_START] = self.fault_start_s
        settings[fk.S_FAULT_RAMP] = self.fault_ramp_s
        lambdas = [float(value) for value in self.loss_of_effectiveness]
        settings[fk.S_EFFECTIVENESS:fk.S_EFFECTIVENESS + 4] = lambdas
        telemetry = self.rotor_speed_noise
        self._flags[P_ESC] = 0 if telemetry is None else 1
        if telemetry is not None:
            settings[fk.S_ESC_SCALE] = 2.0 * math.pi * 1e6 / telemetry.pole_pairs
            settings[fk.S_ESC_JITTER] = telemetry.period_jitter_us
            self._flags[P_QUANTISE] = 1 if telemetry.quantise else 0
        self._gears[0] = [_rotor_gear(self.parameters, i, lambdas[i]) for i in range(4)]
        self._gears[1] = self._gears[0]  # (the gears in force on a ramp: `ramp_gears` writes them)
        self._settings[X_LAMBDAS:X_LAMBDAS + 4] = self.__dict__["_lambdas_python"]
        self._flags[P_FAULT] = 1 if self.__dict__["_fault_active_python"] else 0
        state = self._state
        state[0], state[1], state[2], state[4] = self._rotor_speeds, self._rotor_angles, self._command, self._spin
        state[3] = 0.0
        # the kernel's arrays are the plant's from now on (it writes them in place)
        self._rotor_speeds, self._rotor_angles, self._command = state[0], state[1], state[2]
        self._noise_block = None
        self._noise_row = NOISE_BLOCK
        self._ok = super().numerics_ok()

    def step(self, rotor_speed_command: np.ndarray) -> None:
        """`QuadrotorPlant.step`, compiled (module docstring)."""
        raw = rotor_speed_command
        if type(raw) is not np.ndarray or raw.dtype != np.float64 or raw.shape != (4,):
            raw = np.array(rotor_speed_command, dtype=float).reshape(4)
        noise = self._next_noise()
        model, data, qpos, qvel, act, ctrl, warnings, gear = self._arrays
        clock = self.time
        ok = plant_step(model, data, qpos, qvel, act, ctrl, warnings, gear, raw, self._settings, self._flags,
                        self._ids, self._state, self._gears, noise, clock, self._out)
        self._stepped(clock, noise, ok)

    def _next_noise(self) -> np.ndarray:
        """The coming step's standard normals (a row of the block drawn from the plant's generator)."""
        row = self._noise_row
        if row >= NOISE_BLOCK:
            self._noise_block = self._rng.standard_normal((NOISE_BLOCK, self._noise_size))
            row = 0
        self._noise_row = row + 1
        return self._noise_block[row]

    def _stepped(self, clock: float, noise: np.ndarray, ok: bool) -> None:
        """After the kernel's step from time `clock`: the clock, the numerics, the measurement."""
        self.time = clock + self.control_dt
        self._ok = ok
        d = self.__dict__
        d["_measurement_python"] = None
        d["_true_state_python"] = None
        if not ok:
            self._measure_python(noise.tolist())

    def _measure_python(self, noise: list) -> None:
        """`QuadrotorPlant._measure` with this step's normals (a diverged step: NaN or inf state)."""
        qpos = self._qpos.tolist()
        qvel = self._qvel.tolist()
        north, west, up = qpos[0:3]
        vn, vw, vu = qvel[0:3]
        roll, pitch, yaw = euler_from_quaternion(*flipped_quaternion(*qpos[3:7]))
        reading = [north, -west, -up, vn, -vw, -vu, roll, pitch, yaw, qvel[3], -qvel[4], -qvel[5],
                   *self._rotor_speeds.tolist()]
        self._true_state = tuple(reading[0:12])
        start = 0
        for stage in self._stages:
            stage.apply(reading, noise[start:start + stage.noise_size])
            start += stage.noise_size
        values = np.array([*reading, *rotation_entries(reading[6], reading[7], reading[8])])
        self._measurement = QuadrotorMeasurement(
            time=self.time, position=values[0:3], velocity=values[3:6], euler=values[6:9],
            body_rates=values[9:12], rotor_speeds=values[12:16], rotation=values[16:25].reshape(3, 3))

    def monitored(self) -> np.ndarray:
        if self.__dict__.get("_measurement_python") is None:
            return self._out[12:16].copy()
        return self._measurement.rotor_speeds.copy()

    def numerics_ok(self) -> bool:
        return bool(self._ok)


@_kernel
def observation_into(measured, reference_position, reference_velocity, low, scale, shown, out):
    """`QuadrotorSimulation.observation` (not privileged) of the plant's measurement `measured`
    (the kernel's `out`: position, velocity, Euler angles, rates, rotor speeds) into the float32
    `out`: the seen position and velocity minus the reference's, the angles, the rates, the rotor
    speeds scaled to [-1, 1] and the AC1 row as ``info`` shows it (`shown[0]`, 0.0 in warm-up);
    the same double operations, each value rounded to float32 once.  Returns whether the doubles'
    sum, in that order, is finite (else the caller maps the non-finite values)."""
    total = 0.0
    for i in range(3):
        v = measured[i] - reference_position[i]
        out[i] = v
        total += v
    for i in range(3):
        v = measured[3 + i] - reference_velocity[i]
        out[3 + i] = v
        total += v
    for i in range(6):
        v = measured[6 + i]
        out[6 + i] = v
        total += v
    for i in range(4):
        v = (measured[12 + i] - low) * scale - 1.0
        out[12 + i] = v
        total += v
    for i in range(4):
        v = shown[0, i]
        out[16 + i] = v
        total += v
    return math.isfinite(total)


# `fused_step`'s results: diverged, the alarm raised at this step, the observation's doubles finite
R_DIVERGED = 1
R_ALARM = 2
R_NONFINITE = 4


def _build_fused_step(callee_digest):
    """`fused_step`, a closure over `callee_digest` (the module docstring, "Caching")."""

    def fused_step(map_action, command, limits, model, data, qpos, qvel, act, ctrl, warnings, gear, settings, flags, ids,
                   state, gears, noise, clock, out, reference_position, reference_velocity, iv, fv, shown, valid,
                   difference, observation):
        """One control period of a compiled plant without sensor faults, `advance_plant`'s steps in
        one call: with `map_action`, `command` holds the clipped "motors" action and becomes the
        rotor-speed command ``low + (action + 1) (0.5 (high - low))`` (`limits`: low, high, scale of
        the observation); `plant_step`; unless it diverged, the indicator's push of the measured rotor
        speeds (`mjcsd.envs.kernels.indicator_push`), the true position minus the reference at the new
        time into `difference` (the caller takes its norm, numpy's dot as `_error`) and the
        observation (`observation_into`).  Returns the R_* bits."""
        callee_digest  # part of numba's cache key (`CALLEE_DIGEST`)
        low = limits[0]
        if map_action:
            half_range = 0.5 * (limits[1] - low)
            for i in range(4):
                command[i] = low + (command[i] + 1.0) * half_range
        if not plant_step(model, data, qpos, qvel, act, ctrl, warnings, gear, command, settings, flags, ids, state,
                          gears, noise, clock, out):
            return R_DIVERGED
        result = 0
        if indicator_push(out[12:16], iv, fv, shown, valid):
            result |= R_ALARM
        for i in range(3):
            difference[i] = out[O_TRUE + i] - reference_position[i]
        if not observation_into(out, reference_position, reference_velocity, low, limits[2], shown, observation):
            result |= R_NONFINITE
        return result

    return _kernel(fused_step)


fused_step = _build_fused_step(CALLEE_DIGEST)


# ---------------------------------------------------------------------------------------------
# "position" mode: the compiled INDI cascade in the same call

# `fused_indi_step`'s further results: the controller refused its input (nothing was changed), the
# controller's command holds NaN or inf (its memory has moved on, the plant has not)
R_CONTROLLER = 8
R_COMMAND = 16
# the work array of `fused_indi_step`: the INDI's measurement (`indi_kernel.M_*`), its reference
W_REFERENCE = indi_kernel.MEASUREMENT_SIZE
W_SIZE = W_REFERENCE + indi_kernel.REFERENCE_SIZE


def pack_measurement(measurement, work: np.ndarray) -> None:
    """A `QuadrotorMeasurement` into `work[0:W_REFERENCE]` in `indi_kernel`'s M_* order, as
    `CompiledINDI` packs it (position, velocity, rotation row-major, body rates, rotor speeds)."""
    np.concatenate((measurement.position, measurement.velocity, np.asarray(measurement.rotation).ravel(),
                    measurement.body_rates, measurement.rotor_speeds), out=work[0:W_REFERENCE])


def pack_reference(sample) -> np.ndarray:
    """A `TrajectorySample` as `indi_kernel`'s reference vector (R_*: position, velocity,
    acceleration, jerk, yaw, yaw rate), as `CompiledINDI` packs it."""
    vector = np.empty(indi_kernel.REFERENCE_SIZE)
    np.concatenate((sample.position, sample.velocity, sample.acceleration, sample.jerk), out=vector[:indi_kernel.R_YAW])
    vector[indi_kernel.R_YAW] = sample.yaw
    vector[indi_kernel.R_YAW_RATE] = sample.yaw_rate
    return vector


def _build_fused_indi_step(callee_digest):
    """`fused_indi_step`, a closure over the digest of the modules whose kernels it calls (numba
    keys a cached kernel on its own file only: `mjcsd.control.indi_kernel`, "Caching")."""

    def fused_indi_step(action, indi_params, indi_state, work, limits, model, data, qpos, qvel, act, ctrl, warnings,
                        gear, settings, flags, ids, state, gears, noise, clock, out, reference_now,
                        reference_next, iv, fv, shown, valid, difference, observation, command):
        """One "position" period of a compiled plant without sensor faults in one call: the
        reference at t (`reference_now`, R_* order) shifted by `action` times `limits[3]` (the
        reference offset [m]) where the action is not all zero (`QuadrotorSimulation.command`),
        `indi_kernel.indi_step` on the measurement in `work[0:W_REFERENCE]` (`CompiledINDI.act`)
        into `command`, its finiteness (`_finite_command`), then `fused_step` with the reference
        at t + dt (`reference_next`), and the next step's INDI measurement from the plant's
        (`pack_measurement` of what `observe()` would build).  Returns fused_step's R_* bits, or
        R_CONTROLLER (a refused input: nothing changed) or R_COMMAND (a non-finite command: the
        plant not stepped)."""
        callee_digest  # part of numba's cache key
        measurement = work[0:W_REFERENCE]
        reference = work[W_REFERENCE:W_SIZE]
        shifted = False
        for i in range(3):
            if action[i] != 0.0:
                shifted = True
        offset = limits[3]
        for i in range(indi_kernel.REFERENCE_SIZE):
            reference[i] = reference_now[i]
        if shifted:
            for i in range(3):
                reference[i] = reference_now[i] + action[i] * offset
        if indi_kernel.indi_step(indi_params, indi_state, measurement, reference, command) != indi_kernel.STATUS_OK:
            return R_CONTROLLER
        for i in range(4):
            if not math.isfinite(command[i]):
                return R_COMMAND
        result = fused_step(False, command, limits, model, data, qpos, qvel, act, ctrl, warnings, gear, settings,
                            flags, ids, state, gears, noise, clock, out, reference_next[0:3], reference_next[3:6],
                            iv, fv, shown, valid, difference, observation)
        if not result & R_DIVERGED:
            for i in range(6):  # position, velocity
                measurement[i] = out[i]
            for i in range(9):
                measurement[indi_kernel.M_ROTATION + i] = out[O_ROTATION + i]
            for i in range(3):
                measurement[indi_kernel.M_BODY_RATES + i] = out[9 + i]
            for i in range(4):
                measurement[indi_kernel.M_ROTOR_SPEEDS + i] = out[12 + i]
        return result

    # With numba's reference counts (not `_kernel`'s _nrt=False): `indi_kernel.indi_step` allocates its
    # working arrays, which a kernel without them cannot compile (a fresh cache fails to type it).
    return numba.njit(cache=True)(fused_indi_step) if NUMBA_AVAILABLE else fused_indi_step


fused_indi_step = _build_fused_indi_step(fk.source_digest(*indi_kernel.KERNEL_MODULES, fk, plant_step_kernels,
                                                          quadrotor_faults, kernels, paper_sensing, dshot))


@functools.cache
def compiled_cascade_is_exact() -> bool:
    """Whether the compiled cascade (`indi_kernel.indi_step`) rounds as the Python `CascadedINDI`
    here: its one machine-dependent operation, the attitude error's ``rotation.T @ desired``
    (numpy's matmul, through the BLAS; the kernel forms it as the development machine's OpenBLAS
    does, `mjcsd.control.indi_kernel`'s docstring), compared on 64 fixed random rotation pairs
    through both `tilt_prioritised_error`s.  False without numba; checked once per process."""
    if not NUMBA_AVAILABLE:
        return False
    from mjcsd.control.indi import tilt_prioritised_error

    rng = np.random.default_rng(20)
    for _ in range(64):
        pair = []
        for _ in range(2):
            q = rng.standard_normal(4)
            w, x, y, z = (q / np.linalg.norm(q)).tolist()
            pair.append(np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]))
        python = tilt_prioritised_error(pair[0], pair[1])
        compiled = indi_kernel._tilt_prioritised_error(pair[0].ravel(), pair[1].ravel())
        if tuple(python) != tuple(compiled):
            return False
    return True
