"""The plant step of the compiled flight loop, shared by both chains: the flat layouts (settings,
flags, log columns), the rotor thrust, the damage hub loads, the fault, the true state, the
numerics check and the log row's plant and task columns (`mjcsd.flight.kernel` calls them).

Rotor thrust (the plant's trick, `mjcsd.systems.quadrotor`): with the command c held over a
controller step and d = omega(0) - c, omega(t)^2 = c^2 + 2 c d e^(-t/tau) + d^2 e^(-2t/tau).
Mode FILTER sets, once per controller step, ctrl = c^2 of the plain actuator and the activations
2 c d and d^2 of the two filter actuators (time constants tau and tau/2), which MuJoCo's RK4
integrates with the body: bit-compatible with the plant.  Mode MEAN_SQUARE (models without the
filter actuators, any integrator) sets the plain actuator's ctrl each substep to the exact mean
of omega(t)^2 over that substep.

Damage hub loads (rotor i, its (3, 6) coefficient array of `mjcsd.systems.blade_damage`, rows
1P, 2P, 3P: force [N s^2], moment [N m s^2], ripple per advance ratio, and their phases) come
from that module's `hub_loads_in_wind` per substep, with omega and the rotor angle phi at the
substep's midpoint: the substep means (sinc factor) of the rotating in-plane force and moment,
written to the rotor's hub actuators, and the forward-flight thrust factor 1 + ripple, at the
advance ratio |v_inplane| / (omega R) and the body-frame azimuth of the flight direction (the
body velocity at the substep's start), applied to the rotor's thrust (and, through the same
actuators, its yaw torque).  A `BladeImbalance` is F_1 = m_u r_u with everything else 0: the
plant's `_imbalance_forces` exactly.

Caching.  This file is in both flight loops' source digests (`mjcsd.flight.kernel`, "Caching").
Its own kernels that compile in another file's code (the fault's ramp of
`mjcsd.systems.quadrotor_faults`, the hub loads of `mjcsd.systems.blade_loads`, the attitude
helpers of `mjcsd.flight.paper_sensing` and the ESC telemetry of `mjcsd.maths.dshot` it
re-exports, INDI's `fused_multiply_add` of `mjcsd.control.indi_numerics`) are closures over the
digest of those files (`_CALLEE_DIGEST`): numba keys a cached kernel on its own file only, so
without it a change there would leave `ramp_gears`, `start_plant_step`, `_apply_damage`,
`true_state_of`, `noisy_pose`, `_measure` and `log_tracking` with their old copy, and every loop
compiled anew would link that in (`mjcsd.control.indi_kernel`, "Caching").
"""

from __future__ import annotations

import math

import numpy as np

from mjcsd.control import indi_numerics
from mjcsd.control.indi_numerics import fused_multiply_add
from mjcsd.flight import paper_sensing
from mjcsd.flight._jit import njit
from mjcsd.flight.paper_sensing import (esc_reported_speeds, euler_from_quaternion, ned_quaternion,
                                        rotation_from_euler)
from mjcsd.maths import dshot
from mjcsd.maths._jit import source_digest
from mjcsd.systems import blade_loads, quadrotor_faults
from mjcsd.systems.blade_damage import hub_loads_in_wind

# The files whose kernels and intrinsics this file's kernels compile in ("Caching"; `dshot`: the
# telemetry `paper_sensing` re-exports, `blade_loads`: the hub loads `blade_damage` re-exports).
_CALLEE_MODULES = (quadrotor_faults, blade_loads, paper_sensing, dshot, indi_numerics)
_CALLEE_DIGEST = source_digest(*_CALLEE_MODULES)

# Rotor-thrust modes.
FILTER = 0
MEAN_SQUARE = 1

# Outcome codes of `run_flight`.
NOMINAL = 0
LOC_POSITION = 1
LOC_ATTITUDE = 2
DIVERGED_MEASUREMENT = 3  # INDI refused a non-finite measurement
BAD_REFERENCE = 4  # INDI refused a non-finite reference (an error of the caller, not a divergence)
DIVERGED_COMMAND = 5  # INDI returned a non-finite command
DIVERGED_PLANT = 6  # NaN / inf state or a MuJoCo warning

