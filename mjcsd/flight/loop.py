"""`fly_compiled`: one quadrotor flight through the compiled loop (`mjcsd.flight.kernel`).

It prepares what the kernel needs in Python (the MuJoCo model and its reset, the controller's
packed settings, the reference at every controller step, the whole flight's measurement noise
drawn up front), runs the kernel once, and builds the same `EpisodeRecord` as
`mjcsd.studies.quadrotor.run.fly_built` (log names, shapes and meaning, reference and error logs,
metadata, AC1 computed afterwards with `mjcsd.indicators`).

The noise: the plant draws, from `np.random.default_rng(seed)`, 12 standard normals at reset and
per control step (position, velocity, Euler angles, body rates), or 16 with the ESC telemetry
(one period jitter per rotor).  A Generator's normals do not depend on how they are batched, so
drawing (steps + 1) x 12 (or 16) at once gives the same numbers in the same order.

The builders (`flight_trajectory`, `mjcsd.flight.flight_plant.build_plant`, `_substep_count`,
`_plant_settings`, `monitor_buffers`, `add_monitor_record`, `_outcome`) serve the real craft's chain too
(`mjcsd.flight.real_craft.fly_real_craft`).
"""

from __future__ import annotations

import copy
import functools
import math
import time as _time

import mujoco
import numpy as np

from mjcsd.episode import DIVERGED, EpisodeRecord, _indicator
from mjcsd.flight._jit import compiled_loop_unavailable
# The plant's builders, re-exported here (where the real chain and the tests have found them).
from mjcsd.flight.flight_plant import (_base_model, _damage_coefficients, _damaged_rotors,  # noqa: F401
                                       build_plant, damage_metadata)
from mjcsd.parameters.quadrotor import CONTROL_RATE_HZ, EscTelemetry, QuadrotorParameters, QuadrotorSensing
from mjcsd.systems.quadrotor import PHYSICS_RATE_HZ, PHYSICS_RATE_WITH_VIBRATION_HZ, BladeImbalance, GyroFilter
from mjcsd.tasks.quadrotor import (ATTITUDE_LIMIT_DEG, LOSS_OF_CONTROL, POSITION_ERROR_LIMIT_M, ROTOR_INDICATOR,
                                   TRACKED, FlightConfig)

# The paper chain's log, in `QuadrotorPlant.log_row` order: name -> (first column, width) in the
# kernel's log rows (`mjcsd.flight.kernel.L_*`).
LOG_FIELDS = {
    "position_ned": (0, 3),
    "velocity_ned": (3, 3),
    "euler": (6, 3),
    "body_rates": (9, 3),
    "rotor_speeds": (12, 4),
    "rotor_speeds_measured": (16, 4),
    "rotor_commands": (20, 4),
    "rotor_angles": (24, 4),
    "qpos": (28, 7),
}
FILTER_FIELDS = {"body_rates_filtered": (39, 3), "velocity_filtered_ned": (42, 3)}
TASK_FIELDS = {"reference_position_ned": (35, 3), "position_error_m": (38, 1)}


class CompiledLoopUnavailable(RuntimeError):
    """The compiled loop cannot run here (numba missing or MuJoCo's library not bindable)."""


@functools.lru_cache(maxsize=64)
def _controller_description(parameters, limits, indi_config, control_dt: float) -> dict:
    from mjcsd.control.indi import CascadedINDI

    return CascadedINDI(parameters, limits, indi_config, control_dt).describe()


def controller_description(parameters, limits, indi_config, control_dt: float) -> dict:
    """`CascadedINDI.describe()` of the controller the flight runs (a fresh copy each call)."""
    return copy.deepcopy(_controller_description(parameters, limits, indi_config, control_dt))


@functools.lru_cache(maxsize=64)
def _packed_indi(parameters, limits, indi_config, control_dt: float) -> np.ndarray:
    from mjcsd.control.indi_kernel import pack_indi

    return pack_indi(parameters, limits, indi_config, control_dt)


@functools.lru_cache(maxsize=32)
def _configured_trajectory(name: str, speed_reading: str, climb_rate_m_s):
    return FlightConfig(trajectory=name, speed_reading=speed_reading, climb_rate_m_s=climb_rate_m_s).make_trajectory()


