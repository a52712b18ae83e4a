"""The compiled flight loop: physics substeps, sensing, INDI, failure checks, the recorder, the monitor.

One loop skeleton flies a whole quadrotor flight on flat float64 arrays, for either signal chain:
it calls MuJoCo's `mj_step` directly (`mjcsd.flight._mujoco`), the INDI kernel
(`mjcsd.control.indi_kernel.indi_step`) and the chain's own stages ("One loop" below).  Compiled
with the paper chain's stages it is `run_flight`, which `mjcsd.flight.loop.fly_compiled` feeds
and whose outputs it turns into an `EpisodeRecord`; with the real craft's it is
`mjcsd.flight.real_craft.run_real_craft_flight`.  On the paper chain the loop is the Python
path's (`mjcsd.episode.run_episode` with `QuadrotorPlant`, `CascadedINDI` and `QuadrotorTask`),
step for step and, where the arithmetic is the same, operation for operation:

    chain_start: INDI's measurement vector and the chain's working arrays (the paper chain: its
      first measurement)
    for each controller step k (t = k dt):
        chain_sense (the real chain: telemetry frame, INDI's measurement)
        command = INDI(measurement, reference(t))             non-finite input/output: diverged
        clip the command; switch the fault on when it is due
        for each physics substep j:                           (`substeps` per controller step)
            rotor thrust from the closed-form omega(t)        (mode FILTER or MEAN_SQUARE)
            damage hub loads for the substep                   (harmonic coefficients, if any)
            mj_step
            chain_substep (the paper chain: the `GyroFilter` sample of the vibration study;
                the real chain: its accelerometer and its gyro chain, every physics step)
        rotor speeds and angles in closed form at the end of the step
        numerics: state finite and no MuJoCo warning, else diverged
        chain_measure (the paper chain: the measurement, noise row k + 1, ESC telemetry)
        the reference at t = (k + 1) dt (the table's row, or the safe mode's warped one)
        every `log_every` steps: chain_log (the chain's columns and its monitored signal's
            sample, if this row has one), the log row's plant and task columns, the
            loss-of-control check, and at a monitored sample the monitor: streaming AC1 of the
            monitored signal, the alarm rule; on the alarm, the safe mode's reference from the
            next controller step on (`mjcsd.flight.monitor`)

Rates: the physics rate is `substeps` times the controller rate; the controller and the
chain's sensing before or after it run every controller step; the log and the loss-of-control
check every `log_every` controller steps; the monitor at every monitored sample (every log row
on the paper chain, every second one, the blackbox's 500 Hz, on the real chain).

One loop.  The skeleton (`_loop_template`) calls six stages, `STAGES`: `chain_start`,
`chain_sense`, `chain_command` (between the controller and the plant step: the real chain's
ESC command path), `chain_substep`, `chain_measure` and `chain_log`, njit kernels with fixed leading
parameters, then the chain's own inputs (the loop's last arguments: its noise, its sensing
kernels' params and states) and the working values `chain_start` returns.
`build_flight_loop(name, stages, digest, chain_size, work_size)` compiles the skeleton once per
chain: its source with the template's ``*chain`` and ``*work`` spelled out as that many plain
parameters and variables, the chain's stages bound as its globals, its own cache entry.  Plain
arrays, not tuples, because numba counts references: a tuple of arrays handed to a stage costs an
atomic increment and decrement per array and call, which the real chain, with its every physics
step, paid as +9 % CPU per flight (measured); and for the same reason the stages that run every
step are compiled without reference counts (`mjcsd.flight._jit.stage`: they allocate nothing
and borrow the loop's arrays).  Then a stage costs what its code written in the loop would, and a
chain pays nothing for the stages it does not use (measured against the two separate loops this
skeleton replaced, flights alternated in one process: CPU time per flight within 1 %, both
chains).  Each stage call stays within 30 arguments (`MAX_CALL_ARGUMENTS`; CPython compiles a
longer call through a tuple, `build_flight_loop` refuses a chain that needs one).  A chain's
stages are written once: this file's `_paper_*`, `mjcsd.flight.real_craft`'s `_real_*`.

Shared by both chains through the skeleton (`mjcsd.flight.plant_step`, with the flat layouts, the rotor
thrust and the damage hub loads): `new_plant_state` (the working arrays),
`controller_outcome` (INDI's status), `start_plant_step` (clipping, the fault, the rotor
offsets, the FILTER-mode writes), `rotor_mean_square` and `_apply_damage` (a substep's MEAN_SQUARE
thrust and damage loads), `end_plant_step` (the closed-form rotor speeds and angles), `_plant_ok` (the
numerics check), `log_plant` and `log_tracking` (a log row's plant and task columns, the
loss-of-control check), the monitor's kernels and `stop`; the stages of both use `true_state_of`
and `noisy_pose` (the true state and the noisy point samples).  `mjcsd.flight.loop` holds the
Python builders both share (model ids, gears, reset, settings, the monitor's buffers and record
entries, outcome).

Caching.  numba keys a cached function on its own file only (`mjcsd.control.indi_kernel`,
"Caching"): a cached loop keeps its old copy of a kernel from another file when that file
changes.  Each chain's loop therefore closes over the `source_digest` of the modules whose
kernels it and its stages call (numba's cache key includes a closure's values, not the globals
the stages are bound as), so that a change there recompiles it: the paper chain's stages are in
this file (whose stamp numba checks, the skeleton's file), the real chain's digest covers
`mjcsd.flight.real_craft` itself, its stages' file.  The stages are not cached on their own
(`mjcsd.flight._jit.stage` and `loop_part`): compiled only inside their chain's loop, they live in
its cache entry, under its digest; cached on their own file, they would keep their old copy of
the plant step's or the sensing kernels' code, and a loop compiled anew would link it in.  The
plant step's kernels are cached, each closing over the digest of the files it calls into
(`mjcsd.flight.plant_step`, "Caching").  tests/test_kernel_cache_keys.py checks every cached
kernel of the package for such a digest.
"""

