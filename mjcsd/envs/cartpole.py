"""The cart-pole as an episode an agent steps: the package's plant, its NMPC and its indicator.

`CartPoleSimulation` is what both doors drive.  One step is one 100 Hz RK4 step of
`mjcsd.systems.cartpole.CartPolePlant`, in the order of `mjcsd.episode.run_episode`; the task
is the package's `CartPoleTask` (the pole has escaped at |theta| >= 90 deg).  The balance task
starts at the paper's upright equilibrium z0 = [0, 0, 0, 0] (Section III-A-4, Table I) with the
nominal parameters and the paper's measurement noise.  Control modes (normalised actions):

- ``"force"``: the cart force u_cmd = action x `max_force_n`.
- ``"nmpc_residual"``: the package's NMPC (`mjcsd.control.nmpc.CartPoleNMPC`, every second step,
  its command held in between as the paper's 50 Hz controller) plus action x `max_residual_n`;
  action 0 is the package's episode (`run_episode` with the NMPC, hold 2), to the bit.

Faults: a `ParameterDrift` of d or M (the plant's own drift, the NMPC not told), sensor noise and
delay on what the controller and the agent see.  The monitored signal is the actual force u_act.
"""

from __future__ import annotations

import collections
import math
from typing import Any

import numpy as np

from mjcsd.envs.faults import CARTPOLE_KINDS, SensorDelay, SensorNoise, as_faults, fault_info
from mjcsd.envs.indicator import DEFAULT_ALARM, StepIndicators, ac1_or_zero
from mjcsd.envs.simulation import advance_plant
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleParameters, CartPoleSensing
from mjcsd.parameters.cartpole_drift import ParameterDrift
from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, ESCAPED, STABLE, CartPolePlant, CartPoleTask

CONTROL_MODES = ("force", "nmpc_residual")
UPRIGHT_START = (0.0, 0.0, 0.0, 0.0)  # Section III-A-4: "initialized at the upright equilibrium"
# Stated action scales (not in the paper; the NMPC has no input bound): a 10 N force moves the
# nominal cart at up to ~4 m/s^2; a residual of up to 2 N is a correction, not a takeover.
MAX_FORCE_N = 10.0
MAX_RESIDUAL_N = 2.0