def _substep_count(physics_rate_hz: float, rate_hz: float, rate_name: str) -> int:
    """Physics substeps per controller step; a rate that is no multiple of `rate_hz` is refused."""
    substeps = physics_rate_hz / rate_hz
    if not (math.isfinite(substeps) and substeps >= 1 and abs(substeps - round(substeps)) < 1e-9):
        raise ValueError(
            f"physics_rate_hz must be a multiple of the {rate_hz:g} Hz {rate_name}, got {physics_rate_hz!r}")
    return int(round(substeps))


def _fault_settings(settings: np.ndarray, config, parameters: QuadrotorParameters) -> None:
    """The fault's ramp entries of the kernels' `settings` (`mjcsd.flight.kernel.S_FAULT_RAMP`,
    `S_THRUST_COEFFICIENT`, `S_EFFECTIVENESS`)."""
    from mjcsd.flight import kernel

    settings[kernel.S_FAULT_RAMP] = config.fault_ramp_s
    settings[kernel.S_THRUST_COEFFICIENT] = parameters.thrust_coefficient
    settings[kernel.S_EFFECTIVENESS:kernel.S_EFFECTIVENESS + 4] = config.effectiveness_per_rotor()


def _plant_settings(config, parameters: QuadrotorParameters, limits, damage, coefficients, *, control_dt: float,
                    substeps: int, steps: int, log_every: int, mode: int, fault_active: bool, damaged: tuple,
                    flag_count: int):
    """The kernels' float `settings` and integer `flags` (`mjcsd.flight.kernel.S_*`, `F_*`) both
    chains share, and the substep midpoints' `substep_times` (the plant's `_substep_times`); the
    chain sets its own entries after."""
    from mjcsd.flight import kernel

    sensing = QuadrotorSensing()
    settings = np.zeros(kernel.N_SETTINGS)
    settings[kernel.S_CONTROL_DT] = control_dt
    settings[kernel.S_TAU] = parameters.motor_tau
    decay = math.exp(-control_dt / parameters.motor_tau)
    settings[kernel.S_DECAY] = decay
    settings[kernel.S_ONE_MINUS_DECAY] = 1.0 - decay
    settings[kernel.S_OMEGA_MIN] = limits.omega_min
    settings[kernel.S_OMEGA_MAX] = limits.omega_max
    settings[kernel.S_FAULT_START] = config.fault_start_s
    _fault_settings(settings, config, parameters)
    settings[kernel.S_SIGMA_POSITION] = sensing.sigma_position
    settings[kernel.S_SIGMA_VELOCITY] = sensing.sigma_velocity
    settings[kernel.S_SIGMA_ATTITUDE] = sensing.sigma_attitude
    settings[kernel.S_SIGMA_RATE] = sensing.sigma_rate
    settings[kernel.S_POSITION_LIMIT] = float(POSITION_ERROR_LIMIT_M)
    settings[kernel.S_ATTITUDE_LIMIT] = math.radians(ATTITUDE_LIMIT_DEG)
    settings[kernel.S_HOVER] = parameters.hover_rotor_speed()
    h = control_dt / substeps
    settings[kernel.S_SUBSTEP_DT] = h
    flags = np.zeros(flag_count, dtype=np.int64)
    flags[kernel.F_STEPS] = steps
    flags[kernel.F_SUBSTEPS] = substeps
    flags[kernel.F_LOG_EVERY] = log_every
    flags[kernel.F_ROTOR_MODE] = mode
    flags[kernel.F_FAULT_ACTIVE] = 1 if fault_active else 0
    flags[kernel.F_DAMAGE] = 1 if damaged else 0
    flags[kernel.F_RIPPLE] = 1 if np.any(coefficients[:, :, 2] != 0.0) else 0
    settings[kernel.S_PROPELLER_RADIUS] = damage.propeller.radius_m if flags[kernel.F_RIPPLE] else 0.0
    t_mid = (np.arange(substeps) + 0.5) * h
    decay_mid = np.exp(-t_mid / parameters.motor_tau)
    substep_times = np.vstack([t_mid, decay_mid, 1.0 - decay_mid])
    return settings, flags, substep_times