from __future__ import annotations

import inspect

import numpy as np

from mjcsd.control import indi_kernel
from mjcsd.control.indi_kernel import indi_step
from mjcsd.flight import monitor as flight_monitor
from mjcsd.flight import paper_sensing, plant_step
from mjcsd.flight._jit import loop_part, njit, stage
from mjcsd.flight._mujoco import mj_step
from mjcsd.flight.monitor import (A_SPEED_FRACTION, A_TRANSITION, AF_ON, AF_SAFE_MODE, alarm_step, monitor_push,
                                  new_monitor_state, warped_reference)
# The plant step's layouts and kernels, re-exported here, where the chains, the Gymnasium plant and
# the tests have always found them.
from mjcsd.flight.plant_step import (BAD_REFERENCE, DIVERGED_COMMAND, DIVERGED_MEASUREMENT, DIVERGED_PLANT, FILTER,
                                     F_DAMAGE, F_ESC_QUANTISE, F_FAULT_ACTIVE, F_GYRO_FILTER, F_LOG_EVERY,
                                     F_NOISE_SIZE, F_RIPPLE, F_ROTOR_MODE, F_STEPS, F_SUBSTEPS, LOC_ATTITUDE,
                                     LOC_POSITION, LOG_WIDTH, L_ANGLES, L_COMMANDS, L_ERROR, L_EULER, L_POSITION,
                                     L_QPOS, L_RATES, L_RATES_FILTERED, L_REFERENCE, L_ROTOR_MEASURED, L_ROTOR_SPEEDS,
                                     L_VELOCITY, L_VELOCITY_FILTERED, MEAN_SQUARE, M_SIZE, NOMINAL, N_FLAGS,
                                     N_SETTINGS, S_ATTITUDE_LIMIT, S_CONTROL_DT, S_DECAY, S_EFFECTIVENESS,
                                     S_ESC_JITTER, S_ESC_SCALE, S_FAULT_RAMP, S_FAULT_START, S_GYRO_B0, S_HOVER,
                                     S_OMEGA_MAX, S_OMEGA_MIN, S_ONE_MINUS_DECAY, S_POSITION_LIMIT,
                                     S_PROPELLER_RADIUS, S_SIGMA_ATTITUDE, S_SIGMA_POSITION, S_SIGMA_RATE,
                                     S_SIGMA_VELOCITY, S_SUBSTEP_DT, S_TAU, S_THRUST_COEFFICIENT, controller_outcome,
                                     end_plant_step, log_plant, log_tracking, new_plant_state, noisy_pose, ramp_gears,
                                     ramped_effectiveness, rotor_mean_square, start_plant_step, stop, true_state_of,
                                     _apply_damage, _body_velocity, _gyro_input, _measure, _plant_ok,
                                     _set_rotor_gear)  # noqa: F401
