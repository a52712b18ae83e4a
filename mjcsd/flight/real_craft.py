"""The real craft's chain in the compiled loop: Indiflight's gyro chain, DShot telemetry and a 2 kHz INDI.

`fly_compiled(config, seed, chain=IndiflightProfile(...))` comes here.  The loop is the paper
chain's skeleton (`mjcsd.flight.kernel`, "One loop") compiled with this chain's stages
(`_real_start`, `_real_sense`, `_real_command`, `_real_substep`, `_real_measure`, `_real_log`):
`run_real_craft_flight`.  What differs from the paper's chain (`mjcsd.flight.kernel.run_flight`),
with the profile's numbers
(`mjcsd.systems.indiflight.IndiflightProfile`, sources there):

- physics at the profile's gyro rate (8 kHz), MuJoCo's Euler integrator with each rotor's plain
  thrust actuator set every substep to the exact mean of omega(t)^2 over it (the model is
  compiled without the two filter actuators).  Measured against the paper's rotor-local model
  (tests/rotor_local_model.py, RK4 at 16 kHz, 1.5 s of random commands at 2 kHz):
  0.18 mm / 6.8e-5 rad, against 5.6e-11 m for RK4 with the filter actuators at 8 kHz, which
  costs ~4x as much per step (tests/test_flight_kernel_real.py; the paper chain's own 250 Hz RK4
  is ~0.2 mm over 3 s).
- every physics step: the gyro is sampled (true FRD body rates plus the paper's rate noise,
  sigma_rate per sample) and fed to `mjcsd.systems.sensing.gyro_chain_step` (soft mount, clip,
  downsampling sum; every `pid_process_denom` samples the RPM notches and the gyro low-pass).
  The chain is started `pid_process_denom / 2` samples early (at rest), so that each filter
  iteration falls half an INDI period before the INDI step that reads it, as Indiflight's inner
  loop starts 250 us after the filter task.
- every INDI step (the profile's INDI rate, 2 kHz): a DShot telemetry frame
  (`telemetry_step`, the reply to the last command: period quantisation, pole pairs, held
  dropouts, the RPM filter's motor-frequency low-pass), then INDI (`indi_step`, packed at the
  INDI rate with the profile's synchronous low-pass as both its rate-loop and its thrust-loop
  filter) on: position, velocity and attitude point samples with the paper's noise per INDI
  step; the gyro after the RPM notches (Indiflight's gyroADCafterRpm, which its INDI
  differentiates; the firmware's rate *error* uses the low-passed gyroADCf, but the kernel takes
  one rate measurement for both: the derivative path matters most); the decoded telemetry
  (the kernel's own synchronous filter is the firmware's omega_fs).  The outer loops run at the
  INDI rate too (the firmware runs attitude and position at 500 Hz).  The commands are clipped
  to [omega_min, sqrt(indi_output_limit) omega_max] (the limit bounds the normalised thrust).
- every `indi_rate / log_rate` INDI steps (1 kHz): a log row and the loss-of-control check;
  ``rotor_speeds_measured`` is what the blackbox writes (`log_rotor_speeds`: the profile's
  `logged_rotor_speed`, rounded); `record.monitored` is it resampled to the profile's 500 Hz by
  its `resampling`, and the record's AC1 uses D = 6, W = 48 on it.  `record.time` is the 1 kHz
  log's; `record.monitored` and `record.ac1` are on the 500 Hz grid (`metadata`
  ``monitored_rate_hz``), so `EpisodeRecord.frame` (one table) does not apply to this record.
- the monitor and the safe mode (`fly_compiled(..., monitor=..., safe_mode=...)`,
  `mjcsd.flight.monitor`), when asked for, on that 500 Hz signal as the loop samples it (every
  `log_rate / resample_rate`-th log row from the first: the profile's "decimate" resampling,
  `record.monitored` sample for sample; the other resamplings are refused with a monitor): the
  streaming AC1 and the alarm rule at each sample, ``metadata["alarm_index"]`` a sample of
  `record.monitored`, and the safe mode's warped reference from the INDI step after the alarm.

The airframe is the one handed in (`parameters`: the paper's by default, or TU Delft's 3-inch craft,
`mjcsd.parameters.airframes`), with its own motor lag, rotor positions, spin directions and
rotor-speed limits; INDI's body-rate reference of each step is logged as ``rate_command`` (the
blackbox's ``gyroSp``).

With the profile's `estimator` of kind "ekf" (`mjcsd.systems.estimator`), INDI's position and
velocity are the flight controller's estimate instead of the point samples: at every INDI step the
true position goes into the motion capture's delay line (a message every INDI rate / mocap rate
steps, with its noise), and at the profile's position rate the estimate predicts on the
accelerometer's ``accSmooth`` and the attitude INDI measured, then updates with a new message; it
starts at the true state.  With `esc_command_path` (`mjcsd.systems.esc`, the `_real_command` stage
between INDI and the plant step) each rotor-speed command becomes the firmware's DShot value and
the ESC's speed for it.  The log's ``esc_dshot`` and ``estimate_position`` / ``estimate_velocity`` /
``estimate_acc_bias`` hold them (zeros where off).

Not modelled from the profile: the firmware's own actuator model (its 25 ms lag and
nonlinearity: this INDI feeds back the measured rotor speeds instead); the profile's WLS allocation weights and actuator nonlinearity
(this INDI allocates with its own `INDIConfig.allocation`); the firmware's estimate of the
attitude (the estimator uses the attitude sample).

The plant step (clipping, the fault, the substep thrust and damage loads, the closed-form rotor
speeds), the log's plant and task columns, the monitor and the safe mode are the skeleton's
(`mjcsd.flight.kernel`), the true state and the noisy point samples the paper chain's kernels,
and `fly_real_craft` builds its inputs with the paper chain's builders (`mjcsd.flight.loop`):
what is written here is only what the real chain does differently, as its stages.

The noise, from `np.random.default_rng(seed)`, in this order: (steps) x 13 standard normals
(position, velocity, Euler angles, telemetry period jitter per rotor), (preroll + steps x
substeps) x 3 standard normals (the gyro samples), with dropouts (steps) x 4 uniforms, then
(steps x substeps) x 3 standard normals (the accelerometer's white noise), and last, with the
estimator only, (steps) x 3 standard normals (the motion capture's noise), so that each addition
left every earlier draw, and the flights without it, as they were.  The stages read the per-step
normals, the uniforms and the motion-capture normals as one array (`NOISE_COLUMNS` wide).

The accelerometer (`mjcsd.systems.accelerometer`; INDI reads it only with the profile's
`thrust_feedback` "accelerometer": then the measurement is `MEASUREMENT_SIZE_WITH_ACCELEROMETER`
long and ends with the newest ``accADCafterRpm`` in m/s^2, body FRD, and before the first physics
step the accelerometer holds the noiseless reading of the start's specific force): every
physics step, the specific force at the body origin, R^T (a - g) from MuJoCo's qacc of that
step (which includes the thrust, drag and the damage hub loads set for it) at the attitude the
step started from, into `accelerometer_step` (soft mount, chip noise, anti-alias filter; at the
profile's accelerometer rate the counts, clip, RPM notches and PT2).  The log's columns
``acc_unfiltered`` / ``acc_after_rpm`` / ``acc_filtered`` [counts, forward-left-up] are the
blackbox's ``accUnfiltered`` / ``accADCafterRpm`` / ``accSmooth`` before the blackbox's rounding,
``specific_force`` [m/s^2, forward-left-up] the last physics step's input.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time as _time

import numpy as np

from mjcsd.control import indi_kernel
from mjcsd.control.indi_kernel import (M_SPECIFIC_FORCE, MEASUREMENT_SIZE_WITH_ACCELEROMETER, S_RATE_COMMAND,
                                      new_indi_state, pack_indi)
from mjcsd.flight import kernel, paper_sensing, plant_step
from mjcsd.flight import monitor as flight_monitor
from mjcsd.flight._jit import loop_part, stage
from mjcsd.flight.kernel import (F_SUBSTEPS, L_ROTOR_MEASURED, MEAN_SQUARE, S_SIGMA_RATE, noisy_pose, source_digest,
                                 true_state_of)
from mjcsd.maths import dshot, filters
from mjcsd.systems import accelerometer, blade_damage, blade_loads, esc, estimator, quadrotor_faults, sensing
from mjcsd.systems.accelerometer import accelerometer_step, indi_specific_force, rest_reading, specific_force_flu
from mjcsd.systems.esc import C_DSHOT, esc_command
from mjcsd.systems.estimator import E_ON, E_X, estimator_start, estimator_step
from mjcsd.systems.sensing import gyro_chain_step, telemetry_step
from mjcsd.tasks.quadrotor import ROTOR_CHANNELS, TRACKED

F_PREROLL = 10  # gyro samples fed at rest before the flight
# The real chain's monitored signal in the loop: the blackbox's rotor speeds
# (`sensing.log_rotor_speeds`) of every F_SIGNAL_EVERY-th log row from the first (the profile's
# "decimate" resampling to its `resample_rate_hz`: `record.monitored`, sample for sample).
F_SIGNAL_EVERY = 11
F_SIGNAL_FIRST = 12  # the logged telemetry column: 4 ("omega", the filtered speeds) or 0 ("omega_unfiltered")
F_SIGNAL_ROUND = 13  # 1: rounded to whole rad/s (half to even, as `np.rint`)
F_ACC_FEEDBACK = 14  # 1: INDI's thrust loop reads the accelerometer (the profile's thrust_feedback)
N_REAL_FLAGS = 15
NOISE_PER_STEP = 13
# The chain's `noise` (steps, NOISE_COLUMNS): the NOISE_PER_STEP standard normals of each step, then
# its four telemetry-dropout uniforms (N_UNIFORMS), then the three standard normals of its motion-capture
# message (N_MOCAP; zeros without the estimator), each block drawn in the docstring's order.
N_UNIFORMS = 13
N_MOCAP = 17
NOISE_COLUMNS = 20

# Log columns of the real chain: the paper chain's first 39 (`mjcsd.flight.kernel.L_*`), then
R_GYRO = 39  # 9: gyro averaged (3), after the RPM notches (3), after the gyro low-pass (3) [rad/s]
R_TELEMETRY = 48  # 8: decoded telemetry (4), INDI's synchronous low-pass of it (4) [rad/s]
R_MOTOR_HZ = 56  # 4: the RPM filter's low-passed motor frequencies [Hz]
R_RATE_COMMAND = 60  # 3: INDI's body-rate reference of the step that set the commands [rad/s] (FRD)
R_ACC = 63  # 9: accelerometer reading (3), after its RPM notches (3), after its low-pass (3) [counts] (FLU)
R_SPECIFIC_FORCE = 72  # 3: the specific force at the IMU of the last physics step [m/s^2] (FLU)
R_DSHOT = 75  # 4: the DShot values the ESC command path sent (0 without it)
R_ESTIMATE = 79  # 9: the estimator's position, velocity (NED) and accelerometer bias (FRD) (0 without it)
REAL_LOG_WIDTH = 88


@loop_part
def _measure_real(true_state, noise, gyro_out, telemetry_out, acc_params, acc_out, settings, measurement):
    """INDI's measurement: noisy point samples of position, velocity and attitude, the gyro after
    the RPM notches, the decoded telemetry; with accelerometer thrust feedback (a longer
    `measurement`) the newest accelerometer reading as INDI's specific force."""
    noisy_pose(true_state, true_state[3], true_state[4], true_state[5], noise, settings, measurement)
    for i in range(3):
        measurement[15 + i] = gyro_out[3 + i]
    for i in range(4):
        measurement[18 + i] = telemetry_out[i]
    if measurement.size > M_SPECIFIC_FORCE:
        indi_specific_force(acc_params, acc_out, measurement, M_SPECIFIC_FORCE)


