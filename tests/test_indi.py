"""Cascaded INDI: filters and attitude error against independent results, the allocation's
priorities, closed-loop flight on the paper's rotor-local model (tests/rotor_local_model.py,
an independent numpy RK4 of the paper's equations), bad input and determinism."""

import json
import math

import numpy as np
import pytest
import scipy.optimize
import scipy.signal
from scipy.spatial.transform import Rotation

import rotor_local_model as plant
from mjcsd.control.indi import (CascadedINDI, INDIConfig, NonFiniteMeasurement,
                                butterworth_lowpass, tilt_prioritised_error)
from mjcsd.parameters.quadrotor import (QuadrotorMeasurement, QuadrotorParameters,
                                                QuadrotorSensing, RotorLimits)
from mjcsd.trajectories import Hover, make_trajectory

PARAMETERS = QuadrotorParameters()
LIMITS = RotorLimits()
DT = 1.0 / 250.0


def measure(state, t, rng=None, sensing=QuadrotorSensing()):
    """What the controller sees: the paper's white noise on attitude, velocity and rates."""
    q = state[plant.QUATERNION]
    rotation = plant.quaternion_to_rotation(q)
    velocity = rotation @ state[plant.VELOCITY_BODY]
    euler = plant.quaternion_to_euler(q)
    rates = state[plant.BODY_RATES].copy()
    if rng is not None:
        euler = euler + rng.normal(0.0, sensing.sigma_attitude, 3)
        rotation = plant.quaternion_to_rotation(plant.euler_to_quaternion(*euler))
        velocity = velocity + rng.normal(0.0, sensing.sigma_velocity, 3)
        rates = rates + rng.normal(0.0, sensing.sigma_rate, 3)
    return QuadrotorMeasurement(time=t, position=state[plant.POSITION].copy(), velocity=velocity,
                                rotation=rotation, euler=euler, body_rates=rates,
                                rotor_speeds=state[plant.ROTOR_SPEEDS].copy())


def fly(trajectory, duration, seed=0, noise=True, loss_of_effectiveness=None,
        config=INDIConfig(), limits=LIMITS, start_offset=(0.0, 0.0, 0.0)):
    """Closed loop at 250 Hz; returns (times, position errors [m], euler angles, rates, commands).

    The last position [m] is left in `fly.final_position`."""
    controller = CascadedINDI(PARAMETERS, limits, config)
    rng = np.random.default_rng(seed) if noise else None
    state = plant.hover_state(PARAMETERS, trajectory.sample(0.0).position + np.asarray(start_offset))
    steps = int(round(duration / DT))
    errors, angles, rates, commands, north = [], [], [], [], []
    for k in range(steps):
        t = k * DT
        command = controller.act(measure(state, t, rng), trajectory.sample(t), t)
        state = plant.rk4_step(state, command, DT, PARAMETERS, loss_of_effectiveness)
        errors.append(np.linalg.norm(state[plant.POSITION] - trajectory.sample(t + DT).position))
        angles.append(plant.quaternion_to_euler(state[plant.QUATERNION]))
        rates.append(state[plant.BODY_RATES].copy())
        commands.append(command)
        north.append(state[plant.POSITION][0])
    times = DT * np.arange(1, steps + 1)
    fly.final_position = state[plant.POSITION].copy()
    fly.positions_north = np.array(north)
    return times, np.array(errors), np.array(angles), np.array(rates), np.array(commands)


# --- pieces checked against independent results ----------------------------------------------

@pytest.mark.parametrize("cutoff", [5.0, 20.0, 60.0])
def test_butterworth_matches_scipy(cutoff):
    b, a = butterworth_lowpass(cutoff, 250.0)
    b_ref, a_ref = scipy.signal.butter(2, cutoff, fs=250.0)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12)
    np.testing.assert_allclose(a, a_ref, rtol=1e-12, atol=1e-15)


def test_tilt_prioritised_error_small_angles_are_the_rotation_vector():
    rotation = Rotation.from_euler("ZYX", [0.3, 0.1, -0.2]).as_matrix()
    error_vector = np.array([0.001, -0.002, 0.0015])  # body-frame rotation vector [rad]
    desired = rotation @ Rotation.from_rotvec(error_vector).as_matrix()
    # Tilt-then-yaw differs from the rotation vector at second order (~|e_xy| |e_z| / 2).
    np.testing.assert_allclose(tilt_prioritised_error(rotation, desired), error_vector, atol=3e-6)