def _outcome(code: int, info: np.ndarray, control_dt: float):
    """A kernel's outcome code as the record's (outcome, failure time, failure reason, loss-of-control
    criterion), as `run_episode` words them; a bad reference raises ValueError."""
    from mjcsd.flight import kernel

    outcome, failure_time, failure_reason, criterion = TRACKED, None, None, None
    step = int(info[1])
    t_next = (step + 1) * control_dt
    if code == kernel.LOC_POSITION or code == kernel.LOC_ATTITUDE:
        criterion = "position_error" if code == kernel.LOC_POSITION else "attitude"
        outcome, failure_time, failure_reason = LOSS_OF_CONTROL, t_next, LOSS_OF_CONTROL
    elif code == kernel.DIVERGED_MEASUREMENT:
        outcome, failure_time = DIVERGED, t_next
        failure_reason = f"measurement at t={float(info[0])!r} holds NaN or inf"
    elif code == kernel.DIVERGED_COMMAND:
        outcome, failure_time = DIVERGED, t_next
        failure_reason = f"controller returned a non-finite command at t={step * control_dt:.3f} s"
    elif code == kernel.DIVERGED_PLANT:
        outcome, failure_time = DIVERGED, t_next
        failure_reason = "plant numerics failed (NaN or simulator warning)"
    elif code == kernel.BAD_REFERENCE:
        raise ValueError("reference holds NaN or inf")
    return outcome, failure_time, failure_reason, criterion


def monitor_buffers(monitor, safe_mode, samples: int):
    """A loop's monitor inputs (`mjcsd.flight.kernel.build_flight_loop`): (alarm_settings,
    alarm_flags, monitor_log (samples, or 0 without a monitor, x MONITOR_LOG_WIDTH), alarm_info
    [-1, -1])."""
    from mjcsd.flight import monitor as flight_monitor

    alarm_settings, alarm_flags = flight_monitor.alarm_arrays(monitor, safe_mode)
    monitor_log = np.empty((samples if monitor is not None else 0, flight_monitor.MONITOR_LOG_WIDTH))
    return alarm_settings, alarm_flags, monitor_log, np.full(2, -1, dtype=np.int64)


def add_monitor_record(record_log: dict, metadata: dict, monitor, safe_mode, monitor_inputs, samples: int,
                       sample_times) -> None:
    """A record's monitor logs (``monitor_ac1``, ``monitor_value``, one row per monitored sample)
    and metadata (``monitor``, ``safe_mode``, ``alarm_index``, ``alarm_time_s``), when the monitor
    ran; `sample_times` the times of the monitored samples."""
    if monitor is None:
        return
    monitor_log, alarm_info = monitor_inputs[2], monitor_inputs[3]
    record_log["monitor_ac1"] = monitor_log[:samples, 0:4]
    record_log["monitor_value"] = monitor_log[:samples, 4]
    alarm_row = int(alarm_info[0])
    metadata["monitor"] = monitor.describe()
    metadata["safe_mode"] = None if safe_mode is None else safe_mode.describe()
    metadata["alarm_index"] = alarm_row if alarm_row >= 0 else None
    metadata["alarm_time_s"] = float(sample_times[alarm_row]) if alarm_row >= 0 else None


