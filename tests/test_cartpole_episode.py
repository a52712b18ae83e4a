"""Cart-pole episodes through the shared loop (`mjcsd.episode.run_episode`): record contents,
outcomes (stable, escaped with its time, diverged), determinism.  The controller is a discrete
LQR computed here from the paper's linearised equations, so these tests need no NMPC."""

import math

import numpy as np
import pytest
import scipy.linalg

from mjcsd import indicators
from mjcsd.episode import run_episode
from mjcsd.systems.cartpole import (
    CARTPOLE_INDICATOR,
    ESCAPE_ANGLE_RAD,
    ESCAPED,
    STABLE,
    CartPolePlant,
    CartPoleTask,
)
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleParameters


def linearised(p: CartPoleParameters):
    """Continuous A, B of the paper's equations about upright, z = [x, xdot, theta, thetadot]."""
    ml = p.pole_mass * p.pole_length
    inv = np.linalg.inv([[p.cart_mass + p.pole_mass, ml], [ml, p.pole_inertia + p.pole_mass * p.pole_length**2]])
    # generalised force = F_z z + F_u u with rows (slider, hinge)
    F_z = np.array([[0, -p.cart_friction, 0, 0],
                    [0, 0, ml * p.gravity * p.destabilizing_amplifier, -p.pole_damping]])
    F_u = np.array([[1.0], [0.0]])
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1
    A[[1, 3], :] = inv @ F_z
    B = np.zeros((4, 1))
    B[[1, 3], :] = inv @ F_u
    return A, B


class DiscreteLQR:
    def __init__(self, p: CartPoleParameters, dt=0.02):
        A, B = linearised(p)
        n = 4
        big = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * dt)
        Ad, Bd = big[:n, :n], big[:n, n:]
        Q, R = np.diag([1.0, 1.0, 10.0, 1.0]), np.array([[0.1]])
        S = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
        self.K = np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
        self.calls = 0

    def reset(self):
        self.calls = 0

    def act(self, observation, reference, t):
        self.calls += 1
        return float(-(self.K @ observation)[0])


class Constant:
    def __init__(self, value):
        self.value = value

    def reset(self):
        pass

    def act(self, observation, reference, t):
        return self.value


def _run(controller, seed=0, duration_s=2.0, parameters=CartPoleParameters(), z0=(0.1, 0, 0, 0), **plant_options):
    plant = CartPolePlant(parameters, initial_state=z0, **plant_options)
    return run_episode(plant, controller, CartPoleTask(), duration_s=duration_s, seed=seed,
                       indicator=CARTPOLE_INDICATOR, hold_steps=CONTROL_HOLD_STEPS)


def test_stable_episode_records_true_and_measured_state_forces_and_ac1():
    controller = DiscreteLQR(CartPoleParameters())
    record = _run(controller, duration_s=3.0)
    assert record.outcome == STABLE and record.failure_time_s is None and not record.failed
    n = 300
    np.testing.assert_allclose(record.time, 0.01 * np.arange(1, n + 1))
    assert record.log["z_true"].shape == (n, 4) and record.log["z_measured"].shape == (n, 4)
    assert record.log["u_cmd"].shape == (n,) and record.log["u_act"].shape == (n,)
    assert record.log["qpos"].shape == (n, 2)
    assert controller.calls == n // CONTROL_HOLD_STEPS
    # the command is held for two 100 Hz steps
    np.testing.assert_array_equal(record.log["u_cmd"][0::2], record.log["u_cmd"][1::2])
    # the monitored signal is u_act, and AC1 is the shared indicator with D = 4, W = 32
    np.testing.assert_array_equal(record.monitored[:, 0], record.log["u_act"])
    expected = indicators.resilience_indicator(record.log["u_act"], 4, 32)
    np.testing.assert_allclose(record.ac1[:, 0], expected, equal_nan=True)
    assert np.isnan(record.ac1[:4 - 1 + 32 - 1]).all() and np.isfinite(record.ac1[4 - 1 + 32 - 1:]).all()
    # the LQR brings the cart back from x = 0.1 m
    assert abs(record.log["z_true"][-1, 0]) < 0.05
    assert np.abs(record.log["z_true"][:, 2]).max() < 0.2
    noise = record.log["z_measured"] - record.log["z_true"]
    assert 0.005 < noise[:, 0].std() < 0.015
    np.testing.assert_allclose(record.log["qpos"], record.log["z_true"][:, [0, 2]])


def test_escape_is_detected_with_its_time():
    record = _run(Constant(0.0), z0=(0, 0, 0.1, 0), duration_s=5.0)
    assert record.outcome == ESCAPED and record.failed
    theta = record.log["z_true"][:, 2]
    assert abs(theta[-1]) >= ESCAPE_ANGLE_RAD > np.abs(theta[:-1]).max()
    assert record.failure_time_s == pytest.approx(record.time[-1])
    assert 0.3 < record.failure_time_s < 3.0


def test_destabilised_pole_escapes_sooner_with_larger_d():
    times = [_run(Constant(0.0), z0=(0, 0, 0.05, 0), duration_s=5.0, sensing=None,
                  parameters=CartPoleParameters(destabilizing_amplifier=d)).failure_time_s for d in (1.0, 3.0)]
    # linearised growth rate scales with sqrt(d): the escape time roughly with 1/sqrt(d)
    assert times[1] < times[0] / math.sqrt(3) * 1.3


def test_non_finite_command_and_simulator_blowup_are_divergence_not_crash(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warnings to ./MUJOCO_LOG.TXT
    record = _run(Constant(float("nan")))
    assert record.outcome == "diverged" and record.diverged
    assert record.failure_time_s == pytest.approx(0.01)
    record = _run(Constant(1e30))
    assert record.outcome == "diverged"


def test_same_seed_same_run_different_seed_different_noise():
    p = CartPoleParameters(cart_mass=1.0)
    a, b = _run(DiscreteLQR(p), seed=4, parameters=p), _run(DiscreteLQR(p), seed=4, parameters=p)
    np.testing.assert_array_equal(a.log["z_measured"], b.log["z_measured"])
    np.testing.assert_array_equal(a.log["u_act"], b.log["u_act"])
    c = _run(DiscreteLQR(p), seed=5, parameters=p)
    assert not np.allclose(a.log["z_measured"], c.log["z_measured"])


def test_noise_free_episode_from_rest_stays_at_rest():
    record = _run(DiscreteLQR(CartPoleParameters()), z0=(0, 0, 0, 0), sensing=None)
    assert record.outcome == STABLE
    np.testing.assert_array_equal(record.log["u_act"], 0.0)
