"""The real craft's chain in the compiled loop: Indiflight's gyro chain, DShot telemetry and a 2 kHz INDI.

`fly_compiled(config, seed, chain=IndiflightProfile(...))` comes here.  What differs from the
paper's chain (`mjcsd.flight.kernel.run_flight`), with the profile's numbers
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

The airframe is the one handed in (`parameters`: the paper's by default, or TU Delft's 3-inch craft,
`mjcsd.parameters.airframes`), with its own motor lag, rotor positions, spin directions and
rotor-speed limits; INDI's body-rate reference of each step is logged as ``rate_command`` (the
blackbox's ``gyroSp``).

Not modelled from the profile: the firmware's own actuator model (its 25 ms lag and
nonlinearity: this INDI feeds back the measured rotor speeds instead); the profile's WLS allocation weights and actuator nonlinearity
(this INDI allocates with its own `INDIConfig.allocation`); the position and velocity come from
the paper's noisy point samples, not an EKF.

The plant step (clipping, the fault, the substep thrust and damage loads, the closed-form rotor
speeds), the true state, the noisy point samples and the log's plant and task columns are the
paper chain's kernels (`mjcsd.flight.kernel`), and `fly_real_craft` builds its inputs with the
paper chain's builders (`mjcsd.flight.loop`): what is written here is only what the real chain
does differently.

The noise, from `np.random.default_rng(seed)`, in this order: (steps) x 13 standard normals
(position, velocity, Euler angles, telemetry period jitter per rotor), (preroll + steps x
substeps) x 3 standard normals (the gyro samples), with dropouts (steps) x 4 uniforms, and last
(steps x substeps) x 3 standard normals (the accelerometer's white noise), so that adding the
accelerometer left every earlier draw, and the flight, as it was.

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

import math

import numpy as np

from mjcsd.control import indi_kernel
from mjcsd.control.indi_kernel import (M_SPECIFIC_FORCE, MEASUREMENT_SIZE_WITH_ACCELEROMETER, S_RATE_COMMAND,
                                       indi_step)
from mjcsd.flight import kernel, paper_sensing
from mjcsd.flight._jit import njit
from mjcsd.flight._mujoco import mj_step
from mjcsd.flight.kernel import (DIVERGED_PLANT, F_LOG_EVERY, F_ROTOR_MODE, F_STEPS, F_SUBSTEPS, L_ROTOR_MEASURED,
                                 MEAN_SQUARE, NOMINAL, S_CONTROL_DT, S_PROPELLER_RADIUS, S_SIGMA_RATE, S_SUBSTEP_DT,
                                 S_TAU, _apply_damage, _plant_ok, controller_outcome, end_plant_step, log_plant,
                                 log_tracking, new_plant_state, noisy_pose, rotor_mean_square, source_digest,
                                 start_plant_step, stop, true_state_of)
from mjcsd.maths import dshot, filters
from mjcsd.systems import accelerometer, blade_damage, sensing
from mjcsd.systems.accelerometer import accelerometer_step, indi_specific_force, rest_reading, specific_force_flu
from mjcsd.systems.sensing import gyro_chain_step, telemetry_step
from mjcsd.tasks.quadrotor import ROTOR_CHANNELS, TRACKED

F_PREROLL = 10  # gyro samples fed at rest before the flight
F_ACC_FEEDBACK = 11  # 1: INDI's thrust loop reads the accelerometer (the profile's thrust_feedback)
N_REAL_FLAGS = 12
NOISE_PER_STEP = 13

# Log columns of the real chain: the paper chain's first 39 (`mjcsd.flight.kernel.L_*`), then
R_GYRO = 39  # 9: gyro averaged (3), after the RPM notches (3), after the gyro low-pass (3) [rad/s]
R_TELEMETRY = 48  # 8: decoded telemetry (4), INDI's synchronous low-pass of it (4) [rad/s]
R_MOTOR_HZ = 56  # 4: the RPM filter's low-passed motor frequencies [Hz]
R_RATE_COMMAND = 60  # 3: INDI's body-rate reference of the step that set the commands [rad/s] (FRD)
R_ACC = 63  # 9: accelerometer reading (3), after its RPM notches (3), after its low-pass (3) [counts] (FLU)
R_SPECIFIC_FORCE = 72  # 3: the specific force at the IMU of the last physics step [m/s^2] (FLU)
REAL_LOG_WIDTH = 75


@njit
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


@njit
def _real_measurement(flags, measurement, qpos, qacc, gravity, acc_params, acc_out):
    """INDI's measurement vector: `measurement` as it is, or, with accelerometer thrust feedback, a
    longer one (`MEASUREMENT_SIZE_WITH_ACCELEROMETER`), with `acc_out` given the noiseless reading of
    the start's specific force (at rest: the flight starts in the air, steady) for INDI's first step,
    which comes before the first physics step reads the accelerometer."""
    if flags[F_ACC_FEEDBACK] == 0:
        return measurement
    quaternion, specific_force = np.empty(4), np.empty(3)
    for i in range(4):
        quaternion[i] = qpos[3 + i]
    specific_force_flu(quaternion, qacc, gravity, specific_force)
    rest_reading(acc_params, specific_force, acc_out)
    return np.zeros(MEASUREMENT_SIZE_WITH_ACCELEROMETER)


def _build_real_craft_flight(callee_digest):
    """`run_real_craft_flight`, closing over the digest of the modules whose kernels it calls
    (`mjcsd.flight.kernel`, "Caching")."""
    # Long on purpose: it builds the compiled real-chain loop as one closure (see
    # `kernel._build_run_flight`).

    @njit
    def run_real_craft_flight(model, data, qpos, qvel, act, ctrl, warnings, gear,
                              rotor_actuators, lag_adr, damage_ids, rotor_gear_fault, damage_coefficients, spin,
                              substep_times, settings, flags, references, noise, gyro_noise, uniforms,
                              indi_params, indi_state, gyro_params, gyro_state, telemetry_params, telemetry_state,
                              log, info, qacc, gravity, acc_noise, acc_params, acc_state):
        """Fly one real-craft flight (module docstring); returns (outcome code, logged rows).

        Arguments as `mjcsd.flight.kernel.run_flight`'s, plus `gyro_noise` (preroll + steps x
        substeps, 3) standard normals, `uniforms` (steps, 4), the gyro chain's and the telemetry's
        params and states (`mjcsd.systems.sensing`); `references` (steps + 1, 14) at the INDI steps;
        `qacc` MjData's qacc, `gravity` the model's (3,), `acc_noise` (steps x substeps, 3) standard
        normals and the accelerometer's params and state (`mjcsd.systems.accelerometer`).
        """
        # Long on purpose: the whole multi-rate flight in one compiled loop (physics, gyro chain,
        # telemetry, INDI, log); its stages are the shared helpers, marked in order.
        callee_digest  # part of numba's cache key (`mjcsd.flight.kernel`, "Caching")
        steps = flags[F_STEPS]
        substeps = flags[F_SUBSTEPS]
        log_every = flags[F_LOG_EVERY]
        mode = flags[F_ROTOR_MODE]
        sr = settings[S_SIGMA_RATE]
        h = settings[S_SUBSTEP_DT]
        tau = settings[S_TAU]
        propeller_radius = settings[S_PROPELLER_RADIUS]

        (omega, angles, command, offset, raw, measurement, loads, velocity, scratch,
         fault_active, damage, ripple_on) = new_plant_state(settings, flags)
        true_state = np.zeros(12)
        rates = np.zeros(3)
        gyro_out = np.zeros(9)
        telemetry_out = np.zeros(8)
        motor_hz = np.zeros(4)
        quaternion = np.zeros(4)  # the attitude the substep's qacc is computed at
        specific_force = np.zeros(3)
        acc_out = np.zeros(9)
        acc_sample = 0
        measurement = _real_measurement(flags, measurement, qpos, qacc, gravity, acc_params, acc_out)
        gear_now = rotor_gear_fault.copy()  # the gears in force once the fault is on (as in `run_flight`)
        clock = 0.0  # the plant's time, as in `run_flight`

        # the gyro chain's samples before the start (at rest), so its filter iterations fall half an
        # INDI period before each INDI step
        sample = 0
        for j in range(flags[F_PREROLL]):
            for i in range(3):
                rates[i] = sr * gyro_noise[sample, i]
            rates[0] += qvel[3]
            rates[1] += -qvel[4]
            rates[2] += -qvel[5]
            gyro_chain_step(gyro_params, gyro_state, rates, motor_hz, gyro_out)
            sample += 1

        row = 0
        for k in range(steps):
            # ---- telemetry frame, measurement, INDI
            telemetry_step(telemetry_params, telemetry_state, omega, noise[k, 9:13], uniforms[k],
                           telemetry_out, motor_hz)
            true_state_of(qpos, qvel, scratch, true_state)
            _measure_real(true_state, noise[k], gyro_out, telemetry_out, acc_params, acc_out, settings, measurement)
            status = indi_step(indi_params, indi_state, measurement, references[k], raw)
            code = controller_outcome(status, raw)
            if code != NOMINAL:
                return stop(info, clock, k, code, row)

            # ---- plant: substeps with the gyro chain sampling every one
            fault_active = start_plant_step(raw, settings, mode, clock, fault_active, omega, command, offset, ctrl,
                                            act, gear, rotor_actuators, lag_adr, rotor_gear_fault, gear_now)
            vibrating = damage and fault_active
            for j in range(substeps):
                if mode == MEAN_SQUARE:  # (written out: the loop runs every substep)
                    for i in range(4):
                        ctrl[rotor_actuators[i, 0]] = rotor_mean_square(command[i], offset[i], j * h, h, tau)
                if vibrating:
                    _apply_damage(j, mode, qpos, qvel, ctrl, gear, rotor_actuators, damage_ids, damage_coefficients,
                                  ripple_on, propeller_radius, gear_now, command, offset, angles, spin,
                                  substep_times, tau, h, loads, velocity)
                for i in range(4):
                    quaternion[i] = qpos[3 + i]
                mj_step(model, data)
                # ---- the real craft's accelerometer (logged only): the specific force of the substep
                specific_force_flu(quaternion, qacc, gravity, specific_force)
                accelerometer_step(acc_params, acc_state, specific_force, acc_noise[acc_sample], motor_hz, acc_out)
                acc_sample += 1
                # ---- the real craft's gyro: sampled every physics step
                rates[0] = qvel[3] + sr * gyro_noise[sample, 0]
                rates[1] = -qvel[4] + sr * gyro_noise[sample, 1]
                rates[2] = -qvel[5] + sr * gyro_noise[sample, 2]
                sample += 1
                gyro_chain_step(gyro_params, gyro_state, rates, motor_hz, gyro_out)
            end_plant_step(settings, command, offset, spin, omega, angles)
            clock += settings[S_CONTROL_DT]
            if not _plant_ok(qpos, qvel, act, omega, warnings):
                return stop(info, clock, k, DIVERGED_PLANT, row)

            # ---- log (1 kHz) and loss-of-control check
            if (k + 1) % log_every != 0:
                continue
            true_state_of(qpos, qvel, scratch, true_state)
            out = log[row]
            log_plant(out, true_state, omega, command, angles, qpos)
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
            code = log_tracking(out, true_state, references[k + 1], settings)
            row += 1
            if code != NOMINAL:
                return stop(info, clock, k, code, row)
        return stop(info, clock, steps, NOMINAL, row)

    return run_real_craft_flight


run_real_craft_flight = _build_real_craft_flight(
    source_digest(kernel, indi_kernel, paper_sensing, dshot, blade_damage, sensing, filters, accelerometer))


def fly_real_craft(config, seed: int, profile, *, damage=None, parameters=None, physics_rate_hz=None,
                   trajectory=None, started: float):
    """`mjcsd.flight.fly_compiled` for an `IndiflightProfile` chain (module docstring)."""
    # Long on purpose: inputs checked and packed, outputs turned into the record, in the kernel's
    # order (as `loop.fly_compiled`).
    import dataclasses
    import time as _time

    from mjcsd.control.indi_kernel import new_indi_state, pack_indi
    from mjcsd.episode import EpisodeRecord, IndicatorSettings, _indicator
    from mjcsd.flight import loop
    from mjcsd.systems.quadrotor import _spin_sign

    coefficients = loop._damage_coefficients(damage, parameters)
    limits = config.rotor_limits(parameters)
    limits = dataclasses.replace(limits, omega_max=limits.omega_max * math.sqrt(profile.indi_output_limit))
    indi_config = config.indi_config()
    if trajectory is None:
        trajectory = loop._configured_trajectory(config.trajectory, config.speed_reading, config.climb_rate_m_s)
    indi_rate = profile.indi_rate_hz
    control_dt = 1.0 / indi_rate
    physics_rate_hz = float(profile.gyro_rate_hz if physics_rate_hz is None else physics_rate_hz)
    substeps = loop._substep_count(physics_rate_hz, indi_rate, "INDI rate")
    gyro_params = sensing.pack_gyro_chain(profile, physics_rate_hz)  # checks the rates fit the gyro chain
    log_every = int(round(indi_rate / profile.log_rate_hz))
    steps = int(round(config.duration_s / control_dt))
    steps -= steps % log_every
    if steps < log_every:
        raise ValueError(f"duration_s={config.duration_s} is shorter than one log period")

    damaged = loop._damaged_rotors(coefficients)
    model, data = loop._flight_model(parameters, physics_rate_hz, damaged, False, "Euler")
    rotor_actuators, lag_adr, damage_ids = loop._rotor_ids(model, damaged)
    gear_healthy, gear_fault, fault_active = loop._rotor_gears(config, parameters)
    references = loop._references(trajectory, steps, control_dt)
    loop._reset(model, data, references, rotor_actuators, gear_healthy,
                loop._reset_gear(config, gear_healthy, gear_fault), fault_active,
                hover_ctrl=parameters.hover_rotor_speed() ** 2)

    preroll = substeps // 2
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(steps * NOISE_PER_STEP).reshape(steps, NOISE_PER_STEP)
    gyro_noise = rng.standard_normal((preroll + steps * substeps) * 3).reshape(-1, 3)
    uniforms = (rng.random(steps * 4).reshape(steps, 4) if profile.telemetry_dropout_probability > 0
                else np.ones((steps, 4)))
    acc_noise = rng.standard_normal(steps * substeps * 3).reshape(-1, 3)  # drawn last: the flight is as before
    acc_params = accelerometer.pack_accelerometer(profile, physics_rate_hz)
    sync = sensing.indi_sync_lowpass(profile)
    indi_params = pack_indi(parameters, limits, indi_config, control_dt, rate_filter=sync, force_filter=sync,
                            thrust_feedback=profile.thrust_feedback)
    indi_state = new_indi_state(indi_params)
    telemetry_params = sensing.pack_telemetry(profile)

    settings, flags, substep_times = loop._plant_settings(
        config, parameters, limits, damage, coefficients, control_dt=control_dt, substeps=substeps, steps=steps,
        log_every=log_every, mode=MEAN_SQUARE, fault_active=fault_active, damaged=damaged, flag_count=N_REAL_FLAGS)
    flags[F_PREROLL] = preroll
    flags[F_ACC_FEEDBACK] = profile.thrust_feedback == "accelerometer"

    rows_max = steps // log_every
    log = np.empty((rows_max, REAL_LOG_WIDTH))
    info = np.zeros(2)
    code, rows = run_real_craft_flight(
        model._address, data._address, data.qpos, data.qvel, data.act, data.ctrl, data.warning.number,
        model.actuator_gear, rotor_actuators, lag_adr, damage_ids, gear_fault, coefficients, _spin_sign(parameters),
        substep_times, settings, flags, references, noise, gyro_noise, uniforms, indi_params, indi_state,
        gyro_params, sensing.new_gyro_chain_state(gyro_params), telemetry_params,
        sensing.new_telemetry_state(telemetry_params), log, info, data.qacc, model.opt.gravity.copy(), acc_noise,
        acc_params, accelerometer.new_accelerometer_state(acc_params))
    outcome, failure_time, failure_reason, criterion = loop._outcome(code, info, control_dt)

    log = log[:rows]
    log[:, 16:20] = sensing.log_rotor_speeds(log[:, R_TELEMETRY:R_TELEMETRY + 8], profile)
    fields = dict(loop.LOG_FIELDS)
    fields.update({"gyro_averaged": (R_GYRO, 3), "gyro_after_rpm": (R_GYRO + 3, 3),
                   "gyro_filtered": (R_GYRO + 6, 3), "rotor_speeds_telemetry": (R_TELEMETRY, 4),
                   "rotor_speeds_indi_filtered": (R_TELEMETRY + 4, 4), "rpm_filter_motor_hz": (R_MOTOR_HZ, 4),
                   "rate_command": (R_RATE_COMMAND, 3), "acc_unfiltered": (R_ACC, 3),
                   "acc_after_rpm": (R_ACC + 3, 3), "acc_filtered": (R_ACC + 6, 3),
                   "specific_force": (R_SPECIFIC_FORCE, 3)})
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
    controller = loop.controller_description(parameters, limits, indi_config, control_dt)
    controller["rate_filter"] = list(sync)
    controller["force_filter"] = list(sync)
    if profile.thrust_feedback != "velocity":
        controller["thrust_feedback"] = profile.thrust_feedback
    metadata["controller"] = controller
    metadata.update({"signal_chain": profile.name, "physics_rate_hz": physics_rate_hz, "indi_rate_hz": indi_rate,
                     "log_rate_hz": float(profile.log_rate_hz), "monitored_rate_hz": float(profile.resample_rate_hz),
                     "resampling": profile.resampling, "integrator": "Euler, substep-mean thrust"})
    metadata.update(loop.damage_metadata(damage, parameters))
    return EpisodeRecord(
        outcome=outcome, nominal_outcome=TRACKED, failure_time_s=failure_time, failure_reason=failure_reason,
        time=(control_dt * log_every) * np.arange(1, rows + 1), log=record_log, monitored=signal,
        ac1=_indicator(signal, indicator), indicator=indicator, seed=seed, duration_s=float(config.duration_s),
        wall_time_s=_time.perf_counter() - started, metadata=metadata)
