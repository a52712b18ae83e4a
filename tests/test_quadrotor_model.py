"""Tests of the MuJoCo quadrotor plant against the paper's rotor-local model and its own contracts.

The reference is `tests/rotor_local_model.py`, an independent numpy RK4 integration of the
paper's equations; the other checks use closed forms (first-order rotor response, M_c columns,
the imbalance force m_u r_u omega^2) and MuJoCo's own warning counters.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import rotor_local_model as reference
from mjcsd.systems import quadrotor as quad
from mjcsd.systems.quadrotor import (
    BladeImbalance,
    GyroFilter,
    QuadrotorPlant,
    loss_of_effectiveness_vector,
)
from mjcsd.parameters.quadrotor import (
    ROTOR_LAYOUT,
    ROTOR_YAW_SIGN,
    EscTelemetry,
    QuadrotorParameters,
    QuadrotorSensing,
    RotorLimits,
)

PARAMETERS = QuadrotorParameters()
CONTROL_RATE = 250.0  # [Hz], the paper's loop rate
HOVER = PARAMETERS.hover_rotor_speed()
QUIET = QuadrotorSensing(sigma_attitude=0.0, sigma_velocity=0.0, sigma_rate=0.0)


def quiet_plant(**options) -> QuadrotorPlant:
    options.setdefault("sensing", QUIET)
    options.setdefault("rotor_speed_noise", None)
    options.setdefault("rotor_limits", None)
    plant = QuadrotorPlant(**options)
    plant.reset(np.random.default_rng(0))
    return plant


def fly(plant: QuadrotorPlant, commands: np.ndarray) -> np.ndarray:
    """Open-loop flight; rows are [position NED, quaternion FRD->NED, body rates, rotor speeds]."""
    rows = []
    for command in commands:
        plant.step(command)
        rows.append(np.concatenate([plant.position_ned, plant.quaternion, plant.body_rates, plant.rotor_speeds]))
    return np.array(rows)


def attitude_error(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] between two arrays of unit quaternions (rows)."""
    dot = np.clip(np.abs(np.sum(q_a * q_b, axis=1)), 0.0, 1.0)
    return 2.0 * np.arccos(dot)


# ------------------------------------------------------------------ model and parameters

def test_reference_torque_effectiveness_equals_parameters_module():
    for lambdas in ([1, 1, 1, 1], [1, 1, 0.2, 1], [0.5, 0.9, 1, 0.3]):
        np.testing.assert_allclose(reference.torque_effectiveness_from_paper(PARAMETERS, lambdas),
                                   PARAMETERS.torque_effectiveness(lambdas), rtol=1e-15)


@pytest.mark.parametrize("parameters", [PARAMETERS, PARAMETERS.replace(mass=0.5, arm=0.09, inertia=(1e-3, 2e-3, 3e-3))])
def test_compiled_model_matches_parameters(parameters):
    model = quad.load_model(parameters, physics_rate_hz=1000.0)
    body = model.body(quad.BODY).id
    assert model.body_mass[body] == pytest.approx(parameters.mass, rel=1e-12)
    np.testing.assert_allclose(model.body_inertia[body], parameters.inertia, rtol=1e-12)
    np.testing.assert_allclose(model.body_ipos[body], 0.0, atol=1e-15)
    assert model.opt.timestep == pytest.approx(1e-3)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -parameters.gravity])
    for i, site in enumerate(quad.ROTOR_SITES):
        # FRD layout (+-b, +-b) seen in FLU: y flips.
        x_frd, y_frd = np.array(ROTOR_LAYOUT[i]) * parameters.arm
        np.testing.assert_allclose(model.site(site).pos, [x_frd, -y_frd, 0.0], atol=1e-15)
        for names in (quad.THRUST_ACTUATORS, quad.THRUST_CROSS_ACTUATORS, quad.THRUST_SQUARE_ACTUATORS):
            gear = model.actuator(names[i]).gear
            np.testing.assert_allclose(gear, [0, 0, parameters.thrust_coefficient, 0, 0,
                                              -ROTOR_YAW_SIGN[i] * parameters.yaw_coefficient])
        assert model.actuator(quad.THRUST_CROSS_ACTUATORS[i]).dynprm[0] == parameters.motor_tau
        assert model.actuator(quad.THRUST_SQUARE_ACTUATORS[i]).dynprm[0] == parameters.motor_tau / 2
    for name in quad.ROTOR_PROPS:
        assert model.geom(name).contype == 0  # visual only
    model.camera(quad.CHASE_CAMERA), model.camera(quad.WIDE_CAMERA), model.site(quad.IMU_SITE)  # exist
    hover = model.key(quad.HOVER_KEY)
    np.testing.assert_allclose(hover.ctrl[:4], parameters.hover_rotor_speed() ** 2)


