"""A drifting d or M (mjcsd.systems.cartpole_drift): the linear law at every step, the drifted
plant against the paper's equations of motion and against a model compiled at the drifted value,
no change when the drift goes nowhere, seeds, the codec, and bad input."""

import math

import mujoco
import numpy as np
import pytest

from cartpole_reference import paper_accelerations
from mjcsd.episode import run_episode
from mjcsd.parameters.cartpole import CartPoleParameters, CartPoleSensing
from mjcsd.sweep import from_spec_params, spec_params
from mjcsd.systems.cartpole import (
    CART_BODY,
    CARTPOLE_INDICATOR,
    CartPolePlant,
    CartPoleTask,
    build_model,
)
from mjcsd.systems.cartpole_drift import ParameterDrift, drift_values

DT = CartPolePlant.control_dt


class _StateFeedback:
    """u = -K z, a stabilising-ish linear law: cheap, deterministic, not the NMPC."""

    gains = np.array([-1.0, -3.0, 40.0, 6.0])

    def reset(self) -> None:
        pass

    def act(self, observation, reference, t):
        return float(self.gains @ observation)


def _episode(drift, seed=3, duration_s=1.5, parameters=CartPoleParameters()):
    plant = CartPolePlant(parameters, CartPoleSensing(), initial_state=(0.05, 0.0, 0.05, 0.0), drift=drift)
    return run_episode(plant, _StateFeedback(), CartPoleTask(), duration_s=duration_s, seed=seed,
                       indicator=CARTPOLE_INDICATOR)


def _law(initial, drift, t):
    """The linear law written independently: numpy interpolation between the two corners."""
    if drift.duration_s == 0:
        return drift.final_value if t >= drift.start_s else initial
    return float(np.interp(t, [drift.start_s, drift.end_s], [initial, drift.final_value]))


@pytest.mark.parametrize("drift", [
    ParameterDrift("destabilizing_amplifier", 3.0, start_s=0.2, duration_s=0.5),
    ParameterDrift("destabilizing_amplifier", 0.5, start_s=0.0, duration_s=0.37),
    ParameterDrift("cart_mass", 0.1, start_s=0.1, duration_s=0.8),
    ParameterDrift("cart_mass", 3.5, start_s=0.33, duration_s=0.0),
], ids=["d-up", "d-down", "M-down", "M-step"])
def test_the_parameter_at_each_step_is_the_linear_law_and_is_what_the_model_holds(drift):
    p = CartPoleParameters()
    initial = getattr(p, drift.parameter)
    plant = CartPolePlant(p, None, drift=drift)
    plant.reset(np.random.default_rng(0))
    cart = plant.model.body(CART_BODY).id
    for k in range(120):
        plant.step(0.0)
        expected = _law(initial, drift, k * DT)
        assert plant.log_row()["drift_value"] == pytest.approx(expected, rel=1e-13, abs=1e-15)
        if drift.parameter == "destabilizing_amplifier":
            assert plant.model.opt.gravity[2] == pytest.approx(-p.gravity * expected, rel=1e-13)
            assert plant.model.body_mass[cart] == p.cart_mass
        else:
            assert plant.model.body_mass[cart] == pytest.approx(expected, rel=1e-13)
            assert plant.model.opt.gravity[2] == -p.gravity
    times = DT * np.arange(120)
    np.testing.assert_allclose(drift_values(drift, initial, times),
                               [_law(initial, drift, t) for t in times], rtol=1e-13)


@pytest.mark.parametrize("parameter, final", [("destabilizing_amplifier", 3.5), ("cart_mass", 0.1)])
@pytest.mark.parametrize("actuator_tau", [0.0333, None], ids=["actuator", "no-actuator"])
def test_drifted_accelerations_equal_the_papers_equations_at_the_drifted_value(parameter, final, actuator_tau):
    """Step the drifting plant; at several steps compare qacc at random states with the paper's
    equations (cartpole_reference, numpy) at the value the plant is running, and with a model
    compiled at that value (to the bit: the drifted model is the one MuJoCo would compile)."""
    base = CartPoleParameters(actuator_tau=actuator_tau)
    drift = ParameterDrift(parameter, final, start_s=0.0, duration_s=0.9)
    plant = CartPolePlant(base, None, drift=drift)
    plant.reset(np.random.default_rng(1))
    rng = np.random.default_rng(11)
    seen = []
    for k in range(101):
        plant.step(0.0)
        if k not in (13, 47, 71, 100):
            continue
        value = plant.log_row()["drift_value"]
        seen.append(value)
        drifted = base.replace(**{parameter: value})
        compiled = build_model(drifted)
        compiled_data = mujoco.MjData(compiled)
        data = mujoco.MjData(plant.model)  # a scratch state on the plant's own (drifted) model
        for _ in range(10):
            z = rng.uniform([-2, -3, -math.pi, -8], [2, 3, math.pi, 8])
            u_act = rng.uniform(-50, 50)
            for m, d in ((plant.model, data), (compiled, compiled_data)):
                d.qpos[:] = [z[0], z[2]]
                d.qvel[:] = [z[1], z[3]]
                if m.na:
                    d.act[0] = u_act
                else:
                    d.ctrl[0] = u_act
                mujoco.mj_forward(m, d)
            expected = paper_accelerations(drifted, z, u_act)
            np.testing.assert_allclose(data.qacc, expected, rtol=1e-10, atol=1e-10 * (1 + np.abs(expected).max()))
            assert np.array_equal(data.qacc, compiled_data.qacc)
    assert seen[-1] == final and len(set(seen)) == 4