from mjcsd.maths import dshot
# The digest of a cached kernel's callees' files ("Caching"), written once at the bottom layer and
# re-exported here, where the chains and the Gymnasium plant find it.
from mjcsd.maths._jit import source_digest  # noqa: F401
from mjcsd.systems import blade_damage, blade_loads, quadrotor_faults


# ---------------------------------------------------------------------------------------------
# The loop skeleton, one for both chains, with the chain's stages plugged in ("One loop")


def _loop_template(callee_digest):
    """The loop skeleton: `flight_loop`, a closure over the cache digest, whose chain stages
    (`STAGES`: `chain_start`, `chain_sense`, `chain_command`, `chain_substep`, `chain_measure`,
    `chain_log`) are
    globals that `build_flight_loop` binds per chain (module docstring, "One loop")."""
    # Long on purpose: the whole flight in one compiled loop (a split would cost calls per
    # physics step); the stages are the plant step's kernels (`plant_step`) and the chain's, in order.

    def flight_loop(model, data, qpos, qvel, act, ctrl, warnings, gear,
                    rotor_actuators, lag_adr, damage_ids, rotor_gear_fault,
                    damage_coefficients, spin, substep_times, settings, flags,
                    references, indi_params, indi_state, log, monitored, info,
                    alarm_settings, alarm_flags, monitor_log, alarm_info, *chain):
        """Fly one flight (module docstring).  Returns (outcome code, logged rows).

        `model`, `data`: the `_address` of the MjModel / MjData; `qpos` ... `gear` views of their
        arrays.  `rotor_actuators` (4, 3) each rotor's thrust, cross and square actuator ids (-1
        where absent), `lag_adr` (4, 2) the activation addresses of the cross and square
        actuators; `damage_ids` (4, 4) ctrl ids of each rotor's hub force
        x, y and moment x, y (-1: none).  `rotor_gear_fault` (4, 6) the rotors' gears with the
        fault.  `damage_coefficients` (4, 3, 6) per rotor.  `spin` (4,) rotor spin signs about
        z-up.  `substep_times` (3, substeps): midpoint times, e^(-t/tau), 1 - e^(-t/tau) there.
        `references` (steps + 1, 14) the reference at t = k dt.  `log` (rows, the chain's log
        width) is filled up to the returned row count, `monitored` (samples, 4) with the chain's
        monitored signal (a sample at every log row where `chain_log` says so: every row on the
        paper chain); `info` gets [time of the plant clock at the failure, controller step of
        the failure].  The monitor (`mjcsd.flight.monitor`, off where alarm_flags[AF_ON] is 0):
        `alarm_settings`, `alarm_flags` its settings, `monitor_log` (samples,
        MONITOR_LOG_WIDTH) gets each monitored sample's four AC1 and the rule's watched value,
        `alarm_info` (2,) [the alarm's sample, its controller step] (-1: none).  Then the
        chain's own inputs, which its stages read (its noise, its sensing kernels' params and
        states; `build_flight_loop`).
        """
        callee_digest  # part of numba's cache key (module docstring, "Caching")
        steps = flags[F_STEPS]
        substeps = flags[F_SUBSTEPS]
        log_every = flags[F_LOG_EVERY]
        mode = flags[F_ROTOR_MODE]
        h = settings[S_SUBSTEP_DT]
        tau = settings[S_TAU]
        propeller_radius = settings[S_PROPELLER_RADIUS]

        (omega, angles, command, offset, raw, measurement, loads, velocity, scratch,
         fault_active, damage, ripple_on) = new_plant_state(settings, flags)
        gear_now = rotor_gear_fault.copy()  # the gears in force once the fault is on (a ramp changes them)
        true_state = np.zeros(16)  # the true state (`true_state_of`), then the paper chain's measured speeds
        signal = np.zeros(4)  # the monitored signal's sample of a log row
        clock = 0.0  # the plant's time, a running sum of control_dt as the plant keeps it
        dt = settings[S_CONTROL_DT]
        reference = references[0].copy()  # the reference at the present controller step's time
        monitoring = alarm_flags[AF_ON] != 0
        safe_mode = alarm_flags[AF_SAFE_MODE] != 0
        raw_samples, monitor_values, monitor_sums, counters = new_monitor_state(alarm_flags)
        ac1 = np.zeros(4)
        warping = False  # the safe mode's reference, from the step after the alarm on
        alarm_step_row = 0  # t_a / dt

        # ---- the chain's start: its working arrays and settings (and the paper chain's first measurement)
        # (its measurement vector first: the real chain's is longer with accelerometer thrust feedback)
        measurement, *work, = chain_start(qpos, qvel, omega, settings, flags, scratch, measurement,  # noqa: F821
                                          true_state, *chain)

        row = 0
        sample = 0  # monitored samples
        for k in range(steps):
            # ---- the chain's sensing before the controller (the real chain's), the controller
            chain_sense(k, qpos, qvel, omega, settings, flags, scratch, measurement, true_state, *chain,  # noqa: F821
                        *work)
            status = indi_step(indi_params, indi_state, measurement, reference, raw)
            code = controller_outcome(status, raw)
            if code != NOMINAL:
                return stop(info, clock, k, code, row)
            # ---- the chain's command path from the controller to the rotors (the real chain's ESC)
            chain_command(k, raw, settings, flags, *chain, *work)  # noqa: F821

            # ---- plant step (`QuadrotorPlant.step`), the chain's sensing after every physics step
            fault_active = start_plant_step(raw, settings, mode, clock, fault_active, omega, command, offset, ctrl, act,
                                            gear, rotor_actuators, lag_adr, rotor_gear_fault, gear_now)
            vibrating = damage and fault_active
            for j in range(substeps):
                if mode == MEAN_SQUARE:  # (written out: the loop runs every substep)
                    for i in range(4):
                        ctrl[rotor_actuators[i, 0]] = rotor_mean_square(command[i], offset[i], j * h, h, tau)
                if vibrating:
                    _apply_damage(j, mode, qpos, qvel, ctrl, gear, rotor_actuators, damage_ids, damage_coefficients,
                                  ripple_on, propeller_radius, gear_now, command, offset, angles, spin,
                                  substep_times, tau, h, loads, velocity)
                mj_step(model, data)
                chain_substep(k, j, qpos, qvel, settings, flags, *chain, *work)  # noqa: F821
            end_plant_step(settings, command, offset, spin, omega, angles)
            clock += settings[S_CONTROL_DT]

            if not _plant_ok(qpos, qvel, act, omega, warnings):
                return stop(info, clock, k, DIVERGED_PLANT, row)
            # ---- the chain's sensing after the plant step (the paper chain's), the next reference
            chain_measure(k, qpos, qvel, omega, settings, flags, scratch, measurement, true_state,  # noqa: F821
                          *chain, *work)
            if warping:
                warped_reference(references, dt, alarm_step_row, k + 1, alarm_settings[A_SPEED_FRACTION],
                                 alarm_settings[A_TRANSITION], reference)
            else:
                for i in range(14):
                    reference[i] = references[k + 1, i]

            # ---- recorder and loss-of-control check (`QuadrotorTask.failure` at t = (k + 1) dt)
            if (k + 1) % log_every != 0:
                continue
            out = log[row]
            sampled = chain_log(out, row, qpos, qvel, settings, flags, scratch, true_state, indi_state,  # noqa: F821
                                signal, *chain, *work)
            log_plant(out, true_state, omega, command, angles, qpos)
            code = log_tracking(out, true_state, reference, settings)
            if sampled:
                for i in range(4):
                    monitored[sample, i] = signal[i]
                # ---- the monitor: streaming AC1, the alarm rule, the safe mode from the next step on
                if monitoring:
                    monitor_push(signal, raw_samples, monitor_values, monitor_sums, counters, alarm_settings,
                                 alarm_flags, ac1)
                    value, alarm = alarm_step(ac1, counters, alarm_settings, alarm_flags)
                    for i in range(4):
                        monitor_log[sample, i] = ac1[i]
                    monitor_log[sample, 4] = value
                    if alarm:
                        alarm_info[0] = sample
                        alarm_info[1] = k
                        if safe_mode:
                            warping = True
                            alarm_step_row = k + 1
                            warped_reference(references, dt, alarm_step_row, k + 1,
                                             alarm_settings[A_SPEED_FRACTION], alarm_settings[A_TRANSITION],
                                             reference)
                sample += 1
            row += 1
            if code != NOMINAL:
                return stop(info, clock, k, code, row)
        return stop(info, clock, steps, NOMINAL, row)

    return flight_loop


