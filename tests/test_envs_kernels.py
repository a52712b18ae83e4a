"""The envs' compiled step (`mjcsd.envs.kernels`, `mjcsd.envs.compiled_plant`) against the Python
step it replaces: every observation, reward, termination, ``info`` and plant log row equal to the
bit, for every quadrotor mode, faults, sensor faults, ESC telemetry and a loss of control; the
compiled indicator against `StepIndicators`' Python objects on synthetic signals (constant
windows, spikes, offsets, both estimators, every alarm channel); `fsum` against `math.fsum`."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mjcsd.envs
from mjcsd.envs import kernels
from mjcsd.envs.indicator import StepIndicators
from mjcsd.indicators import AlarmRule, IndicatorSettings
from mjcsd.maths._jit import NUMBA_AVAILABLE

pytestmark = pytest.mark.skipif(not NUMBA_AVAILABLE, reason="the compiled step needs numba")
gym.register_envs(mjcsd.envs)


def _same(a, b, path=""):
    """Equal to the bit: same types, dtypes, shapes and bytes (NaN equal to NaN)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            _same(a[key], b[key], f"{path}/{key}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), path
        for n, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{n}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), (path, a, b)
    elif hasattr(a, "__dataclass_fields__"):
        for field in a.__dataclass_fields__:
            _same(getattr(a, field), getattr(b, field), f"{path}.{field}")
    else:
        assert type(a) is type(b) and (a == b or (a != a and b != b)), (path, a, b)


def _episode(compiled: bool, mode: str, steps: int, scale: float, seed: int = 3, **options):
    env = gym.make("mjcsd/Quadrotor-v0", control_mode=mode, compiled_step=compiled, **options)
    simulation = env.unwrapped.simulation
    observation, info = env.reset(seed=seed)
    rows = [(observation, info)]
    rng = np.random.default_rng(1)
    limits = simulation.limits
    hover = 2 * (simulation.parameters.hover_rotor_speed() - limits.omega_min) / (limits.omega_max - limits.omega_min) - 1
    for _ in range(steps):
        action = rng.uniform(-scale, scale, env.action_space.shape) + (hover if mode == "motors" else 0.0)
        result = env.step(action.astype(np.float32))
        plant = simulation.plant
        rows.append((result, plant.log_row(), plant.observe(), plant.active_loss_of_effectiveness,
                     simulation.indicators.alarm_time_s))
        if result[2] or result[3]:
            break
    env.close()
    return type(simulation.plant).__name__, rows