@loop_part
def _real_measurement(flags, measurement, qpos, qacc, gravity, acc_params, acc_out, estimating):
    """INDI's measurement vector: `measurement` as it is, or, with accelerometer thrust feedback, a
    longer one (`MEASUREMENT_SIZE_WITH_ACCELEROMETER`), with `acc_out` given the noiseless reading of
    the start's specific force (at rest: the flight starts in the air, steady) for INDI's first step,
    which comes before the first physics step reads the accelerometer; `estimating` (the estimator
    on) gives `acc_out` that reading too, for the estimator's first prediction."""
    if flags[F_ACC_FEEDBACK] == 0 and not estimating:
        return measurement
    quaternion, specific_force = np.empty(4), np.empty(3)
    for i in range(4):
        quaternion[i] = qpos[3 + i]
    specific_force_flu(quaternion, qacc, gravity, specific_force)
    rest_reading(acc_params, specific_force, acc_out)
    if flags[F_ACC_FEEDBACK] == 0:
        return measurement
    return np.zeros(MEASUREMENT_SIZE_WITH_ACCELEROMETER)


# ---- the real chain's stages in the loop skeleton (`mjcsd.flight.kernel.build_flight_loop`).
# Its inputs (`CHAIN_INPUTS`, in this order), then its working arrays (`_real_start`'s seven).
CHAIN_INPUTS = ("noise", "gyro_noise", "gyro_params", "gyro_state", "telemetry_params",
                "telemetry_state", "qacc", "gravity", "acc_noise", "acc_params", "acc_state", "estimate", "esc_params")