def fly_compiled(config, seed: int, *, chain=None, damage=None, parameters: QuadrotorParameters | None = None,
                 physics_rate_hz: float | None = None, trajectory=None, monitor=None,
                 safe_mode=None) -> EpisodeRecord:
    """Fly `config` (a `mjcsd.tasks.quadrotor.FlightConfig`) with `seed` through the compiled loop.

    `chain`: None for the paper's simulation chain (today's plant: 250 Hz point samples with the
    paper's noise, ESC telemetry unless `config.esc_telemetry` is False); a
    `mjcsd.systems.quadrotor.GyroFilter` for the paper chain with the vibration study's gyro
    low-pass at the physics rate; or a `mjcsd.systems.indiflight.IndiflightProfile` for the real
    craft's chain (`mjcsd.flight.real_craft`; `config.esc_telemetry` does not apply there, the
    profile's DShot telemetry does).
    `damage`: None, a `BladeImbalance` (the rotating mass imbalance) or a
    `mjcsd.systems.blade_damage.BladeDamage` (its hub loads: 1P..3P in-plane force and moment,
    the forward-flight thrust ripple), from `config.fault_start_s` on, like the plant's.  The
    thrust loss is always the config's (`FlightConfig.loss_of_effectiveness` on
    `damaged_rotor`): for a `BladeDamage` pass ``loss_of_effectiveness=damage.loss_of_effectiveness()``
    and ``damaged_rotor=damage.rotor``.
    `parameters`: the airframe (default the paper's), which the controller also takes as its
    nominal model, as `build_flight` does.  `physics_rate_hz`: paper chain, default 250 Hz, or
    4 kHz with damage or a gyro filter (the plant's defaults), a multiple of the 250 Hz control
    rate; real chain, default the profile's gyro rate.  `trajectory` replaces
    `config.make_trajectory()` (e.g. the Section IV lemniscate).  `chain`, `damage` and
    `physics_rate_hz` left None take the config's plant options (`FlightConfig.gyro_filter`,
    `vibration`, `physics_rate_hz`).

    `monitor`: a `mjcsd.flight.monitor.FlightMonitor`: the streaming AC1 of the four monitored
    rotor speeds (`record.monitored`, sample for sample) and its alarm rule at every monitored
    sample, in the loop; the record gains ``metadata["monitor"]`` (its settings),
    ``["alarm_index"]`` (the sample of `record.monitored` at the alarm, None if none),
    ``["alarm_time_s"]`` (its time, None if none) and the logs ``monitor_ac1`` (n, 4) (the
    streaming AC1 the monitor saw, equal to `record.ac1` to round-off for the record's own
    windows) and ``monitor_value`` (n,) (the value the rule watched), n the monitored samples.
    On the paper chain a sample is a log row; on the real chain, a sample of the 500 Hz blackbox
    rotor speeds (the profile's "decimate" resampling only: `mjcsd.flight.real_craft`), and the
    record's windows are the profile's (D = 6, W = 48: pass them to the monitor).  `safe_mode`: a
    `mjcsd.flight.monitor.SafeMode` (needs `monitor`): from the controller step after the
    alarm on, the reference slows down along the path (``reference_position_ned`` shows it,
    and the loss-of-control check measures the position error from it);
    ``metadata["safe_mode"]`` its settings.  With neither the flight is the one without them,
    to the bit.

    For the paper chain, returns the `EpisodeRecord` that `mjcsd.studies.quadrotor.run.fly_built`
    gives for the same flight (tests/test_flight_kernel.py).  Raises `CompiledLoopUnavailable`
    where numba is missing (use `fly_built`, the Python path).
    """
    started = _time.perf_counter()
    seed, parameters = _checked_inputs(config, seed, parameters)
    from mjcsd.flight import kernel
    from mjcsd.flight import monitor as flight_monitor
    from mjcsd.systems.indiflight import IndiflightProfile

    chain, damage, physics_rate_hz = _plant_options(config, chain, damage, physics_rate_hz)
    flight_monitor.alarm_arrays(monitor, safe_mode)  # (checks both)
    if isinstance(chain, IndiflightProfile):
        from mjcsd.flight.real_craft import fly_real_craft

        return fly_real_craft(config, seed, chain, damage=damage, parameters=parameters,
                              physics_rate_hz=physics_rate_hz, trajectory=trajectory, monitor=monitor,
                              safe_mode=safe_mode, started=started)
    gyro_filter = _checked_gyro_filter(chain)
    coefficients = _damage_coefficients(damage, parameters)
    limits, indi_config = config.rotor_limits(parameters), config.indi_config()
    trajectory = flight_trajectory(config, trajectory)
    control_dt = 1.0 / CONTROL_RATE_HZ
    physics_rate_hz, substeps, gyro_coefficients, steps = _paper_rates(config, damage, gyro_filter, physics_rate_hz,
                                                                       control_dt)
    plant = build_plant(config, parameters, coefficients, trajectory, steps, control_dt, physics_rate_hz)
    noise, settings, flags, substep_times = _paper_inputs(config, seed, parameters, limits, damage, coefficients,
                                                          plant, gyro_filter, gyro_coefficients, control_dt,
                                                          substeps, steps)
    indi_params = _packed_indi(parameters, limits, indi_config, control_dt).copy()
    log, monitored, info = _paper_outputs(steps)
    monitor_inputs = monitor_buffers(monitor, safe_mode, steps)
    code, rows = kernel.run_flight(
        *plant.arguments(coefficients, parameters), substep_times, settings, flags, plant.references, indi_params,
        _new_indi_state(indi_params), log, monitored, info, *monitor_inputs, noise)
    return _paper_record(config, seed, code, rows, info, log, monitored, monitor, safe_mode, monitor_inputs,
                         gyro_filter, damage, parameters, limits, indi_config, control_dt, started)


