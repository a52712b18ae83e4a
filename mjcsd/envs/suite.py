"""The testbed as dm_control tasks: ``suite.load("quadrotor", "hover")``, ``suite.load("cartpole", "balance")``.

dm_control's convention (`dm_control.suite`): a `Physics` over the MJCF, a `Task` with
`initialize_episode` / `before_step` / `after_step` / `get_observation` / `get_reward`, joined
by `dm_control.rl.control.Environment`.  Here the `Physics` is a `dm_control.mujoco.Physics`
over the *plant's own* `MjData` (`QuadrotorPlant` / `CartPolePlant` of `mjcsd.systems`, compiled
from the package's MJCF by their `load_model` / `build_model`), and `PlantPhysics.step` is the
plant's step (rotor dynamics, LOE, blade imbalance, sensing, drift), not `mj_step` on a second
model: the task's `before_step` turns the action into the plant command through the same
`QuadrotorSimulation` / `CartPoleSimulation` the Gymnasium envs use, so a dm_control episode and
a Gymnasium episode of the same seed and faults are the same run.

Tasks and their `task_kwargs`: ``random`` (an int seed, a `RandomState` or None; an int seed s
gives the episode streams of the Gymnasium env's ``reset(seed=s)``, a `RandomState` (also the
one Shimmy's ``reset(seed)`` installs) seeds them with its first draw), ``faults``
(specs or dicts, `mjcsd.envs.faults`), ``fault_sampler``, ``privileged``, ``control_mode``
(quadrotor default "position", cart-pole "nmpc_residual") and the simulation's options.
`environment_kwargs` go to `control.Environment` (``time_limit`` defaults to the package's 20 s
flight and 10 s episode; ``flat_observation``).  dm_env has no ``info``: the ground truth and the
indicators of the latest step are `env.task.info` (the Gymnasium envs' ``info``); the AC1 is
also the observation's ``"ac1"``.  A loss of control or an escape ends the episode with
discount 0.  Actions are in [-1, 1] (clipped); NaN raises ValueError.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np
from dm_control import mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import containers
from dm_env import specs

from mjcsd.envs import cartpole as cartpole_env
from mjcsd.envs import quadrotor as quadrotor_env
from mjcsd.envs.streams import episode_sequence, episode_streams

QUADROTOR_TIME_LIMIT_S = 20.0  # the package's flight length (DEFAULT_DURATION_S of the quadrotor study)
CARTPOLE_TIME_LIMIT_S = 10.0  # the package's cart-pole episode length

_DOMAINS: dict[str, containers.TaggedTasks] = {"quadrotor": containers.TaggedTasks(),
                                              "cartpole": containers.TaggedTasks()}


class PlantPhysics(mujoco.Physics):
    """`dm_control.mujoco.Physics` over a package plant's `MjData`; `step` is the plant's step."""

    @classmethod
    def from_simulation(cls, simulation) -> "PlantPhysics":
        physics = cls(wrapper.MjData(simulation.plant.data))
        physics.simulation = simulation
        physics.action = np.zeros(simulation.action_size)
        return physics

    def attach(self, simulation) -> None:
        """Follow the simulation's current plant (a new plant after a fault that changes the model)."""
        if self.data.ptr is not simulation.plant.data:
            self._reload_from_data(wrapper.MjData(simulation.plant.data))

    def step(self, nstep: int = 1) -> None:
        for _ in range(nstep):
            if self.simulation.terminated:
                return
            self.simulation.step(self.action)

    def timestep(self) -> float:
        """One control period: the plant's step (its MuJoCo substeps are its own)."""
        return self.simulation.control_dt


class PlantTask(base.Task):
    """A dm_control task over a `QuadrotorSimulation` or `CartPoleSimulation`."""

    def __init__(self, simulation, observation_parts: tuple[tuple[str, int], ...], random=None) -> None:
        self._seed = None
        if random is not None and not isinstance(random, np.random.RandomState):
            if isinstance(random, bool) or not isinstance(random, (int, np.integer)) or int(random) < 0:
                raise ValueError(f"random must be a non-negative int seed, a RandomState or None, got {random!r}")
            self._seed = int(random)
        super().__init__(random=random)
        self.simulation = simulation
        self.observation_parts = observation_parts
        self._episode = 0
        self._seeded_from = self._random
        self.info: dict[str, Any] = {}

    def initialize_episode(self, physics) -> None:
        if self._random is not self._seeded_from:
            # A new RandomState (Shimmy's reset(seed) puts one in `task._random`): start over from it.
            self._seed, self._episode, self._seeded_from = None, 0, self._random
        if self._seed is None:
            self._seed = int(self.random.randint(0, 2**31 - 1))
        streams = episode_streams(episode_sequence(self._seed, self._episode))
        faults = self.simulation.prepare(None, streams["faults"])
        self._episode += 1
        self.simulation.reset(streams, faults)
        physics.attach(self.simulation)
        self.info = self.simulation.info()
        super().initialize_episode(physics)

    def action_spec(self, physics):
        n = self.simulation.action_size
        return specs.BoundedArray((n,), np.float64, -np.ones(n), np.ones(n), name="action")

    def before_step(self, action, physics) -> None:
        values = np.asarray(action, dtype=np.float64).reshape(-1)
        if values.size != self.simulation.action_size:
            raise ValueError(f"action must have {self.simulation.action_size} values, got {values.size}")
        if not np.all(np.isfinite(values)):
            raise ValueError(f"action holds NaN or inf: {values.tolist()}")
        physics.action = np.clip(values, -1.0, 1.0)

    def after_step(self, physics) -> None:
        self.info = self.simulation.info()

    def get_observation(self, physics) -> collections.OrderedDict:
        flat = self.simulation.observation().astype(np.float64)
        out, start = collections.OrderedDict(), 0
        for name, size in self.observation_parts:
            out[name] = flat[start:start + size]
            start += size
        return out

    def get_reward(self, physics) -> float:
        return self.simulation.reward()

    def get_termination(self, physics):
        return 0.0 if self.simulation.terminated else None