WORK_SIZE = 7


@loop_part
def _real_start(qpos, qvel, omega, settings, flags, scratch, measurement, true_state,
                noise, gyro_noise, gyro_params, gyro_state, telemetry_params, telemetry_state, qacc,
                gravity, acc_noise, acc_params, acc_state, estimate, esc_params):
    """INDI's measurement vector (`_real_measurement`) and the working arrays, after the gyro
    chain's samples before the start (at rest), so that its filter iterations fall half an INDI
    period before each INDI step."""
    sr = settings[S_SIGMA_RATE]
    rates = np.zeros(3)
    gyro_out = np.zeros(9)
    telemetry_out = np.zeros(8)
    motor_hz = np.zeros(4)
    quaternion = np.zeros(4)  # the attitude the next physics step's qacc is computed at
    for i in range(4):
        quaternion[i] = qpos[3 + i]
    specific_force = np.zeros(3)
    acc_out = np.zeros(9)
    for sample in range(flags[F_PREROLL]):
        for i in range(3):
            rates[i] = sr * gyro_noise[sample, i]
        rates[0] += qvel[3]
        rates[1] += -qvel[4]
        rates[2] += -qvel[5]
        gyro_chain_step(gyro_params, gyro_state, rates, motor_hz, gyro_out)
    estimating = estimate[E_ON] != 0.0
    measurement = _real_measurement(flags, measurement, qpos, qacc, gravity, acc_params, acc_out, estimating)
    if estimating:
        position = np.array([qpos[0], -qpos[1], -qpos[2]])  # NED, as `true_state_of`
        velocity = np.array([qvel[0], -qvel[1], -qvel[2]])
        estimator_start(estimate, position, velocity)
    return measurement, rates, gyro_out, telemetry_out, motor_hz, quaternion, specific_force, acc_out