STAGES = ("chain_start", "chain_sense", "chain_command", "chain_substep", "chain_measure", "chain_log")
STAGE_PARAMETERS = 10  # the most leading parameters of a stage (`chain_log`'s)
# CPython compiles a call of more than 30 arguments as a call with *args (its compiler's
# STACK_USE_GUIDELINE), which numba lowers through a tuple: a reference count per array and call
MAX_CALL_ARGUMENTS = 30


def build_flight_loop(name: str, stages: dict, callee_digest: str, chain_size: int, work_size: int):
    """The compiled loop of one chain: the skeleton (`_loop_template`) with `stages` (the njit
    kernels named in `STAGES`) bound as its globals, its `chain_size` inputs and the `work_size`
    working values `chain_start` returns as plain arguments and variables, compiled as `name`
    (its cache entry's name), closing over `callee_digest` (the digest of every module whose
    kernels it calls, the chain's own stage module included: module docstring, "Caching")."""
    if sorted(stages) != sorted(STAGES):
        raise ValueError(f"a chain's stages are {', '.join(STAGES)}, got {', '.join(sorted(stages))}")
    if STAGE_PARAMETERS + chain_size + work_size > MAX_CALL_ARGUMENTS:
        raise ValueError(f"a chain's inputs and working values are at most "
                         f"{MAX_CALL_ARGUMENTS - STAGE_PARAMETERS} together, got {chain_size} + {work_size}")
    lines, first = inspect.getsourcelines(_loop_template)
    source = "".join(lines)
    # the template's `*chain` and `*work` spelled out (same lines: tracebacks point into this file)
    source = source.replace("*chain", ", ".join(f"chain_{i}" for i in range(chain_size)))
    source = source.replace("*work", ", ".join(f"work_{i}" for i in range(work_size)))
    namespace = dict(globals())
    namespace.update(stages)
    exec(compile("\n" * (first - 1) + source, __file__, "exec"), namespace)
    function = namespace["_loop_template"](callee_digest)
    function.__name__ = name
    function.__qualname__ = name
    return njit(function)