# Float settings, `settings[...]`.
S_CONTROL_DT = 0
S_TAU = 1
S_DECAY = 2  # e^(-control_dt / tau)
S_ONE_MINUS_DECAY = 3
S_OMEGA_MIN = 4  # NaN: no limits
S_OMEGA_MAX = 5
S_FAULT_START = 6
S_SIGMA_POSITION = 7
S_SIGMA_VELOCITY = 8
S_SIGMA_ATTITUDE = 9
S_SIGMA_RATE = 10
S_ESC_SCALE = 11  # 2 pi 1e6 / pole pairs; 0: exact rotor speeds
S_ESC_JITTER = 12
S_POSITION_LIMIT = 13
S_ATTITUDE_LIMIT = 14  # [rad]
S_HOVER = 15  # initial rotor speed [rad/s]
S_SUBSTEP_DT = 16
S_GYRO_B0 = 17  # GyroFilter coefficients b0, b1, b2, a1, a2 (S_GYRO_B0 .. + 4)
S_PROPELLER_RADIUS = 22  # [m], for the advance ratio of the thrust ripple
S_FAULT_RAMP = 23  # [s] the LOE's linear growth from S_FAULT_START (0: a step)
S_THRUST_COEFFICIENT = 24  # kappa, the thrust gear per unit lambda (`_rotor_gear`)
S_EFFECTIVENESS = 25  # lambda of each rotor with the whole fault (S_EFFECTIVENESS .. + 3)
N_SETTINGS = 29

# Integer settings, `flags[...]`.
F_STEPS = 0  # controller steps
F_SUBSTEPS = 1
F_LOG_EVERY = 2
F_ROTOR_MODE = 3
F_ESC_QUANTISE = 4
F_GYRO_FILTER = 5  # 0 none, 3 body rates, 6 body rates and velocity
F_FAULT_ACTIVE = 6  # at the start
F_DAMAGE = 7  # 1: some rotor carries damage loads
F_NOISE_SIZE = 8
F_RIPPLE = 9  # 1: some damaged rotor has a forward-flight thrust ripple
N_FLAGS = 10

# Log columns (one row per logged step), in `mjcsd.flight.loop.LOG_FIELDS` order.
L_POSITION = 0
L_VELOCITY = 3
L_EULER = 6
L_RATES = 9
L_ROTOR_SPEEDS = 12
L_ROTOR_MEASURED = 16
L_COMMANDS = 20
L_ANGLES = 24
L_QPOS = 28
L_REFERENCE = 35
L_ERROR = 38
L_RATES_FILTERED = 39
L_VELOCITY_FILTERED = 42
LOG_WIDTH = 45

# Measurement vector handed to INDI: position, velocity, rotation (9), rates, rotor speeds.
M_SIZE = 22


@njit
def _set_rotor_gear(gear, rotor_actuators, rotor_gear):
    """Write each rotor's (6,) gear into its thrust actuators (the loss of effectiveness)."""
    for i in range(4):
        for a in range(rotor_actuators.shape[1]):
            if rotor_actuators[i, a] >= 0:
                for j in range(6):
                    gear[rotor_actuators[i, a], j] = rotor_gear[i, j]


# lambda(t) of a growing fault, written once: the plant's `ramped_effectiveness`
# (`mjcsd.systems.quadrotor_faults`) compiled, so the plant's and the loop's gears agree to the
# bit; that file is in both loops' source digests and in this file's kernels' ("Caching").
ramped_effectiveness = njit(quadrotor_faults.ramped_effectiveness)


