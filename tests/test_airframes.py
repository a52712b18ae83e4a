"""Airframes (`mjcsd.parameters.airframes`): TU Delft's 3-inch craft beside the paper's.

- Its effectiveness equals the G1 TU Delft computed for the craft (the "from genGMc.py" matrix
  in ``tudelft/indiflightSupport`` ``Documentation/Papers/IROS2024/generateFigures.py``), and
  its signs are those of the craft's flight profile (``indi_act_g1_*``): an independent source.
- The MuJoCo model built from it puts each rotor where the parameters say: rotor i alone gives
  I^-1 M_c[:, i] omega^2 and thrust kappa omega^2, through MuJoCo's own dynamics.
- Its hover speed lies inside the public flights' 1940-2009 rad/s; its limits, motor command
  model and spin directions follow from its numbers.
- The paper's craft is described as before (no new keys), and bad airframes are refused.
- The compiled flight loop flies it as the Python plant and controller do (to round-off).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcsd.parameters.airframes import AIRFRAMES, PAPER, TUDELFT_3INCH, airframe
from mjcsd.parameters.quadrotor import QuadrotorParameters, RotorLimits
from mjcsd.systems import quadrotor as quad

sys.path.insert(0, str(Path(__file__).resolve().parent))

# generateFigures.py's G1_fromData, rows fz, roll, pitch, yaw (the fx, fy rows are zero), motors 1..4:
# k / m and k * lever / I, in (N/kg or rad/s^2) per (rad/s)^2.
G1_FROM_GENGMC = np.array([
    [-6.21495327e-07] * 4,
    [-2.34401887e-05, -2.34401887e-05, 2.34401887e-05, 2.34401887e-05],
    [-1.57181818e-05, 1.57181818e-05, -1.57181818e-05, 1.57181818e-05],
    [-2.98876404e-06, 2.98876404e-06, 2.98876404e-06, -2.98876404e-06]])
# The CineRat profile's indiprofile 0 signs of indi_act_g1_roll / _pitch / _yaw, motors 1..4.
PROFILE_G1_SIGNS = np.array([[-1, -1, 1, 1], [-1, 1, -1, 1], [-1, 1, 1, -1]])


def _g1(parameters: QuadrotorParameters) -> np.ndarray:
    thrust = -np.full(4, parameters.thrust_coefficient) / parameters.mass  # FRD z: up is -z
    return np.vstack([thrust, parameters.torque_effectiveness() / np.asarray(parameters.inertia)[:, None]])


def test_the_real_airframes_effectiveness_is_tu_delfts_g1():
    # generateFigures.py's matrix was computed with rounder inertias: its numbers give back
    # Ixx 7.206e-4, Iyy 7.70e-4, Izz 8.90e-4 exactly (with m 0.428, k 2.66e-7 and genGMc's
    # levers), against genGMc's measured 7.2058e-4 / 7.7569e-4 / 8.8603e-4 that the airframe takes.
    rounded = TUDELFT_3INCH.replace(inertia=(7.206e-4, 7.70e-4, 8.90e-4))
    np.testing.assert_allclose(_g1(rounded), G1_FROM_GENGMC, rtol=1e-8)
    np.testing.assert_allclose(_g1(TUDELFT_3INCH), G1_FROM_GENGMC, rtol=8e-3)
    np.testing.assert_array_equal(np.sign(TUDELFT_3INCH.torque_effectiveness()), PROFILE_G1_SIGNS)


def test_the_real_airframe_is_not_square_and_spins_the_other_way_from_the_papers():
    roll, pitch = np.abs(TUDELFT_3INCH.torque_effectiveness()[:2, 0])
    assert roll / pitch == pytest.approx(127.0 / 91.0, rel=1e-12)  # levers width / 2 and length / 2
    np.testing.assert_array_equal(TUDELFT_3INCH.spin_signs(), -PAPER.spin_signs())


def test_the_real_airframe_hovers_where_its_public_flights_do():
    assert 1940.0 < TUDELFT_3INCH.hover_rotor_speed() < 2009.0  # median omega over the 27 public logs
    limits = RotorLimits.of_airframe(TUDELFT_3INCH)
    assert (limits.omega_min, limits.omega_max) == (TUDELFT_3INCH.idle_rotor_speed, TUDELFT_3INCH.max_rotor_speed)
    # genGMc's Tmax = 4.5 N is k omega_max^2.
    assert TUDELFT_3INCH.thrust_coefficient * limits.omega_max ** 2 == pytest.approx(4.5, rel=1e-9)
    assert limits.thrust_to_weight(TUDELFT_3INCH) == pytest.approx(4.5 * 4 / (0.428 * 9.81), rel=1e-9)
    assert RotorLimits.of_airframe(PAPER) == RotorLimits()


@pytest.mark.parametrize("parameters", [PAPER, TUDELFT_3INCH], ids=lambda p: p.name)
def test_each_rotor_of_the_built_model_gives_its_m_c_column(parameters):
    model = quad.load_model(parameters, 1000.0, lag_actuators=False)
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    effectiveness = parameters.torque_effectiveness()
    omega_squared = 1.0e6
    for i in range(4):
        data.qvel[:] = 0.0
        data.ctrl[:] = 0.0
        data.ctrl[model.actuator(quad.THRUST_ACTUATORS[i]).id] = omega_squared
        mujoco.mj_forward(model, data)
        angular_frd = quad._FLIP * data.qacc[3:6]
        np.testing.assert_allclose(angular_frd * np.asarray(parameters.inertia), effectiveness[:, i] * omega_squared,
                                   rtol=1e-12)
        np.testing.assert_allclose(quad._FLIP * data.qacc[0:3],
                                   [0, 0, -parameters.thrust_coefficient * omega_squared / parameters.mass],
                                   rtol=1e-12, atol=1e-12)
        x, y = parameters.rotor_positions_frd()[i]
        np.testing.assert_allclose(model.site(quad.ROTOR_HUBS[i]).pos[:2], [x, -y], rtol=0, atol=1e-15)


def test_the_papers_model_is_unchanged_by_the_airframe_fields():
    """The paper's compiled model holds the bits the MJCF file and the old placement gave."""
    model = quad.load_model(PAPER)
    raw = mujoco.MjModel.from_xml_path(str(quad.SCENE_PATH))
    for name in quad.ROTOR_SITES + quad.ROTOR_HUBS:
        np.testing.assert_array_equal(model.site(name).pos, raw.site(name).pos)
    for name in quad.ROTOR_PROPS + quad.ROTOR_ARMS:
        np.testing.assert_array_equal(model.geom(name).pos, raw.geom(name).pos)
        np.testing.assert_array_equal(model.geom(name).size, raw.geom(name).size)


