"""The MuJoCo cart-pole against the paper's Section III-A-1: equations of motion (with the
destabilising amplifier d), inertia, actuator lag, sensing noise and delay, names and bad input."""

import math

import mujoco
import numpy as np
import pytest

from mjcsd.systems.cartpole import (
    CAMERAS,
    CARTPOLE_INDICATOR,
    FORCE_ACTUATOR,
    HINGE_JOINT,
    MODEL_XML,
    SCENE_XML,
    SLIDER_JOINT,
    CartPolePlant,
    build_model,
)
from mjcsd.parameters.cartpole import CartPoleParameters, CartPoleSensing
from cartpole_reference import paper_accelerations

D_GRID = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
M_GRID = (0.1, 0.2, 1.0, 2.0, 3.0)


def _set_state(model, data, z, u_act):
    data.qpos[:] = [z[0], z[2]]
    data.qvel[:] = [z[1], z[3]]
    if model.na:
        data.act[0] = u_act  # filter dynamics: the force is the activation
    else:
        data.ctrl[0] = u_act


@pytest.mark.parametrize("actuator_tau", [0.0333, None], ids=["actuator", "no-actuator"])
def test_accelerations_equal_the_papers_equations_across_d_and_M(actuator_tau):
    rng = np.random.default_rng(7)
    for d in D_GRID:
        for cart_mass in M_GRID:
            p = CartPoleParameters(cart_mass=cart_mass, destabilizing_amplifier=d, actuator_tau=actuator_tau)
            model = build_model(p)
            data = mujoco.MjData(model)
            for _ in range(20):
                z = rng.uniform([-2, -3, -math.pi, -8], [2, 3, math.pi, 8])
                u_act = rng.uniform(-50, 50)
                _set_state(model, data, z, u_act)
                mujoco.mj_forward(model, data)
                expected = paper_accelerations(p, z, u_act)
                np.testing.assert_allclose(data.qacc, expected, rtol=1e-10, atol=1e-10 * (1 + np.abs(expected).max()))


def test_mass_matrix_holds_pole_inertia_about_its_centre_of_mass():
    p = CartPoleParameters(cart_mass=0.2)
    model = build_model(p)
    data = mujoco.MjData(model)
    for theta in (0.0, 0.4, -1.2, 2.5):
        data.qpos[:] = [0.3, theta]
        mujoco.mj_forward(model, data)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        ml = p.pole_mass * p.pole_length
        expected = [[p.cart_mass + p.pole_mass, ml * math.cos(theta)],
                    [ml * math.cos(theta), p.pole_inertia + p.pole_mass * p.pole_length**2]]
        np.testing.assert_allclose(full, expected, rtol=1e-12, atol=1e-14)


def test_positive_theta_tilts_the_pole_towards_plus_x():
    model = build_model()
    data = mujoco.MjData(model)
    data.qpos[:] = [0.0, 0.3]
    mujoco.mj_forward(model, data)
    pole_com = data.body("pole").xipos
    cart = data.body("cart").xpos
    assert pole_com[0] - cart[0] == pytest.approx(0.5 * math.sin(0.3), abs=1e-12)
    assert pole_com[2] - cart[2] == pytest.approx(0.5 * math.cos(0.3), abs=1e-12)


def test_destabilizing_amplifier_is_a_gravity_scale_and_integration_is_rk4_at_100_hz():
    model = build_model(CartPoleParameters(destabilizing_amplifier=2.5))
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -9.81 * 2.5])
    assert model.opt.timestep == pytest.approx(0.01)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.actuator_dyntype[0] == mujoco.mjtDyn.mjDYN_FILTER


def _rk4_lag_factor(h_over_tau):
    z = -h_over_tau
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


def test_actuator_step_response_is_the_first_order_lag_under_rk4():
    tau = 0.0333
    plant = CartPolePlant(CartPoleParameters(actuator_tau=tau), sensing=None)
    plant.reset(np.random.default_rng(0))
    u_act = []
    for _ in range(30):
        plant.step(1.0)
        u_act.append(plant.u_act)
    k = np.arange(1, 31)
    exact_rk4 = 1 - _rk4_lag_factor(0.01 / tau) ** k
    np.testing.assert_allclose(u_act, exact_rk4, rtol=0, atol=1e-13)
    continuous = 1 - np.exp(-k * 0.01 / tau)
    # RK4's local error at h/tau = 0.3 is about 0.3^5/120 = 2e-5 per step.
    np.testing.assert_allclose(u_act, continuous, rtol=0, atol=1e-4)
    assert abs(u_act[2] - continuous[2]) > 1e-7  # it is RK4, not the exact exponential


