"""The envs' compiled step (`mjcsd.envs.kernels`, `mjcsd.envs.compiled_plant`) against the Python
step it replaces: every observation, reward, termination, ``info`` and plant log row equal to the
bit, for every quadrotor mode, faults, sensor faults, ESC telemetry and a loss of control; the
compiled indicator against `StepIndicators`' Python objects on synthetic signals (constant
windows, spikes, offsets, both estimators, every alarm channel); `fsum` against `math.fsum`."""

from __future__ import annotations

import dataclasses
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


# ---------------------------------------------------------------------------------------------
# "position" mode: the compiled cascade inside the step's kernel (`compiled_plant.fused_indi_step`)

def _position_env(**options):
    env = gym.make("mjcsd/Quadrotor-v0", control_mode="position", **options)
    return env, env.unwrapped.simulation


def test_the_default_position_controller_is_the_fused_compiled_cascade_where_it_is_exact():
    from mjcsd.envs.compiled_plant import compiled_cascade_is_exact

    assert compiled_cascade_is_exact()  # (the development machine; elsewhere the default is the Python class)
    env, simulation = _position_env()
    env.reset(seed=0)
    assert simulation.controller_kind == "compiled" and simulation._fused_indi
    assert type(simulation.controller).__name__ == "CompiledINDI"
    for options, kind in (({"controller": "python"}, "python"), ({"compiled_step": False}, "python"),
                          ({"controller": "compiled", "compiled_step": False}, "compiled")):
        env, simulation = _position_env(**options)
        env.reset(seed=0)
        assert simulation.controller_kind == kind and not simulation._fused_indi
    for mode in ("motors", "rates"):
        assert gym.make("mjcsd/Quadrotor-v0", control_mode=mode).unwrapped.simulation.controller_kind == "python"
    with pytest.raises(ValueError, match="controller"):
        gym.make("mjcsd/Quadrotor-v0", controller="numba")


POSITION_CASES = {
    # the fused compiled cascade, the compiled step with the Python cascade, CompiledINDI.act
    # without the fused call (sensor faults), each against the Python step with the Python cascade
    "fused-lemniscate-loe": ({}, {"trajectory": "lemniscate", "faults": LOE_RAMP}, 500),
    "fused-spiral-least-squares": ({}, {"trajectory": "spiral", "allocation": "least-squares"}, 400),
    "fused-esc-step": ({"controller": "compiled"}, {"esc_telemetry": True, "faults": [
        {"kind": "loe", "rotor": 4, "target": 0.7, "start_s": 0.2, "ramp_s": 0.0}]}, 400),
    "compiled-step-python-cascade": ({"controller": "python"}, {"faults": LOE_RAMP}, 400),
    "compiled-cascade-sensor-faults": ({"controller": "compiled"}, {"faults": [
        *LOE_RAMP, {"kind": "sensor_noise", "scale": 2.0, "start_s": 0.3},
        {"kind": "sensor_delay", "steps": 2, "start_s": 0.5}]}, 400),
}


def _position_actions(steps: int) -> list[np.ndarray]:
    """Small offsets, all-zero actions (the reference unshifted), signed zeros and some zero
    components, and actions beyond the box (clipped)."""
    rng = np.random.default_rng(5)
    actions = []
    for k in range(steps):
        action = rng.uniform(-0.05, 0.05, 3)
        if k % 7 == 0:
            action[:] = 0.0
        elif k % 7 == 1:
            action[:] = [-0.0, 0.0, -0.0]
        elif k % 7 == 2:
            action[rng.integers(0, 3)] = 0.0
        elif k % 53 == 3:
            action[0] = 1.5
        actions.append(action.astype(np.float32))
    return actions


def _position_episode(options: dict, steps: int, seed: int = 11):
    env, simulation = _position_env(**options)
    rows = [env.reset(seed=seed)]
    for action in _position_actions(steps):
        result = env.step(action)
        plant = simulation.plant
        rows.append((result, plant.log_row(), plant.observe(), simulation.controller.last,
                     simulation.indicators.alarm_time_s))
        if result[2] or result[3]:
            break
    env.close()
    return simulation, rows


@pytest.mark.parametrize("name", sorted(POSITION_CASES))
def test_the_position_step_equals_the_python_step_to_the_bit(name):
    controller, options, steps = POSITION_CASES[name]
    simulation, compiled = _position_episode({**controller, **options}, steps)
    python_simulation, python = _position_episode({**options, "compiled_step": False, "controller": "python"}, steps)
    assert simulation._fused_indi == name.startswith("fused") and not python_simulation._fused_indi
    assert type(python_simulation.controller).__name__ == "CascadedINDI"
    assert len(compiled) == len(python) == steps + 1
    _same(compiled, python)


class _Interrupted:
    """A hover whose acceleration is NaN while `broken` (the controller refuses that reference;
    the position and velocity the observation reads stay finite)."""

    def __init__(self, trajectory):
        self.trajectory, self.broken = trajectory, False

    def sample(self, t):
        sample = self.trajectory.sample(t)
        if self.broken:
            sample = dataclasses.replace(sample, acceleration=np.full(3, np.nan))
        return sample


def test_a_refused_input_changes_nothing_as_in_the_python_step():
    def run(options):
        env, simulation = _position_env(**options)
        simulation.trajectory = _Interrupted(simulation.trajectory)
        rows = [env.reset(seed=2)]
        actions = _position_actions(120)
        for k, action in enumerate(actions):
            if k == 40:
                simulation.trajectory.broken = True
                simulation._reference_time = None
            if k == 43:
                simulation.trajectory.broken = False
                simulation._reference_time = None
            if 40 <= k < 43:
                with pytest.raises(ValueError, match="reference holds NaN or inf"):
                    env.step(action)
                rows.append((simulation.steps, simulation.time))
                continue
            if k == 60 and simulation._fused_indi:  # the kernel refuses its measurement: CompiledINDI.act steps
                simulation._indi_work[0] = np.nan
            rows.append((env.step(action), simulation.plant.log_row()))
            if k == 60 and simulation._fused_indi:
                assert np.array_equal(simulation._indi_work[0:3], simulation.plant.observe().position)
        return simulation, rows

    simulation, compiled = run({})
    python_simulation, python = run({"compiled_step": False, "controller": "python"})
    assert simulation._fused_indi and not python_simulation._fused_indi
    _same(compiled, python)


def test_the_kernels_that_call_other_files_close_over_their_digest():
    """numba keys a cached kernel on its own file only: each kernel of the compiled plant that calls
    `mjcsd.flight.kernel`'s (or the indicator's, or INDI's) is a closure over the digest of those files,
    so a change there recompiles it (the mechanism `tests/test_flight_skeleton.py` checks end to end)."""
    from mjcsd.control import indi_kernel
    from mjcsd.envs import compiled_plant, kernels
    from mjcsd.flight import kernel as fk
    from mjcsd.flight import paper_sensing, plant_step
    from mjcsd.maths import dshot
    from mjcsd.systems import quadrotor_faults

    assert compiled_plant.CALLEE_DIGEST == fk.source_digest(fk, plant_step, quadrotor_faults, paper_sensing, dshot, kernels,
                                                            *indi_kernel.KERNEL_MODULES)
    for name in ("_chain", "plant_step", "fused_step", "fused_indi_step"):
        function = getattr(compiled_plant, name)
        code = getattr(function, "py_func", function).__code__
        assert "callee_digest" in code.co_freevars, name