# ---------------------------------------------------------------------------------------------
# The paper chain's stages: point samples at the control rate, the vibration study's gyro filter


@loop_part
def _paper_start(qpos, qvel, omega, settings, flags, scratch, measurement, true_state, noise):
    """The gyro filter's working arrays (input, its two states, output) at steady state at the
    present rates (the plant's `_reset_filter`), and the reset's measurement (noise row 0)."""
    gyro = flags[F_GYRO_FILTER]
    b1 = settings[S_GYRO_B0 + 1]
    b2 = settings[S_GYRO_B0 + 2]
    a1 = settings[S_GYRO_B0 + 3]
    a2 = settings[S_GYRO_B0 + 4]
    x = np.zeros(6)
    state1 = np.zeros(6)
    state2 = np.zeros(6)
    filtered = np.zeros(6)
    if gyro > 0:
        _gyro_input(qvel, x)
        for i in range(gyro):
            state1[i] = (b1 - a1 + b2 - a2) * x[i]
            state2[i] = (b2 - a2) * x[i]
            filtered[i] = x[i]
    _measure(qpos, qvel, omega, filtered, noise[0], settings, flags, scratch, measurement, true_state)
    return measurement, x, state1, state2, filtered


@stage
def _paper_sense(k, qpos, qvel, omega, settings, flags, scratch, measurement, true_state, noise,
                 x, state1, state2, filtered):
    """Nothing: the paper chain measures at the end of the plant step (`_paper_measure`)."""