@stage
def _real_sense(k, qpos, qvel, omega, settings, flags, scratch, measurement, true_state,
                noise, gyro_noise, gyro_params, gyro_state, telemetry_params, telemetry_state, qacc,
                gravity, acc_noise, acc_params, acc_state, estimate, esc_params,
                rates, gyro_out, telemetry_out, motor_hz, quaternion, specific_force, acc_out):
    """Before INDI: a DShot telemetry frame (the reply to the last command), then INDI's
    measurement (`_measure_real`); with the estimator on, its step (the motion capture's message,
    the prediction on the low-passed accelerometer ``accSmooth`` and the attitude INDI measured, the
    update), whose position and velocity then replace the point samples'."""
    telemetry_step(telemetry_params, telemetry_state, omega, noise[k, 9:13], noise[k, N_UNIFORMS:N_UNIFORMS + 4],
                   telemetry_out, motor_hz)
    true_state_of(qpos, qvel, scratch, true_state)
    _measure_real(true_state, noise[k], gyro_out, telemetry_out, acc_params, acc_out, settings, measurement)
    if estimate[E_ON] != 0.0:
        estimator_step(estimate, k, true_state, noise[k, N_MOCAP:N_MOCAP + 3], acc_out[6:9], measurement, 6)
        for i in range(6):
            measurement[i] = estimate[E_X + i]