def test_the_motor_command_inverts_the_esc_nonlinearity():
    craft = TUDELFT_3INCH
    omega = np.linspace(craft.idle_rotor_speed, craft.max_rotor_speed, 41)
    u = craft.motor_command(omega)
    assert u[0] == 0.0 and u[-1] == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.diff(u) > 0)
    np.testing.assert_allclose(craft.steady_rotor_speed(u), omega, rtol=1e-12)
    # Thrust above idle: ((omega - omega_0) / (omega_max - omega_0))^2 = k u^2 + (1 - k) u.
    k = craft.esc_nonlinearity
    np.testing.assert_allclose(k * u * u + (1 - k) * u,
                               ((omega - craft.idle_rotor_speed) / (craft.max_rotor_speed - craft.idle_rotor_speed)) ** 2,
                               rtol=1e-12, atol=1e-15)
    linear = craft.replace(esc_nonlinearity=0.0)
    np.testing.assert_allclose(linear.steady_rotor_speed(linear.motor_command(omega)), omega, rtol=1e-12)
    with pytest.raises(ValueError, match="no motor-command model"):
        PAPER.motor_command(1000.0)


def test_the_papers_craft_is_described_as_before():
    old_fields = {"mass", "inertia", "arm", "thrust_coefficient", "yaw_coefficient", "motor_tau", "gravity"}
    assert set(PAPER.describe()) == old_fields
    assert PAPER.describe() == {name: dataclasses.asdict(PAPER)[name] for name in old_fields}
    assert PAPER.yaw_torque_coefficient() == 4.29e-9
    assert TUDELFT_3INCH.yaw_torque_coefficient() == pytest.approx(0.01 * 2.66e-7, rel=1e-15)
    assert set(TUDELFT_3INCH.describe()) > old_fields


def test_airframes_by_name():
    assert airframe("paper") == QuadrotorParameters()
    assert airframe("tudelft-3inch") is TUDELFT_3INCH
    assert set(AIRFRAMES) == {"paper", "tudelft-3inch"}
    with pytest.raises(ValueError, match="unknown airframe 'x'"):
        airframe("x")


@pytest.mark.parametrize("changes, message", [
    (dict(yaw_moment_per_thrust=0.01), "exactly one of yaw_coefficient"),
    (dict(yaw_coefficient=None), "exactly one of yaw_coefficient"),
    (dict(rotor_positions=((0.1, 0.1),) * 4), "rotor order"),
    (dict(rotor_positions=((-0.1, 0.1),) * 3), "four"),
    (dict(rotor_yaw_signs=(1.0, 1.0, 1.0, -1.0)), "two \\+1 and two -1"),
    (dict(idle_rotor_speed=3000.0, max_rotor_speed=2000.0), "must be below"),
    (dict(idle_rotor_speed=-1.0), "positive finite"),
    (dict(esc_nonlinearity=1.5), "esc_nonlinearity"),
    (dict(name=""), "name"),
])
def test_bad_airframes_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        QuadrotorParameters(**changes)


def test_the_controller_hovers_the_real_airframe_at_its_hover_speed():
    from mjcsd.control.indi import CascadedINDI
    from mjcsd.parameters.quadrotor import QuadrotorMeasurement
    from mjcsd.trajectories import hover

    controller = CascadedINDI(TUDELFT_3INCH, RotorLimits.of_airframe(TUDELFT_3INCH))
    hover_speed = TUDELFT_3INCH.hover_rotor_speed()
    reference = hover().sample(0.0)
    measurement = QuadrotorMeasurement(time=0.0, position=np.array(reference.position), velocity=np.zeros(3),
                                       rotation=np.eye(3), euler=np.zeros(3), body_rates=np.zeros(3),
                                       rotor_speeds=np.full(4, hover_speed))
    for _ in range(3):
        command = controller.act(measurement, reference, 0.0)
    np.testing.assert_allclose(command, hover_speed, rtol=1e-12)