def test_each_rotor_produces_the_force_and_torque_of_its_m_c_column():
    """Frame mapping: rotor i alone, at rest, gives thrust kappa w^2 up and I^-1 M_c[:, i] w^2."""
    plant = quiet_plant(loss_of_effectiveness=(1.0, 0.7, 0.4, 1.0))
    model, data = plant.model, plant.data
    lambdas = plant.loss_of_effectiveness
    effectiveness = PARAMETERS.torque_effectiveness(lambdas)
    omega_squared = 1.0e6
    model.opt.gravity[:] = 0.0
    for i in range(4):
        data.qvel[:] = 0.0
        data.act[:] = 0.0
        data.ctrl[:] = 0.0
        data.ctrl[plant._thrust_ids[i]] = omega_squared
        mujoco.mj_forward(model, data)
        angular_frd = quad._FLIP * data.qacc[3:6]
        np.testing.assert_allclose(angular_frd * PARAMETERS.inertia, effectiveness[:, i] * omega_squared, rtol=1e-12)
        linear_ned = quad._FLIP * data.qacc[0:3]
        thrust = lambdas[i] * PARAMETERS.thrust_coefficient * omega_squared
        np.testing.assert_allclose(linear_ned, [0, 0, -thrust / PARAMETERS.mass], rtol=1e-12, atol=1e-12)
        # Column 1 of M_c: rotor 1 (rear right) rolls left and pitches down.
        if i == 0:
            assert angular_frd[0] < 0 and angular_frd[1] < 0 and angular_frd[2] > 0


# ------------------------------------------------------------------ against the rotor-local model

@pytest.mark.parametrize("case", ["healthy", "damaged_rotor3_yawed"])
def test_open_loop_flight_matches_rotor_local_model(case):
    """3 s of random rotor commands: MuJoCo plant (default physics rate) vs the paper's model.

    Tolerances: position 3 mm, attitude 1e-3 rad, body rates 3e-3 rad/s, rotor speeds 1e-5 rad/s
    (measured at 250 Hz: 0.7 mm, 8e-5 rad, 2e-4 rad/s; the reference's own RK4 error on omega is
    ~5e-7 rad/s).  The commands are white noise of +-200 rad/s about hover, so the craft travels
    tens of metres and turns through large angles.  In the damaged case rotor 3's command is
    raised by 1 / sqrt(lambda) so that the thrust stays balanced and the flight stays in the
    envelope a controller would keep it in (yaw still drifts: nu is not scaled).
    """
    rng = np.random.default_rng(11)
    steps = 750
    commands = HOVER + rng.uniform(-200.0, 200.0, (steps, 4))
    if case == "healthy":
        lambdas, position, yaw = (1.0, 1.0, 1.0, 1.0), (0.0, 0.0, 0.0), 0.0
    else:
        lambdas, position, yaw = (1.0, 1.0, 0.5, 1.0), (1.0, -2.0, -3.0), 0.7
        commands[:, 2] /= math.sqrt(lambdas[2])
    plant = quiet_plant(loss_of_effectiveness=lambdas)
    plant.reset(np.random.default_rng(0), position=position, yaw=yaw)
    flown = fly(plant, commands)
    states = reference.simulate(PARAMETERS, reference.hover_state(PARAMETERS, position, yaw), commands,
                                plant.control_dt, steps, loss_of_effectiveness=lambdas, substeps=8)[1:]
    assert np.abs(states[-1, :3] - states[0, :3]).max() > 5.0  # it really flew somewhere
    assert np.abs(flown[:, 0:3] - states[:, reference.POSITION]).max() < 3e-3
    assert attitude_error(flown[:, 3:7], states[:, reference.QUATERNION]).max() < 1e-3
    assert np.abs(flown[:, 7:10] - states[:, reference.BODY_RATES]).max() < 3e-3
    assert np.abs(flown[:, 10:14] - states[:, reference.ROTOR_SPEEDS]).max() < 1e-5


def test_fault_onset_mid_flight_matches_the_rotor_local_model():
    """Healthy for 0.5 s, then rotor 3 at lambda = 0.4: the reference is run in two pieces."""
    rng = np.random.default_rng(8)
    steps, onset = 375, 125
    commands = HOVER + rng.uniform(-100.0, 100.0, (steps, 4))
    lambdas = (1.0, 1.0, 0.4, 1.0)
    plant = quiet_plant(loss_of_effectiveness=lambdas, fault_start_s=onset / 250.0)
    flown = fly(plant, commands)
    before = reference.simulate(PARAMETERS, reference.hover_state(PARAMETERS), commands[:onset],
                                plant.control_dt, onset, substeps=8)
    after = reference.simulate(PARAMETERS, before[-1], commands[onset:], plant.control_dt,
                               steps - onset, loss_of_effectiveness=lambdas, substeps=8)
    states = np.vstack([before[1:], after[1:]])
    assert np.abs(flown[:, 0:3] - states[:, reference.POSITION]).max() < 1e-3
    assert attitude_error(flown[:, 3:7], states[:, reference.QUATERNION]).max() < 1e-4
    # The same flight with the fault from the start differs by far more than that.
    early = fly(quiet_plant(loss_of_effectiveness=lambdas), commands)
    assert np.abs(early[:, 0:3] - states[:, reference.POSITION]).max() > 0.1


