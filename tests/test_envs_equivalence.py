"""The environments are the package's runs: an env episode with the built-in controller and zero
action is, step for step and to the bit, the package's own episode for the same seed and fault.

- `Quadrotor-v0` in "position" mode with action 0 against `fly_built(build_flight(config), seed)`
  (what `experiments/quad_hover.py` flies), with an LOE ramp, on hover and on the lemniscate, and
  to a loss of control at the same step;
- `CartPole-v0` in "nmpc_residual" mode with residual 0 against `run_episode` with the NMPC
  (hold 2), healthy and with a drift of d;
- the dm_control task against the Gymnasium env for the same seed and fault;
- the "rates" inner loop against the cascade, fed the cascade's own rate command and specific force;
- the streaming AC1 in `info` against the record's batch AC1.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mjcsd.envs
from mjcsd.envs import LossOfEffectiveness, ParameterDrift, suite

gym.register_envs(mjcsd.envs)


def _fly_env(faults, seed: int, n: int, trajectory: str = "hover", omega_max=None):
    env = gym.make("mjcsd/Quadrotor-v0", control_mode="position", trajectory=trajectory, faults=faults,
                   omega_max=omega_max)
    env.reset(seed=seed)
    plant = env.unwrapped.simulation.plant
    rows, ac1, info, terminated = [], [], None, False
    for _ in range(n):
        _, _, terminated, _, info = env.step(np.zeros(3, dtype=np.float32))
        rows.append(plant.log_row())
        ac1.append(np.where(info["indicators"]["ac1_valid"], info["indicators"]["ac1"], np.nan))
        if terminated:
            break
    env.close()
    return rows, np.array(ac1), info, terminated


# The last case loses control (a 90 % LOE with a top speed of 1150 rad/s, 4 % over hover) at 4.292 s.
@pytest.mark.parametrize("trajectory, loss, duration, omega_max", [("hover", 0.5, 1.2, None),
                                                                   ("lemniscate", 0.9, 2.0, None),
                                                                   ("hover", 0.9, 5.0, 1150.0)])
def test_position_mode_is_the_package_flight(trajectory, loss, duration, omega_max):
    from mjcsd.tasks.quadrotor import FlightConfig
    from mjcsd.studies.quadrotor.run import build_flight, fly_built

    config = FlightConfig(trajectory=trajectory, loss_of_effectiveness=loss, damaged_rotor=3, duration_s=duration,
                          fault_start_s=0.3, fault_ramp_s=0.2, omega_max=omega_max)
    record = fly_built(build_flight(config), seed=7)
    fault = LossOfEffectiveness(rotor=3, target=loss, start_s=0.3, ramp_s=0.2)
    rows, ac1, info, terminated = _fly_env([fault], 7, len(record.time), trajectory, omega_max)
    assert len(rows) == len(record.time)
    for name in ("position_ned", "velocity_ned", "euler", "rotor_speeds", "rotor_commands", "qpos"):
        assert np.array_equal(np.array([row[name] for row in rows]), record.log[name]), name
    assert terminated == record.failed == (omega_max is not None)
    if record.failed:
        assert info["failure_time_s"] == record.failure_time_s
        assert info["cost"] == 1.0 and info["outcome"] == "loss_of_control"
    # The streaming indicator is the record's batch indicator at each step (to round-off).
    assert np.array_equal(np.isnan(ac1), np.isnan(record.ac1))
    finite = np.isfinite(ac1)
    assert np.max(np.abs(ac1[finite] - record.ac1[finite])) < 1e-9


def test_position_mode_on_the_compiled_cascade_is_the_package_flight():
    """``controller="compiled"`` (the numba INDI kernel) against the Python flight: to 1e-9."""
    from mjcsd.tasks.quadrotor import FlightConfig
    from mjcsd.studies.quadrotor.run import build_flight, fly_built

    config = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.5, duration_s=1.0, fault_start_s=0.3,
                          fault_ramp_s=0.2)
    record = fly_built(build_flight(config), seed=5)
    env = gym.make("mjcsd/Quadrotor-v0", control_mode="position", trajectory="lemniscate", controller="compiled",
                   faults=[LossOfEffectiveness(3, 0.5, 0.3, 0.2)])
    env.reset(seed=5)
    plant = env.unwrapped.simulation.plant
    commands, positions = [], []
    for _ in range(len(record.time)):
        env.step(np.zeros(3, dtype=np.float32))
        commands.append(plant.rotor_commands)
        positions.append(plant.position_ned)
    assert np.max(np.abs(np.array(commands) - record.log["rotor_commands"])) < 1e-9 * 2200
    assert np.max(np.abs(np.array(positions) - record.log["position_ned"])) < 1e-9
    with pytest.raises(ValueError, match="position mode"):
        gym.make("mjcsd/Quadrotor-v0", control_mode="motors", controller="compiled")


def test_cartpole_zero_residual_is_run_episode():
    from mjcsd.control.nmpc import CartPoleNMPC
    from mjcsd.episode import run_episode
    from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleParameters, CartPoleSensing
    from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, CartPolePlant, CartPoleTask

    drift = ParameterDrift("destabilizing_amplifier", 2.5, start_s=0.2, duration_s=0.4)
    for faults in ([], [drift]):
        parameters = CartPoleParameters()
        plant = CartPolePlant(parameters, CartPoleSensing(), initial_state=(0.0, 0.0, 0.0, 0.0),
                              drift=faults[0] if faults else None)
        record = run_episode(plant, CartPoleNMPC(parameters), CartPoleTask(), duration_s=1.0, seed=3,
                             indicator=CARTPOLE_INDICATOR, hold_steps=CONTROL_HOLD_STEPS)
        env = gym.make("mjcsd/CartPole-v0", control_mode="nmpc_residual", faults=faults)
        env.reset(seed=3)
        env_plant = env.unwrapped.simulation.plant
        rows, ac1 = [], []
        for _ in range(len(record.time)):
            _, _, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
            rows.append(env_plant.log_row())
            indicators = info["indicators"]
            ac1.append(indicators["ac1"][0] if indicators["ac1_valid"][0] else np.nan)
        for name in ("z_true", "z_observed", "u_cmd", "u_act", "qpos"):
            assert np.array_equal(np.array([row[name] for row in rows]), record.log[name]), name
        ac1 = np.array(ac1)
        finite = np.isfinite(ac1)
        assert np.array_equal(finite, np.isfinite(record.ac1[:, 0]))
        assert np.max(np.abs(ac1[finite] - record.ac1[finite, 0])) < 1e-9
        env.close()


def test_dm_control_task_is_the_gymnasium_env():
    fault = {"kind": "loe", "rotor": 2, "target": 0.6, "start_s": 0.1, "ramp_s": 0.1}
    env = suite.load("quadrotor", "hover", task_kwargs={"random": 11, "faults": [fault], "control_mode": "motors"})
    gym_env = gym.make("mjcsd/Quadrotor-v0", control_mode="motors", faults=[fault])
    timestep = env.reset()
    observation, _ = gym_env.reset(seed=11)
    rng = np.random.default_rng(0)
    hover = env.task.simulation.parameters.hover_rotor_speed()
    limits = env.task.simulation.limits
    base = (hover - limits.omega_min) / (limits.omega_max - limits.omega_min) * 2 - 1
    for _ in range(100):
        action = np.clip(base + rng.uniform(-0.05, 0.05, 4), -1, 1).astype(np.float32)
        timestep = env.step(action)
        observation, reward, terminated, _, info = gym_env.step(action)
        flat = np.concatenate(list(timestep.observation.values()))
        assert np.array_equal(flat, observation.astype(np.float64))
        assert timestep.reward == reward
        assert env.task.info["fault"] == info["fault"]
        assert timestep.last() == terminated
        if terminated:  # the open-loop motors lose control: both doors at the same step
            assert timestep.discount == 0.0 and info["cost"] == 1.0
            break
    assert env.physics.data.ptr is env.task.simulation.plant.data  # the plant's own MjData


def test_rate_inner_loop_is_the_cascade_below_its_attitude_loop():
    """Fed what the cascade's outer loops produced, `RateINDI` commands what the cascade did."""
    from mjcsd.control.indi import CascadedINDI, INDIConfig
    from mjcsd.envs.inner_loop import RateINDI
    from mjcsd.parameters.quadrotor import QuadrotorParameters, RotorLimits
    from mjcsd.systems.quadrotor import QuadrotorPlant
    from mjcsd.trajectories import make_trajectory

    parameters, limits, config = QuadrotorParameters(), RotorLimits(), INDIConfig()
    plant = QuadrotorPlant(parameters, rotor_speed_noise=None, loss_of_effectiveness=(1, 1, 0.6, 1))
    cascade, inner = CascadedINDI(parameters, limits, config), RateINDI(parameters, limits, config)
    trajectory = make_trajectory("lemniscate")
    plant.reset(np.random.default_rng(5), position=trajectory.sample(0.0).position)
    worst = 0.0
    for k in range(300):
        t = k * plant.control_dt
        measurement, reference = plant.observe(), trajectory.sample(t)
        command = cascade.act(measurement, reference, t)
        # The cascade's desired specific force along -b3, from its position loop (module docstring of
        # mjcsd.control.indi, loop 1), written out here independently.
        p, v = measurement.position, measurement.velocity
        f = reference.acceleration + config.velocity_gain * (reference.velocity + config.position_gain
                                                              * (reference.position - p) - v)
        f[2] = min(f[2] - parameters.gravity, -config.min_vertical_specific_force)
        horizontal, limit = math.hypot(f[0], f[1]), -f[2] * math.tan(math.radians(config.max_tilt_deg))
        if horizontal > limit:
            f[:2] *= limit / horizontal
        specific_force = -float(f @ measurement.rotation[:, 2])
        inner_command = inner.act_rates(measurement, specific_force, cascade.last["rate_command"])
        worst = max(worst, float(np.max(np.abs(inner_command - command) / command)))
        plant.step(command)
    assert worst < 1e-9


def test_shimmy_wraps_the_dm_control_tasks():
    shimmy = pytest.importorskip("shimmy.dm_control_compatibility")
    from gymnasium.utils.env_checker import check_env

    for domain, task in (("quadrotor", "hover"), ("cartpole", "balance")):
        env = shimmy.DmControlCompatibilityV0(suite.load(domain, task, task_kwargs={"random": 0}))
        check_env(env, skip_render_check=True)
        observation, _ = env.reset(seed=0)
        assert "ac1" in observation
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
        assert not terminated and not truncated
        env.close()