def _checked_inputs(config, seed, parameters):
    """`fly_compiled`'s checks of the loop, `config`, `seed` and `parameters` (default the
    paper's), in that order: (seed, parameters); `CompiledLoopUnavailable` without numba."""
    reason = compiled_loop_unavailable()
    if reason:
        raise CompiledLoopUnavailable(
            f"the compiled flight loop is unavailable: {reason}; fly with mjcsd.studies.quadrotor.run.fly_built")
    if not isinstance(config, FlightConfig):
        raise ValueError(f"config must be a FlightConfig, got {type(config).__name__}")
    if int(seed) != seed or int(seed) < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    parameters = parameters or QuadrotorParameters()
    if not isinstance(parameters, QuadrotorParameters):
        raise ValueError("parameters must be a QuadrotorParameters")
    return int(seed), parameters


def _checked_gyro_filter(chain):
    """The paper chain's `chain`: None or a `GyroFilter` (the real chain's profile went before)."""
    if chain is not None and not isinstance(chain, GyroFilter):
        raise ValueError("chain must be None (the paper's chain), a GyroFilter or an IndiflightProfile, "
                         f"got {type(chain).__name__}")
    return chain


def flight_trajectory(config, trajectory):
    """The flight's trajectory: `trajectory`, or the config's (`FlightConfig.make_trajectory`, kept)."""
    if trajectory is None:
        return _configured_trajectory(config.trajectory, config.speed_reading, config.climb_rate_m_s)
    return trajectory


def _new_indi_state(indi_params: np.ndarray) -> np.ndarray:
    from mjcsd.control.indi_kernel import new_indi_state

    return new_indi_state(indi_params)


def _paper_outputs(steps: int):
    """The paper chain's output buffers: the log (steps, LOG_WIDTH), its monitored rotor speeds
    (steps, 4) and `info` (the failure's time and step)."""
    from mjcsd.flight import kernel

    log = np.empty((steps, kernel.LOG_WIDTH))
    log[:, kernel.L_RATES_FILTERED:] = 0.0  # (kept 0 without a gyro filter)
    return log, np.empty((steps, 4)), np.zeros(2)


def _paper_rates(config, damage, gyro_filter, physics_rate_hz, control_dt: float):
    """The paper chain's (physics rate [Hz], substeps per controller step, the gyro filter's five
    coefficients (0 without one), controller steps)."""
    if physics_rate_hz is None:
        physics_rate_hz = _default_physics_rate(damage, gyro_filter)
    substeps = _substep_count(physics_rate_hz, CONTROL_RATE_HZ, "control rate")
    physics_rate_hz = float(physics_rate_hz)
    gyro_coefficients = (0.0,) * 5 if gyro_filter is None else gyro_filter.coefficients(physics_rate_hz)
    steps = int(round(config.duration_s / control_dt))
    if steps < 1:
        raise ValueError(f"duration_s={config.duration_s} is shorter than one control step")
    return physics_rate_hz, substeps, gyro_coefficients, steps


def _paper_inputs(config, seed: int, parameters, limits, damage, coefficients, plant, gyro_filter, gyro_coefficients,
                  control_dt: float, substeps: int, steps: int):
    """The paper chain's noise (the whole flight's, drawn up front: module docstring) and its
    `settings`, `flags` and `substep_times` (`_plant_settings` with the chain's entries)."""
    from mjcsd.flight import kernel

    telemetry = EscTelemetry() if config.esc_telemetry else None
    noise_size = 12 if telemetry is None else 16
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((steps + 1) * noise_size).reshape(steps + 1, noise_size)
    settings, flags, substep_times = _plant_settings(
        config, parameters, limits, damage, coefficients, control_dt=control_dt, substeps=substeps, steps=steps,
        log_every=1, mode=kernel.FILTER, fault_active=plant.fault_active, damaged=plant.damaged,
        flag_count=kernel.N_FLAGS)
    if telemetry is not None:
        settings[kernel.S_ESC_SCALE] = 2.0 * math.pi * 1e6 / telemetry.pole_pairs
        settings[kernel.S_ESC_JITTER] = telemetry.period_jitter_us
    settings[kernel.S_GYRO_B0:kernel.S_GYRO_B0 + 5] = gyro_coefficients
    flags[kernel.F_ESC_QUANTISE] = 1 if telemetry is not None and telemetry.quantise else 0
    flags[kernel.F_GYRO_FILTER] = 0 if gyro_filter is None else (6 if gyro_filter.filter_velocity else 3)
    flags[kernel.F_NOISE_SIZE] = noise_size
    return noise, settings, flags, substep_times