def test_log_row_holds_the_true_state_and_the_rotor_angles_turn_with_the_spin():
    plant = QuadrotorPlant()
    plant.reset(np.random.default_rng(0), position=(1.0, 2.0, -3.0), yaw=0.2)
    plant.step(np.full(4, HOVER))
    row = plant.log_row()
    assert set(row) >= {"position_ned", "velocity_ned", "euler", "body_rates", "rotor_speeds",
                        "rotor_speeds_measured", "rotor_commands", "rotor_angles", "qpos"}
    np.testing.assert_allclose(row["position_ned"], plant.position_ned)
    np.testing.assert_allclose(row["euler"], plant.euler)
    np.testing.assert_array_equal(row["rotor_speeds_measured"], plant.monitored())
    assert row["qpos"].shape == (plant.model.nq,)
    # One period at hover turns each rotor by omega dt, counter-clockwise (seen from above) for
    # rotors 1 and 4, clockwise for 2 and 3.
    turn = HOVER * plant.control_dt
    expected = np.mod(np.array([1, -1, -1, 1]) * turn, 2 * np.pi)
    np.testing.assert_allclose(row["rotor_angles"], expected, rtol=1e-12)


def test_open_loop_error_shrinks_at_fourth_order_with_the_physics_rate():
    """Halving the MuJoCo step cuts the error ~16x: omega^2 is continuous inside a step."""
    rng = np.random.default_rng(5)
    steps = 250
    commands = HOVER + rng.uniform(-200.0, 200.0, (steps, 4))
    states = reference.simulate(PARAMETERS, reference.hover_state(PARAMETERS), commands,
                                1 / 250, steps, substeps=16)[1:]
    errors = []
    for rate in (250.0, 500.0):
        flown = fly(quiet_plant(physics_rate_hz=rate), commands)
        errors.append(np.abs(flown[:, 0:3] - states[:, 0:3]).max())
    assert errors[1] < errors[0] / 8.0


