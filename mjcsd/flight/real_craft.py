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

Not modelled from the profile: the plant keeps the paper's motor lag (`QuadrotorParameters.motor_tau`,
17 ms; the profile's 25 ms is INDI's actuator model in the firmware, and this INDI feeds back the
measured rotor speeds instead); the profile's WLS allocation weights and actuator nonlinearity
(this INDI allocates with its own `INDIConfig.allocation`); the position and velocity come from
the paper's noisy point samples, not an EKF.

The noise, from `np.random.default_rng(seed)`, in this order: (steps) x 13 standard normals
(position, velocity, Euler angles, telemetry period jitter per rotor), (preroll + steps x
substeps) x 3 standard normals (the gyro samples), and, with dropouts, (steps) x 4 uniforms.
"""

from __future__ import annotations

import math

import numpy as np

from mjcsd.control.indi_kernel import indi_step
from mjcsd.flight._jit import njit
from mjcsd.flight._mujoco import mj_step
from mjcsd.flight.kernel import (BAD_REFERENCE, DIVERGED_COMMAND, DIVERGED_MEASUREMENT, DIVERGED_PLANT,
                                 F_DAMAGE, F_FAULT_ACTIVE, F_LOG_EVERY, F_RIPPLE, F_ROTOR_MODE, F_STEPS,
                                 F_SUBSTEPS, FILTER, LOC_ATTITUDE, LOC_POSITION, M_SIZE, MEAN_SQUARE, NOMINAL,
                                 S_ATTITUDE_LIMIT, S_CONTROL_DT, S_DECAY, S_FAULT_START, S_HOVER,
                                 S_ONE_MINUS_DECAY, S_OMEGA_MAX, S_OMEGA_MIN, S_POSITION_LIMIT,
                                 S_PROPELLER_RADIUS, S_SIGMA_ATTITUDE, S_SIGMA_POSITION, S_SIGMA_RATE,
                                 S_SIGMA_VELOCITY, S_SUBSTEP_DT, S_TAU, _apply_damage, _plant_ok,
                                 _set_rotor_gear, fused_multiply_add, rotor_mean_square)
from mjcsd.flight.paper_sensing import euler_from_quaternion, ned_quaternion, rotation_from_euler
from mjcsd.systems.sensing import gyro_chain_step, telemetry_step

F_PREROLL = 10  # gyro samples fed at rest before the flight
N_REAL_FLAGS = 11
NOISE_PER_STEP = 13

# Log columns of the real chain: the paper chain's first 39 (`mjcsd.flight.kernel.L_*`), then
R_GYRO = 39  # 9: gyro averaged (3), after the RPM notches (3), after the gyro low-pass (3) [rad/s]
R_TELEMETRY = 48  # 8: decoded telemetry (4), INDI's synchronous low-pass of it (4) [rad/s]
R_MOTOR_HZ = 56  # 4: the RPM filter's low-passed motor frequencies [Hz]
REAL_LOG_WIDTH = 60


@njit
def _true_state(qpos, qvel, scratch, out):
    """NED position, NED velocity, Euler angles, FRD rates (the plant's true state)."""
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


@njit
def _measure_real(true_state, noise, gyro_out, telemetry_out, settings, measurement):
    """INDI's measurement: noisy point samples of position, velocity and attitude, the gyro after
    the RPM notches, the decoded telemetry."""
    sp = settings[S_SIGMA_POSITION]
    sv = settings[S_SIGMA_VELOCITY]
    sa = settings[S_SIGMA_ATTITUDE]
    for i in range(3):
        measurement[i] = true_state[i] + sp * noise[i]
        measurement[3 + i] = true_state[3 + i] + sv * noise[3 + i]
    roll = true_state[6] + sa * noise[6]
    pitch = true_state[7] + sa * noise[7]
    yaw = (true_state[8] + sa * noise[8] + math.pi) % (2.0 * math.pi) - math.pi
    rotation_from_euler(roll, pitch, yaw, measurement, 6)
    for i in range(3):
        measurement[15 + i] = gyro_out[3 + i]
    for i in range(4):
        measurement[18 + i] = telemetry_out[i]


@njit
def run_real_craft_flight(model, data, qpos, qvel, act, ctrl, warnings, gear,
                          rotor_actuators, lag_adr, damage_ids, rotor_gear_fault, damage_coefficients, spin,
                          substep_times, settings, flags, references, noise, gyro_noise, uniforms,
                          indi_params, indi_state, gyro_params, gyro_state, telemetry_params, telemetry_state,
                          log, info):
    """Fly one real-craft flight (module docstring); returns (outcome code, logged rows).

    Arguments as `mjcsd.flight.kernel.run_flight`'s, plus `gyro_noise` (preroll + steps x
    substeps, 3) standard normals, `uniforms` (steps, 4), the gyro chain's and the telemetry's
    params and states (`mjcsd.systems.sensing`); `references` (steps + 1, 14) at the INDI steps.
    """
    steps = flags[F_STEPS]
    substeps = flags[F_SUBSTEPS]
    log_every = flags[F_LOG_EVERY]
    mode = flags[F_ROTOR_MODE]
    dt = settings[S_CONTROL_DT]
    h = settings[S_SUBSTEP_DT]
    tau = settings[S_TAU]
    decay = settings[S_DECAY]
    rise = settings[S_ONE_MINUS_DECAY]
    low = settings[S_OMEGA_MIN]
    high = settings[S_OMEGA_MAX]
    sr = settings[S_SIGMA_RATE]
    position_limit = settings[S_POSITION_LIMIT]
    attitude_limit = settings[S_ATTITUDE_LIMIT]
    turn = 2.0 * math.pi

    omega = np.full(4, settings[S_HOVER])
    angles = np.zeros(4)
    command = np.full(4, settings[S_HOVER])
    offset = np.zeros(4)
    measurement = np.zeros(M_SIZE)
    true_state = np.zeros(12)
    scratch = np.zeros(8)
    loads = np.zeros(5)
    velocity = np.zeros(3)
    rates = np.zeros(3)
    gyro_out = np.zeros(9)
    telemetry_out = np.zeros(8)
    motor_hz = np.zeros(4)
    raw = np.zeros(4)
    fault_active = flags[F_FAULT_ACTIVE] != 0
    damage = flags[F_DAMAGE] != 0
    ripple_on = flags[F_RIPPLE] != 0
    clock = 0.0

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
        _true_state(qpos, qvel, scratch, true_state)
        _measure_real(true_state, noise[k], gyro_out, telemetry_out, settings, measurement)
        status = indi_step(indi_params, indi_state, measurement, references[k], raw)
        if status != 0:
            info[0] = clock
            info[1] = k
            return (DIVERGED_MEASUREMENT if status == 1 else BAD_REFERENCE), row
        for i in range(4):
            if not math.isfinite(raw[i]):
                info[0] = clock
                info[1] = k
                return DIVERGED_COMMAND, row

        # ---- plant: substeps with the gyro chain sampling every one
        for i in range(4):
            c = raw[i]
            command[i] = low if c < low else (high if c > high else c)
        if not fault_active and clock >= settings[S_FAULT_START] - 1e-9:
            _set_rotor_gear(gear, rotor_actuators, rotor_gear_fault)
            fault_active = True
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
        vibrating = damage and fault_active
        for j in range(substeps):
            if mode == MEAN_SQUARE:
                for i in range(4):
                    ctrl[rotor_actuators[i, 0]] = rotor_mean_square(command[i], offset[i], j * h, h, tau)
            if vibrating:
                _apply_damage(j, mode, qpos, qvel, ctrl, gear, rotor_actuators, damage_ids, damage_coefficients,
                              ripple_on, settings[S_PROPELLER_RADIUS], rotor_gear_fault, command, offset, angles,
                              spin, substep_times, tau, h, loads, velocity)
            mj_step(model, data)
            # ---- the real craft's gyro: sampled every physics step
            rates[0] = qvel[3] + sr * gyro_noise[sample, 0]
            rates[1] = -qvel[4] + sr * gyro_noise[sample, 1]
            rates[2] = -qvel[5] + sr * gyro_noise[sample, 2]
            sample += 1
            gyro_chain_step(gyro_params, gyro_state, rates, motor_hz, gyro_out)
        for i in range(4):
            c = command[i]
            d = offset[i]
            omega[i] = c + d * decay
            angles[i] = (angles[i] + spin[i] * (c * dt + d * tau * rise)) % turn
        clock += dt
        if not _plant_ok(qpos, qvel, act, omega, warnings):
            info[0] = clock
            info[1] = k
            return DIVERGED_PLANT, row

        # ---- log (1 kHz) and loss-of-control check
        if (k + 1) % log_every != 0:
            continue
        _true_state(qpos, qvel, scratch, true_state)
        out = log[row]
        for i in range(12):
            out[i] = true_state[i]
        for i in range(4):
            out[12 + i] = omega[i]
            out[16 + i] = 0.0  # (the blackbox's rotor speeds, filled in from the telemetry afterwards)
            out[20 + i] = command[i]
            out[24 + i] = angles[i]
            out[R_MOTOR_HZ + i] = motor_hz[i]
        for i in range(7):
            out[28 + i] = qpos[i]
        for i in range(9):
            out[R_GYRO + i] = gyro_out[i]
        for i in range(8):
            out[R_TELEMETRY + i] = telemetry_out[i]
        reference = references[k + 1]
        e0 = true_state[0] - reference[0]
        e1 = true_state[1] - reference[1]
        e2 = true_state[2] - reference[2]
        error = math.sqrt(fused_multiply_add(e2, e2, fused_multiply_add(e1, e1, e0 * e0)))
        out[35] = reference[0]
        out[36] = reference[1]
        out[37] = reference[2]
        out[38] = error
        row += 1
        if not error <= position_limit:
            info[0] = clock
            info[1] = k
            return LOC_POSITION, row
        if abs(true_state[6]) > attitude_limit or abs(true_state[7]) > attitude_limit:
            info[0] = clock
            info[1] = k
            return LOC_ATTITUDE, row
    info[0] = clock
    info[1] = steps
    return NOMINAL, row


def fly_real_craft(config, seed: int, profile, *, damage=None, parameters=None, physics_rate_hz=None,
                   trajectory=None, started: float):
    """`mjcsd.flight.fly_compiled` for an `IndiflightProfile` chain (module docstring)."""
    import dataclasses
    import functools
    import time as _time

    import mujoco

    from mjcsd.control.indi_kernel import new_indi_state, pack_indi
    from mjcsd.episode import DIVERGED, EpisodeRecord, IndicatorSettings, _indicator
    from mjcsd.flight import loop
    from mjcsd.studies.quadrotor import (ATTITUDE_LIMIT_DEG, LOSS_OF_CONTROL, POSITION_ERROR_LIMIT_M,
                                         ROTOR_CHANNELS, TRACKED)
    from mjcsd.systems import sensing
    from mjcsd.systems.quadrotor import (HOVER_KEY, IMBALANCE_ACTUATORS, MOMENT_ACTUATORS, THRUST_ACTUATORS,
                                         THRUST_CROSS_ACTUATORS, THRUST_SQUARE_ACTUATORS, _rotor_gear,
                                         _spin_sign, ned_to_world)
    from mjcsd.systems.quadrotor_parameters import QuadrotorSensing

    coefficients = loop._damage_coefficients(damage, parameters)
    limits = config.rotor_limits()
    limits = dataclasses.replace(limits, omega_max=limits.omega_max * math.sqrt(profile.indi_output_limit))
    indi_config = config.indi_config()
    if trajectory is None:
        trajectory = loop._configured_trajectory(config.trajectory, config.speed_reading, config.climb_rate_m_s)
    indi_rate = profile.indi_rate_hz
    control_dt = 1.0 / indi_rate
    physics_rate_hz = float(profile.gyro_rate_hz if physics_rate_hz is None else physics_rate_hz)
    substeps = physics_rate_hz / indi_rate
    if not (math.isfinite(substeps) and substeps >= 1 and abs(substeps - round(substeps)) < 1e-9):
        raise ValueError(f"physics_rate_hz must be a multiple of the {indi_rate:g} Hz INDI rate, got {physics_rate_hz!r}")
    substeps = int(round(substeps))
    gyro_params = sensing.pack_gyro_chain(profile, physics_rate_hz)  # checks the rates fit the gyro chain
    log_every = int(round(indi_rate / profile.log_rate_hz))
    steps = int(round(config.duration_s / control_dt))
    steps -= steps % log_every
    if steps < log_every:
        raise ValueError(f"duration_s={config.duration_s} is shorter than one log period")

    damaged = tuple(i + 1 for i in range(4) if np.any(coefficients[i, :, 0:3] != 0.0))
    model, data = loop._flight_model(parameters, physics_rate_hz, damaged, False, "Euler")
    actuator = functools.partial(mujoco.mj_name2id, model, mujoco.mjtObj.mjOBJ_ACTUATOR)
    rotor_actuators = np.array([[actuator(THRUST_ACTUATORS[i]), actuator(THRUST_CROSS_ACTUATORS[i]),
                                 actuator(THRUST_SQUARE_ACTUATORS[i])] for i in range(4)], dtype=np.int64)
    lag_adr = np.full((4, 2), -1, dtype=np.int64)
    damage_ids = np.full((4, 4), -1, dtype=np.int64)
    for rotor in damaged:
        damage_ids[rotor - 1] = [actuator(name) for name in IMBALANCE_ACTUATORS[rotor - 1] + MOMENT_ACTUATORS[rotor - 1]]
    lambdas = config.effectiveness_per_rotor()
    gear_healthy = np.array([_rotor_gear(parameters, i, 1.0) for i in range(4)])
    gear_fault = np.array([_rotor_gear(parameters, i, lambdas[i]) for i in range(4)])
    fault_active = config.fault_start_s <= 0.0

    references = loop._references(trajectory, steps, control_dt)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOVER_KEY))
    data.qpos[0:3] = ned_to_world(references[0, 0:3])
    yaw = float(references[0, 12])
    data.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, -math.sin(yaw / 2))
    data.qvel[:] = 0.0
    for i in range(4):
        for actuator_id in rotor_actuators[i]:
            if actuator_id >= 0:
                model.actuator_gear[actuator_id] = gear_fault[i] if fault_active else gear_healthy[i]
    data.ctrl[rotor_actuators[:, 0]] = parameters.hover_rotor_speed() ** 2
    mujoco.mj_forward(model, data)

    sensing_noise = QuadrotorSensing()
    preroll = substeps // 2
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(steps * NOISE_PER_STEP).reshape(steps, NOISE_PER_STEP)
    gyro_noise = rng.standard_normal((preroll + steps * substeps) * 3).reshape(-1, 3)
    uniforms = (rng.random(steps * 4).reshape(steps, 4) if profile.telemetry_dropout_probability > 0
                else np.ones((steps, 4)))
    sync = sensing.indi_sync_lowpass(profile)
    indi_params = pack_indi(parameters, limits, indi_config, control_dt, rate_filter=sync, force_filter=sync)
    indi_state = new_indi_state(indi_params)
    telemetry_params = sensing.pack_telemetry(profile)

    from mjcsd.flight import kernel

    settings = np.zeros(kernel.N_SETTINGS)
    settings[S_CONTROL_DT] = control_dt
    settings[S_TAU] = parameters.motor_tau
    decay = math.exp(-control_dt / parameters.motor_tau)
    settings[S_DECAY] = decay
    settings[S_ONE_MINUS_DECAY] = 1.0 - decay
    settings[S_OMEGA_MIN] = limits.omega_min
    settings[S_OMEGA_MAX] = limits.omega_max
    settings[S_FAULT_START] = config.fault_start_s
    settings[S_SIGMA_POSITION] = sensing_noise.sigma_position
    settings[S_SIGMA_VELOCITY] = sensing_noise.sigma_velocity
    settings[S_SIGMA_ATTITUDE] = sensing_noise.sigma_attitude
    settings[S_SIGMA_RATE] = sensing_noise.sigma_rate
    settings[S_POSITION_LIMIT] = float(POSITION_ERROR_LIMIT_M)
    settings[S_ATTITUDE_LIMIT] = math.radians(ATTITUDE_LIMIT_DEG)
    settings[S_HOVER] = parameters.hover_rotor_speed()
    h = control_dt / substeps
    settings[S_SUBSTEP_DT] = h
    flags = np.zeros(N_REAL_FLAGS, dtype=np.int64)
    flags[F_STEPS] = steps
    flags[F_SUBSTEPS] = substeps
    flags[F_LOG_EVERY] = log_every
    flags[F_ROTOR_MODE] = MEAN_SQUARE
    flags[F_FAULT_ACTIVE] = 1 if fault_active else 0
    flags[F_DAMAGE] = 1 if damaged else 0
    flags[F_RIPPLE] = 1 if np.any(coefficients[:, :, 2] != 0.0) else 0
    flags[F_PREROLL] = preroll
    settings[S_PROPELLER_RADIUS] = damage.propeller.radius_m if flags[F_RIPPLE] else 0.0
    t_mid = (np.arange(substeps) + 0.5) * h
    decay_mid = np.exp(-t_mid / parameters.motor_tau)
    substep_times = np.vstack([t_mid, decay_mid, 1.0 - decay_mid])

    rows_max = steps // log_every
    log = np.empty((rows_max, REAL_LOG_WIDTH))
    info = np.zeros(2)
    code, rows = run_real_craft_flight(
        model._address, data._address, data.qpos, data.qvel, data.act, data.ctrl, data.warning.number,
        model.actuator_gear, rotor_actuators, lag_adr, damage_ids, gear_fault, coefficients, _spin_sign(),
        substep_times, settings, flags, references, noise, gyro_noise, uniforms, indi_params, indi_state,
        gyro_params, sensing.new_gyro_chain_state(gyro_params), telemetry_params,
        sensing.new_telemetry_state(telemetry_params), log, info)

    outcome, failure_time, failure_reason, criterion = TRACKED, None, None, None
    step = int(info[1])
    t_next = (step + 1) * control_dt
    if code in (LOC_POSITION, LOC_ATTITUDE):
        criterion = "position_error" if code == LOC_POSITION else "attitude"
        outcome, failure_time, failure_reason = LOSS_OF_CONTROL, t_next, LOSS_OF_CONTROL
    elif code == DIVERGED_MEASUREMENT:
        outcome, failure_time = DIVERGED, t_next
        failure_reason = f"measurement at t={float(info[0])!r} holds NaN or inf"
    elif code == DIVERGED_COMMAND:
        outcome, failure_time = DIVERGED, t_next
        failure_reason = f"controller returned a non-finite command at t={step * control_dt:.3f} s"
    elif code == DIVERGED_PLANT:
        outcome, failure_time = DIVERGED, t_next
        failure_reason = "plant numerics failed (NaN or simulator warning)"
    elif code == BAD_REFERENCE:
        raise ValueError("reference holds NaN or inf")

    log = log[:rows]
    log[:, 16:20] = sensing.log_rotor_speeds(log[:, R_TELEMETRY:R_TELEMETRY + 8], profile)
    fields = dict(loop.LOG_FIELDS)
    fields.update({"gyro_averaged": (R_GYRO, 3), "gyro_after_rpm": (R_GYRO + 3, 3),
                   "gyro_filtered": (R_GYRO + 6, 3), "rotor_speeds_telemetry": (R_TELEMETRY, 4),
                   "rotor_speeds_indi_filtered": (R_TELEMETRY + 4, 4), "rpm_filter_motor_hz": (R_MOTOR_HZ, 4)})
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