def _build_ramp_gears(callee_digest):
    """`ramp_gears`, a closure over `callee_digest` (module docstring, "Caching")."""

    @njit
    def ramp_gears(settings, clock, rotor_gear_fault, gear_now):
        """The rotors' gears at lambda(clock) into `gear_now` (4, 6): `_rotor_gear` is linear in
        lambda, [0, 0, lambda kappa, 0, 0, yaw], so only the thrust entry changes (the same product
        as `_rotor_gear`'s); the yaw entries are the fault's (they do not depend on lambda)."""
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        kappa = settings[S_THRUST_COEFFICIENT]
        for i in range(4):
            for j in range(6):
                gear_now[i, j] = rotor_gear_fault[i, j]
            lam = ramped_effectiveness(settings[S_EFFECTIVENESS + i], settings[S_FAULT_START],
                                       settings[S_FAULT_RAMP], clock)
            gear_now[i, 2] = lam * kappa

    return ramp_gears


ramp_gears = _build_ramp_gears(_CALLEE_DIGEST)


@njit
def _body_velocity(qpos, qvel, out):
    """The world-frame linear velocity qvel[0:3] in the body frame (x forward, y left, z up)."""
    w, x, y, z = qpos[3], qpos[4], qpos[5], qpos[6]
    vx, vy, vz = qvel[0], qvel[1], qvel[2]
    # v_body = R^T v, with R the rotation matrix of the unit quaternion (w, x, y, z)
    out[0] = (1.0 - 2.0 * (y * y + z * z)) * vx + 2.0 * (x * y + w * z) * vy + 2.0 * (x * z - w * y) * vz
    out[1] = 2.0 * (x * y - w * z) * vx + (1.0 - 2.0 * (x * x + z * z)) * vy + 2.0 * (y * z + w * x) * vz
    out[2] = 2.0 * (x * z + w * y) * vx + 2.0 * (y * z - w * x) * vy + (1.0 - 2.0 * (x * x + y * y)) * vz


@njit
def rotor_mean_square(c, d, t0, h, tau):
    """Exact mean of omega(t)^2 over [t0, t0 + h] for omega(t) = c + d e^(-t / tau) [rad^2/s^2]."""
    e0 = math.exp(-t0 / tau)
    e1 = math.exp(-(t0 + h) / tau)
    return c * c + 2.0 * c * d * tau / h * (e0 - e1) + d * d * 0.5 * tau / h * (e0 * e0 - e1 * e1)


def _build__apply_damage(callee_digest):
    """`_apply_damage`, a closure over `callee_digest` (module docstring, "Caching")."""

    @njit
    def _apply_damage(j, mode, qpos, qvel, ctrl, gear, rotor_actuators, damage_ids, coefficients, ripple_on,
                      propeller_radius, rotor_gear_now, command, offset, angles, spin, substep_times, tau, h,
                      loads, velocity):
        """Substep j's hub loads of every damaged rotor (`hub_loads_in_wind`, module docstring): the
        in-plane force and moment actuators' ctrl, and the forward-flight thrust ripple as a factor
        on the rotor's thrust (its ctrl in mode MEAN_SQUARE, its actuators' gear in mode FILTER)."""
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        t_mid = substep_times[0, j]
        decay_mid = substep_times[1, j]
        rise_mid = substep_times[2, j]
        if ripple_on:
            _body_velocity(qpos, qvel, velocity)
            airspeed = math.sqrt(velocity[0] * velocity[0] + velocity[1] * velocity[1])
            azimuth = math.atan2(velocity[1], velocity[0])
        for i in range(4):
            if damage_ids[i, 0] < 0:
                continue
            c = command[i]
            d = offset[i]
            omega_mid = c + d * decay_mid
            phi_mid = angles[i] + spin[i] * (c * t_mid + d * tau * rise_mid)
            advance_ratio = 0.0
            azimuth_i = 0.0
            if ripple_on and omega_mid > 0.0:
                advance_ratio = airspeed / (omega_mid * propeller_radius)
                azimuth_i = azimuth
            hub_loads_in_wind(coefficients[i], phi_mid, omega_mid, h, advance_ratio, azimuth_i, loads)
            for m in range(4):
                ctrl[damage_ids[i, m]] = loads[m]
            if ripple_on:
                factor = loads[4]
                if mode == MEAN_SQUARE:
                    ctrl[rotor_actuators[i, 0]] *= factor
                else:
                    for a in range(3):
                        actuator = rotor_actuators[i, a]
                        if actuator >= 0:
                            for g in range(6):
                                gear[actuator, g] = rotor_gear_now[i, g] * factor

    return _apply_damage


