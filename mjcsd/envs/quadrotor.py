"""The quadrotor as an episode an agent steps: the package's plant, its INDI and its indicator.

`QuadrotorSimulation` is what both doors (the Gymnasium env and the dm_control task) drive.  One
step is one 250 Hz control period of `mjcsd.systems.quadrotor.QuadrotorPlant`, in the order of
`mjcsd.episode.run_episode`: the controller (or the agent) acts on the measurement at t, the
plant steps, its numerics are checked, its monitored row (the four measured rotor speeds) goes
to the streaming indicator, and the true state is checked against the paper's loss-of-control
limits at t + dt (position error over 30 m, or |roll| or |pitch| over 90 deg, Section III-B-4).
The control modes (normalised actions in [-1, 1]):

- ``"motors"``: four rotor-speed commands, -1 -> omega_min, +1 -> omega_max (`RotorLimits`).
- ``"rates"``: collective specific force along -b3 (-1 -> 0, +1 -> the four rotors' full thrust
  over the mass) and body rates p, q, r (+-`max_rates_rad_s`), through `RateINDI`, the
  package's INDI rate and thrust loops.
- ``"position"``: the whole INDI cascade (`CascadedINDI`) tracks the trajectory's reference
  shifted by the action times `reference_offset_m` in NED; action 0 flies the package's flight
  (`mjcsd.studies.quadrotor.run.fly_built`), step for step, to the bit.  ``controller``:
  ``"python"`` the Python `CascadedINDI`, ``"compiled"`` the same cascade as the package's
  compiled kernel (`mjcsd.control.indi_kernel`), called inside the step's one kernel call
  (`compiled_plant.fused_indi_step`) where the step is compiled and no sensor fault is given, else
  through `CompiledINDI.act`; None (default) ``"compiled"`` where the step is compiled and the
  kernel rounds as the Python class on this machine (`compiled_plant.compiled_cascade_is_exact`),
  else ``"python"``.  Either gives the same numbers to the bit (tests/test_envs_kernels.py).

The noise stream of an episode is the root of its seed (`numpy.random.default_rng(seed)`, the
package's run), the initial state, the faults and the sensor-fault noise each draw from a stream
spawned from it (`SeedSequence.spawn`), so neither the agent nor a fault changes another
stream's numbers.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from typing import Any, Sequence

import numpy as np

from mjcsd.control.indi import CascadedINDI, INDIConfig
from mjcsd.envs.compiled_plant import (O_TRUE, R_ALARM, R_COMMAND, R_CONTROLLER, R_DIVERGED, R_NONFINITE, W_SIZE,
                                       CompiledQuadrotorPlant, compiled_cascade_is_exact, fused_indi_step, fused_step, observation_into,
                                       pack_measurement, pack_reference)
from mjcsd.envs.faults import (QUADROTOR_KINDS, BladeCut, LossOfEffectiveness, SensorDelay, SensorNoise, as_faults,
                               fault_info)
from mjcsd.envs.indicator import DEFAULT_ALARM, StepIndicators, ac1_or_zero
from mjcsd.envs.inner_loop import RateINDI
from mjcsd.envs.simulation import advance_plant
from mjcsd.episode import DIVERGED, NumericalDivergence
from mjcsd.indicators import IndicatorSettings
from mjcsd.maths._jit import NUMBA_AVAILABLE
from mjcsd.maths.rotations import rotation_entries
from mjcsd.parameters.quadrotor import QuadrotorParameters, QuadrotorSensing, RotorLimits
from mjcsd.systems.quadrotor import BladeImbalance, QuadrotorPlant
from mjcsd.trajectories import TRAJECTORY_NAMES, Hover, TrajectorySample, make_trajectory

CONTROL_MODES = ("motors", "rates", "position")
# The position mode's cascade: the Python `CascadedINDI` or the same controller as the package's
# numba kernel (`indi_kernel.indi_step`; tests/test_indi_kernel.py), by default the kernel where
# the step is compiled and the kernel rounds as the Python class here (module docstring).
CONTROLLERS = ("python", "compiled")
# Section III-B-3: the indicator on the four measured rotor speeds, D = 3, W = 8 D = 24 at 250 Hz.
ROTOR_CHANNELS = ("rotor1", "rotor2", "rotor3", "rotor4")
ROTOR_INDICATOR = IndicatorSettings(detrend_window=3, window=24, channels=ROTOR_CHANNELS)
# Section III-B-4: the loss-of-control limits.
POSITION_ERROR_LIMIT_M = 30.0
ATTITUDE_LIMIT_DEG = 90.0
TRACKED = "tracked"
LOSS_OF_CONTROL = "loss_of_control"
# Stated choices of the action scales (not in the paper): a rate command of 10 rad/s in roll and
# pitch and 5 rad/s in yaw spans what the cascade commands while tracking the lemniscate; an agent
# steering the reference in "position" mode moves it by up to 2 m.
MAX_RATES_RAD_S = (10.0, 10.0, 5.0)
REFERENCE_OFFSET_M = 2.0
OBSERVATION_NAMES = ("position_error_ned", "velocity_error_ned", "euler", "body_rates", "rotor_speeds", "ac1")
OBSERVATION_SIZES = (3, 3, 3, 3, 4, 4)
PRIVILEGED_SIZES = (4, 1)  # lambda per rotor now, fault active


@dataclasses.dataclass(frozen=True)
class _PlantFaults:
    """What the plant's constructor and its fault schedule take, from an episode's faults."""

    effectiveness: tuple[float, float, float, float]
    start_s: float
    ramp_s: float
    vibration: BladeImbalance | None


def _plant_faults(faults: Sequence[Any]) -> _PlantFaults:
    lambdas = [1.0, 1.0, 1.0, 1.0]
    start, ramp, vibration = 0.0, 0.0, None
    for fault in faults:
        if isinstance(fault, LossOfEffectiveness):
            lambdas[fault.rotor - 1] = fault.effectiveness
            start, ramp = fault.start_s, fault.ramp_s
        elif isinstance(fault, BladeCut):
            damage = fault.damage()
            lambdas[fault.rotor - 1] = 1.0 - damage.loss_of_effectiveness()
            start, ramp = fault.start_s, 0.0
            mass = damage.removed_mass_kg()
            if damage.blades_cut == 1 and mass > 0:
                vibration = BladeImbalance(fault.rotor, mass, damage.imbalance_kg_m() / mass)
    if min(lambdas) <= 0:
        raise ValueError("a fault leaves a rotor no thrust at all (lambda must stay above 0)")
    return _PlantFaults(tuple(lambdas), start, ramp, vibration)


def _rotation(euler: list[float]) -> np.ndarray:
    return np.array(rotation_entries(*euler)).reshape(3, 3)


def _finite_command(command: np.ndarray) -> bool:
    """Whether the four rotor commands are finite (the sum first: one float check in the usual case)."""
    return math.isfinite(sum(command.tolist())) or bool(np.all(np.isfinite(command)))


class QuadrotorSimulation:
    """One quadrotor episode at a time, stepped by normalised actions (module docstring)."""

    control_dt = QuadrotorPlant.control_dt

    def __init__(self, trajectory: str = "hover", *, control_mode: str = "position", faults=None,
                 fault_sampler=None, privileged: bool = False, alarm=DEFAULT_ALARM,
                 esc_telemetry: bool = False, allocation: str | None = None,
                 reference_offset_m: float = REFERENCE_OFFSET_M, max_rates_rad_s=MAX_RATES_RAD_S,
                 initial_position_noise_m: float = 0.0, trajectory_options: dict | None = None,
                 omega_max: float | None = None, controller: str | None = None,
                 compiled_step: bool | None = None) -> None:
        if trajectory not in TRAJECTORY_NAMES:
            raise ValueError(f"unknown trajectory {trajectory!r}; known: {', '.join(TRAJECTORY_NAMES)}")
        if control_mode not in CONTROL_MODES:
            raise ValueError(f"unknown quadrotor control_mode {control_mode!r}; known: {', '.join(CONTROL_MODES)}")
        if not isinstance(privileged, (bool, np.bool_)):
            raise ValueError(f"privileged must be True or False, got {privileged!r}")
        if controller is not None and controller not in CONTROLLERS:
            raise ValueError(f"controller must be None or one of {CONTROLLERS}, got {controller!r}")
        if compiled_step not in (None, True, False):
            raise ValueError(f"compiled_step must be None, True or False, got {compiled_step!r}")
        if compiled_step and not NUMBA_AVAILABLE:
            raise ValueError("compiled_step=True needs numba, which could not be imported")
        if controller == "compiled" and control_mode != "position":
            raise ValueError(f"controller='compiled' is the position mode's INDI cascade, not the {control_mode} mode's")
        if not (math.isfinite(reference_offset_m) and reference_offset_m > 0):
            raise ValueError(f"reference_offset_m must be positive, got {reference_offset_m!r}")
        rates = np.asarray(max_rates_rad_s, dtype=float)
        if rates.shape != (3,) or not np.all(np.isfinite(rates) & (rates > 0)):
            raise ValueError(f"max_rates_rad_s must be three positive numbers, got {max_rates_rad_s!r}")
        if not (math.isfinite(initial_position_noise_m) and initial_position_noise_m >= 0):
            raise ValueError(f"initial_position_noise_m must be >= 0, got {initial_position_noise_m!r}")
        if fault_sampler is not None and not callable(fault_sampler):
            raise ValueError(f"fault_sampler must be a FaultSampler (callable), got {fault_sampler!r}")
        self.trajectory_name = trajectory
        self.trajectory = make_trajectory(trajectory, **dict(trajectory_options or {}))
        self.control_mode = control_mode
        self.faults = as_faults(faults, QUADROTOR_KINDS)
        self.fault_sampler = fault_sampler
        self.privileged = bool(privileged)
        self.parameters = QuadrotorParameters()
        self.limits = RotorLimits() if omega_max is None else dataclasses.replace(RotorLimits(), omega_max=omega_max)
        self.sensing = QuadrotorSensing()
        self.esc_telemetry = bool(esc_telemetry)
        self.indi_config = INDIConfig() if allocation is None else INDIConfig(allocation=allocation)
        self.reference_offset_m = float(reference_offset_m)
        self.max_rates = rates
        self.initial_position_noise_m = float(initial_position_noise_m)
        self.compiled_step = NUMBA_AVAILABLE if compiled_step is None else bool(compiled_step)
        if controller is None:  # the compiled cascade where it is the Python one to the bit (`compiled_cascade_is_exact`)
            controller = ("compiled" if control_mode == "position" and self.compiled_step and compiled_cascade_is_exact()
                          else "python")
        self.controller_kind = controller
        self.indicators = StepIndicators(ROTOR_INDICATOR, alarm, compiled=None if self.compiled_step else False)
        self.position_error_limit_m = POSITION_ERROR_LIMIT_M
        self.attitude_limit_rad = math.radians(ATTITUDE_LIMIT_DEG)
        self.max_specific_force = 4.0 * self.parameters.thrust_coefficient * self.limits.omega_max ** 2 / self.parameters.mass
        self.action_size = 3 if control_mode == "position" else 4
        self.observation_size = sum(OBSERVATION_SIZES) + (sum(PRIVILEGED_SIZES) if self.privileged else 0)
        self._plants: dict[Any, QuadrotorPlant] = {}
        self._observation_buffer = np.zeros(sum(OBSERVATION_SIZES), dtype=np.float32)
        self._difference = np.zeros(3)
        self._indi_work = np.zeros(W_SIZE)
        self._packed_reference = (None, None)
        low, high = self.limits.omega_min, self.limits.omega_max
        self._limits_row = np.array([low, high, 2.0 / (high - low), self.reference_offset_m])
        self._seen_value = None
        self._fast = False
        self.plant: QuadrotorPlant | None = None
        self.controller: CascadedINDI | None = None
        self.episode_faults: tuple = ()
        self._ready = False

    # ------------------------------------------------------------------ episode

    def _plant_for(self, vibration: BladeImbalance | None) -> QuadrotorPlant:
        key = vibration
        plant = self._plants.get(key)
        if plant is None:
            telemetry = {} if self.esc_telemetry else {"rotor_speed_noise": None}
            plant_class = QuadrotorPlant
            if self.compiled_step and vibration is None:
                plant_class = CompiledQuadrotorPlant
            plant = plant_class(self.parameters, sensing=self.sensing, rotor_limits=self.limits,
                                vibration=vibration, **telemetry)
            self._plants[key] = plant
        return plant

    def prepare(self, faults=None, fault_rng: np.random.Generator | None = None) -> tuple:
        """The episode's faults (checked; nothing is changed): `faults`, else the sampler's draw,
        else the simulation's own."""
        if faults is not None:
            chosen = as_faults(faults, QUADROTOR_KINDS)
        elif self.fault_sampler is not None:
            chosen = as_faults(self.fault_sampler(fault_rng if fault_rng is not None else np.random.default_rng()),
                               QUADROTOR_KINDS)
        else:
            chosen = self.faults
        _plant_faults(chosen)
        return chosen

    def reset(self, streams: dict[str, np.random.Generator], faults: tuple) -> None:
        """Start an episode with `faults` (from `prepare`) and the generators of `episode_streams`."""
        schedule = _plant_faults(faults)
        plant = self._plant_for(schedule.vibration)
        if plant is not self.plant:
            self.plant = plant
            if self.controller_kind == "compiled":
                from mjcsd.control.indi_kernel import CompiledINDI

                controller_class = CompiledINDI
            else:
                controller_class = RateINDI if self.control_mode == "rates" else CascadedINDI
            self.controller = controller_class(self.parameters, self.limits, self.indi_config, plant.control_dt)
        plant.loss_of_effectiveness = np.asarray(schedule.effectiveness, dtype=float)
        plant.fault_start_s = schedule.start_s
        plant.fault_ramp_s = schedule.ramp_s
        self.episode_faults = faults
        self._noise_fault = next((f for f in faults if isinstance(f, SensorNoise)), None)
        self._delay_fault = next((f for f in faults if isinstance(f, SensorDelay)), None)
        self._sensor_rng = streams["sensor"]
        start = self.trajectory.sample(0.0)
        position = np.asarray(start.position, dtype=float)
        offset = streams["initial_state"].standard_normal(3) * self.initial_position_noise_m
        if self.initial_position_noise_m > 0:
            position = position + offset
        plant.reset(streams["noise"], position=position, yaw=float(start.yaw))
        self.controller.reset()
        self.indicators.reset()
        self.steps = 0
        self.time = 0.0
        self.outcome = TRACKED
        self.failure_reason: str | None = None
        self.failure_time_s: float | None = None
        self.criterion: str | None = None
        self.cost = 0.0
        self.last_command = plant.rotor_commands
        self._reference_time, self._reference_sample = None, None
        self._history: collections.deque = collections.deque(
            maxlen=(self._delay_fault.steps + 1) if self._delay_fault is not None else 1)
        self._fast = self.compiled_step and isinstance(plant, CompiledQuadrotorPlant)
        self._lazy_seen = self._fast and self._noise_fault is None and self._delay_fault is None
        self._fused = self._lazy_seen and self.indicators.compiled and len(self.indicators.channels) == 4
        self._fused_observation = False
        self._seen = self._sense(plant.observe())
        self._fused_indi = self._fused and self.control_mode == "position" and self.controller_kind == "compiled"
        if self._fused_indi:
            pack_measurement(self._seen, self._indi_work)
            self._packed_reference = (None, None)
        self.error_m = self._error(plant.position_ned, self.reference(0.0).position)
        self._ready = True

    @property
    def _seen(self):
        """What the controller and the agent saw last (`_sense` of the plant's measurement); None
        in the store: the plant's present measurement, built when first asked for (a compiled
        plant without sensor faults, whose "motors" observation reads the kernel's numbers)."""
        seen = self._seen_value
        if seen is None:
            seen = self._seen_value = self.plant.observe()
        return seen

    @_seen.setter
    def _seen(self, value) -> None:
        self._seen_value = value

    def _sense_plant(self) -> None:
        """After a plant step: ``_seen = _sense(plant.observe())`` (lazily where nothing is faulted)."""
        if self._lazy_seen:
            self._seen_value = None
        else:
            self._seen_value = self._sense(self.plant.observe())

    def reference(self, t: float) -> TrajectorySample:
        """The trajectory's reference at t (one-entry cache, as the package's task keeps; a hover's
        is the same at every t, so its first sample serves the episode)."""
        if t != self._reference_time:
            if self._reference_sample is None or type(self.trajectory) is not Hover:
                self._reference_sample = self.trajectory.sample(t)
            self._reference_time = t
        return self._reference_sample

    def _sense(self, measurement):
        """What the controller and the agent see: the plant's measurement through the sensor faults."""
        noise, delay = self._noise_fault, self._delay_fault
        if noise is not None and measurement.time >= noise.start_s - 1e-9 and noise.scale > 0:
            draw = self._sensor_rng.standard_normal(12) * noise.scale
            s = self.sensing
            euler = (measurement.euler + draw[6:9] * s.sigma_attitude).tolist()
            measurement = dataclasses.replace(
                measurement, position=measurement.position + draw[0:3] * s.sigma_position,
                velocity=measurement.velocity + draw[3:6] * s.sigma_velocity, euler=np.array(euler),
                rotation=_rotation(euler), body_rates=measurement.body_rates + draw[9:12] * s.sigma_rate)
        if delay is None:
            return measurement
        self._history.append(measurement)
        if measurement.time >= delay.start_s - 1e-9:
            return self._history[0]
        return measurement

    # ------------------------------------------------------------------ step

    def command(self, action: np.ndarray) -> np.ndarray:
        """Rotor-speed commands [rad/s] for a (clipped, finite) normalised action at the current time."""
        t = self.steps * self.control_dt
        if self.control_mode == "motors":
            low, high = self.limits.omega_min, self.limits.omega_max
            return low + (action + 1.0) * (0.5 * (high - low))
        if self.control_mode == "rates":
            specific_force = (float(action[0]) + 1.0) * 0.5 * self.max_specific_force
            return self.controller.act_rates(self._seen, specific_force, action[1:4] * self.max_rates)
        reference = self.reference(t)
        if action.any():
            reference = dataclasses.replace(reference, position=reference.position + action * self.reference_offset_m)
        return self.controller.act(self._seen, reference, t)

    def step(self, action: np.ndarray) -> None:
        """One control period with a finite normalised action of the mode (already clipped)."""
        if not self._ready:
            raise RuntimeError("reset the environment before stepping it")
        if self.outcome != TRACKED:
            raise RuntimeError("the episode has ended (loss of control or divergence): reset it")
        self._fused_observation = False
        if self._fused:
            t_next = self._advance_fused(action)
            if t_next is None:
                return
            roll, pitch = self.plant._out[O_TRUE + 6:O_TRUE + 8].tolist()
        else:
            t_next = advance_plant(self, action, _finite_command)
            if t_next is None:
                return
            plant = self.plant
            reference_position = self.reference(t_next).position
            if self._fast:  # the kernel's true state: NED position, velocity, Euler angles (the same numbers)
                true_state = plant._out
                self.error_m = self._error(true_state[O_TRUE:O_TRUE + 3], reference_position)
                roll, pitch = true_state[O_TRUE + 6:O_TRUE + 8].tolist()
            else:
                self.error_m = self._error(plant.position_ned, reference_position)
                roll, pitch = plant.euler.tolist()[0:2]
        if not self.error_m <= self.position_error_limit_m:
            self.criterion = "position_error"
        elif abs(roll) > self.attitude_limit_rad or abs(pitch) > self.attitude_limit_rad:
            self.criterion = "attitude"
        if self.criterion is not None:
            self.outcome, self.failure_reason, self.failure_time_s = LOSS_OF_CONTROL, LOSS_OF_CONTROL, t_next
            self.cost = 1.0

    def _advance_fused(self, action: np.ndarray) -> float | None:
        """`advance_plant` and the error to the reference for a compiled plant and indicator
        without sensor faults: the command (the "motors" mapping inside the kernel, else the
        controller's), the plant step, the indicator and the next observation in one kernel call
        (`mjcsd.envs.compiled_plant.fused_step`); the same outcomes, numbers and messages."""
        plant = self.plant
        t_next = (self.steps + 1) * self.control_dt
        if self._fused_indi:
            return self._advance_fused_indi(action, t_next)
        motors = self.control_mode == "motors"
        if motors:
            command = action.copy()  # (mapped to rotor speeds in place by the kernel)
        else:
            try:
                command = self.command(action)
                if not _finite_command(command):
                    raise NumericalDivergence(f"controller returned a non-finite command at t={self.time:.3f} s")
            except (NumericalDivergence, FloatingPointError) as error:
                self.steps += 1
                self.time = t_next
                self.outcome, self.failure_reason, self.failure_time_s = DIVERGED, str(error) or type(error).__name__, t_next
                return None
            if type(command) is not np.ndarray or command.dtype != np.float64 or command.shape != (4,):
                command = np.array(command, dtype=float).reshape(4)
        reference = self._reference_sample if t_next == self._reference_time else self.reference(t_next)
        noise = plant._next_noise()
        model, data, qpos, qvel, act, ctrl, warnings, gear = plant._arrays
        indicators = self.indicators
        clock = plant.time
        result = fused_step(motors, command, self._limits_row, model, data, qpos, qvel, act, ctrl, warnings, gear,
                            plant._settings, plant._flags, plant._ids, plant._state, plant._gears, noise, clock,
                            plant._out, reference.position, reference.velocity, indicators._iv, indicators._fv,
                            indicators._shown, indicators._valid, self._difference, self._observation_buffer)
        return self._finish_fused(result, command, plant, indicators, clock, noise, t_next)

    def _finish_fused(self, result, command, plant, indicators, clock, noise, t_next):
        """The bookkeeping after a fused kernel's period (`advance_plant`'s, for its R_* `result`):
        the plant's clock and stale caches, the step count, a divergence as the episode's end, the
        command, the alarm's time, the observation's source and the tracking error; returns the
        new time, or None where the plant diverged."""
        if result & R_DIVERGED:
            plant._stepped(clock, noise, False)
        else:  # (`_stepped` written out: the common case)
            plant.time = clock + plant.control_dt
            plant._ok = True
            stale = plant.__dict__
            stale["_measurement_python"] = None
            stale["_true_state_python"] = None
        self.steps += 1
        self.time = t_next
        if result & R_DIVERGED:
            self.outcome, self.failure_reason, self.failure_time_s = (
                DIVERGED, "plant numerics failed (NaN or simulator warning)", t_next)
            return None
        self.last_command = command
        if result & R_ALARM and indicators.alarm_time_s is None:
            indicators.alarm_time_s = float(t_next)
        self._seen_value = None
        self._fused_observation = not result & R_NONFINITE
        difference = self._difference
        self.error_m = math.sqrt(float(difference @ difference))  # (`_error`'s operations)
        return t_next

    def _reference_vector(self, sample: TrajectorySample) -> np.ndarray:
        """`sample` packed for the INDI kernel (one entry kept: a hover's one sample, or the
        previous step's sample at t + dt, which is this step's at t)."""
        cached_sample, vector = self._packed_reference
        if sample is not cached_sample:
            vector = pack_reference(sample)
            self._packed_reference = (sample, vector)
        return vector

    def _advance_fused_indi(self, action: np.ndarray, t_next: float) -> float | None:
        """`_advance_fused` in "position" mode with the compiled cascade: the reference offset,
        the INDI step and everything `fused_step` does in one kernel call
        (`mjcsd.envs.compiled_plant.fused_indi_step`); the same outcomes, numbers and messages as
        `command` and `_advance_fused` with `CompiledINDI.act`."""
        plant = self.plant
        reference_now = self._reference_vector(self.reference(self.steps * self.control_dt))
        reference_next = self._reference_vector(self.reference(t_next))
        noise = plant._next_noise()
        model, data, qpos, qvel, act, ctrl, warnings, gear = plant._arrays
        indicators = self.indicators
        clock = plant.time
        command = np.empty(4)
        result = fused_indi_step(action, self.controller.params, self.controller.state, self._indi_work,
                                 self._limits_row, model, data, qpos, qvel, act, ctrl, warnings, gear, plant._settings,
                                 plant._flags, plant._ids, plant._state, plant._gears, noise, clock, plant._out,
                                 reference_now, reference_next, indicators._iv, indicators._fv, indicators._shown,
                                 indicators._valid, self._difference, self._observation_buffer, command)
        if result & R_CONTROLLER:  # (nothing changed: the controller's own call raises what it raises)
            plant._noise_row -= 1  # (the normals not used: the next step takes them)
            self._fused_indi = False
            try:
                t_next = self._advance_fused(action)
            finally:
                self._fused_indi = True
            if t_next is not None:  # (the kernel's measurement for the next step)
                pack_measurement(self._seen, self._indi_work)
            return t_next
        if result & R_COMMAND:
            plant._noise_row -= 1
            self.steps += 1
            error = f"controller returned a non-finite command at t={self.time:.3f} s"
            self.time = t_next
            self.outcome, self.failure_reason, self.failure_time_s = DIVERGED, error, t_next
            return None
        return self._finish_fused(result, command, plant, indicators, clock, noise, t_next)

    @staticmethod
    def _error(position: np.ndarray, reference_position: np.ndarray) -> float:
        """|position - reference| [m] (NaN for a NaN position), in the operations of the package's
        quadrotor task (`QuadrotorTask._check`), so the loss-of-control step is the same to the bit."""
        difference = position - reference_position
        return math.sqrt(float(difference @ difference))

    # ------------------------------------------------------------------ what the agent gets

    @property
    def terminated(self) -> bool:
        return self.outcome != TRACKED

    def reward(self) -> float:
        """exp(-position error [m]) in (0, 1]; 0 on the step that loses control or diverges."""
        if self.terminated:
            return 0.0
        return math.exp(-self.error_m)

    def observation(self) -> np.ndarray:
        """float32: the seen measurement against the reference, rotor speeds in [-1, 1], AC1
        (0 in warm-up); with `privileged`, each rotor's lambda over the coming control period and
        whether a fault is active."""
        reference = self.reference(self.time)
        low, high = self.limits.omega_min, self.limits.omega_max
        scale = 2.0 / (high - low)
        if self._fused_observation and not self.privileged:  # written by the step's kernel
            return self._observation_buffer.copy()
        if self._seen_value is None and not self.privileged and self.indicators.compiled:
            out = self._observation_buffer
            finite = observation_into(self.plant._out, reference.position, reference.velocity, low, scale,
                                      self.indicators._shown, out)
            return out.copy() if finite else np.nan_to_num(out, nan=0.0, posinf=1e6, neginf=-1e6)
        m = self._seen
        rp, rv = reference.position.tolist(), reference.velocity.tolist()
        values = ([a - b for a, b in zip(m.position.tolist(), rp)] + [a - b for a, b in zip(m.velocity.tolist(), rv)]
                  + m.euler.tolist() + m.body_rates.tolist() + [(w - low) * scale - 1.0 for w in m.rotor_speeds.tolist()]
                  + ac1_or_zero(self.indicators._ac1_row))
        if self.privileged:
            # lambda per rotor over the coming control period (as ``info["fault"]`` describes it).
            lambdas = [1.0, 1.0, 1.0, 1.0]
            for fault in self.episode_faults:
                if isinstance(fault, (LossOfEffectiveness, BladeCut)):
                    lambdas[fault.rotor - 1] = 1.0 - fault.severity(self.time)
            values += lambdas
            values.append(1.0 if fault_info(self.episode_faults, self.time)["active"] else 0.0)
        if not math.isfinite(sum(values)):  # a diverged state (the episode's last observation) is reported finite
            return np.nan_to_num(np.array(values, dtype=np.float32), nan=0.0, posinf=1e6, neginf=-1e6)
        return np.array(values, dtype=np.float32)

    def info(self) -> dict[str, Any]:
        return {
            "time_s": self.time,
            "fault": fault_info(self.episode_faults, self.time),
            "indicators": self.indicators.info(),
            "cost": self.cost,
            "outcome": self.outcome,
            "failure_time_s": self.failure_time_s,
            "loc_criterion": self.criterion,
            "position_error_m": self.error_m,
            "rotor_commands": (command.copy() if type(command := self.last_command) is np.ndarray
                               and command.dtype == np.float64 else np.asarray(command, dtype=float).copy()),
        }
