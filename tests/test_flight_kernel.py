"""The compiled flight loop (`mjcsd.flight`) against the Python path it replaces.

The reference is the Python path itself: `fly_built(build_flight(config))` (plant, INDI class,
task and `run_episode`) and `fly_vibration` for the 4 kHz blade-imbalance flights.  Every flight
must give the same outcome and failure time, the same log names and shapes, and agree to
1e-9 m in position and 1e-9 in AC1 (here they agree to the bit; the tolerance leaves room for a
BLAS that rounds its dot products differently, see `mjcsd.flight.kernel`).  Also: a diverging
flight is caught as diverged at the same time; the same seed gives the same record; the model
without hub-load actuators flies the same physics; the hub-load kernel is the mean of the
rotating load over a substep (checked by quadrature); the package still imports and flies
(the Python path) without numba.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy import integrate

from mjcsd.flight import fly_compiled
from mjcsd.studies.quadrotor.run import build_flight, fly_built
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.studies.vibration.config import VibrationCondition
from mjcsd.studies.vibration.run import fly_condition, fly_vibration
from mjcsd.systems.quadrotor import (IMBALANCE_ACTUATORS, MOMENT_ACTUATORS, BladeImbalance, GyroFilter,
                                     load_model)
from mjcsd.parameters.quadrotor import QuadrotorParameters
from mjcsd.trajectories import (AscendingSpiral, Hover, LemniscateOfGerono, sample_table)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from regression_flights import FLIGHT_IDS, FLIGHTS, VIBRATION_FLIGHTS, VIBRATION_IDS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
POSITION_TOLERANCE_M = 1e-9
AC1_TOLERANCE = 1e-9
RELATIVE_TOLERANCE = 1e-9  # every other logged number, relative to its scale


def assert_same_flight(python, compiled) -> None:
    """Same outcome, failure, log layout and metadata; position and AC1 within the tolerances."""
    assert compiled.outcome == python.outcome
    assert compiled.failure_time_s == python.failure_time_s
    assert compiled.failure_reason == python.failure_reason
    assert compiled.nominal_outcome == python.nominal_outcome
    assert compiled.seed == python.seed and compiled.duration_s == python.duration_s
    assert list(compiled.log) == list(python.log)
    for name, values in python.log.items():
        assert compiled.log[name].shape == values.shape, name
        assert compiled.log[name].dtype == values.dtype, name
    np.testing.assert_array_equal(compiled.time, python.time)
    np.testing.assert_allclose(compiled.log["position_ned"], python.log["position_ned"],
                               rtol=0.0, atol=POSITION_TOLERANCE_M)
    np.testing.assert_allclose(compiled.ac1, python.ac1, rtol=0.0, atol=AC1_TOLERANCE)
    assert np.array_equal(np.isnan(compiled.ac1), np.isnan(python.ac1))
    for name, values in python.log.items():
        scale = max(1.0, float(np.max(np.abs(values)))) if values.size else 1.0
        np.testing.assert_allclose(compiled.log[name], values, rtol=0.0, atol=RELATIVE_TOLERANCE * scale,
                                   err_msg=name)
    np.testing.assert_allclose(compiled.monitored, python.monitored, rtol=0.0,
                               atol=RELATIVE_TOLERANCE * max(1.0, float(np.abs(python.monitored).max(initial=0.0))))
    assert compiled.indicator == python.indicator
    assert compiled.metadata == python.metadata


def python_flight(config: FlightConfig, seed: int, parameters=None):
    return fly_built(build_flight(config, parameters), seed)


@pytest.mark.parametrize("options, seed, duration, outcome", FLIGHTS, ids=FLIGHT_IDS)
def test_regression_flights_equal_the_python_path(options, seed, duration, outcome):
    config = FlightConfig(duration_s=duration, **options)
    python = python_flight(config, seed)
    compiled = fly_compiled(config, seed)
    assert python.outcome == outcome  # the case still is the one tests/regression_flights.py describes
    assert_same_flight(python, compiled)


@pytest.mark.parametrize("options, seed, duration", VIBRATION_FLIGHTS, ids=VIBRATION_IDS)
def test_vibration_flights_equal_the_python_path(options, seed, duration):
    condition = VibrationCondition(duration_s=duration, **options)
    python, _ = fly_vibration(condition, seed)
    compiled = fly_compiled(condition.flight_config(), seed, damage=condition.blade_imbalance(),
                            chain=condition.gyro_filter_setting(), physics_rate_hz=condition.physics_rate_hz)
    compiled.metadata.update(condition.describe())
    assert_same_flight(python, compiled)


# The vibration study's own grid points (its defaults: exact rotor speeds, 4 kHz physics even at
# scale 0, the Section IV lemniscate) as the study flies them, `fly_condition`.
STUDY_CONDITIONS = [
    dict(trajectory="lemniscate_flight", loss_of_effectiveness=0.146, imbalance_scale=1.0, gyro_filter=True),
    dict(trajectory="lemniscate_flight", loss_of_effectiveness=0.215, imbalance_scale=2.0, gyro_filter=False),
    dict(trajectory="hover", loss_of_effectiveness=0.0, imbalance_scale=0.0, gyro_filter=False),
    dict(trajectory="hover", loss_of_effectiveness=0.215, imbalance_scale=0.5, gyro_filter=True),
]


@pytest.mark.parametrize("options", STUDY_CONDITIONS, ids=range(len(STUDY_CONDITIONS)))
def test_the_vibration_study_flies_the_python_paths_record(options):
    condition = VibrationCondition(duration_s=0.4, **options)
    python, _ = fly_vibration(condition, 2)
    compiled = fly_condition(condition, 2)
    assert compiled.metadata.get("reference") == python.metadata.get("reference")
    assert_same_flight(python, compiled)


SHORT_FLIGHTS = [
    dict(trajectory="hover", loss_of_effectiveness=0.5, esc_telemetry=False),
    dict(trajectory="hover", allocation="least-squares", damaged_rotor=1, loss_of_effectiveness=0.3),
    dict(trajectory="lemniscate", speed_reading="mean", esc_telemetry=False, allocation="least-squares"),
    dict(trajectory="lemniscate", speed_reading="constant", loss_of_effectiveness=0.2),
    dict(trajectory="spiral", climb_rate_m_s=1.0, damaged_rotor=2, loss_of_effectiveness=0.5),
    dict(trajectory="spiral", loss_of_effectiveness=0.8, fault_start_s=0.6, esc_telemetry=False),
    dict(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=0.5, allocation="least-squares",
         omega_max=1900.0),
]


@pytest.mark.parametrize("options", SHORT_FLIGHTS, ids=range(len(SHORT_FLIGHTS)))
def test_short_flights_equal_the_python_path(options):
    config = FlightConfig(duration_s=1.2, **options)
    assert_same_flight(python_flight(config, 7), fly_compiled(config, 7))


@pytest.mark.parametrize("gyro_filter", [None, GyroFilter(), GyroFilter(cutoff_hz=150.0, filter_velocity=True)],
                         ids=["unfiltered", "filtered", "filtered-velocity"])
def test_blade_imbalance_flights_equal_the_python_path(gyro_filter):
    """The 4 kHz imbalance (a mid-flight fault on rotor 2) with and without the gyro filter."""
    from mjcsd.systems.quadrotor import QuadrotorPlant

    config = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.3, damaged_rotor=2,
                          fault_start_s=0.1, duration_s=0.3)
    imbalance = BladeImbalance(rotor=2, imbalance_mass_kg=40e-6)
    flight = build_flight(config)
    plant = flight.plant
    flight.plant = QuadrotorPlant(plant.parameters, sensing=plant.sensing, rotor_limits=plant.rotor_limits,
                                  loss_of_effectiveness=tuple(plant.loss_of_effectiveness),
                                  fault_start_s=plant.fault_start_s, rotor_speed_noise=plant.rotor_speed_noise,
                                  vibration=imbalance, gyro_filter=gyro_filter)
    python = fly_built(flight, 3)
    assert_same_flight(python, fly_compiled(config, 3, damage=imbalance, chain=gyro_filter))


def test_a_diverging_flight_is_caught_as_diverged_at_the_same_time():
    """A 0.1 ms motor lag under 4 ms RK4 steps: MuJoCo's integration of the lag blows up, warns and
    resets the state; both paths must call it diverged at the same step."""
    parameters = QuadrotorParameters(motor_tau=1e-4)
    # Through the ESC telemetry model, as when the case was made (with exact speeds it loses control instead).
    config = FlightConfig(trajectory="hover", duration_s=1.0, esc_telemetry=True)
    python = python_flight(config, 0, parameters)
    compiled = fly_compiled(config, 0, parameters=parameters)
    assert python.outcome == "diverged" and python.diverged
    assert_same_flight(python, compiled)
    assert compiled.failure_time_s < 0.1


def test_the_same_seed_gives_the_same_record_and_another_seed_another():
    config = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.2, duration_s=1.0)
    first, second, other = fly_compiled(config, 5), fly_compiled(config, 5), fly_compiled(config, 6)
    for name in first.log:
        np.testing.assert_array_equal(first.log[name], second.log[name])
    np.testing.assert_array_equal(first.ac1, second.ac1)
    assert first.summary() | {"wall_time_s": 0} == second.summary() | {"wall_time_s": 0}
    assert not np.array_equal(first.log["position_ned"], other.log["position_ned"])


def test_a_flight_longer_than_one_ac1_window_has_an_indicator_and_a_short_one_none():
    config = FlightConfig(trajectory="hover", duration_s=0.06)  # 15 steps < D - 1 + W = 26
    record = fly_compiled(config, 0)
    assert len(record.time) == 15 and np.isnan(record.ac1).all()
    assert np.isfinite(fly_compiled(dataclass_replace(config, duration_s=0.2), 0).ac1[-1]).all()


def dataclass_replace(config, **changes):
    import dataclasses

    return dataclasses.replace(config, **changes)


def test_fly_compiled_rejects_bad_input():
    config = FlightConfig(duration_s=0.1)
    with pytest.raises(ValueError, match="seed"):
        fly_compiled(config, -1)
    with pytest.raises(ValueError, match="FlightConfig"):
        fly_compiled({"trajectory": "hover"}, 0)
    with pytest.raises(ValueError, match="chain"):
        fly_compiled(config, 0, chain="indiflight")
    with pytest.raises(ValueError, match="physics_rate_hz"):
        fly_compiled(config, 0, physics_rate_hz=1000.0 / 3.0)
    with pytest.raises(ValueError, match="damage"):
        fly_compiled(config, 0, damage=0.2)
    with pytest.raises(ValueError, match="shorter"):
        fly_compiled(dataclass_replace(config, duration_s=0.001), 0)


# --- pieces ----------------------------------------------------------------------------------


@pytest.mark.parametrize("trajectory", [
    Hover(), Hover(start=(1.0, 2.0, -3.0), yaw=0.4), LemniscateOfGerono(), LemniscateOfGerono(speed_reading="mean"),
    LemniscateOfGerono(speed_reading="constant", ramp_time_s=1.0), LemniscateOfGerono(ramp_time_s=0.0, yaw=-1.0),
    AscendingSpiral(), AscendingSpiral(start=(1.5, -2.0, -3.0), climb_rate_m_s=-0.2, ramp_time_s=2.2)],
    ids=["hover", "hover-elsewhere", "lemniscate-peak", "lemniscate-mean", "lemniscate-constant",
         "lemniscate-no-ramp", "spiral", "spiral-elsewhere"])
def test_sample_table_is_sample_to_the_bit(trajectory):
    times = np.arange(0, 2001) * (1.0 / 250.0)
    table = sample_table(trajectory, times)
    for k in range(0, len(times), 7):
        sample = trajectory.sample(float(times[k]))
        expected = np.concatenate([sample.position, sample.velocity, sample.acceleration, sample.jerk,
                                   [sample.yaw, sample.yaw_rate]])
        np.testing.assert_array_equal(table[k], expected)


def test_sample_table_rejects_non_finite_times():
    with pytest.raises(ValueError, match="finite"):
        sample_table(Hover(), [0.0, math.nan])


def test_the_model_without_hub_load_actuators_flies_the_same_physics():
    """Leaving the (zero) hub-load actuators out changes nothing but the cost of a step."""
    full = load_model(physics_rate_hz=4000.0)
    lean = load_model(physics_rate_hz=4000.0, damage_actuators=False)
    lean_names = {lean.actuator(i).name for i in range(lean.nu)}
    assert not lean_names & {n for pairs in (IMBALANCE_ACTUATORS, MOMENT_ACTUATORS) for pair in pairs for n in pair}
    assert full.nu == lean.nu + 16
    datas = [mujoco.MjData(full), mujoco.MjData(lean)]
    rng = np.random.default_rng(0)
    for data in datas:
        data.qpos[3:7] = (math.cos(0.3), math.sin(0.3), 0.0, 0.0)
    for _ in range(400):
        ctrl = rng.uniform(0.5, 1.5, 4) * 1.2e6
        act = rng.normal(0.0, 1e5, 8)
        for data in datas:
            data.ctrl[:4] = ctrl
            data.act[:] = act
        mujoco.mj_step(full, datas[0])
        mujoco.mj_step(lean, datas[1])
    np.testing.assert_array_equal(datas[0].qpos, datas[1].qpos)
    np.testing.assert_array_equal(datas[0].qvel, datas[1].qvel)


def test_rotor_mean_square_is_the_mean_of_omega_squared_over_the_substep():
    """The MEAN_SQUARE thrust: the time average of (c + d e^(-t/tau))^2 over [t0, t0 + h] (scipy quad)."""
    from mjcsd.flight.kernel import rotor_mean_square

    c, d, tau, h = 1150.0, -240.0, 0.017, 1.0 / 8000.0
    for t0 in (0.0, 3 * h, 0.0004):
        expected = integrate.quad(lambda t: (c + d * math.exp(-t / tau)) ** 2, t0, t0 + h,
                                  epsabs=0, epsrel=1e-13)[0] / h
        assert rotor_mean_square(c, d, t0, h, tau) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("mode", [0, 1], ids=["filter", "mean-square"])
def test_damage_loads_go_to_the_hub_actuators_and_the_ripple_scales_the_thrust(mode):
    """`_apply_damage` writes `hub_loads_in_wind` at the substep's midpoint (advance ratio and azimuth
    from the body velocity) to the hub actuators and multiplies the rotor's thrust by 1 + ripple."""
    from mjcsd.flight.kernel import MEAN_SQUARE, _apply_damage
    from mjcsd.systems.blade_damage import BladeDamage, hub_loads_in_wind

    damage = BladeDamage(0.2, rotor=2)
    coefficients = np.zeros((4, 3, 6))
    coefficients[1] = damage.load_coefficients()
    assert coefficients[1, 0, 2] != 0.0  # this damage has a ripple
    qpos = np.array([0.0, 0.0, 1.0, math.cos(0.2), 0.0, 0.0, math.sin(0.2)])  # yawed 0.4 rad
    qvel = np.array([3.0, 1.0, 0.5, 0.0, 0.0, 0.0])
    rotor_actuators = np.array([[0, 4, 8], [1, 5, 9], [2, 6, 10], [3, 7, 11]])
    if mode == MEAN_SQUARE:
        rotor_actuators[:, 1:] = -1
    damage_ids = np.full((4, 4), -1)
    damage_ids[1] = [12, 13, 14, 15]
    ctrl = np.full(16, 2.0)
    gear = np.ones((12, 6))
    base_gear = np.arange(24.0).reshape(4, 6)
    command, offset = np.full(4, 1100.0), np.full(4, 30.0)
    angles, spin = np.array([0.1, 0.2, 0.3, 0.4]), np.array([1.0, -1.0, -1.0, 1.0])
    tau, h, j = 0.017, 1.0 / 8000.0, 2
    t_mid = (np.arange(4) + 0.5) * h
    substep_times = np.vstack([t_mid, np.exp(-t_mid / tau), 1.0 - np.exp(-t_mid / tau)])
    _apply_damage(j, mode, qpos, qvel, ctrl, gear, rotor_actuators, damage_ids, coefficients, True,
                  damage.propeller.radius_m, base_gear, command, offset, angles, spin, substep_times, tau, h,
                  np.zeros(5), np.zeros(3))
    omega = 1100.0 + 30.0 * substep_times[1, j]
    phi = 0.2 - (1100.0 * t_mid[j] + 30.0 * tau * substep_times[2, j])
    # body velocity: the world velocity turned back by the 0.4 rad yaw
    vx, vy = 3.0 * math.cos(0.4) + 1.0 * math.sin(0.4), -3.0 * math.sin(0.4) + 1.0 * math.cos(0.4)
    expected = np.zeros(5)
    hub_loads_in_wind(coefficients[1], phi, omega, h, math.hypot(vx, vy) / (omega * damage.propeller.radius_m),
                      math.atan2(vy, vx), expected)
    np.testing.assert_allclose(ctrl[12:16], expected[:4], rtol=1e-12)
    assert expected[4] != 1.0
    if mode == MEAN_SQUARE:
        assert ctrl[1] == pytest.approx(2.0 * expected[4], rel=1e-14) and ctrl[0] == 2.0
        np.testing.assert_array_equal(gear, 1.0)
    else:
        for actuator in (1, 5, 9):
            np.testing.assert_allclose(gear[actuator], base_gear[1] * expected[4], rtol=1e-14)
        np.testing.assert_array_equal(gear[[0, 2, 3, 4, 6, 7, 8, 10, 11]], 1.0)