@stage
def _real_command(k, raw, settings, flags,
                  noise, gyro_noise, gyro_params, gyro_state, telemetry_params, telemetry_state, qacc,
                  gravity, acc_noise, acc_params, acc_state, estimate, esc_params,
                  rates, gyro_out, telemetry_out, motor_hz, quaternion, specific_force, acc_out):
    """INDI's rotor-speed commands through the ESC command path (`mjcsd.systems.esc`; off: as
    they are)."""
    esc_command(esc_params, raw)


@stage
def _real_substep(k, j, qpos, qvel, settings, flags,
                  noise, gyro_noise, gyro_params, gyro_state, telemetry_params, telemetry_state, qacc,
                  gravity, acc_noise, acc_params, acc_state, estimate, esc_params,
                  rates, gyro_out, telemetry_out, motor_hz, quaternion, specific_force, acc_out):
    """After physics step j of controller step k: the accelerometer (logged only: the specific
    force of the step at the attitude it started from, then that attitude for the next step),
    then the gyro (true FRD rates plus rate noise) into the gyro chain."""
    step = k * flags[F_SUBSTEPS] + j  # the physics step's index from the start
    specific_force_flu(quaternion, qacc, gravity, specific_force)
    accelerometer_step(acc_params, acc_state, specific_force, acc_noise[step], motor_hz, acc_out)
    for i in range(4):
        quaternion[i] = qpos[3 + i]
    sample = flags[F_PREROLL] + step
    sr = settings[S_SIGMA_RATE]
    rates[0] = qvel[3] + sr * gyro_noise[sample, 0]
    rates[1] = -qvel[4] + sr * gyro_noise[sample, 1]
    rates[2] = -qvel[5] + sr * gyro_noise[sample, 2]
    gyro_chain_step(gyro_params, gyro_state, rates, motor_hz, gyro_out)


@stage
def _real_measure(k, qpos, qvel, omega, settings, flags, scratch, measurement, true_state,
                  noise, gyro_noise, gyro_params, gyro_state, telemetry_params, telemetry_state, qacc,
                  gravity, acc_noise, acc_params, acc_state, estimate, esc_params,
                  rates, gyro_out, telemetry_out, motor_hz, quaternion, specific_force, acc_out):
    """Nothing: the real chain measures before INDI (`_real_sense`)."""


@stage
def _real_log(out, row, qpos, qvel, settings, flags, scratch, true_state, indi_state, signal,
              noise, gyro_noise, gyro_params, gyro_state, telemetry_params, telemetry_state, qacc,
              gravity, acc_noise, acc_params, acc_state, estimate, esc_params,
              rates, gyro_out, telemetry_out, motor_hz, quaternion, specific_force, acc_out):
    """The true state at the log row, the real chain's columns, and its monitored signal (the
    blackbox's rotor speeds, a sample at every F_SIGNAL_EVERY-th row from the first: returns
    whether this row is one)."""
    true_state_of(qpos, qvel, scratch, true_state)
    for i in range(4):
        out[L_ROTOR_MEASURED + i] = 0.0  # (the blackbox's, filled in from the telemetry afterwards)
        out[R_MOTOR_HZ + i] = motor_hz[i]
    for i in range(9):
        out[R_GYRO + i] = gyro_out[i]
    for i in range(8):
        out[R_TELEMETRY + i] = telemetry_out[i]
    for i in range(3):
        out[R_RATE_COMMAND + i] = indi_state[S_RATE_COMMAND + i]
        out[R_SPECIFIC_FORCE + i] = specific_force[i]
    for i in range(9):
        out[R_ACC + i] = acc_out[i]
        out[R_ESTIMATE + i] = estimate[E_X + i]
    for i in range(4):
        out[R_DSHOT + i] = esc_params[C_DSHOT + i]
    first = flags[F_SIGNAL_FIRST]
    rounded = flags[F_SIGNAL_ROUND] != 0
    for i in range(4):
        speed = telemetry_out[first + i]
        signal[i] = np.rint(speed) if rounded else speed
    return row % flags[F_SIGNAL_EVERY] == 0