def test_tilt_error_does_not_depend_on_the_heading_error():
    desired = Rotation.from_euler("ZYX", [0.0, 0.4, 0.2]).as_matrix()
    desired_axis = desired[:, 2]
    for yaw in (0.0, 1.0, 2.5, -3.0):
        rotation = Rotation.from_euler("ZYX", [yaw, -0.1, 0.3]).as_matrix()
        ex, ey, _ = tilt_prioritised_error(rotation, desired)
        # Independent: the tilt is the rotation taking the body z axis onto the desired one.
        axis_in_body = rotation.T @ desired_axis
        angle = math.acos(axis_in_body[2])
        expected = np.cross([0.0, 0.0, 1.0], axis_in_body)
        expected *= 2.0 * math.sin(angle / 2.0) / np.linalg.norm(expected)
        np.testing.assert_allclose([ex, ey], expected[:2], atol=1e-12)


def test_pure_heading_error_gives_only_yaw():
    rotation = Rotation.from_euler("ZYX", [0.2, 0.0, 0.0]).as_matrix()
    desired = Rotation.from_euler("ZYX", [0.7, 0.0, 0.0]).as_matrix()
    ex, ey, ez = tilt_prioritised_error(rotation, desired)
    assert (ex, ey) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert ez == pytest.approx(2.0 * math.sin(0.25), rel=1e-12)


# --- allocation -----------------------------------------------------------------------------

def controller(**config):
    return CascadedINDI(PARAMETERS, LIMITS, INDIConfig(**config))


def effectiveness():
    return np.vstack([np.full(4, PARAMETERS.thrust_coefficient), PARAMETERS.torque_effectiveness()])


HOVER_THRUST = PARAMETERS.mass * PARAMETERS.gravity


@pytest.mark.parametrize("allocation", ["yaw-last", "least-squares"])
def test_allocation_is_exact_when_the_demand_fits(allocation):
    indi = controller(allocation=allocation)
    allocate = indi.allocate_yaw_last if allocation == "yaw-last" else indi.allocate_least_squares
    demand = np.array([1.2 * HOVER_THRUST, 2e-3, -1.5e-3, 4e-4])
    u = allocate(demand[0], demand[1:])
    np.testing.assert_allclose(effectiveness() @ u, demand, rtol=1e-10)


def test_yaw_last_gives_up_yaw_when_a_rotor_is_pinned():
    indi = controller()
    u_max = LIMITS.omega_max**2
    # Rotor 3 (yaw sign -) is asked beyond its limit by roll, pitch and a yaw demand of its sign.
    demand = np.array([3.0 * HOVER_THRUST, 0.05, -0.05, -0.02])
    assert (np.linalg.solve(effectiveness(), demand)).max() > u_max  # infeasible as asked
    u = indi.allocate_yaw_last(demand[0], demand[1:])
    achieved = effectiveness() @ u
    np.testing.assert_allclose(achieved[:3], demand[:3], rtol=1e-9)  # thrust, roll, pitch met
    assert u.max() == pytest.approx(u_max, rel=1e-12)  # a rotor at its limit
    assert demand[3] < achieved[3] <= 0.0  # yaw is what gave way (same sense, smaller)
    # ... and only as much as needed: a little more yaw no longer fits.
    more_yaw = np.linalg.solve(effectiveness(), np.append(demand[:3], achieved[3] - 1e-6))
    assert more_yaw.max() > u_max or more_yaw.min() < LIMITS.omega_min**2


def test_yaw_last_uses_yaw_room_for_thrust():
    # A rotor pinned by roll/pitch: more thrust must come from rotors of one yaw sense,
    # at the cost of yaw, instead of being clipped.
    indi = controller()
    demand = np.array([3.6 * HOVER_THRUST, 0.1, -0.1, 0.0])
    assert (np.linalg.solve(effectiveness(), demand)).max() > LIMITS.omega_max**2
    u = indi.allocate_yaw_last(demand[0], demand[1:])
    achieved = effectiveness() @ u
    np.testing.assert_allclose(achieved[:3], demand[:3], rtol=1e-9)
    assert abs(achieved[3]) > 1e-4  # yaw was given up to make the thrust