def test_a_mass_only_blade_damage_flies_as_the_blade_imbalance_of_the_same_m_u_r_u():
    from mjcsd.systems.blade_damage import BladeDamage

    damage = BladeDamage(0.1, mass=True, aerodynamic=False, ripple=False, rotor=3)
    imbalance = BladeImbalance(rotor=3, imbalance_mass_kg=damage.imbalance_kg_m() / 0.035, imbalance_radius_m=0.035)
    config = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.15, duration_s=0.3)
    first, second = fly_compiled(config, 2, damage=damage), fly_compiled(config, 2, damage=imbalance)
    assert first.outcome == second.outcome == "tracked"
    np.testing.assert_allclose(first.log["position_ned"], second.log["position_ned"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(first.log["body_rates"], second.log["body_rates"], rtol=0, atol=1e-9)


def test_without_numba_the_package_flies_the_python_path_and_fly_compiled_says_why():
    script = (
        "import sys; sys.modules['numba'] = None\n"
        "from mjcsd.flight import NUMBA_AVAILABLE, fly_compiled, CompiledLoopUnavailable\n"
        "from mjcsd.studies.quadrotor.run import fly, build_flight, fly_built\n"
        "from mjcsd.tasks.quadrotor import FlightConfig\n"
        "from mjcsd.parameters.quadrotor import EscTelemetry\n"
        "assert not NUMBA_AVAILABLE\n"
        "config = FlightConfig(duration_s=0.2)\n"
        "record = fly(config, 0)\n"
        "reference = fly_built(build_flight(config), 0)\n"
        "assert record.outcome == 'tracked' and (record.log['position_ned'] == reference.log['position_ned']).all()\n"
        "print(EscTelemetry().reported_speeds([1100.0], [0.0])[0])\n"
        "try:\n"
        "    fly_compiled(config, 0)\n"
        "except CompiledLoopUnavailable as error:\n"
        "    print('unavailable:', error)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert 1090.0 < float(lines[0]) < 1110.0
    assert lines[1].startswith("unavailable: the compiled flight loop is unavailable: numba could not be imported")
    assert "fly_built" in lines[1]


@pytest.mark.slow
@pytest.mark.parametrize("trajectory", ["hover", "lemniscate", "spiral"])
def test_a_seeded_loe_sweep_gives_the_python_paths_outcomes_and_numbers(trajectory):
    """The sweep's conditions (the paper's lambda grid, 20 s flights), two seeds each."""
    from mjcsd.studies.quadrotor.config import EFFECTIVENESS_GRID

    for effectiveness in EFFECTIVENESS_GRID:
        config = FlightConfig.from_effectiveness(effectiveness, trajectory=trajectory)
        for seed in (0, 1):
            assert_same_flight(python_flight(config, seed), fly_compiled(config, seed))


def test_flights_in_threads_do_not_share_a_model():
    """Each thread flies its own MuJoCo data: concurrent flights give the records flown alone."""
    from concurrent.futures import ThreadPoolExecutor

    configs = [FlightConfig(trajectory=name, duration_s=0.4) for name in ("hover", "lemniscate", "spiral")] * 2
    alone = [fly_compiled(config, seed) for seed, config in enumerate(configs)]
    with ThreadPoolExecutor(max_workers=3) as pool:
        together = list(pool.map(lambda item: fly_compiled(item[1], item[0]), enumerate(configs)))
    for first, second in zip(alone, together):
        np.testing.assert_array_equal(first.log["position_ned"], second.log["position_ned"])


class _BrokenTrajectory:
    """A hover whose reference turns NaN after 0.1 s (a caller's bug, not a divergence)."""

    name = "broken"

    def sample(self, t):
        from mjcsd.trajectories import TrajectorySample

        value = math.nan if t > 0.1 else 0.0
        return TrajectorySample(np.array([0.0, 0.0, -2.0 + value]), np.zeros(3), np.zeros(3), np.zeros(3))

    def describe(self):
        return {"name": self.name}


def test_a_non_finite_reference_fails_as_on_the_python_path():
    """The task checks the reference position after each step before INDI reads it: both paths
    call the flight lost (a NaN position error) at the same time."""
    config = FlightConfig(duration_s=0.3)
    flight = build_flight(config)
    flight.task.trajectory = _BrokenTrajectory()
    python = fly_built(flight, 0)
    compiled = fly_compiled(config, 0, trajectory=_BrokenTrajectory())
    assert python.outcome == "loss_of_control"
    assert_same_flight(python, compiled)


def test_a_non_finite_reference_reaching_indi_is_an_error():
    """On the real chain INDI (2 kHz) meets the NaN reference before the 1 kHz check does: the
    caller's error, raised as `CascadedINDI` raises it."""
    from mjcsd.systems.indiflight import IndiflightProfile

    with pytest.raises(ValueError, match="reference holds NaN or inf"):
        fly_compiled(FlightConfig(duration_s=0.3), 0, chain=IndiflightProfile(), trajectory=_BrokenTrajectory())


def test_flight_model_is_the_model_the_flight_flew_when_the_config_names_the_plant_options():
    # A vibration named in the config (not the call): 4 kHz physics and the damaged rotor's hub actuators.
    from mjcsd.flight.loop import flight_model
    from mjcsd.systems.quadrotor import BladeImbalance

    config = FlightConfig(trajectory="hover", duration_s=0.1, vibration=BladeImbalance(rotor=3))
    named = flight_model(config, damage=config.vibration)
    from_config = flight_model(config)
    assert from_config.opt.timestep == named.opt.timestep < 1.0 / 250
    assert from_config.nu == named.nu > flight_model(FlightConfig()).nu