@pytest.mark.parametrize("parameter", ["destabilizing_amplifier", "cart_mass"])
def test_a_drift_to_the_nominal_value_is_bit_identical_to_no_drift(parameter):
    nominal = getattr(CartPoleParameters(), parameter)
    plain = _episode(None)
    drifted = _episode(ParameterDrift(parameter, nominal, start_s=0.1, duration_s=0.5))
    assert drifted.log.pop("drift_value").tolist() == [nominal] * len(drifted.time)
    assert plain.log.keys() == drifted.log.keys()
    for name in plain.log:
        assert np.array_equal(plain.log[name], drifted.log[name]), name
    assert np.array_equal(plain.monitored, drifted.monitored)
    assert np.array_equal(plain.ac1, drifted.ac1, equal_nan=True)
    assert (plain.outcome, plain.failure_time_s) == (drifted.outcome, drifted.failure_time_s)


def test_a_drift_changes_the_run_and_a_seed_fixes_it_across_resets_of_one_plant():
    drift = ParameterDrift("destabilizing_amplifier", 4.0, start_s=0.0, duration_s=1.0)
    plant = CartPolePlant(CartPoleParameters(), CartPoleSensing(), initial_state=(0.05, 0.0, 0.05, 0.0), drift=drift)
    runs = [run_episode(plant, _StateFeedback(), CartPoleTask(), duration_s=1.5, seed=5,
                        indicator=CARTPOLE_INDICATOR) for _ in range(2)]
    # the second run starts from the nominal model again (reset re-applies p(0))
    assert np.array_equal(runs[0].log["z_true"], runs[1].log["z_true"])
    assert runs[0].log["drift_value"][0] == 1.0
    fresh = _episode(drift, seed=5)
    assert np.array_equal(fresh.log["z_true"], runs[0].log["z_true"])
    nominal = _episode(None, seed=5)
    n = min(len(nominal.time), len(fresh.time))
    assert not np.array_equal(nominal.log["z_true"][:n], fresh.log["z_true"][:n])


def test_the_plant_describes_its_drift_and_leaves_its_description_alone_without_one():
    drift = ParameterDrift("cart_mass", 0.2, start_s=1.0, duration_s=4.0)
    described = CartPolePlant(drift=drift).describe()
    assert {k: described[k] for k in drift.describe()} == {
        "drift_parameter": "cart_mass", "drift_final_value": 0.2, "drift_start_s": 1.0, "drift_duration_s": 4.0}
    assert not any(key.startswith("drift") for key in CartPolePlant().describe())


def test_a_drift_is_plain_numbers_that_the_sweep_codec_round_trips():
    drift = ParameterDrift("destabilizing_amplifier", 3, start_s=2, duration_s=15)
    params = spec_params(drift)
    assert params == {"parameter": "destabilizing_amplifier", "final_value": 3.0, "start_s": 2.0, "duration_s": 15.0}
    assert all(type(v) in (str, float) for v in params.values())
    assert from_spec_params(ParameterDrift, params) == drift


@pytest.mark.parametrize("kwargs, message", [
    ({"parameter": "pole_mass", "final_value": 1.0}, "drift parameter must be one of"),
    ({"parameter": "cart_mass", "final_value": 0.0}, "final_value must be a positive finite"),
    ({"parameter": "cart_mass", "final_value": -1.0}, "final_value must be a positive finite"),
    ({"parameter": "cart_mass", "final_value": math.nan}, "final_value must be a positive finite"),
    ({"parameter": "destabilizing_amplifier", "final_value": math.inf}, "final_value must be a positive finite"),
    ({"parameter": "destabilizing_amplifier", "final_value": "3"}, "final_value must be a number"),
    ({"parameter": "cart_mass", "final_value": 1.0, "start_s": -0.1}, "start_s must be a non-negative"),
    ({"parameter": "cart_mass", "final_value": 1.0, "duration_s": -1.0}, "duration_s must be a non-negative"),
    ({"parameter": "cart_mass", "final_value": 1.0, "duration_s": math.nan}, "duration_s must be a non-negative"),
    ({"parameter": "cart_mass", "final_value": 1.0, "start_s": math.inf}, "start_s must be a non-negative"),
    ({"parameter": "cart_mass", "final_value": True}, "final_value must be a number"),
])
def test_bad_drifts_raise_one_line_value_errors(kwargs, message):
    with pytest.raises(ValueError, match=message) as error:
        ParameterDrift(**kwargs)
    assert "\n" not in str(error.value)


def test_a_plant_rejects_a_drift_that_is_not_a_parameter_drift():
    with pytest.raises(ValueError, match="drift must be a ParameterDrift or None, got dict"):
        CartPolePlant(drift={"parameter": "cart_mass", "final_value": 1.0})
