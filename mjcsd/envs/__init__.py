"""The testbed as environments: Gymnasium envs and dm_control tasks over the package's plants.

Importing this package registers ``mjcsd/Quadrotor-v0`` and ``mjcsd/CartPole-v0`` with
Gymnasium (``gym.register_envs(mjcsd.envs)`` keeps the import visible to linters);
`mjcsd.envs.suite.load(domain, task)` gives the dm_control tasks.  Faults are scheduled, labelled
events (`mjcsd.envs.faults`), the resilience indicator is in every step's ``info`` and the streams
of an episode's randomness are independent (`mjcsd.envs.streams`).  See docs/envs.md.
"""

from __future__ import annotations

import gymnasium as gym

from mjcsd.envs.faults import (BladeCut, FaultSampler, LossOfEffectiveness, ParameterDrift, SensorDelay,  # noqa: F401
                               SensorNoise, fault_from_dict)
from mjcsd.envs.gym_envs import CartPoleEnv, QuadrotorEnv  # noqa: F401

QUADROTOR_ID = "mjcsd/Quadrotor-v0"
CARTPOLE_ID = "mjcsd/CartPole-v0"
# Truncation: the package's flight (20 s at 250 Hz) and cart-pole episode (10 s at 100 Hz) lengths.
QUADROTOR_EPISODE_STEPS = 5000
CARTPOLE_EPISODE_STEPS = 1000
ENV_IDS = (QUADROTOR_ID, CARTPOLE_ID)


def _register() -> None:
    for env_id, entry_point, steps in ((QUADROTOR_ID, "mjcsd.envs.gym_envs:QuadrotorEnv", QUADROTOR_EPISODE_STEPS),
                                       (CARTPOLE_ID, "mjcsd.envs.gym_envs:CartPoleEnv", CARTPOLE_EPISODE_STEPS)):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=steps)


_register()