SHORT_FLIGHTS = [
    dict(trajectory="hover", loss_of_effectiveness=0.3, esc_telemetry=False),
    dict(trajectory="lemniscate", loss_of_effectiveness=0.2, damaged_rotor=3, allocation="least-squares"),
    dict(trajectory="lemniscate", loss_of_effectiveness=0.5, fault_start_s=0.4, damaged_rotor=2),
]


@pytest.mark.parametrize("options", SHORT_FLIGHTS, ids=range(len(SHORT_FLIGHTS)))
def test_the_compiled_loop_flies_the_real_airframe_as_the_python_path(options):
    from test_flight_kernel import assert_same_flight

    from mjcsd.flight import fly_compiled
    from mjcsd.studies.quadrotor.run import build_flight, fly_built
    from mjcsd.tasks.quadrotor import FlightConfig

    config = FlightConfig(duration_s=1.2, **options)
    python = fly_built(build_flight(config, TUDELFT_3INCH), 7)
    compiled = fly_compiled(config, 7, parameters=TUDELFT_3INCH)
    assert_same_flight(python, compiled)
    assert python.metadata["controller"]["rotor_limits"]["omega_max"] == TUDELFT_3INCH.max_rotor_speed
    hover = np.median(python.log["rotor_speeds"][-50:], axis=0)
    assert math.isfinite(float(hover.mean()))


def test_a_blade_imbalance_on_the_real_airframe_flies_as_the_python_path():
    """The imbalance turns with the rotor's own spin direction, which this craft reverses."""
    from test_flight_kernel import assert_same_flight

    from mjcsd.flight import fly_compiled
    from mjcsd.studies.quadrotor.run import build_flight, fly_built
    from mjcsd.tasks.quadrotor import FlightConfig

    config = FlightConfig(trajectory="hover", loss_of_effectiveness=0.2, damaged_rotor=3, duration_s=0.3)
    imbalance = quad.BladeImbalance(rotor=3, imbalance_mass_kg=40e-6)
    flight = build_flight(config, TUDELFT_3INCH)
    plant = flight.plant
    flight.plant = quad.QuadrotorPlant(plant.parameters, sensing=plant.sensing, rotor_limits=plant.rotor_limits,
                                       loss_of_effectiveness=tuple(plant.loss_of_effectiveness),
                                       rotor_speed_noise=plant.rotor_speed_noise, vibration=imbalance)
    assert_same_flight(fly_built(flight, 3), fly_compiled(config, 3, damage=imbalance, parameters=TUDELFT_3INCH))


@pytest.mark.parametrize("allocation", ["yaw-last", "least-squares"])
def test_the_compiled_controller_equals_the_python_one_on_the_real_airframe(allocation):
    """The compiled INDI (`indi_kernel`) packs the non-square G1 as the Python class builds it:
    random inputs, in and far past the envelope, give the same commands (to 1e-12)."""
    from scipy.spatial.transform import Rotation

    from mjcsd.control.indi import CascadedINDI, INDIConfig
    from mjcsd.control.indi_kernel import CompiledINDI
    from mjcsd.parameters.quadrotor import QuadrotorMeasurement
    from mjcsd.trajectories import TrajectorySample

    limits = RotorLimits.of_airframe(TUDELFT_3INCH)
    config = INDIConfig(allocation=allocation)
    python, compiled = CascadedINDI(TUDELFT_3INCH, limits, config), CompiledINDI(TUDELFT_3INCH, limits, config)
    rng = np.random.default_rng(3)
    saturated = 0
    for k in range(300):
        scale = 6.0 if k % 2 else 1.0
        measurement = QuadrotorMeasurement(
            time=k / 250.0, position=rng.normal(0, scale, 3), velocity=rng.normal(0, scale, 3),
            rotation=Rotation.from_rotvec(rng.normal(0, 0.3 * scale, 3)).as_matrix(), euler=np.zeros(3),
            body_rates=rng.normal(0, 2 * scale, 3), rotor_speeds=rng.uniform(limits.omega_min, limits.omega_max, 4))
        reference = TrajectorySample(position=rng.normal(0, scale, 3), velocity=rng.normal(0, scale, 3),
                                     acceleration=rng.normal(0, 3 * scale, 3), jerk=rng.normal(0, 10 * scale, 3),
                                     yaw=float(rng.uniform(-3, 3)), yaw_rate=float(rng.normal(0, scale)))
        expected = python.act(measurement, reference, measurement.time)
        np.testing.assert_allclose(compiled.act(measurement, reference, measurement.time), expected, rtol=1e-12, atol=0)
        saturated += int(np.any(np.isclose(expected, [limits.omega_min, limits.omega_max][k % 2], rtol=1e-12)))
    assert saturated > 20  # the bounded branches were exercised