@stage
def _paper_command(k, raw, settings, flags, noise, x, state1, state2, filtered):
    """Nothing: the paper chain's rotors take INDI's commands as they are."""


@stage
def _paper_substep(k, j, qpos, qvel, settings, flags, noise, x, state1, state2, filtered):
    """`GyroFilter` (the vibration study's): direct form II transposed, per channel, at the
    physics rate."""
    gyro = flags[F_GYRO_FILTER]
    if gyro > 0:
        b0 = settings[S_GYRO_B0]
        b1 = settings[S_GYRO_B0 + 1]
        b2 = settings[S_GYRO_B0 + 2]
        a1 = settings[S_GYRO_B0 + 3]
        a2 = settings[S_GYRO_B0 + 4]
        _gyro_input(qvel, x)
        for i in range(gyro):
            y = b0 * x[i] + state1[i]
            state1[i] = b1 * x[i] - a1 * y + state2[i]
            state2[i] = b2 * x[i] - a2 * y
            filtered[i] = y


@stage
def _paper_measure(k, qpos, qvel, omega, settings, flags, scratch, measurement, true_state, noise,
                   x, state1, state2, filtered):
    """The measurement after the step (`_measure`, noise row k + 1)."""
    _measure(qpos, qvel, omega, filtered, noise[k + 1], settings, flags, scratch, measurement, true_state)


@stage
def _paper_log(out, row, qpos, qvel, settings, flags, scratch, true_state, indi_state, signal, noise,
               x, state1, state2, filtered):
    """The paper chain's log columns (the measured rotor speeds, the gyro filter's output) and its
    monitored signal, a sample at every log row: the measured rotor speeds."""
    for i in range(4):
        out[L_ROTOR_MEASURED + i] = true_state[12 + i]
        signal[i] = true_state[12 + i]
    for i in range(6):
        out[L_RATES_FILTERED + i] = filtered[i]
    return True


PAPER_STAGES = {"chain_start": _paper_start, "chain_sense": _paper_sense, "chain_command": _paper_command,
                "chain_substep": _paper_substep,
                "chain_measure": _paper_measure, "chain_log": _paper_log}

# (this file's own stages, compiled in its cache entry, are covered by numba's check of this file's
# stamp; the digest covers every other file the loop and its stages compile in)
# the chain's input: noise, the standard normals of reset (row 0) and of each step; its working
# values: `_paper_start`'s four arrays
run_flight = build_flight_loop("run_flight", PAPER_STAGES,
                               source_digest(*indi_kernel.KERNEL_MODULES, paper_sensing, dshot, blade_damage, blade_loads,
                                             flight_monitor, quadrotor_faults, plant_step), 1, 4)