def _paper_record(config, seed: int, code: int, rows: int, info, log, monitored, monitor, safe_mode, monitor_inputs,
                  gyro_filter, damage, parameters, limits, indi_config, control_dt: float,
                  started: float) -> EpisodeRecord:
    """The paper chain's kernel outputs as the record `run_episode` and `fly_built` make."""
    outcome, failure_time, failure_reason, criterion = _outcome(code, info, control_dt)
    fields = dict(LOG_FIELDS)
    if gyro_filter is not None:
        fields["body_rates_filtered"] = FILTER_FIELDS["body_rates_filtered"]
        if gyro_filter.filter_velocity:
            fields["velocity_filtered_ned"] = FILTER_FIELDS["velocity_filtered_ned"]
    fields.update(TASK_FIELDS)
    # Views of the one log buffer (no copies): each field its own columns.
    record_log = {name: log[:rows, first] if name == "position_error_m" else log[:rows, first:first + width]
                  for name, (first, width) in fields.items()}
    signal = monitored[:rows]
    metadata = config.describe()
    metadata["loc_criterion"] = criterion
    metadata["controller"] = controller_description(parameters, limits, indi_config, control_dt)
    if not isinstance(damage, BladeImbalance):  # (the Python path's metadata has none for it)
        metadata.update(damage_metadata(damage, parameters))
    time = control_dt * np.arange(1, rows + 1)
    add_monitor_record(record_log, metadata, monitor, safe_mode, monitor_inputs, rows, time)
    return EpisodeRecord(
        outcome=outcome, nominal_outcome=TRACKED, failure_time_s=failure_time, failure_reason=failure_reason,
        time=time, log=record_log, monitored=signal,
        ac1=_indicator(signal, ROTOR_INDICATOR), indicator=ROTOR_INDICATOR, seed=seed,
        duration_s=float(config.duration_s), wall_time_s=_time.perf_counter() - started, metadata=metadata)


def flight_model(config, *, chain=None, damage=None, parameters: QuadrotorParameters | None = None,
                 physics_rate_hz: float | None = None) -> mujoco.MjModel:
    """A fresh copy of the MuJoCo model `fly_compiled` flies for these settings (for rendering a
    record: the same bodies, sites and actuators; its rotor gears are the healthy ones)."""
    from mjcsd.systems.indiflight import IndiflightProfile

    chain, damage, physics_rate_hz = _plant_options(config, chain, damage, physics_rate_hz)
    parameters = parameters or QuadrotorParameters()
    damaged = _damaged_rotors(_damage_coefficients(damage, parameters))
    if isinstance(chain, IndiflightProfile):
        rate = float(chain.gyro_rate_hz if physics_rate_hz is None else physics_rate_hz)
        return copy.copy(_base_model(parameters, rate, damaged, False, "Euler"))
    if physics_rate_hz is None:
        physics_rate_hz = _default_physics_rate(damage, chain)
    return copy.copy(_base_model(parameters, float(physics_rate_hz), damaged))


def _plant_options(config, chain, damage, physics_rate_hz):
    """The flight's plant options: the call's own, else the config's (`FlightConfig.gyro_filter`,
    `vibration`, `physics_rate_hz`), so `fly_compiled` and `flight_model` build the same model."""
    return (config.gyro_filter if chain is None else chain,
            config.vibration if damage is None else damage,
            config.physics_rate_hz if physics_rate_hz is None else physics_rate_hz)


def _default_physics_rate(damage, gyro_filter) -> float:
    """The paper chain's physics rate when none is named: the plant's 250 Hz, or its vibration rate
    when a damage load or a gyro filter needs the physics faster than the controller."""
    return PHYSICS_RATE_HZ if damage is None and gyro_filter is None else PHYSICS_RATE_WITH_VIBRATION_HZ