class CartPoleSimulation:
    """One cart-pole episode at a time, stepped by normalised actions (module docstring)."""

    control_dt = CartPolePlant.control_dt

    def __init__(self, *, control_mode: str = "nmpc_residual", faults=None, fault_sampler=None,
                 privileged: bool = False, alarm=DEFAULT_ALARM, parameters: CartPoleParameters | None = None,
                 noise: bool = True, initial_state=UPRIGHT_START, initial_state_noise: float = 0.0,
                 max_force_n: float = MAX_FORCE_N, max_residual_n: float = MAX_RESIDUAL_N) -> None:
        if control_mode not in CONTROL_MODES:
            raise ValueError(f"unknown cart-pole control_mode {control_mode!r}; known: {', '.join(CONTROL_MODES)}")
        if not isinstance(privileged, (bool, np.bool_)):
            raise ValueError(f"privileged must be True or False, got {privileged!r}")
        for name, value in (("max_force_n", max_force_n), ("max_residual_n", max_residual_n)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value!r}")
        if not (math.isfinite(initial_state_noise) and initial_state_noise >= 0):
            raise ValueError(f"initial_state_noise must be >= 0, got {initial_state_noise!r}")
        if fault_sampler is not None and not callable(fault_sampler):
            raise ValueError(f"fault_sampler must be a FaultSampler (callable), got {fault_sampler!r}")
        self.control_mode = control_mode
        self.parameters = parameters or CartPoleParameters()
        self.sensing = CartPoleSensing() if noise else None
        self.initial_state = np.asarray(initial_state, dtype=float).reshape(4)
        self.initial_state_noise = float(initial_state_noise)
        self.faults = as_faults(faults, CARTPOLE_KINDS)
        self.fault_sampler = fault_sampler
        self.privileged = bool(privileged)
        self.max_force = float(max_force_n)
        self.max_residual = float(max_residual_n)
        self.task = CartPoleTask()
        self.indicators = StepIndicators(CARTPOLE_INDICATOR, alarm)
        self.controller = None
        if control_mode == "nmpc_residual":
            from mjcsd.control.nmpc import CartPoleNMPC

            self.controller = CartPoleNMPC(self.parameters)
        self.action_size = 1
        self.observation_size = 4 + 1 + (1 if control_mode == "nmpc_residual" else 0) + (3 if self.privileged else 0)
        self._plants: dict[Any, CartPolePlant] = {}
        self.plant: CartPolePlant | None = None
        self.episode_faults: tuple = ()
        self._ready = False

    def prepare(self, faults=None, fault_rng: np.random.Generator | None = None) -> tuple:
        """The episode's faults (checked; nothing is changed)."""
        if faults is not None:
            return as_faults(faults, CARTPOLE_KINDS)
        if self.fault_sampler is not None:
            return as_faults(self.fault_sampler(fault_rng if fault_rng is not None else np.random.default_rng()),
                             CARTPOLE_KINDS)
        return self.faults

    def _plant_for(self, drift: ParameterDrift | None) -> CartPolePlant:
        plant = self._plants.get(drift)
        if plant is None:
            plant = CartPolePlant(self.parameters, self.sensing, initial_state=self.initial_state, drift=drift)
            self._plants[drift] = plant
        return plant

    def reset(self, streams: dict[str, np.random.Generator], faults: tuple) -> None:
        drift = next((fault for fault in faults if isinstance(fault, ParameterDrift)), None)
        self.plant = plant = self._plant_for(drift)
        self.episode_faults = faults
        self._noise_fault = next((f for f in faults if isinstance(f, SensorNoise)), None)
        self._delay_fault = next((f for f in faults if isinstance(f, SensorDelay)), None)
        self._sensor_rng = streams["sensor"]
        z0 = self.initial_state + streams["initial_state"].standard_normal(4) * self.initial_state_noise
        plant.reset(streams["noise"], None if self.initial_state_noise == 0 else z0)
        if self.controller is not None:
            self.controller.reset()
        self.indicators.reset()
        self.steps = 0
        self.time = 0.0
        self.outcome = STABLE
        self.failure_reason: str | None = None
        self.failure_time_s: float | None = None
        self.cost = 0.0
        self.nmpc_command = 0.0
        self.last_command = 0.0
        self._history: collections.deque = collections.deque(
            maxlen=(self._delay_fault.steps + 1) if self._delay_fault is not None else 1)
        self._seen = self._sense(plant.observe())
        self._ready = True

    def _sense_plant(self) -> None:
        self._seen = self._sense(self.plant.observe())

    def _sense(self, z: np.ndarray) -> np.ndarray:
        t = self.steps * self.control_dt
        noise, delay = self._noise_fault, self._delay_fault
        if noise is not None and t >= noise.start_s - 1e-9 and noise.scale > 0:
            sigmas = np.asarray((self.sensing or CartPoleSensing()).as_vector(), dtype=float)
            z = z + self._sensor_rng.standard_normal(4) * sigmas * noise.scale
        if delay is None:
            return z
        self._history.append(z)
        return self._history[0] if t >= delay.start_s - 1e-9 else z

    def command(self, action: np.ndarray) -> float:
        if self.control_mode == "force":
            return float(action[0]) * self.max_force
        if self.steps % CONTROL_HOLD_STEPS == 0:
            self.nmpc_command = self.controller.act(self._seen, self.task.reference(self.time), self.time)
        residual = float(action[0])
        return self.nmpc_command + residual * self.max_residual if residual else self.nmpc_command

    def step(self, action: np.ndarray) -> None:
        if not self._ready:
            raise RuntimeError("reset the environment before stepping it")
        if self.outcome != STABLE:
            raise RuntimeError("the episode has ended (the pole escaped or the run diverged): reset it")
        t_next = advance_plant(self, action, math.isfinite)
        if t_next is None:
            return
        if self.task.failure(self.plant, t_next) is not None:
            self.outcome, self.failure_reason, self.failure_time_s = ESCAPED, ESCAPED, t_next
            self.cost = 1.0

    @property
    def terminated(self) -> bool:
        return self.outcome != STABLE

    def reward(self) -> float:
        """(1 + cos theta) / 2 of the true pole angle, in [0, 1]; 0 on the step that ends the episode."""
        if self.terminated:
            return 0.0
        return 0.5 * (1.0 + math.cos(self.plant.theta))

    def observation(self) -> np.ndarray:
        """float32: the seen z = [x, xdot, theta, thetadot], AC1 (0 in warm-up), with the NMPC's
        command / max_force in "nmpc_residual" mode; with `privileged`, d and M now and whether a
        fault is active."""
        parts = [self._seen, ac1_or_zero(self.indicators._ac1_row)]
        if self.control_mode == "nmpc_residual":
            parts.append([self.nmpc_command / self.max_force])
        if self.privileged:
            model = self.plant.model
            d = -float(model.opt.gravity[2]) / self.parameters.gravity
            mass = float(model.body_mass[model.body("cart").id])
            parts.append([d, mass, 1.0 if fault_info(self.episode_faults, self.time)["active"] else 0.0])
        out = np.concatenate([np.asarray(part, dtype=float).reshape(-1) for part in parts]).astype(np.float32)
        return np.nan_to_num(out, nan=0.0, posinf=1e6, neginf=-1e6) if not np.isfinite(out).all() else out

    def info(self) -> dict[str, Any]:
        return {
            "time_s": self.time,
            "fault": fault_info(self.episode_faults, self.time),
            "indicators": self.indicators.info(),
            "cost": self.cost,
            "outcome": self.outcome,
            "failure_time_s": self.failure_time_s,
            "u_cmd": float(self.last_command),
            "u_act": self.plant.u_act,
        }