_apply_damage = _build__apply_damage(_CALLEE_DIGEST)


def _build_true_state_of(callee_digest):
    """`true_state_of`, a closure over `callee_digest` (module docstring, "Caching")."""

    @njit
    def true_state_of(qpos, qvel, scratch, out):
        """The plant's true state into out[0:12]: NED position, NED velocity, Euler angles, FRD rates
        (`scratch` (>= 7) holds the NED quaternion and the angles on the way)."""
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        out[0] = qpos[0]
        out[1] = -qpos[1]
        out[2] = -qpos[2]
        out[3] = qvel[0]
        out[4] = -qvel[1]
        out[5] = -qvel[2]
        ned_quaternion(qpos, scratch)
        euler_from_quaternion(scratch, scratch[4:7])
        out[6] = scratch[4]
        out[7] = scratch[5]
        out[8] = scratch[6]
        out[9] = qvel[3]
        out[10] = -qvel[4]
        out[11] = -qvel[5]

    return true_state_of


true_state_of = _build_true_state_of(_CALLEE_DIGEST)


def _build_noisy_pose(callee_digest):
    """`noisy_pose`, a closure over `callee_digest` (module docstring, "Caching")."""

    @njit
    def noisy_pose(true_state, vn, ve, vd, noise, settings, measurement):
        """INDI's position, velocity and attitude: point samples with the paper's noise.

        measurement[0:3] the true position plus sigma_position noise[0:3], measurement[3:6] the
        velocity (vn, ve, vd) (the true NED velocity, or the gyro filter's) plus sigma_velocity
        noise[3:6], and measurement[6:15] the rotation of the true Euler angles plus sigma_attitude
        noise[6:9], the yaw wrapped to [-pi, pi) as the plant does.
        """
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        sp = settings[S_SIGMA_POSITION]
        sv = settings[S_SIGMA_VELOCITY]
        sa = settings[S_SIGMA_ATTITUDE]
        measurement[0] = true_state[0] + sp * noise[0]
        measurement[1] = true_state[1] + sp * noise[1]
        measurement[2] = true_state[2] + sp * noise[2]
        measurement[3] = vn + sv * noise[3]
        measurement[4] = ve + sv * noise[4]
        measurement[5] = vd + sv * noise[5]
        roll = true_state[6] + sa * noise[6]
        pitch = true_state[7] + sa * noise[7]
        yaw = (true_state[8] + sa * noise[8] + math.pi) % (2.0 * math.pi) - math.pi
        rotation_from_euler(roll, pitch, yaw, measurement, 6)

    return noisy_pose


noisy_pose = _build_noisy_pose(_CALLEE_DIGEST)


def _build__measure(callee_digest):
    """`_measure`, a closure over `callee_digest` (module docstring, "Caching")."""

    @njit
    def _measure(qpos, qvel, rotor_speeds, filtered, noise, settings, flags, scratch, measurement, true_state):
        """The paper chain's measurement (the plant's `_measure`): noisy state for INDI, true state.

        `measurement` (M_SIZE) gets position, velocity, rotation, rates and rotor speeds;
        `true_state` (16): NED position, velocity, Euler angles, FRD rates (`true_state_of`) and the
        noisy rotor speeds at 12..15 (the monitored signal).
        """
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        true_state_of(qpos, qvel, scratch, true_state)
        vn, ve, vd = true_state[3], true_state[4], true_state[5]
        p, q, r = true_state[9], true_state[10], true_state[11]
        gyro = flags[F_GYRO_FILTER]
        if gyro >= 3:
            p, q, r = filtered[0], filtered[1], filtered[2]
        if gyro == 6:
            vn, ve, vd = filtered[3], filtered[4], filtered[5]
        noisy_pose(true_state, vn, ve, vd, noise, settings, measurement)
        sr = settings[S_SIGMA_RATE]
        measurement[15] = p + sr * noise[9]
        measurement[16] = q + sr * noise[10]
        measurement[17] = r + sr * noise[11]
        if settings[S_ESC_SCALE] > 0.0:
            esc_reported_speeds(rotor_speeds, noise[12:16], settings[S_ESC_SCALE], settings[S_ESC_JITTER],
                                flags[F_ESC_QUANTISE] != 0, measurement[18:22])
        else:
            for i in range(4):
                measurement[18 + i] = rotor_speeds[i]
        for i in range(4):
            true_state[12 + i] = measurement[18 + i]

    return _measure