def test_yaw_last_scales_roll_and_pitch_together_when_they_alone_do_not_fit():
    indi = controller()
    demand = np.array([HOVER_THRUST, 0.5, 0.25, 0.0])  # far beyond the torque authority
    u = indi.allocate_yaw_last(demand[0], demand[1:])
    achieved = effectiveness() @ u
    assert u.min() >= LIMITS.omega_min**2 - 1e-6 and u.max() <= LIMITS.omega_max**2 + 1e-6
    assert achieved[1] / achieved[2] == pytest.approx(2.0, rel=1e-9)  # direction kept
    assert 0.0 < achieved[1] < demand[1]


def test_least_squares_allocation_matches_scipy_bounded_least_squares():
    indi = controller(allocation="least-squares")
    g = effectiveness()
    scale = 1.0 / (np.abs(g).sum(axis=1) * (LIMITS.omega_max**2 - LIMITS.omega_min**2))
    rng = np.random.default_rng(3)
    for _ in range(30):
        demand = np.array([rng.uniform(0.0, 5.0) * HOVER_THRUST, *rng.normal(0.0, 0.02, 2),
                           rng.normal(0.0, 0.01)])
        u = indi.allocate_least_squares(demand[0], demand[1:])
        reference = scipy.optimize.lsq_linear(g * scale[:, None], demand * scale,
                                              bounds=(LIMITS.omega_min**2, LIMITS.omega_max**2),
                                              method="bvls", tol=1e-14)
        cost = np.sum((scale * (g @ u - demand)) ** 2)
        assert cost <= np.sum(reference.fun**2) + 1e-12
        assert u.min() >= LIMITS.omega_min**2 - 1e-6 and u.max() <= LIMITS.omega_max**2 + 1e-6


def test_least_squares_spreads_the_shortfall_over_every_channel():
    indi = controller(allocation="least-squares")
    demand = np.array([3.0 * HOVER_THRUST, 0.05, -0.05, -0.02])  # as in the yaw-last test
    achieved = effectiveness() @ indi.allocate_least_squares(demand[0], demand[1:])
    shortfall = 1.0 - achieved / demand
    assert np.all(shortfall > 0.01)  # every channel, thrust and roll/pitch included, gives way


# --- the controller as a whole ----------------------------------------------------------------

def test_trim_command_at_rest_in_hover_is_the_hover_speed():
    indi = controller()
    state = plant.hover_state(PARAMETERS, (0.0, 0.0, -2.0))
    for _ in range(3):
        command = indi.act(measure(state, 0.0), Hover().sample(0.0), 0.0)
    np.testing.assert_allclose(command, PARAMETERS.hover_rotor_speed(), rtol=1e-12)


def test_commands_stay_within_the_rotor_limits_for_wild_inputs():
    indi = controller()
    rng = np.random.default_rng(5)
    for k in range(300):
        rotation = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
        measurement = QuadrotorMeasurement(
            time=k * DT, position=rng.normal(0, 20, 3), velocity=rng.normal(0, 10, 3),
            rotation=rotation, euler=np.zeros(3), body_rates=rng.normal(0, 20, 3),
            rotor_speeds=rng.uniform(LIMITS.omega_min, LIMITS.omega_max, 4))
        command = indi.act(measurement, make_trajectory("lemniscate").sample(k * DT), k * DT)
        assert command.shape == (4,) and np.all(np.isfinite(command))
        assert np.all(command >= LIMITS.omega_min - 1e-9) and np.all(command <= LIMITS.omega_max + 1e-9)


def test_hover_holds_from_a_small_offset():
    times, errors, angles, _, _ = fly(Hover(), 6.0, start_offset=(0.5, -0.3, 0.2))
    assert errors[0] == pytest.approx(math.sqrt(0.38), abs=0.01)
    assert errors[times > 5.0].max() < 0.02  # settled to noise level (measured ~6 mm)
    assert np.degrees(np.abs(angles[:, :2]).max()) < 10.0


def test_step_response_of_position():
    # A 1 m step north: starts from rest 1 m south of the hover point.
    times, errors, _, _, _ = fly(Hover(), 6.0, noise=False, start_offset=(-1.0, 0.0, 0.0))
    settled = times[np.flatnonzero(errors > 0.05)[-1]]
    assert 1.5 < settled < 4.0  # 5 % settling time [s] (measured 2.1 s; rise 10-90 % 1.4 s)
    overshoot = fly.positions_north.max()  # the target is north = 0
    assert overshoot < 0.05  # under 5 % of the step (measured: none)
    assert errors[-1] < 0.01


