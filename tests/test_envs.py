"""The Gymnasium envs and dm_control tasks: Gymnasium's checker, faults, seeding, indicators, bad input, vectors.

Short episodes only (a few hundred steps at most).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mjcsd.envs
from mjcsd.envs import (BladeCut, FaultSampler, LossOfEffectiveness, ParameterDrift, SensorDelay, SensorNoise,
                        fault_from_dict, suite)
from mjcsd.envs.indicator import StepIndicators
from mjcsd.indicators import IndicatorSettings, moving_average_detrend, resilience_indicator, rolling_variance

gym.register_envs(mjcsd.envs)

MODES = [("mjcsd/Quadrotor-v0", "motors"), ("mjcsd/Quadrotor-v0", "rates"), ("mjcsd/Quadrotor-v0", "position"),
         ("mjcsd/CartPole-v0", "force"), ("mjcsd/CartPole-v0", "nmpc_residual")]


def _hover_action(env) -> np.ndarray:
    simulation = env.unwrapped.simulation
    limits = simulation.limits
    value = (simulation.parameters.hover_rotor_speed() - limits.omega_min) / (limits.omega_max - limits.omega_min)
    return np.full(4, 2 * value - 1, dtype=np.float32)


@pytest.mark.parametrize("env_id, mode", MODES)
def test_gymnasium_env_checker_passes(env_id, mode):
    env = gym.make(env_id, control_mode=mode)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.dtype == np.float32 and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.spec.max_episode_steps in (mjcsd.envs.QUADROTOR_EPISODE_STEPS, mjcsd.envs.CARTPOLE_EPISODE_STEPS)
    assert env.metadata["render_fps"] * env.unwrapped.dt == pytest.approx(1.0)
    observation, info = env.reset(seed=0)
    assert {"fault", "indicators", "cost", "outcome"} <= set(info)
    assert env.observation_space.contains(observation)
    env.close()


def test_unknown_id_mode_and_options_are_refused():
    with pytest.raises(gym.error.Error):
        gym.make("mjcsd/Quadrotor-v9")
    with pytest.raises(ValueError, match="unknown quadrotor control_mode 'thrust'"):
        gym.make("mjcsd/Quadrotor-v0", control_mode="thrust")
    with pytest.raises(ValueError, match="unknown cart-pole control_mode"):
        gym.make("mjcsd/CartPole-v0", control_mode="position")
    with pytest.raises(ValueError, match="unknown trajectory"):
        gym.make("mjcsd/Quadrotor-v0", trajectory="loop")
    env = gym.make("mjcsd/Quadrotor-v0")
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=0, options={"fault": []})
    with pytest.raises(ValueError, match="seed must be"):
        env.reset(seed=-1)


@pytest.mark.parametrize("spec, message", [
    ({"kind": "loe", "rotor": 5}, "rotor 5 does not exist"),
    ({"kind": "loe", "rotor": 0}, "rotor 0 does not exist"),
    ({"kind": "loe", "ramp_s": -1.0}, "ramp ends before it starts"),
    ({"kind": "loe", "target": 1.0}, "target"),
    ({"kind": "loe", "profile": "step", "ramp_s": 1.0}, "a step LOE has no ramp"),
    ({"kind": "loe", "profile": "cubic"}, "profile"),
    ({"kind": "loe", "start_s": float("nan")}, "start_s"),
    ({"kind": "blade_cut", "cut_fraction": 0.99}, "cut_fraction"),
    ({"kind": "drift", "parameter": "pole_length", "final_value": 1.0}, "drift parameter"),
    ({"kind": "sensor_delay", "steps": -2}, "sensor delay steps"),
    ({"kind": "loe", "rotr": 3}, "unknown field"),
    ({"kind": "icing"}, "unknown fault kind"),
])
def test_bad_fault_specs_are_refused_in_one_line(spec, message):
    with pytest.raises(ValueError, match=message) as raised:
        fault_from_dict(spec)
    assert "\n" not in str(raised.value)


def test_faults_that_do_not_fit_the_system_are_refused():
    with pytest.raises(ValueError, match="does not apply here"):
        gym.make("mjcsd/Quadrotor-v0", faults=[ParameterDrift("cart_mass", 0.5)])
    with pytest.raises(ValueError, match="does not apply here"):
        gym.make("mjcsd/CartPole-v0", faults=[LossOfEffectiveness()])
    with pytest.raises(ValueError, match="share start_s and ramp_s"):
        gym.make("mjcsd/Quadrotor-v0", faults=[LossOfEffectiveness(1, 0.2, 1.0), LossOfEffectiveness(2, 0.2, 2.0)])
    with pytest.raises(ValueError, match="same rotor"):
        gym.make("mjcsd/Quadrotor-v0", faults=[LossOfEffectiveness(1, 0.2), LossOfEffectiveness(1, 0.3)])


def test_a_refused_reset_leaves_the_episode_as_it_was():
    faults = [LossOfEffectiveness(3, 0.4, 0.1, 0.1)]
    env, reference = (gym.make("mjcsd/Quadrotor-v0", faults=faults) for _ in range(2))
    env.reset(seed=4)
    reference.reset(seed=4)
    zero = np.zeros(3, dtype=np.float32)
    for _ in range(20):
        env.step(zero)
        reference.step(zero)
    for options in ({"faults": [{"kind": "loe", "rotor": 7}]}, {"faults": [{"kind": "loe", "ramp_s": -0.5}]}):
        with pytest.raises(ValueError):
            env.reset(seed=9, options=options)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0.0, np.nan, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(4, dtype=np.float32))
    for _ in range(20):
        observation, _, _, _, info = env.step(zero)
        expected, _, _, _, expected_info = reference.step(zero)
        assert np.array_equal(observation, expected)
        assert info["fault"] == expected_info["fault"]


def test_actions_outside_the_box_are_clipped():
    env, reference = (gym.make("mjcsd/Quadrotor-v0", control_mode="motors") for _ in range(2))
    env.reset(seed=1)
    reference.reset(seed=1)
    hover = _hover_action(env)
    for k in range(5):
        big = hover.copy()
        big[k % 4] = 7.0 if k % 2 else -7.0
        clipped = np.clip(big, -1, 1)
        assert np.array_equal(env.step(big)[0], reference.step(clipped)[0])


def test_two_policies_meet_the_same_fault_at_the_same_time():
    """The fault is drawn from its own stream: whatever the policy, it starts at the same instant."""
    sampler = FaultSampler.loss_of_effectiveness(target=(0.3, 0.6), start_s=(0.1, 0.5), ramp_s=(0.0, 0.2))
    traces = []
    for policy in ("zero", "random"):
        env = gym.make("mjcsd/Quadrotor-v0", control_mode="position", fault_sampler=sampler)
        _, info = env.reset(seed=21)
        rng = np.random.default_rng(99)
        active, effectiveness, positions = [], [], []
        for _ in range(160):
            action = np.zeros(3) if policy == "zero" else rng.uniform(-0.5, 0.5, 3)
            _, _, terminated, _, info = env.step(action.astype(np.float32))
            active.append(info["fault"]["active"])
            effectiveness.append(env.unwrapped.simulation.plant.active_loss_of_effectiveness)
            positions.append(env.unwrapped.simulation.plant.position_ned)
            assert not terminated
        traces.append((info["fault"], np.array(active), np.array(effectiveness), np.array(positions)))
    (fault_a, active_a, lambda_a, position_a), (fault_b, active_b, lambda_b, position_b) = traces
    assert fault_a == fault_b and fault_a["kind"] == "loe"
    assert np.array_equal(active_a, active_b) and active_a.any() and not active_a[0]
    assert np.array_equal(lambda_a, lambda_b)
    assert not np.allclose(position_a, position_b)  # the policies did fly differently
    # Another seed draws another fault; the same seed the same one.
    env = gym.make("mjcsd/Quadrotor-v0", fault_sampler=sampler)
    assert env.reset(seed=22)[1]["fault"] != env.reset(seed=21)[1]["fault"]
    assert env.reset(seed=21)[1]["fault"]["faults"] == env.reset(seed=21)[1]["fault"]["faults"]


def test_reset_with_a_seed_repeats_and_later_resets_continue():
    env = gym.make("mjcsd/CartPole-v0", control_mode="force", initial_state_noise=0.01)
    first = env.reset(seed=3)[0]
    second = env.reset()[0]
    assert np.array_equal(env.reset(seed=3)[0], first)
    assert np.array_equal(env.reset()[0], second)
    assert not np.array_equal(first, second)


def test_ground_truth_is_in_the_observation_only_when_privileged():
    faults = [LossOfEffectiveness(2, 0.5, start_s=0.04)]
    plain = gym.make("mjcsd/Quadrotor-v0", faults=faults)
    privileged = gym.make("mjcsd/Quadrotor-v0", faults=faults, privileged=True)
    assert privileged.observation_space.shape[0] == plain.observation_space.shape[0] + 5
    a, _ = plain.reset(seed=0)
    b, _ = privileged.reset(seed=0)
    assert np.array_equal(a, b[:len(a)]) and b[-1] == 0.0
    for _ in range(12):
        a, _, _, _, info = plain.step(np.zeros(3, dtype=np.float32))
        b, _, _, _, _ = privileged.step(np.zeros(3, dtype=np.float32))
    assert np.array_equal(a, b[:len(a)])
    assert np.allclose(b[-5:-1], [1.0, 0.5, 1.0, 1.0]) and b[-1] == 1.0
    assert info["fault"]["active"] and info["fault"]["rotor"] == 2 and info["fault"]["severity"] == 0.5
    assert info["fault"]["onset_s"] == 0.04


def test_cartpole_drift_is_labelled_and_costs_on_escape():
    drift = ParameterDrift("destabilizing_amplifier", 40.0, start_s=0.05, duration_s=0.2)
    env = gym.make("mjcsd/CartPole-v0", control_mode="force", faults=[drift], privileged=True, noise=False,
                   initial_state=(0.0, 0.0, 0.05, 0.0))
    env.reset(seed=0)
    for step in range(300):
        observation, reward, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
        if terminated:
            break
    assert terminated and info["outcome"] == "escaped" and info["cost"] == 1.0 and reward == 0.0
    assert info["fault"]["kind"] == "drift" and info["fault"]["active"]
    assert observation[-3] == pytest.approx(40.0) if info["time_s"] >= 0.25 else observation[-3] > 1.0


def test_sensor_delay_and_noise_act_on_what_is_seen():
    delayed = gym.make("mjcsd/CartPole-v0", control_mode="force", faults=[SensorDelay(steps=3, start_s=0.0)])
    observation, _ = delayed.reset(seed=2)
    plant = delayed.unwrapped.simulation.plant
    truth = [plant.observe()]
    seen = [observation[:4]]
    for _ in range(10):
        observation, *_ = delayed.step(np.array([0.3], dtype=np.float32))
        truth.append(plant.observe())
        seen.append(observation[:4])
    for k in range(3, 11):
        assert np.array_equal(seen[k], truth[k - 3].astype(np.float32))
    quiet = gym.make("mjcsd/Quadrotor-v0", faults=[SensorNoise(scale=0.0)])
    clean = gym.make("mjcsd/Quadrotor-v0")
    noisy = gym.make("mjcsd/Quadrotor-v0", faults=[SensorNoise(scale=5.0, start_s=0.02)])
    outputs = [env.reset(seed=1)[0] for env in (quiet, clean, noisy)]
    for _ in range(10):
        outputs = [env.step(np.zeros(3, dtype=np.float32))[0] for env in (quiet, clean, noisy)]
    assert np.array_equal(outputs[0], outputs[1]) and not np.array_equal(outputs[1], outputs[2])


def test_blade_cut_builds_the_vibrating_plant():
    cut = BladeCut(rotor=1, cut_fraction=0.1, start_s=0.0)
    env = gym.make("mjcsd/Quadrotor-v0", faults=[cut])
    _, info = env.reset(seed=0)
    plant = env.unwrapped.simulation.plant
    assert plant.vibration is not None and plant.vibration.rotor == 1
    assert plant.loss_of_effectiveness[0] == pytest.approx(1 - cut.damage().loss_of_effectiveness())
    assert plant.vibration.imbalance == pytest.approx(cut.damage().imbalance_kg_m())
    for _ in range(10):
        _, _, terminated, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert not terminated and info["fault"]["kind"] == "blade_cut"
    # The next episode without the cut goes back to the plant without vibration.
    env.reset(seed=0, options={"faults": []})
    assert env.unwrapped.simulation.plant.vibration is None


def test_streaming_variance_and_ac1_match_the_batch_indicators():
    rng = np.random.default_rng(0)
    n, settings = 700, IndicatorSettings(detrend_window=3, window=24, channels=("a", "b"))
    signal = np.cumsum(rng.standard_normal((n, 2)), axis=0) + np.array([1e4, -3.0])
    signal[300:340, 1] = 2.5  # a constant stretch: variance 0, AC1 undefined
    monitor = StepIndicators(settings)
    ac1, variance, full = [], [], []
    for k, row in enumerate(signal):
        monitor.push(row, k * 0.004)
        info = monitor.info()
        ac1.append(np.where(info["ac1_valid"], info["ac1"], np.nan))
        variance.append(np.where(info["variance_valid"], info["variance"], np.nan))
        full.append(info["window_full"])
    ac1, variance = np.array(ac1), np.array(variance)
    expected_variance = rolling_variance(moving_average_detrend(signal, 3), 24)
    expected_ac1 = resilience_indicator(signal, 3, 24)
    assert np.array_equal(np.isnan(variance), np.isnan(expected_variance))
    finite = np.isfinite(expected_variance)
    assert np.allclose(variance[finite], expected_variance[finite], rtol=1e-9, atol=1e-12)
    both = np.isfinite(expected_ac1)
    assert np.array_equal(np.isfinite(ac1), both)
    assert np.max(np.abs(ac1[both] - expected_ac1[both])) < 1e-9
    assert full.index(True) == 3 - 1 + 24 - 1


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs(mode):
    envs = gym.make_vec("mjcsd/Quadrotor-v0", num_envs=2, vectorization_mode=mode, control_mode="position")
    try:
        observations, infos = envs.reset(seed=[0, 1])
        assert observations.shape == (2, 20) and observations.dtype == np.float32
        for _ in range(5):
            observations, rewards, terminated, truncated, infos = envs.step(np.zeros((2, 3), dtype=np.float32))
        assert rewards.shape == (2,) and not terminated.any()
        assert "indicators" in infos and "cost" in infos
    finally:
        envs.close()


def test_dm_control_tasks_load_step_and_refuse_nonsense():
    for domain, task in suite.ALL_TASKS:
        env = suite.load(domain, task, task_kwargs={"random": 0})
        timestep = env.reset()
        assert timestep.first() and "ac1" in timestep.observation
        spec = env.action_spec()
        timestep = env.step(np.zeros(spec.shape))
        assert timestep.mid() and np.isfinite(timestep.reward)
        assert env.control_timestep() == pytest.approx(env.task.simulation.control_dt)
        with pytest.raises(ValueError, match="NaN"):
            env.step(np.full(spec.shape, np.nan))
    assert ("quadrotor", "lemniscate") in suite.ALL_TASKS and ("cartpole", "balance") in suite.ALL_TASKS
    with pytest.raises(ValueError, match="unknown domain"):
        suite.load("hopper", "hop")
    with pytest.raises(ValueError, match="unknown task"):
        suite.load("quadrotor", "backflip")
    with pytest.raises(ValueError, match="does not exist"):
        suite.load("quadrotor", "hover", task_kwargs={"faults": [{"kind": "loe", "rotor": 6}]})


@pytest.mark.render
def test_rgb_array_render_with_the_indicator_panel():
    from mjcsd import _gl

    available, reason = _gl.render_available()
    if not available:
        pytest.skip(reason)
    env = gym.make("mjcsd/Quadrotor-v0", render_mode="rgb_array", width=96, height=80, indicator_panel=True)
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.zeros(3, dtype=np.float32))
    frame = env.render()
    assert frame.shape == (80, 96, 3) and frame.dtype == np.uint8
    assert frame[-20:].std() > 0  # the AC1 traces are drawn in the panel
    env.close()


def test_the_demo_runs_and_refuses_bad_flags(capsys):
    from mjcsd.cli import envs_demo

    results = envs_demo.main(["--duration", "0.4", "--fault-start", "0.1", "--ramp", "0.1", "--no-video"])
    assert [result["policy"] for result in results] == ["builtin", "random"]
    assert "alarm: AC1 above" in capsys.readouterr().out
    for argv in (["--loe", "1.5"], ["--duration", "0"], ["--repeat", "0"], ["--seed", "-1"]):
        with pytest.raises(SystemExit) as exited:
            envs_demo.main(argv + ["--no-video"])
        assert exited.value.code == 2
        assert "error: argument" in capsys.readouterr().err.strip().splitlines()[-1]  # argparse's usage, then one line


def test_privileged_lambda_is_what_the_plant_applies_next():
    """On a ramp, the privileged lambda at t is the plant's lambda over the period that starts at t."""
    env = gym.make("mjcsd/Quadrotor-v0", faults=[LossOfEffectiveness(4, 0.6, start_s=0.02, ramp_s=0.1)],
                   privileged=True)
    observation, _ = env.reset(seed=0)
    plant = env.unwrapped.simulation.plant
    for _ in range(40):
        seen = observation[-5:-1].astype(np.float64)
        observation, *_ = env.step(np.zeros(3, dtype=np.float32))
        assert np.allclose(seen, plant.active_loss_of_effectiveness, rtol=0, atol=1e-6)


@pytest.mark.render
def test_dm_control_physics_renders_the_plants_scene():
    from mjcsd import _gl

    available, reason = _gl.render_available()
    if not available:
        pytest.skip(reason)
    for domain, task, camera in (("quadrotor", "hover", "chase"), ("cartpole", "balance", "fixed")):
        env = suite.load(domain, task, task_kwargs={"random": 0})
        env.reset()
        env.step(np.zeros(env.action_spec().shape))
        image = env.physics.render(48, 64, camera_id=camera)
        assert image.shape == (48, 64, 3) and image.std() > 0