_measure = _build__measure(_CALLEE_DIGEST)


@njit
def _gyro_input(qvel, x):
    """What the `GyroFilter` samples: FRD body rates, then the NED velocity."""
    x[0] = qvel[3]
    x[1] = -qvel[4]
    x[2] = -qvel[5]
    x[3] = qvel[0]
    x[4] = -qvel[1]
    x[5] = -qvel[2]


@njit
def _plant_ok(qpos, qvel, act, rotor_speeds, warnings):
    """The plant's `numerics_ok`: every state number finite and no MuJoCo warning raised."""
    for v in qpos:
        if not math.isfinite(v):
            return False
    for v in qvel:
        if not math.isfinite(v):
            return False
    for v in act:
        if not math.isfinite(v):
            return False
    for v in rotor_speeds:
        if not math.isfinite(v):
            return False
    for w in warnings:
        if w != 0:
            return False
    return True


@njit
def new_plant_state(settings, flags):
    """A loop's plant state and working arrays: rotor speeds, angles, commands and offsets (the
    speeds and commands at the hover speed, the rest 0), INDI's raw command and measurement, the
    scratch of `_apply_damage` (loads (5), body velocity (3)) and of `true_state_of` (8); and the
    switches: the fault on at the start, damage loads, a thrust ripple."""
    hover = settings[S_HOVER]
    return (np.full(4, hover), np.zeros(4), np.full(4, hover), np.zeros(4), np.zeros(4), np.zeros(M_SIZE),
            np.zeros(5), np.zeros(3), np.zeros(8),
            flags[F_FAULT_ACTIVE] != 0, flags[F_DAMAGE] != 0, flags[F_RIPPLE] != 0)


@njit
def controller_outcome(status, command):
    """What `indi_step`'s status and its command mean for the flight: NOMINAL (go on),
    DIVERGED_MEASUREMENT, BAD_REFERENCE or DIVERGED_COMMAND (a non-finite command)."""
    if status == 1:
        return DIVERGED_MEASUREMENT
    if status != 0:
        return BAD_REFERENCE
    for i in range(4):
        if not math.isfinite(command[i]):
            return DIVERGED_COMMAND
    return NOMINAL


def _build_start_plant_step(callee_digest):
    """`start_plant_step`, a closure over `callee_digest` (module docstring, "Caching")."""

    @njit
    def start_plant_step(raw, settings, mode, clock, fault_active, omega, command, offset, ctrl, act, gear,
                         rotor_actuators, lag_adr, rotor_gear_fault, gear_now):
        """The start of a plant step (`QuadrotorPlant.step`); returns whether the fault is on.

        The command `raw` clipped to [omega_min, omega_max] into `command` (NaN limits: none); the
        fault switched on (the faulty rotor gears) when the plant's clock reaches its start, and
        on a ramp (S_FAULT_RAMP > 0) the gears of lambda(clock) set at every step from then on
        (`ramp_gears` into `gear_now`, the gears in force, which the damage kernel's ripple
        scales; without a ramp `gear_now` stays the fault's); the rotor offsets d = omega - c of
        the closed-form response; in mode FILTER the plain actuator's ctrl c^2 and the two filter
        actuators' activations 2 c d and d^2 (module docstring).
        """
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        low = settings[S_OMEGA_MIN]
        high = settings[S_OMEGA_MAX]
        limited = not math.isnan(low)
        for i in range(4):
            c = raw[i]
            if limited:  # NaN kept: both comparisons fail
                c = low if c < low else (high if c > high else c)
            command[i] = c
        if not fault_active and clock >= settings[S_FAULT_START] - 1e-9:
            fault_active = True
            if settings[S_FAULT_RAMP] <= 0.0:
                _set_rotor_gear(gear, rotor_actuators, rotor_gear_fault)
        if fault_active and settings[S_FAULT_RAMP] > 0.0:
            ramp_gears(settings, clock, rotor_gear_fault, gear_now)
            _set_rotor_gear(gear, rotor_actuators, gear_now)
        for i in range(4):
            offset[i] = omega[i] - command[i]
        if mode == FILTER:
            for i in range(4):
                c = command[i]
                d = offset[i]
                ctrl[rotor_actuators[i, 0]] = c * c
                cd = c * d
                act[lag_adr[i, 0]] = cd + cd
                act[lag_adr[i, 1]] = d * d
        return fault_active

    return start_plant_step