def _quadrotor_parts(privileged: bool) -> tuple[tuple[str, int], ...]:
    parts = tuple(zip(quadrotor_env.OBSERVATION_NAMES, quadrotor_env.OBSERVATION_SIZES))
    return parts + ((("effectiveness", 4), ("fault_active", 1)) if privileged else ())


def _cartpole_parts(control_mode: str, privileged: bool) -> tuple[tuple[str, int], ...]:
    parts = (("state", 4), ("ac1", 1))
    if control_mode == "nmpc_residual":
        parts += (("nmpc_command", 1),)
    return parts + ((("destabilizing_amplifier", 1), ("cart_mass", 1), ("fault_active", 1)) if privileged else ())


def _environment(simulation, parts, random, time_limit: float, environment_kwargs) -> control.Environment:
    task = PlantTask(simulation, parts, random=random)
    # A first episode builds the plant the Physics wraps (its faults decide the model).
    streams = episode_streams(episode_sequence(0, 0))
    simulation.reset(streams, simulation.prepare(None, streams["faults"]))
    physics = PlantPhysics.from_simulation(simulation)
    kwargs = {"time_limit": time_limit, **dict(environment_kwargs or {})}
    return control.Environment(physics, task, **kwargs)


def _quadrotor(trajectory: str, time_limit=QUADROTOR_TIME_LIMIT_S, random=None, environment_kwargs=None,
               **task_kwargs) -> control.Environment:
    simulation = quadrotor_env.QuadrotorSimulation(trajectory, **task_kwargs)
    return _environment(simulation, _quadrotor_parts(simulation.privileged), random, time_limit, environment_kwargs)


@_DOMAINS["quadrotor"].add("benchmarking")
def hover(time_limit=QUADROTOR_TIME_LIMIT_S, random=None, environment_kwargs=None, **task_kwargs):
    """Hold the hover point (the package's hover trajectory) under the chosen control mode."""
    return _quadrotor("hover", time_limit, random, environment_kwargs, **task_kwargs)


@_DOMAINS["quadrotor"].add("benchmarking")
def lemniscate(time_limit=QUADROTOR_TIME_LIMIT_S, random=None, environment_kwargs=None, **task_kwargs):
    """Track the lemniscate of Gerono (the paper's 5 m/s figure of eight)."""
    return _quadrotor("lemniscate", time_limit, random, environment_kwargs, **task_kwargs)


@_DOMAINS["quadrotor"].add("benchmarking")
def spiral(time_limit=QUADROTOR_TIME_LIMIT_S, random=None, environment_kwargs=None, **task_kwargs):
    """Track the ascending spiral."""
    return _quadrotor("spiral", time_limit, random, environment_kwargs, **task_kwargs)


@_DOMAINS["cartpole"].add("benchmarking")
def balance(time_limit=CARTPOLE_TIME_LIMIT_S, random=None, environment_kwargs=None, **task_kwargs):
    """Keep the pole upright from the paper's upright start, z0 = 0 (Section III-A-4)."""
    simulation = cartpole_env.CartPoleSimulation(**task_kwargs)
    parts = _cartpole_parts(simulation.control_mode, simulation.privileged)
    return _environment(simulation, parts, random, time_limit, environment_kwargs)


ALL_TASKS = tuple((domain, name) for domain, tasks in _DOMAINS.items() for name in tasks)


def load(domain_name: str, task_name: str, task_kwargs: dict | None = None, environment_kwargs: dict | None = None,
         visualize_reward: bool = False) -> control.Environment:
    """The `control.Environment` of `domain_name` / `task_name` (`ALL_TASKS`), as `dm_control.suite.load`."""
    if domain_name not in _DOMAINS:
        raise ValueError(f"unknown domain {domain_name!r}; known: {', '.join(_DOMAINS)}")
    tasks = _DOMAINS[domain_name]
    if task_name not in tasks:
        raise ValueError(f"unknown task {task_name!r} of domain {domain_name!r}; known: {', '.join(tasks)}")
    if visualize_reward:
        raise ValueError("visualize_reward is not supported (the package's models have no reward materials)")
    task_kwargs = dict(task_kwargs or {})
    return tasks[task_name](environment_kwargs=environment_kwargs, **task_kwargs)