def test_no_actuator_switch_applies_the_command_at_once():
    plant = CartPolePlant(CartPoleParameters(actuator_tau=None), sensing=None)
    assert plant.model.na == 0 and not plant.has_actuator_dynamics
    plant.reset(np.random.default_rng(0))
    plant.step(3.0)
    assert plant.u_act == 3.0
    row = plant.log_row()
    assert row["u_cmd"] == row["u_act"] == 3.0
    # one RK4 step of a constant force from rest: the cart has moved
    assert row["z_true"][1] > 0


def test_names_cameras_and_random_controls_raise_no_warnings():
    for path in (MODEL_XML, SCENE_XML):
        model = mujoco.MjModel.from_xml_path(str(path))
        for name in (SLIDER_JOINT, HINGE_JOINT):
            model.joint(name)
        model.actuator(FORCE_ACTUATOR)
    scene = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    for camera in CAMERAS:
        scene.camera(camera)
    plant = CartPolePlant()
    rng = np.random.default_rng(3)
    plant.reset(rng)
    for _ in range(500):
        plant.step(rng.normal(0, 5))
        assert plant.numerics_ok()
    assert CARTPOLE_INDICATOR.detrend_window == 4 and CARTPOLE_INDICATOR.window == 32


def _noise(seed, steps=4000, sensing=CartPoleSensing()):
    plant = CartPolePlant(sensing=sensing)
    plant.reset(np.random.default_rng(seed))
    out = []
    for _ in range(steps):
        plant.step(0.0)
        row = plant.log_row()
        out.append(row["z_measured"] - row["z_true"])
    return np.array(out)


def test_measurement_noise_has_the_papers_scales_and_is_seeded():
    noise = _noise(11, steps=20000)
    sigma = np.array(CartPoleSensing().as_vector())
    np.testing.assert_allclose(noise.std(axis=0), sigma, rtol=0.03)
    assert np.all(np.abs(noise.mean(axis=0)) < 4 * sigma / math.sqrt(len(noise)))
    # white: no lag-1 correlation
    for j in range(4):
        assert abs(np.corrcoef(noise[1:, j], noise[:-1, j])[0, 1]) < 0.03
    np.testing.assert_array_equal(_noise(5, 200), _noise(5, 200))
    assert not np.allclose(_noise(5, 200), _noise(6, 200))
    np.testing.assert_array_equal(_noise(5, 50, sensing=None), 0.0)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_measurement_delay_shows_the_measurement_from_delay_samples_ago(delay):
    plant = CartPolePlant(CartPoleParameters(), measurement_delay=delay, initial_state=(0.1, 0, 0.05, 0))
    plant.reset(np.random.default_rng(2))
    measured = [plant.observe()]  # measurement at t = 0
    observed = [plant.observe()]
    for k in range(20):
        plant.step(np.sin(k))
        measured.append(plant.log_row()["z_measured"])
        observed.append(plant.observe())
    for n in range(len(measured)):
        np.testing.assert_array_equal(observed[n], measured[max(n - delay, 0)])
    # the delay does not change the noise drawn
    undelayed = CartPolePlant(CartPoleParameters(), initial_state=(0.1, 0, 0.05, 0))
    undelayed.reset(np.random.default_rng(2))
    for k in range(20):
        undelayed.step(np.sin(k))
    np.testing.assert_array_equal(undelayed.log_row()["z_measured"], measured[-1])


def test_bad_parameters_raise_value_errors():
    with pytest.raises(ValueError, match="cart_mass"):
        CartPoleParameters(cart_mass=0.0)
    with pytest.raises(ValueError, match="destabilizing_amplifier"):
        CartPoleParameters(destabilizing_amplifier=-1.0)
    with pytest.raises(ValueError, match="measurement_delay"):
        CartPolePlant(measurement_delay=-1)
    with pytest.raises(ValueError, match="state"):
        CartPolePlant(initial_state=(0, 0, 0))
    with pytest.raises(ValueError, match="noise"):
        CartPolePlant(sensing=CartPoleSensing(sigma_x=-0.1))


def test_plants_with_equal_parameters_own_separate_models():
    first, second = CartPolePlant(), CartPolePlant()
    assert first.model is not second.model
    first.model.body_mass[first.model.body("cart").id] = 9.0
    assert second.model.body_mass[second.model.body("cart").id] == pytest.approx(2.0)
    assert CartPolePlant().model.body_mass[first.model.body("cart").id] == pytest.approx(2.0)