def test_filter_activations_follow_the_exact_exponentials():
    """MuJoCo's RK4-integrated activations equal 2cd e^(-T/tau) and d^2 e^(-2T/tau)."""
    plant = quiet_plant(physics_rate_hz=1000.0)
    command = np.array([1500.0, 800.0, 1104.0, 1300.0])
    offset = plant.rotor_speeds - command
    plant.step(command)
    decay = math.exp(-plant.control_dt / PARAMETERS.motor_tau)
    act = plant.data.act
    # RK4's local error on a decay with time constant T_c is ~(h / T_c)^5 / 120 per step:
    # 4 steps of 1 ms with T_c = 8.5 ms give ~7e-7.
    np.testing.assert_allclose(act[plant._cross_act], 2 * command * offset * decay, rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(act[plant._square_act], offset ** 2 * decay ** 2, rtol=2e-6, atol=1e-6)
    np.testing.assert_allclose(plant.rotor_speeds, command + offset * decay, rtol=1e-14)


def test_hover_trim_holds():
    plant = quiet_plant(rotor_limits=RotorLimits())
    plant.reset(np.random.default_rng(0), position=(0.5, -0.5, -1.0), yaw=1.0)
    for _ in range(750):
        plant.step(np.full(4, HOVER))
    np.testing.assert_allclose(plant.position_ned, [0.5, -0.5, -1.0], atol=1e-9)
    np.testing.assert_allclose(plant.velocity_ned, 0.0, atol=1e-9)
    np.testing.assert_allclose(plant.body_rates, 0.0, atol=1e-12)
    np.testing.assert_allclose(plant.euler, [0.0, 0.0, 1.0], atol=1e-12)
    assert plant.numerics_ok()


# ------------------------------------------------------------------ faults and limits

def test_loss_of_effectiveness_scales_thrust_not_yaw_torque():
    plant = quiet_plant(loss_of_effectiveness=loss_of_effectiveness_vector(0.8, 3))
    gear = plant.model.actuator(quad.THRUST_ACTUATORS[2]).gear
    assert gear[2] == pytest.approx(0.2 * PARAMETERS.thrust_coefficient)
    assert gear[5] == pytest.approx(PARAMETERS.yaw_coefficient)  # rotor 3: -(-1) nu about z-up
    healthy = plant.model.actuator(quad.THRUST_ACTUATORS[1]).gear
    assert healthy[2] == pytest.approx(PARAMETERS.thrust_coefficient)


def test_fault_starts_at_its_time():
    plant = quiet_plant(loss_of_effectiveness=(1.0, 1.0, 0.5, 1.0), fault_start_s=0.1)
    np.testing.assert_array_equal(plant.active_loss_of_effectiveness, 1.0)
    for _ in range(25):
        plant.step(np.full(4, HOVER))
    np.testing.assert_array_equal(plant.active_loss_of_effectiveness, 1.0)
    assert abs(plant.position_ned[2]) < 1e-9  # still in trim
    plant.step(np.full(4, HOVER))
    np.testing.assert_array_equal(plant.active_loss_of_effectiveness, [1.0, 1.0, 0.5, 1.0])
    plant.reset(np.random.default_rng(0))
    np.testing.assert_array_equal(plant.active_loss_of_effectiveness, 1.0)


def test_loss_of_effectiveness_vector_reads_the_command_line_convention():
    assert loss_of_effectiveness_vector(0.2, 3) == (1.0, 1.0, 0.8, 1.0)
    for bad in ((1.0, 3), (-0.1, 3), (0.2, 0), (0.2, 5)):
        with pytest.raises(ValueError):
            loss_of_effectiveness_vector(*bad)
    with pytest.raises(ValueError):
        QuadrotorPlant(loss_of_effectiveness=(1, 1, 0, 1))


def test_commands_are_clipped_to_the_rotor_limits():
    limits = RotorLimits()
    plant = quiet_plant(rotor_limits=limits)
    plant.step(np.array([1e5, 0.0, -5.0, HOVER]))
    np.testing.assert_array_equal(plant.rotor_commands, [limits.omega_max, limits.omega_min, limits.omega_min, HOVER])
    for _ in range(100):
        plant.step(np.array([1e5, 0.0, -5.0, HOVER]))
    np.testing.assert_allclose(plant.rotor_speeds, [limits.omega_max, limits.omega_min, limits.omega_min, HOVER], rtol=1e-9)


def test_thrust_to_weight_of_the_default_limits():
    limits = RotorLimits()
    assert limits.thrust_to_weight() == pytest.approx((limits.omega_max / HOVER) ** 2)
    assert 3.0 < limits.thrust_to_weight() < 5.0  # a 3-inch craft (see the RotorLimits docstring)
    assert RotorLimits.from_thrust_to_weight(2.5).thrust_to_weight() == pytest.approx(2.5)


@pytest.mark.parametrize("effectiveness", [1.0, 0.8, 0.5, 0.2, 0.1])
@pytest.mark.parametrize("weak_rotor", [0, 2])
def test_thrust_capacity_equals_a_linear_programme(effectiveness, weak_rotor):
    """Max thrust over u = omega^2 in [u_min, u_max] with zero torque (M_c u = 0), by scipy."""
    scipy_optimize = pytest.importorskip("scipy.optimize")
    limits = RotorLimits()
    lambdas = np.ones(4)
    lambdas[weak_rotor] = effectiveness
    kappa = PARAMETERS.thrust_coefficient * lambdas
    weight = PARAMETERS.mass * PARAMETERS.gravity
    for yaw_balanced in (True, False):
        torque_rows = PARAMETERS.torque_effectiveness(lambdas)[: 3 if yaw_balanced else 2]
        result = scipy_optimize.linprog(-kappa, A_eq=torque_rows / PARAMETERS.thrust_coefficient,
                                        b_eq=np.zeros(len(torque_rows)),
                                        bounds=[(limits.omega_min ** 2, limits.omega_max ** 2)] * 4)
        assert result.success
        assert -result.fun / weight == pytest.approx(
            limits.thrust_capacity(effectiveness, yaw_balanced=yaw_balanced), rel=1e-6)


# ------------------------------------------------------------------ numerics

def test_numerics_ok_turns_false_on_nan_and_on_mujoco_warnings():
    plant = quiet_plant()
    assert plant.numerics_ok()
    plant.step(np.array([np.nan, HOVER, HOVER, HOVER]))
    assert not plant.numerics_ok()
    plant.reset(np.random.default_rng(0))
    assert plant.numerics_ok()
    plant.data.qvel[3] = 1e12  # huge spin: MuJoCo flags bad QACC/QVEL and resets the state
    plant.step(np.full(4, HOVER))
    assert not plant.numerics_ok()


def test_random_controls_raise_no_mujoco_warning():
    """Menagerie's generic test: step the raw model with random controls, fail on any warning."""
    model = mujoco.MjModel.from_xml_path(str(quad.SCENE_PATH))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    mujoco.mj_resetDataKeyframe(model, data, model.key(quad.HOVER_KEY).id)
    for _ in range(500):
        data.ctrl[:4] = rng.uniform(0.8, 1.2, 4) * HOVER ** 2
        data.ctrl[12:] = rng.normal(0.0, 0.5, model.nu - 12)  # hub forces and moments [N, N m]
        mujoco.mj_step(model, data, nstep=4)
    assert not data.warning.number.any()
    assert np.isfinite(data.qpos).all()
    plant = QuadrotorPlant(vibration=BladeImbalance())
    plant.reset(rng)
    limits = RotorLimits()
    for _ in range(100):
        plant.step(rng.uniform(limits.omega_min, limits.omega_max, 4))
        assert plant.numerics_ok()


# ------------------------------------------------------------------ sensing

def test_same_seed_same_measurements():
    def measurements(seed):
        plant = QuadrotorPlant()
        plant.reset(np.random.default_rng(seed))
        out = []
        for k in range(50):
            plant.step(np.full(4, HOVER + 10.0 * math.sin(k)))
            m = plant.observe()
            out.append(np.concatenate([m.position, m.velocity, m.euler, m.body_rates, m.rotor_speeds]))
        return np.array(out)

    np.testing.assert_array_equal(measurements(4), measurements(4))
    assert not np.array_equal(measurements(4), measurements(5))


def test_measurement_noise_has_the_papers_scales():
    sensing = QuadrotorSensing()
    plant = QuadrotorPlant(sensing=sensing, rotor_speed_noise=None)
    plant.reset(np.random.default_rng(2))
    samples = []
    for _ in range(3000):
        plant.step(np.full(4, HOVER))
        m = plant.observe()
        samples.append(np.concatenate([m.position, m.velocity, m.euler, m.body_rates]))
        np.testing.assert_allclose(m.rotation, quad.rotation_from_euler(m.euler), atol=1e-15)
    std = np.std(np.array(samples), axis=0)
    np.testing.assert_allclose(std[0:3], 0.0, atol=1e-9)  # the paper gives no position noise
    np.testing.assert_allclose(std[3:6], sensing.sigma_velocity, rtol=0.06)
    np.testing.assert_allclose(std[6:9], sensing.sigma_attitude, rtol=0.06)
    np.testing.assert_allclose(std[9:12], sensing.sigma_rate, rtol=0.06)
    np.testing.assert_array_equal(plant.monitored(), plant.observe().rotor_speeds)


def test_esc_telemetry_is_quantised_like_bidirectional_dshot():
    esc = EscTelemetry(period_jitter_us=0.0)
    rng = np.random.default_rng(0)
    speeds = np.linspace(300.0, 2200.0, 400)
    reported = esc.measure(speeds, rng)
    period = 2 * np.pi * 1e6 / (reported * esc.pole_pairs)
    exponent = np.maximum(0, np.ceil(np.log2(period / 511.0)))
    mantissa = period / 2 ** exponent
    np.testing.assert_allclose(mantissa, np.round(mantissa), atol=1e-6)
    assert np.all(mantissa <= 511)
    relative = np.abs(reported - speeds) / speeds
    assert relative.max() < 1.0 / 256  # half a mantissa step at worst, of a >= 256 mantissa
    at_hover = esc.measure(np.array([HOVER]), rng)[0]
    assert at_hover != HOVER and abs(at_hover - HOVER) < 2.0
    np.testing.assert_array_equal(esc.measure(np.array([0.0, -3.0]), rng), [0.0, 0.0])
    jittery = EscTelemetry().measure(np.full(2000, HOVER), rng)
    assert 0.3 < np.std(jittery) < 3.0  # a few quantisation steps of 2.7 rad/s at most


# ------------------------------------------------------------------ blade-imbalance vibration

def test_imbalance_starts_with_the_fault():
    plant = quiet_plant(vibration=BladeImbalance(rotor=3), fault_start_s=0.02)
    ids = [plant.model.actuator(n).id for n in quad.IMBALANCE_ACTUATORS[2]]
    for _ in range(5):
        plant.step(np.full(4, HOVER))
        np.testing.assert_array_equal(plant.data.ctrl[ids], 0.0)
    plant.step(np.full(4, HOVER))
    assert np.hypot(*plant.data.ctrl[ids]) > 0.8


def test_vibration_is_off_by_default():
    plant = QuadrotorPlant()
    assert plant.vibration is None and plant.physics_rate_hz == quad.PHYSICS_RATE_HZ
    plant.step(np.full(4, HOVER))
    # Without a damaged blade the model carries no hub-load actuators at all (they cost mj_step time).
    names = {plant.model.actuator(i).name for i in range(plant.model.nu)}
    hub_loads = {n for pairs in (quad.IMBALANCE_ACTUATORS, quad.MOMENT_ACTUATORS) for pair in pairs for n in pair}
    assert names and not names & hub_loads
    assert QuadrotorPlant(vibration=BladeImbalance()).physics_rate_hz == quad.PHYSICS_RATE_WITH_VIBRATION_HZ


def test_imbalance_force_has_magnitude_m_u_r_u_omega_squared_at_hover():
    imbalance = BladeImbalance(rotor=3)
    plant = quiet_plant(vibration=imbalance)
    ids = [plant.model.actuator(n).id for n in quad.IMBALANCE_ACTUATORS[2]]
    angles = []
    for _ in range(20):
        plant.step(np.full(4, HOVER))
        force = plant.data.actuator_force[ids]
        # The force is held at its mean over each 0.25 ms substep, in which the rotor turns by
        # omega h = 0.28 rad: the mean of a rotating vector is shorter by sinc(omega h / 2).
        substep_turn = HOVER / plant.physics_rate_hz
        expected = imbalance.imbalance * HOVER ** 2 * np.sinc(substep_turn / 2 / np.pi)
        assert np.hypot(*force) == pytest.approx(expected, rel=1e-9)
        angles.append(math.atan2(force[1], force[0]))
    # The force direction turns by -omega dt per period (rotor 3 spins clockwise seen from above).
    turn = np.angle(np.exp(1j * np.diff(angles)))
    expected = np.angle(np.exp(-1j * HOVER * plant.control_dt))
    np.testing.assert_allclose(turn, expected, atol=1e-9)
    assert imbalance.force_amplitude(HOVER) == pytest.approx(0.852, abs=0.01)


def test_imbalance_shakes_the_body_at_the_rotor_frequency():
    """FFT of the horizontal acceleration peaks at omega / 2 pi with |F| / m, in the spin sense.

    The rotor is held at 400 rad/s (63.7 Hz) so that the 250 Hz samples resolve it; the complex
    signal a_north + i a_west separates counter-clockwise (positive) from clockwise spin.
    """
    omega = 400.0
    imbalance = BladeImbalance(rotor=2, imbalance_mass_kg=1e-4, imbalance_radius_m=0.035)
    plant = quiet_plant(vibration=imbalance)
    plant.model.opt.gravity[:] = 0.0  # keep the craft in place at low thrust
    command = np.full(4, omega)  # balanced, so the craft does not tumble
    for _ in range(50):  # let the rotors settle at omega
        plant.step(command)
    velocities = []
    for _ in range(1000):
        plant.step(command)
        velocities.append(plant.data.qvel[0:3].copy())
    velocities = np.array(velocities)
    dt = plant.control_dt
    acceleration = np.diff(velocities, axis=0) / dt
    horizontal = acceleration[:, 0] + 1j * acceleration[:, 1]
    horizontal -= horizontal.mean()
    window = np.hanning(len(horizontal))
    spectrum = np.fft.fftshift(np.fft.fft(horizontal * window))
    frequencies = np.fft.fftshift(np.fft.fftfreq(len(horizontal), dt))
    peak = np.argmax(np.abs(spectrum))
    assert frequencies[peak] == pytest.approx(-omega / (2 * np.pi), abs=1.0 / (len(horizontal) * dt))  # rotor 2: clockwise
    # Parseval over the Hann main lobe: sum |X_k|^2 = N A^2 sum w^2 for A exp(i w t), wherever
    # the tone falls between bins (a plain peak reading loses up to 15 % to scalloping).
    power = np.sum(np.abs(spectrum[peak - 4: peak + 5]) ** 2)
    amplitude = math.sqrt(power / (len(horizontal) * np.sum(window ** 2)))
    # A velocity difference over dt averages the acceleration: attenuation sinc(f dt).
    expected = imbalance.force_amplitude(omega) / PARAMETERS.mass * np.sinc(omega / (2 * np.pi) * dt)
    assert amplitude == pytest.approx(expected, rel=0.02)


def test_bad_arguments_raise_value_error():
    with pytest.raises(ValueError):
        BladeImbalance(rotor=5)
    with pytest.raises(ValueError):
        BladeImbalance(imbalance_mass_kg=-1.0)
    with pytest.raises(ValueError):
        QuadrotorPlant(physics_rate_hz=300.0)
    with pytest.raises(ValueError):
        QuadrotorPlant(fault_start_s=-1.0)
    with pytest.raises(ValueError):
        QuadrotorSensing(sigma_rate=-0.1)


# ------------------------------------------------------------------ fast paths against the plain ones

def test_attitude_properties_agree_with_mujocos_quaternion_to_matrix():
    """`rotation` / `euler` are plain arithmetic on qpos; MuJoCo's mju_quat2Mat is the reference."""
    plant = quiet_plant()
    rng = np.random.default_rng(6)
    for _ in range(50):
        quaternion = rng.normal(size=4)
        plant.data.qpos[3:7] = quaternion / np.linalg.norm(quaternion)
        world_body = np.empty(9)
        mujoco.mju_quat2Mat(world_body, plant.data.qpos[3:7])
        expected = quad._FLIP[:, None] * world_body.reshape(3, 3) * quad._FLIP[None, :]
        np.testing.assert_allclose(plant.rotation, expected, atol=1e-14)
        np.testing.assert_allclose(plant.euler, quad.euler_from_rotation(expected), atol=1e-9)
        np.testing.assert_allclose(quad.rotation_from_euler(plant.euler), expected, atol=1e-12)


def test_esc_telemetry_on_lists_equals_measure_on_one_stream():
    """The plant hands the ESC its share of one batched draw; `measure` draws it itself."""
    esc = EscTelemetry()
    speeds = np.array([0.0, -1.0, np.nan, 20.0, 300.0, 1104.0, 2200.0, 5e4])
    drawn = esc.measure(speeds, np.random.default_rng(3))
    unit_noise = np.random.default_rng(3).standard_normal(len(speeds)).tolist()
    np.testing.assert_array_equal(esc.reported_speeds(speeds.tolist(), unit_noise), drawn)
    batched = np.random.default_rng(3).standard_normal(12 + len(speeds))[12:]
    separate = np.random.default_rng(3)
    separate.standard_normal(12)
    np.testing.assert_array_equal(batched, separate.standard_normal(len(speeds)))


# ------------------------------------------------------------------ scene

def test_wide_camera_frames_the_whole_lemniscate_as_a_figure_eight():
    """Pinhole projection of the lemniscate through the `wide` camera (fovy is vertical in MuJoCo).

    Every point lands inside the frame with a margin, and the figure spans a good part of it in
    both directions (seen from 1 m above the flight plane it was a flat line a few pixels high).
    """
    from mjcsd.trajectories import make_trajectory

    model = quad.load_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = model.camera(quad.WIDE_CAMERA)
    trajectory = make_trajectory("lemniscate")
    points = np.array([trajectory.sample(t).position for t in np.arange(0.0, 20.0, 0.02)]) * quad._FLIP
    axes = data.cam_xmat[camera.id].reshape(3, 3)  # columns: camera x (right), y (up), z (backwards)
    local = (points - data.cam_xpos[camera.id]) @ axes
    depth = -local[:, 2]
    assert depth.min() > 5.0
    tan_half = math.tan(math.radians(camera.fovy[0]) / 2)
    aspect = model.vis.global_.offwidth / model.vis.global_.offheight
    horizontal = local[:, 0] / depth / (tan_half * aspect)  # -1 .. 1 across the frame
    vertical = local[:, 1] / depth / tan_half
    assert np.abs(horizontal).max() < 0.9 and np.abs(vertical).max() < 0.9
    assert np.ptp(horizontal) > 0.8 and np.ptp(vertical) > 0.5
    # The floor is the NED origin's plane: the flights' 2 m altitude is 2 m above it.
    assert model.geom("floor").pos[2] == 0.0


# ------------------------------------------------------------------ frames

def test_ned_world_conversion_round_trips_and_maps_a_known_point():
    # 1 m north, 2 m east, 3 m up (NED z = -3) is MuJoCo's x = 1, y = -2 (west), z = 3.
    np.testing.assert_array_equal(quad.ned_to_world([1.0, 2.0, -3.0]), [1.0, -2.0, 3.0])
    np.testing.assert_array_equal(quad.world_to_ned([1.0, -2.0, 3.0]), [1.0, 2.0, -3.0])
    points = np.random.default_rng(1).normal(size=(5, 7, 3))
    np.testing.assert_array_equal(quad.world_to_ned(quad.ned_to_world(points)), points)
    assert quad.ned_to_world(points).shape == (5, 7, 3)
    # The plant's own convention: reset at a NED position puts the free joint at its world image.
    plant = quiet_plant()
    plant.reset(np.random.default_rng(0), position=(4.0, -1.0, -2.0))
    np.testing.assert_array_equal(plant.data.qpos[0:3], quad.ned_to_world([4.0, -1.0, -2.0]))
    np.testing.assert_array_equal(quad.world_to_ned(plant.data.qpos[0:3]), plant.position_ned)
    for bad in (1.0, [1.0, 2.0], np.zeros((4, 2))):
        with pytest.raises(ValueError):
            quad.ned_to_world(bad)



# ------------------------------------------------------------------ gyro filter (not in the paper)

def test_gyro_filter_is_scipys_butterworth():
    signal = pytest.importorskip("scipy.signal")
    for cutoff, rate in ((100.0, 4000.0), (60.0, 2000.0), (400.0, 1000.0)):
        b, a = signal.butter(2, cutoff, fs=rate)
        b0, b1, b2, a1, a2 = GyroFilter(cutoff_hz=cutoff).coefficients(rate)
        np.testing.assert_allclose([b0, b1, b2], b, rtol=1e-12)
        np.testing.assert_allclose([1.0, a1, a2], a, rtol=1e-12, atol=1e-15)
        frequencies = np.array([1.0, cutoff, 1.7 * cutoff, 0.45 * rate])
        _, response = signal.freqz(b, a, worN=frequencies, fs=rate)
        np.testing.assert_allclose(GyroFilter(cutoff_hz=cutoff).gain(frequencies, rate), np.abs(response), rtol=1e-10)
    assert GyroFilter().gain(100.0, 4000.0) == pytest.approx(1 / math.sqrt(2), rel=1e-12)  # -3 dB at the cut-off


def _hover_with_vibration(gyro_filter, steps):
    plant = quiet_plant(vibration=BladeImbalance(), gyro_filter=gyro_filter)
    measured, true = [], []
    for _ in range(steps):
        plant.step(np.full(4, HOVER))
        measured.append(plant.observe().body_rates)
        true.append(plant.log_row()["body_rates"])
    return np.array(measured), np.array(true)


def test_gyro_filter_attenuates_the_aliased_vibration_by_its_designed_gain():
    """Blade imbalance at hover: 175.7 Hz rocking, sampled at 250 Hz, shows up at 74.3 Hz.

    The same flight with and without the filter (the physics is identical): the 74 Hz line of
    the measured body rates shrinks by |H(175.7 Hz)| of the filter run at 4 kHz (0.306), not by
    |H(74 Hz)| (0.89) as a filter after the sampler would; the amplitude is summed over the
    Hann window's main lobe (Parseval), per rate axis.
    """
    gyro_filter = GyroFilter()
    skip, steps = 50, 550  # the first 0.2 s hold the filter's start-up transient
    raw, true_raw = _hover_with_vibration(None, steps)
    filtered, true_filtered = _hover_with_vibration(gyro_filter, steps)
    np.testing.assert_array_equal(true_filtered, true_raw)  # the filter does not touch the physics
    np.testing.assert_array_equal(raw, true_raw)  # quiet sensing: raw measurement = point sample
    rotor_hz = HOVER / (2 * np.pi)
    alias_hz = CONTROL_RATE - rotor_hz
    raw, filtered = raw[skip:], filtered[skip:]
    window = np.hanning(len(raw))
    frequencies = np.fft.rfftfreq(len(raw), 1.0 / CONTROL_RATE)
    line = np.argmin(np.abs(frequencies - alias_hz))
    lobe = slice(line - 4, line + 5)
    designed = gyro_filter.gain(rotor_hz, quad.PHYSICS_RATE_WITH_VIBRATION_HZ)
    assert designed == pytest.approx(0.306, abs=0.002)
    for axis in range(3):
        raw_spectrum = np.abs(np.fft.rfft((raw[:, axis] - raw[:, axis].mean()) * window))
        filtered_spectrum = np.abs(np.fft.rfft((filtered[:, axis] - filtered[:, axis].mean()) * window))
        assert abs(frequencies[np.argmax(raw_spectrum)] - alias_hz) < 1.0  # the vibration dominates, aliased
        ratio = math.sqrt(np.sum(filtered_spectrum[lobe] ** 2) / np.sum(raw_spectrum[lobe] ** 2))
        assert ratio == pytest.approx(designed, rel=0.01)


def test_gyro_filter_without_vibration_only_delays_the_rates():
    """Smooth 2 Hz roll manoeuvre: filtered rates = true rates delayed by the group delay.

    The delay is scipy's group delay of the same Butterworth at 2 Hz (2.25 ms at 100 Hz); the
    residual after removing it is far below the error of ignoring it (about omega * delay).
    """
    signal = pytest.importorskip("scipy.signal")
    gyro_filter = GyroFilter(filter_velocity=True)
    rate = quad.PHYSICS_RATE_WITH_VIBRATION_HZ
    b, a = signal.butter(2, gyro_filter.cutoff_hz, fs=rate)
    _, delay_samples = signal.group_delay((b, a), w=[2.0], fs=rate)
    delay = delay_samples[0] / rate
    assert delay == pytest.approx(math.sqrt(2) / (2 * math.pi * gyro_filter.cutoff_hz), rel=0.01)
    roll_pattern = np.array([-1.0, -1.0, 1.0, 1.0])  # M_c row 1: rotors 3 and 4 roll right
    times = np.arange(1, 251) / CONTROL_RATE
    commands = HOVER + 40.0 * np.sin(2 * np.pi * 2.0 * times)[:, None] * roll_pattern
    plain = quiet_plant(physics_rate_hz=rate)
    filtered_plant = quiet_plant(gyro_filter=gyro_filter)
    assert filtered_plant.physics_rate_hz == rate
    true, measured, true_velocity, measured_velocity = [], [], [], []
    for command in commands:
        plain.step(command)
        filtered_plant.step(command)
        row = filtered_plant.log_row()
        for key in ("position_ned", "velocity_ned", "euler", "body_rates", "rotor_speeds", "qpos"):
            np.testing.assert_array_equal(row[key], plain.log_row()[key])
        np.testing.assert_array_equal(row["body_rates_filtered"], filtered_plant.observe().body_rates)
        true.append(row["body_rates"][0])
        measured.append(filtered_plant.observe().body_rates[0])
        true_velocity.append(row["velocity_ned"][1])
        measured_velocity.append(filtered_plant.observe().velocity[1])
    true, measured = np.array(true), np.array(measured)
    amplitude = np.abs(true).max()
    assert amplitude > 0.5  # rad/s: a real manoeuvre
    delayed = np.interp(times - delay, times, true)
    settled = times > 0.05
    lag_error = np.abs(measured - true)[settled].max()
    residual = np.abs(measured - delayed)[settled].max()
    assert lag_error > 0.01 * amplitude
    assert residual < 0.05 * lag_error
    delayed_velocity = np.interp(times - delay, times, true_velocity)
    assert np.abs(np.array(measured_velocity) - delayed_velocity)[settled].max() < 0.05 * np.abs(
        np.array(measured_velocity) - true_velocity)[settled].max()
    # Without `filter_velocity` the velocity stays a point sample.
    unfiltered_velocity = quiet_plant(gyro_filter=GyroFilter())
    unfiltered_velocity.step(commands[0])
    np.testing.assert_array_equal(unfiltered_velocity.observe().velocity, unfiltered_velocity.velocity_ned)


def test_gyro_filtered_flights_are_deterministic():
    def measurements(seed):
        plant = QuadrotorPlant(vibration=BladeImbalance(), gyro_filter=GyroFilter(filter_velocity=True))
        plant.reset(np.random.default_rng(seed))
        out = []
        for k in range(40):
            plant.step(np.full(4, HOVER + 10.0 * math.sin(k)))
            m = plant.observe()
            out.append(np.concatenate([m.velocity, m.euler, m.body_rates, m.rotor_speeds]))
        return np.array(out)

    np.testing.assert_array_equal(measurements(4), measurements(4))
    assert not np.array_equal(measurements(4), measurements(5))


def test_gyro_filter_rejects_bad_cutoffs():
    for bad in (0.0, -5.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            GyroFilter(cutoff_hz=bad)
    with pytest.raises(ValueError):
        QuadrotorPlant(gyro_filter=GyroFilter(cutoff_hz=2000.0))  # at the 4 kHz Nyquist rate
    with pytest.raises(ValueError):
        QuadrotorPlant(gyro_filter=GyroFilter(cutoff_hz=130.0), physics_rate_hz=250.0)  # past 125 Hz