start_plant_step = _build_start_plant_step(_CALLEE_DIGEST)


@njit
def end_plant_step(settings, command, offset, spin, omega, angles):
    """The rotor speeds and angles at the end of a controller step, in closed form:
    omega = c + d e^(-dt/tau), and phi-dot = spin omega integrated over the step (mod 2 pi)."""
    dt = settings[S_CONTROL_DT]
    tau = settings[S_TAU]
    decay = settings[S_DECAY]
    rise = settings[S_ONE_MINUS_DECAY]
    turn = 2.0 * math.pi
    for i in range(4):
        c = command[i]
        d = offset[i]
        omega[i] = c + d * decay
        angles[i] = (angles[i] + spin[i] * (c * dt + d * tau * rise)) % turn


@njit
def log_plant(out, true_state, omega, command, angles, qpos):
    """A log row's plant columns: the true state (`true_state_of`), rotor speeds, commands and
    angles, qpos (`L_*`; the measured rotor speeds are the chain's own)."""
    for i in range(12):
        out[L_POSITION + i] = true_state[i]
    for i in range(4):
        out[L_ROTOR_SPEEDS + i] = omega[i]
        out[L_COMMANDS + i] = command[i]
        out[L_ANGLES + i] = angles[i]
    for i in range(7):
        out[L_QPOS + i] = qpos[i]


def _build_log_tracking(callee_digest):
    """`log_tracking`, a closure over `callee_digest` (module docstring, "Caching")."""

    @njit
    def log_tracking(out, true_state, reference, settings):
        """The task's columns (reference position, position error) of a log row and its
        loss-of-control check (`QuadrotorTask.failure`): LOC_POSITION, LOC_ATTITUDE or NOMINAL."""
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        e0 = true_state[0] - reference[0]
        e1 = true_state[1] - reference[1]
        e2 = true_state[2] - reference[2]
        # numpy's `difference @ difference` (the task's) is OpenBLAS's ddot, a fused multiply-add
        # chain on x86-64 with FMA (measured: bit-equal; plain sums differ in ~20 % of cases)
        error = math.sqrt(fused_multiply_add(e2, e2, fused_multiply_add(e1, e1, e0 * e0)))
        out[L_REFERENCE] = reference[0]
        out[L_REFERENCE + 1] = reference[1]
        out[L_REFERENCE + 2] = reference[2]
        out[L_ERROR] = error
        if not error <= settings[S_POSITION_LIMIT]:  # a NaN position counts as lost too
            return LOC_POSITION
        attitude_limit = settings[S_ATTITUDE_LIMIT]
        if abs(true_state[6]) > attitude_limit or abs(true_state[7]) > attitude_limit:
            return LOC_ATTITUDE
        return NOMINAL

    return log_tracking


log_tracking = _build_log_tracking(_CALLEE_DIGEST)


@njit
def stop(info, clock, step, code, row):
    """A loop's return: `info` gets [the plant clock, the controller step]; (code, row)."""
    info[0] = clock
    info[1] = step
    return code, row