@pytest.mark.parametrize("name, options, duration, rms_limit, max_limit", [
    ("lemniscate", {"speed_reading": "peak"}, 12.0, 0.03, 0.05),  # measured 1.0 / 1.6 cm
    ("lemniscate", {"speed_reading": "mean"}, 10.0, 0.12, 0.2),  # measured 6 / 10 cm
    ("spiral", {}, 10.0, 0.02, 0.03),  # measured 0.5 / 1.3 cm
])
def test_tracks_the_trajectories_at_nominal_parameters(name, options, duration, rms_limit, max_limit):
    times, errors, angles, _, _ = fly(make_trajectory(name, **options), duration)
    assert math.sqrt(np.mean(errors[times > 3.0] ** 2)) < rms_limit
    assert errors.max() < max_limit
    assert np.degrees(np.abs(angles[:, :2]).max()) < 60.0


def test_rejects_a_loss_of_effectiveness_it_does_not_know_about():
    # Rotor 3 at half thrust from t = 0: INDI's feedback keeps hover without yaw drift.
    times, errors, angles, rates, _ = fly(Hover(), 5.0, loss_of_effectiveness=[1, 1, 0.5, 1])
    assert errors.max() < 0.15
    assert errors[times > 4.0].max() < 0.02
    assert np.abs(rates[:, 2]).max() < 0.2


def test_turns_to_the_reference_heading():
    times, errors, angles, _, _ = fly(Hover(yaw=1.0), 3.0)
    assert abs(angles[-1, 2] - 1.0) < 0.02  # measured: within 0.016 rad after 1 s
    assert errors.max() < 0.02  # turning does not disturb the position


def test_thrust_indi_rejects_what_the_rotor_model_alone_cannot():
    # The specific force measured from velocity differences sees the lost thrust; the nominal
    # thrust model (plain NDI in thrust) does not, and the PD loops leave a steady sag.
    weak = [1.0, 1.0, 0.5, 1.0]
    _, errors, _, _, _ = fly(Hover(), 4.0, loss_of_effectiveness=weak)
    _, model_errors, _, _, _ = fly(Hover(), 4.0, loss_of_effectiveness=weak,
                                   config=INDIConfig(specific_force_source="rotor-model"))
    assert errors[-1] < 0.02  # measured ~3 mm
    assert model_errors[-1] > 0.3  # measured ~0.65 m


@pytest.mark.parametrize("margin, spins", [(1.1, False), (0.9, True)])
def test_spin_threshold_is_the_yaw_balanced_thrust_capacity(margin, spins):
    # With one rotor at lambda the yaw-balanced thrust capacity is
    # T/W (1 + 3 lambda) / 4.  Rotor limits set it 10 % above or below the weight: above, the
    # craft hovers without turning; below, yaw is given up and it spins up.
    thrust_to_weight = margin * 4.0 / (1.0 + 3.0 * 0.1)
    limits = RotorLimits(omega_min=200.0,
                         omega_max=PARAMETERS.hover_rotor_speed() * math.sqrt(thrust_to_weight))
    times, errors, _, rates, _ = fly(Hover(), 4.0, loss_of_effectiveness=[1.0, 1.0, 0.1, 1.0],
                                     limits=limits)
    yaw_rate = np.abs(rates[times > 2.0, 2]).max()  # measured 0.02 and 8.4 rad/s
    assert (yaw_rate > 3.0) if spins else (yaw_rate < 0.2)
    assert errors.max() < 0.6