REAL_STAGES = {"chain_start": _real_start, "chain_sense": _real_sense, "chain_command": _real_command,
               "chain_substep": _real_substep,
               "chain_measure": _real_measure, "chain_log": _real_log}

# The skeleton is `mjcsd.flight.kernel`'s (numba checks that file's stamp); the digest covers this
# file (the stages) and every module whose kernels the skeleton and the stages call.
run_real_craft_flight = kernel.build_flight_loop(
    "run_real_craft_flight", REAL_STAGES,
    source_digest(sys.modules[__name__], kernel, *indi_kernel.KERNEL_MODULES, paper_sensing, dshot, blade_damage,
                  blade_loads, flight_monitor, sensing, filters, accelerometer, estimator, esc, quadrotor_faults,
                  plant_step), len(CHAIN_INPUTS), WORK_SIZE)


def fly_real_craft(config, seed: int, profile, *, damage=None, parameters=None, physics_rate_hz=None,
                   trajectory=None, monitor=None, safe_mode=None, started: float):
    """`mjcsd.flight.fly_compiled` for an `IndiflightProfile` chain (module docstring); `monitor`
    and `safe_mode` as there, on the 500 Hz monitored signal (the profile's "decimate"
    resampling only)."""
    from mjcsd.flight import loop

    if monitor is not None and profile.resampling != "decimate":
        raise ValueError("the monitor on the real chain streams the profile's 'decimate' resampling only, "
                         f"not {profile.resampling!r}")
    coefficients = loop._damage_coefficients(damage, parameters)
    limits = config.rotor_limits(parameters)
    limits = dataclasses.replace(limits, omega_max=limits.omega_max * math.sqrt(profile.indi_output_limit))
    indi_config = config.indi_config()
    trajectory = loop.flight_trajectory(config, trajectory)
    control_dt, physics_rate_hz, substeps, gyro_params, log_every, steps = _real_rates(config, profile,
                                                                                       physics_rate_hz)
    plant = loop.build_plant(config, parameters, coefficients, trajectory, steps, control_dt, physics_rate_hz,
                             False, "Euler", hover_ctrl=parameters.hover_rotor_speed() ** 2)
    preroll = substeps // 2
    noise, gyro_noise, acc_noise = _real_noise(seed, profile, steps, substeps, preroll)
    estimate = estimator.pack_estimator(profile.estimator, profile.indi_rate_hz, profile.position_rate_hz,
                                        profile.accelerometer.counts_per_g)
    esc_params = esc.pack_esc(profile.esc_command_path, parameters, profile.indi_output_limit)
    acc_params = accelerometer.pack_accelerometer(profile, physics_rate_hz)
    sync = sensing.indi_sync_lowpass(profile)
    indi_params = pack_indi(parameters, limits, indi_config, control_dt, rate_filter=sync, force_filter=sync,
                            thrust_feedback=profile.thrust_feedback)
    indi_state = new_indi_state(indi_params)
    telemetry_params = sensing.pack_telemetry(profile)
    settings, flags, substep_times = loop._plant_settings(
        config, parameters, limits, damage, coefficients, control_dt=control_dt, substeps=substeps, steps=steps,
        log_every=log_every, mode=MEAN_SQUARE, fault_active=plant.fault_active, damaged=plant.damaged,
        flag_count=N_REAL_FLAGS)
    sample_every = _real_flags(flags, profile, preroll)
    chain_inputs = (noise, gyro_noise, gyro_params, sensing.new_gyro_chain_state(gyro_params),
                    telemetry_params, sensing.new_telemetry_state(telemetry_params), plant.data.qacc,
                    plant.model.opt.gravity.copy(), acc_noise, acc_params,
                    accelerometer.new_accelerometer_state(acc_params), estimate, esc_params)

    rows_max = steps // log_every
    samples_max = -(-rows_max // sample_every)
    log = np.empty((rows_max, REAL_LOG_WIDTH))
    monitored = np.empty((samples_max, 4))  # the loop's samples of the monitored signal (the monitor's input)
    info = np.zeros(2)
    monitor_inputs = loop.monitor_buffers(monitor, safe_mode, samples_max)
    code, rows = run_real_craft_flight(
        *plant.arguments(coefficients, parameters), substep_times, settings, flags, plant.references, indi_params,
        indi_state, log, monitored, info, *monitor_inputs, *chain_inputs)
    return _real_record(config, seed, profile, code, rows, info, log, monitor, safe_mode, monitor_inputs, damage,
                        parameters, limits, indi_config, sync, control_dt, physics_rate_hz, log_every, sample_every,
                        started)


def _real_rates(config, profile, physics_rate_hz):
    """The real chain's (controller step [s], physics rate [Hz], substeps per INDI step, the gyro
    chain's params, INDI steps per log row, INDI steps: whole log periods)."""
    indi_rate = profile.indi_rate_hz
    control_dt = 1.0 / indi_rate
    physics_rate_hz = float(profile.gyro_rate_hz if physics_rate_hz is None else physics_rate_hz)
    from mjcsd.flight import loop

    substeps = loop._substep_count(physics_rate_hz, indi_rate, "INDI rate")
    gyro_params = sensing.pack_gyro_chain(profile, physics_rate_hz)  # checks the rates fit the gyro chain
    log_every = int(round(indi_rate / profile.log_rate_hz))
    steps = int(round(config.duration_s / control_dt))
    steps -= steps % log_every
    if steps < log_every:
        raise ValueError(f"duration_s={config.duration_s} is shorter than one log period")
    return control_dt, physics_rate_hz, substeps, gyro_params, log_every, steps


def _real_noise(seed: int, profile, steps: int, substeps: int, preroll: int):
    """The whole flight's random numbers, drawn up front in this order from `default_rng(seed)`:
    (noise (steps, NOISE_COLUMNS): the point noise, the telemetry dropouts' uniforms and the
    position fixes' noise; the gyro's; the accelerometer's)."""
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(steps * NOISE_PER_STEP).reshape(steps, NOISE_PER_STEP)
    gyro_noise = rng.standard_normal((preroll + steps * substeps) * 3).reshape(-1, 3)
    uniforms = (rng.random(steps * 4).reshape(steps, 4) if profile.telemetry_dropout_probability > 0
                else np.ones((steps, 4)))
    acc_noise = rng.standard_normal(steps * substeps * 3).reshape(-1, 3)  # drawn after: the flight is as before
    estimating = profile.estimator.kind != "mocap"
    mocap = rng.standard_normal(steps * 3).reshape(steps, 3) if estimating else np.zeros((steps, 3))  # then these
    return np.hstack([noise, uniforms, mocap]), gyro_noise, acc_noise  # (NOISE_COLUMNS: one array for the stages)


def _real_flags(flags: np.ndarray, profile, preroll: int) -> int:
    """The real chain's own `flags` (`F_PREROLL` .. `F_ACC_FEEDBACK`); returns the log rows per
    monitored sample."""
    flags[F_PREROLL] = preroll
    flags[F_ACC_FEEDBACK] = profile.thrust_feedback == "accelerometer"
    sample_every = max(int(round(profile.log_rate_hz / profile.resample_rate_hz)), 1)
    flags[F_SIGNAL_EVERY] = sample_every  # (a whole ratio for "decimate": `resample_log` checks it)
    flags[F_SIGNAL_FIRST] = 4 if profile.logged_rotor_speed == "omega" else 0
    flags[F_SIGNAL_ROUND] = 1 if profile.log_round_rad_s else 0
    return sample_every


# The record's logs beyond the paper chain's: name -> (first column, width) in the loop's log rows.
REAL_FIELDS = {"gyro_averaged": (R_GYRO, 3), "gyro_after_rpm": (R_GYRO + 3, 3),
               "gyro_filtered": (R_GYRO + 6, 3), "rotor_speeds_telemetry": (R_TELEMETRY, 4),
               "rotor_speeds_indi_filtered": (R_TELEMETRY + 4, 4), "rpm_filter_motor_hz": (R_MOTOR_HZ, 4),
               "rate_command": (R_RATE_COMMAND, 3), "acc_unfiltered": (R_ACC, 3),
               "acc_after_rpm": (R_ACC + 3, 3), "acc_filtered": (R_ACC + 6, 3),
               "specific_force": (R_SPECIFIC_FORCE, 3), "esc_dshot": (R_DSHOT, 4),
               "estimate_position": (R_ESTIMATE, 3), "estimate_velocity": (R_ESTIMATE + 3, 3),
               "estimate_acc_bias": (R_ESTIMATE + 6, 3)}


def _real_record(config, seed: int, profile, code: int, rows: int, info, log, monitor, safe_mode, monitor_inputs,
                 damage, parameters, limits, indi_config, sync, control_dt: float, physics_rate_hz: float,
                 log_every: int, sample_every: int, started: float):
    """The real chain's kernel outputs as an `EpisodeRecord` (the paper chain's logs and
    `REAL_FIELDS`, the blackbox's monitored signal, the profile's AC1 windows)."""
    from mjcsd.episode import EpisodeRecord, IndicatorSettings, _indicator
    from mjcsd.flight import loop

    outcome, failure_time, failure_reason, criterion = loop._outcome(code, info, control_dt)
    log = log[:rows]
    log[:, 16:20] = sensing.log_rotor_speeds(log[:, R_TELEMETRY:R_TELEMETRY + 8], profile)
    fields = dict(loop.LOG_FIELDS)
    fields.update(REAL_FIELDS)
    fields.update(loop.TASK_FIELDS)
    record_log = {}
    for name, (first, width) in fields.items():
        values = log[:, first:first + width]
        record_log[name] = values[:, 0].copy() if name == "position_error_m" else values.copy()
    indicator = IndicatorSettings(detrend_window=profile.ac1_detrend_window, window=profile.ac1_window,
                                  channels=ROTOR_CHANNELS)
    measured = record_log["rotor_speeds_measured"]
    if len(measured):
        signal = sensing.resample_log(measured, profile.log_rate_hz, profile.resample_rate_hz, profile.resampling)
    else:
        signal = np.empty((0, 4))
    metadata = config.describe()
    metadata["loc_criterion"] = criterion
    metadata["controller"] = _controller_metadata(profile, parameters, limits, indi_config, sync, control_dt)
    metadata.update({"signal_chain": profile.name, "physics_rate_hz": physics_rate_hz,
                     "indi_rate_hz": profile.indi_rate_hz, "log_rate_hz": float(profile.log_rate_hz),
                     "monitored_rate_hz": float(profile.resample_rate_hz), "resampling": profile.resampling,
                     "integrator": "Euler, substep-mean thrust"})
    metadata.update(loop.damage_metadata(damage, parameters))
    time = (control_dt * log_every) * np.arange(1, rows + 1)
    loop.add_monitor_record(record_log, metadata, monitor, safe_mode, monitor_inputs, len(signal),
                            time[::sample_every])
    return EpisodeRecord(
        outcome=outcome, nominal_outcome=TRACKED, failure_time_s=failure_time, failure_reason=failure_reason,
        time=time, log=record_log, monitored=signal,
        ac1=_indicator(signal, indicator), indicator=indicator, seed=seed, duration_s=float(config.duration_s),
        wall_time_s=_time.perf_counter() - started, metadata=metadata)


def _controller_metadata(profile, parameters, limits, indi_config, sync, control_dt: float) -> dict:
    """`CascadedINDI.describe()` of the flight's controller with the real chain's additions."""
    from mjcsd.flight import loop

    controller = loop.controller_description(parameters, limits, indi_config, control_dt)
    controller["rate_filter"] = list(sync)
    controller["force_filter"] = list(sync)
    if profile.thrust_feedback != "velocity":
        controller["thrust_feedback"] = profile.thrust_feedback
    if profile.estimator.kind != "mocap":
        controller["estimator"] = dataclasses.asdict(profile.estimator)
    if profile.esc_command_path:
        controller["esc_command_path"] = True
    return controller