LOE_RAMP = [{"kind": "loe", "rotor": 2, "target": 0.6, "start_s": 0.5, "ramp_s": 1.0}]
CASES = {
    "motors": ("motors", 600, 0.05, {}),
    "motors-loe": ("motors", 400, 0.05, {"faults": LOE_RAMP}),
    "motors-escape": ("motors", 300, 0.9, {}),
    "motors-sensor-faults": ("motors", 400, 0.05, {"faults": [{"kind": "sensor_noise", "scale": 2.0, "start_s": 0.3},
                                                             {"kind": "sensor_delay", "steps": 3, "start_s": 0.5}]}),
    "rates": ("rates", 300, 0.05, {}),
    "position-loe": ("position", 600, 0.05, {"faults": LOE_RAMP}),
    "position-step-esc": ("position", 400, 0.05, {"esc_telemetry": True, "faults": [
        {"kind": "loe", "rotor": 3, "target": 0.95, "start_s": 0.0, "ramp_s": 0.0}]}),
    "position-lemniscate-loss": ("position", 1500, 0.05, {"trajectory": "lemniscate", "faults": [
        {"kind": "loe", "rotor": 1, "target": 0.99, "start_s": 1.0, "ramp_s": 0.5}]}),
    "position-privileged": ("position", 300, 0.05, {"privileged": True, "faults": LOE_RAMP}),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_compiled_step_equals_the_python_step_to_the_bit(name):
    mode, steps, scale, options = CASES[name]
    kind, compiled = _episode(True, mode, steps, scale, **options)
    python_kind, python = _episode(False, mode, steps, scale, **options)
    assert kind == "CompiledQuadrotorPlant" and python_kind == "QuadrotorPlant"
    assert len(compiled) == len(python)
    _same(compiled, python)
    if name in ("motors-escape", "position-lemniscate-loss"):
        assert compiled[-1][0][4]["outcome"] == "loss_of_control"


def test_a_cut_blade_keeps_the_python_plant():
    env = gym.make("mjcsd/Quadrotor-v0", faults=[{"kind": "blade_cut", "rotor": 1, "cut_fraction": 0.1, "start_s": 0.1}])
    env.reset(seed=0)
    assert type(env.unwrapped.simulation.plant).__name__ == "QuadrotorPlant"
    env.step(np.zeros(3, dtype=np.float32))


def test_compiled_step_is_checked():
    with pytest.raises(ValueError, match="compiled_step"):
        gym.make("mjcsd/Quadrotor-v0", compiled_step="yes")


def test_fsum_is_math_fsum():
    rng = np.random.default_rng(0)
    partials = np.zeros(kernels.FSUM_PARTIALS)
    cases = [rng.standard_normal(24), rng.standard_normal(24) * 1e-8 + 1100.0, np.array([1e-16, 1.0, 1e16]),
             np.array([1e308, 1e308 * 0.5, -1e308]), np.array([0.1] * 10), np.array([1.0, -1.0, 1e-300]),
             np.zeros(5), np.array([-0.0, -0.0]), np.array([2.0 ** -1074, 1.0, -1.0]),
             rng.standard_normal(40) * 10.0 ** rng.integers(-30, 30, 40)]
    for values in cases:
        if not all(map(math.isfinite, np.cumsum(values))):
            continue
        assert kernels.fsum(values, len(values), partials) == math.fsum(values.tolist())


def _signals():
    rng = np.random.default_rng(7)
    n = 700
    walk = np.cumsum(rng.standard_normal((n, 4)), axis=0)
    yield "walk", walk
    yield "offset", 1100.0 + 1e-6 * walk
    constant = np.full((n, 4), 1104.5)
    constant[300:310] += rng.standard_normal((10, 4))
    yield "constant-with-burst", constant
    quantised = np.round(1100.0 + rng.standard_normal((n, 4)) * 2.0, 0)
    yield "quantised", quantised
    ar = np.zeros((n, 4))
    for k in range(1, n):
        ar[k] = (0.5 + 0.49 * k / n) * ar[k - 1] + rng.standard_normal(4)
    yield "rising-ar1", ar
    spiky = rng.standard_normal((n, 4))
    spiky[200] = 1e6
    spiky[400, 1] = math.nan
    yield "spike-and-nan", spiky


@pytest.mark.parametrize("estimator", ["pearson", "acf"])
@pytest.mark.parametrize("channel", ["max", 2, None])
@pytest.mark.parametrize("sizes", [(3, 24, 4), (4, 32, 1), (1, 5, 2)])
def test_the_compiled_indicator_equals_the_python_one(estimator, channel, sizes):
    detrend, window, channels = sizes
    settings = IndicatorSettings(detrend_window=detrend, window=window,
                                 channels=tuple(f"c{i}" for i in range(channels)), estimator=estimator)
    if channel == 2 and channels < 3:
        channel = 0
    rule = None if channel is None else AlarmRule(threshold=0.6, consecutive=3, channel=channel)
    compiled, python = StepIndicators(settings, rule, compiled=True), StepIndicators(settings, rule, compiled=False)
    assert compiled.compiled and not python.compiled
    for name, signal in _signals():
        compiled.reset()
        python.reset()
        for k, row in enumerate(signal[:, :channels]):
            compiled.push(row.copy(), k * 0.004)
            python.push(row.copy(), k * 0.004)
            assert compiled._ac1_row == python._ac1_row or np.array_equal(compiled.ac1, python.ac1, equal_nan=True), (
                name, k)
            _same(compiled.info(), python.info(), f"{name}[{k}]")
        assert compiled.samples == python.samples


def test_the_cartpole_env_is_the_same_with_either_indicator():
    def run(compiled):
        env = gym.make("mjcsd/CartPole-v0")
        simulation = env.unwrapped.simulation
        simulation.indicators = StepIndicators(simulation.indicators.settings, simulation.indicators.rule,
                                               compiled=compiled)
        rows = [env.reset(seed=4)]
        rng = np.random.default_rng(0)
        for _ in range(300):
            rows.append(env.step(rng.uniform(-0.3, 0.3, 1).astype(np.float32)))
            if rows[-1][2]:
                break
        return rows

    _same(run(True), run(False))