def test_yaw_last_hovers_spinning_when_yaw_balance_is_out_of_reach():
    # With one rotor at lambda = 0.1 the yaw-balanced thrust capacity is
    # T/W (1 + 3 lambda) / 4; with rotor limits giving T/W = 2.5 that is 0.81 < 1, but roll and
    # pitch can still be held with thrust 2.5 (2 + 2 lambda) / 4 = 1.375: hover, spinning.
    omega_max = PARAMETERS.hover_rotor_speed() * math.sqrt(2.5)
    limits = RotorLimits(omega_min=200.0, omega_max=omega_max)
    weak = [1.0, 1.0, 0.1, 1.0]
    times, errors, angles, rates, commands = fly(Hover(), 4.0, loss_of_effectiveness=weak,
                                                 limits=limits)
    assert errors.max() < 0.6  # position held (measured ~0.4 m)
    assert np.degrees(np.abs(angles[:, :2]).max()) < 25.0
    assert abs(rates[-1, 2]) > 5.0  # spinning up: yaw was given up (measured ~11 rad/s)
    assert np.mean(commands[times > 1.0, 2] > omega_max - 1e-6) > 0.5  # weak rotor pinned
    # Unprioritised least squares loses control in the same situation.
    times, errors, angles, _, _ = fly(Hover(), 4.0, loss_of_effectiveness=weak, limits=limits,
                                      config=INDIConfig(allocation="least-squares"))
    assert errors.max() > 5.0 or np.degrees(np.abs(angles[:, :2]).max()) > 60.0


def test_deterministic_and_reset_restores_the_start():
    first = fly(make_trajectory("spiral"), 1.0, seed=4)
    second = fly(make_trajectory("spiral"), 1.0, seed=4)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    indi = controller()
    state = plant.hover_state(PARAMETERS, (0.3, 0.0, -2.0))
    rng = np.random.default_rng(1)
    measurements = [measure(state, k * DT, rng) for k in range(20)]
    def run():
        return np.array([indi.act(m, Hover().sample(m.time), m.time) for m in measurements])

    once = run()
    indi.reset()
    np.testing.assert_array_equal(run(), once)


# --- bad input --------------------------------------------------------------------------------

def good_measurement():
    return measure(plant.hover_state(PARAMETERS, (0.0, 0.0, -2.0)), 0.0)


@pytest.mark.parametrize("field, value", [
    ("position", np.zeros(2)),
    ("rotation", np.eye(4)),
    ("rotor_speeds", np.zeros(3)),
    ("body_rates", np.zeros((3, 1))),
])
def test_rejects_wrongly_shaped_measurements(field, value):
    import dataclasses
    measurement = dataclasses.replace(good_measurement(), **{field: value})
    with pytest.raises(ValueError, match=field):
        controller().act(measurement, Hover().sample(0.0), 0.0)


@pytest.mark.parametrize("field", ["position", "velocity", "body_rates", "rotor_speeds"])
def test_non_finite_measurement_raises_a_divergence_error(field):
    import dataclasses
    measurement = good_measurement()
    bad = getattr(measurement, field).copy()
    bad[0] = np.nan
    with pytest.raises(NonFiniteMeasurement) as raised:
        controller().act(dataclasses.replace(measurement, **{field: bad}), Hover().sample(0.0), 0.0)
    # A ValueError for library users; a FloatingPointError, which episode records as "diverged".
    assert isinstance(raised.value, ValueError) and isinstance(raised.value, FloatingPointError)


def test_non_finite_reference_raises():
    import dataclasses
    reference = dataclasses.replace(Hover().sample(0.0), yaw=float("inf"))
    with pytest.raises(ValueError, match="reference"):
        controller().act(good_measurement(), reference, 0.0)


@pytest.mark.parametrize("changes", [
    {"rate_gain": 0.0}, {"max_tilt_deg": 90.0}, {"allocation": "pseudo-inverse"},
    {"specific_force_source": "accelerometer"}, {"angular_acceleration_cutoff_hz": 200.0},
    {"position_gain": float("nan")},
])
def test_rejects_bad_configuration(changes):
    with pytest.raises(ValueError):
        CascadedINDI(PARAMETERS, LIMITS, INDIConfig(**changes))


def test_rejects_bad_construction():
    with pytest.raises(ValueError):
        CascadedINDI(PARAMETERS, LIMITS, control_dt=0.0)
    with pytest.raises(ValueError):
        CascadedINDI("quad", LIMITS)


def test_describe_is_json():
    description = controller().describe()
    assert json.loads(json.dumps(description))["allocation"] == "yaw-last"


def test_controller_and_trajectories_never_import_mujoco():
    import subprocess
    import sys
    code = ("import sys, mjcsd.control.indi, mjcsd.trajectories; "
            "sys.exit(1 if 'mujoco' in sys.modules or 'scipy' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
