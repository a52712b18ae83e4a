"""The real chain's accelerometer (`mjcsd.systems.accelerometer`, in `mjcsd.flight.real_craft`).

- The compiled kernel equals the plain-Python reference (tests/accelerometer_reference.py) to the
  bit, with every stage on and at both firmware rates.
- The specific force equals MuJoCo's own accelerometer sensor at the body origin, and a level
  craft at rest reads +1 g on z (Betaflight's forward-left-up frame, as the logs hold it); a craft
  rolled right reads +sin(roll) g on y.
- A sine at the soft mount's natural frequency comes out with the analytic transmissibility of
  the mount (gain sqrt(1 + 4 zeta^2) / (2 zeta), phase -atan(1 / (2 zeta))); the PT2 with its
  designed response; clipping at +-16 g (-32768 / +32767 counts); steps of one count = 1/acc_1G g.
- With the RPM filter on, the notches remove a tone at the rotors' frequency and pass one away
  from it; off, the after-RPM reading is the reading.
- In flight: a blade imbalance shakes the accelerometer at the rotor frequency with the force
  over the mass, m_u r_u omega^2 / m; the accelerometer does not act on the flight; the twin's
  blackbox log carries it and the log reader gives it back in m/s^2 (+1 g on z at hover).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjcsd.flight import fly_compiled
from mjcsd.flight.blackbox import accelerometer_header, blackbox_fields, write_blackbox
from mjcsd.logs import read_log
from mjcsd.parameters.airframes import TUDELFT_3INCH
from mjcsd.parameters.quadrotor import QuadrotorParameters
from mjcsd.systems import accelerometer as acc_kernel
from mjcsd.systems.indiflight import IROS_2024_ACCELEROMETER, Accelerometer, IndiflightProfile, SoftMount
from mjcsd.systems.quadrotor import BladeImbalance
from mjcsd.tasks.quadrotor import FlightConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from accelerometer_reference import reference_accelerometer  # noqa: E402

G = 9.80665
QUIET = dict(noise_density_g=0.0, anti_alias_hz=0.0, lpf_hz=0.0)


def _run(profile, force, noise=None, motor_hz=None, physics_rate_hz=8000.0):
    params = acc_kernel.pack_accelerometer(profile, physics_rate_hz)
    state = acc_kernel.new_accelerometer_state(params)
    n = len(force)
    noise = np.zeros((n, 3)) if noise is None else noise
    motor_hz = np.zeros((n, 4)) if motor_hz is None else motor_hz
    out = np.zeros(9)
    flags, rows = [], []
    for i in range(n):
        read = acc_kernel.accelerometer_step(params, state, force[i], noise[i], motor_hz[i], out)
        flags.append(read)
        if read:
            rows.append(out.copy())
    return np.array(flags), np.array(rows).reshape(-1, 9)


def _profile(**acc):
    return IndiflightProfile(accelerometer=Accelerometer(**acc))


@pytest.mark.parametrize("profile", [
    IndiflightProfile(),
    IndiflightProfile(accelerometer=dataclasses.replace(IROS_2024_ACCELEROMETER, rpm_filter=True),
                      soft_mount=SoftMount(180.0, 0.08)),
    IndiflightProfile(accelerometer=Accelerometer(rpm_filter=True, range_g=2.0), soft_mount=SoftMount()),
], ids=["default", "iros-build-mount-notch", "8khz-mount-notch-2g"])
def test_the_kernel_equals_the_python_reference_to_the_bit(profile):
    rng = np.random.default_rng(3)
    n = 6000
    t = np.arange(n) / 8000.0
    force = np.column_stack([25.0 * np.sin(2 * np.pi * 176 * t), 2.0 * np.cos(2 * np.pi * 316 * t),
                             G + 12.0 * np.sin(2 * np.pi * 40 * t)]) + rng.normal(0, 2.0, (n, 3))
    noise = rng.standard_normal((n, 3))
    # the motors sweep from below the notches' minimum, through the fade range, past the ceiling
    motor_hz = np.linspace(20.0, 560.0, n)[:, None] * np.array([1.0, 0.97, 1.03, 0.9]) + rng.normal(0, 1.0, (n, 4))
    flags, rows = _run(profile, force, noise, motor_hz)
    ref_flags, ref_rows = reference_accelerometer(profile, 8000.0, force, noise, motor_hz)
    np.testing.assert_array_equal(flags, ref_flags)
    np.testing.assert_array_equal(rows, ref_rows)
    assert len(rows) == n * profile.accelerometer.rate_hz / 8000.0
    if profile.accelerometer.range_g == 2.0:
        assert rows[:, :3].max() == 4095 and rows[:, :3].min() == -4096  # it clipped


def _mujoco_free_body_with_accelerometer():
    xml = """<mujoco><option timestep="0.001"/><worldbody><body name="b" pos="0 0 1">
      <freejoint/><inertial pos="0 0 0" mass="0.4" diaginertia="7e-4 8e-4 9e-4"/>
      <site name="imu" pos="0 0 0"/></body></worldbody>
      <sensor><accelerometer site="imu"/></sensor></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def test_the_specific_force_is_mujocos_accelerometer_at_the_body_origin():
    model = _mujoco_free_body_with_accelerometer()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    out = np.zeros(3)
    for _ in range(20):
        quaternion = rng.normal(size=4)
        data.qpos[3:7] = quaternion / np.linalg.norm(quaternion)
        data.qvel[:] = rng.normal(0, 3.0, 6)
        data.xfrc_applied[1] = rng.normal(0, 2.0, 6)
        mujoco.mj_forward(model, data)
        acc_kernel.specific_force_flu(data.qpos[3:7], data.qacc, model.opt.gravity, out)
        np.testing.assert_allclose(out, data.sensordata, rtol=1e-12, atol=1e-12)


def test_a_level_craft_at_rest_reads_plus_one_g_on_z_and_rolled_right_plus_y():
    out = np.zeros(3)
    acc_kernel.specific_force_flu(np.array([1.0, 0, 0, 0]), np.zeros(6), np.array([0, 0, -G]), out)
    np.testing.assert_array_equal(out, [0.0, 0.0, G])
    _, rows = _run(_profile(**QUIET), np.tile(out, (8, 1)))
    np.testing.assert_array_equal(rows[-1], [0, 0, 2048] * 3)  # +acc_1G on z
    roll = math.radians(30.0)  # right side down: about the forward axis, left side up
    acc_kernel.specific_force_flu(np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0]), np.zeros(6),
                                  np.array([0, 0, -G]), out)
    np.testing.assert_allclose(out, [0.0, G * math.sin(roll), G * math.cos(roll)], atol=1e-12)
    _, rows = _run(_profile(**QUIET), np.tile(out, (8, 1)))
    np.testing.assert_array_equal(rows[-1, :3], [0, 1024, round(2048 * math.cos(roll))])


def _phasor(signal, rate_hz, frequency_hz):
    t = np.arange(len(signal)) / rate_hz
    basis = np.column_stack([np.cos(2 * np.pi * frequency_hz * t), -np.sin(2 * np.pi * frequency_hz * t),
                             np.ones(len(t))])
    c = np.linalg.lstsq(basis, signal, rcond=None)[0]
    return complex(c[0], c[1])


@pytest.mark.parametrize("natural_hz, damping", [(200.0, 0.1), (120.0, 0.2)])
def test_a_sine_at_the_mounts_natural_frequency_has_the_analytic_transmissibility(natural_hz, damping):
    profile = IndiflightProfile(soft_mount=SoftMount(natural_hz, damping), accelerometer=Accelerometer(**QUIET))
    n = 16000
    t = np.arange(1, n + 1) / 8000.0
    amplitude = 0.5  # g
    force = np.zeros((n, 3))
    force[:, 2] = G * (1.0 + amplitude * np.cos(2 * np.pi * natural_hz * t))
    _, rows = _run(profile, force)
    keep = slice(8000, None)  # after the transient
    measured = _phasor(rows[keep, 2], 8000.0, natural_hz) / (2048 * amplitude)
    measured *= np.exp(-2j * np.pi * natural_hz * t[8000])  # phase relative to the input's
    expected_gain = math.sqrt(1 + 4 * damping ** 2) / (2 * damping)
    assert abs(measured) == pytest.approx(expected_gain, rel=2e-4)  # quantisation: 0.5 count in 10^4
    assert math.atan2(measured.imag, measured.real) == pytest.approx(-math.atan(1 / (2 * damping)), abs=2e-4)


def test_the_pt2_has_its_designed_response_at_the_accelerometer_rate():
    profile = _profile(noise_density_g=0.0, anti_alias_hz=0.0, rate_hz=1000.0)
    n = 24000
    t = np.arange(1, n + 1) / 8000.0
    force = np.zeros((n, 3))
    force[:, 0] = G * np.cos(2 * np.pi * 10.0 * t)
    _, rows = _run(profile, force)
    reads = t[7::8]
    measured = _phasor(rows[1000:, 6], 1000.0, 10.0) / 2048 * np.exp(-2j * np.pi * 10.0 * reads[1000])
    # Betaflight's pt2FilterGain (filter.c): two PT1 stages with RC = 1 / (2 pi 1.553773974 f_cut)
    rc, dt = 1.0 / (2 * math.pi * 1.553773974 * 25.0), 1e-3
    k = dt / (rc + dt)
    expected = (k / (1 - (1 - k) * np.exp(-2j * np.pi * 10.0 * dt))) ** 2
    assert abs(measured - expected) < 2e-3
    assert abs(acc_kernel.accelerometer_response(profile, 10.0, 8000.0)["lowpass"] - expected) < 1e-9


def test_the_reading_clips_at_16_g_and_steps_by_one_count():
    force = np.array([[20 * G, -20 * G, 15.9 * G], [-16.5 * G, 16 * G, -16 * G]])
    _, rows = _run(_profile(**QUIET, rate_hz=8000.0), force)
    np.testing.assert_array_equal(rows[:, :3], [[32767, -32768, round(15.9 * 2048)], [-32768, 32767, -32768]])
    ramp = np.zeros((4000, 3))
    ramp[:, 1] = np.linspace(0.0, 0.01, 4000) * G  # 0 to 20.48 counts
    _, rows = _run(_profile(**QUIET), ramp)
    steps = np.diff(rows[:, 1])
    assert set(np.unique(steps)) == {0.0, 1.0}
    np.testing.assert_array_equal(np.unique(rows[:, 1]), np.arange(0, 21))
    np.testing.assert_array_equal(rows[:, 1], np.floor(ramp[:, 1] / G * 2048 + 0.5))


def test_the_rpm_notches_remove_a_tone_at_the_rotor_frequency_and_pass_others():
    n = 16000
    t = np.arange(n) / 8000.0
    motors = np.tile([300.0, 310.0, 320.0, 330.0], (n, 1))
    for rpm_filter in (True, False):
        profile = _profile(**QUIET, rpm_filter=rpm_filter)
        for tone, passes in ((320.0, False), (100.0, True)):
            force = np.zeros((n, 3))
            force[:, 1] = 2.0 * G * np.sin(2 * np.pi * tone * t)
            _, rows = _run(profile, force, motor_hz=motors)
            keep = slice(4000, None)
            before = abs(_phasor(rows[keep, 1], 8000.0, tone))
            after = abs(_phasor(rows[keep, 4], 8000.0, tone))
            assert before == pytest.approx(2.0 * 2048, rel=1e-3)
            if not rpm_filter:
                np.testing.assert_array_equal(rows[:, 3:6], rows[:, 0:3])
            elif passes:
                assert after > 0.9 * before
            else:
                assert after < 0.01 * before


def test_the_chip_noise_has_the_datasheet_density():
    n = 40000
    rng = np.random.default_rng(1)
    force = np.tile([0.0, 0.0, G], (n, 1))
    profile = _profile(anti_alias_hz=0.0, lpf_hz=0.0, noise_density_g=1e-3)  # 1 mg/sqrt(Hz): many counts
    _, rows = _run(profile, force, noise=rng.standard_normal((n, 3)))
    sigma_counts = 1e-3 * math.sqrt(4000.0) * 2048  # white up to the 4 kHz Nyquist frequency
    assert rows[:, 0].std() == pytest.approx(sigma_counts, rel=0.02)


def test_bad_accelerometer_settings_are_one_line_value_errors():
    for bad in (dict(rate_hz=0.0), dict(range_g=-1.0), dict(lpf_hz=600.0, rate_hz=1000.0), dict(rpm_filter=1),
                dict(noise_density_g=math.nan)):
        with pytest.raises(ValueError):
            Accelerometer(**bad)
    with pytest.raises(ValueError, match="whole multiple of the accelerometer rate"):
        acc_kernel.pack_accelerometer(_profile(rate_hz=3000.0), 8000.0)


# ----------------------------------------------------------------------------------------- flight


@pytest.fixture(scope="module")
def imbalance_record():
    profile = IndiflightProfile(accelerometer=Accelerometer(anti_alias_hz=0.0))
    return fly_compiled(FlightConfig(trajectory="hover", duration_s=0.8), 0, chain=profile,
                        damage=BladeImbalance(rotor=3))


def test_a_blade_imbalance_shakes_the_accelerometer_with_the_force_over_the_mass(imbalance_record):
    record = imbalance_record
    assert record.outcome == "tracked"
    keep = slice(300, None)
    angle = record.log["rotor_angles"][keep, 2]
    omega = float(np.median(record.log["rotor_speeds"][keep, 2]))
    damage = BladeImbalance(rotor=3)
    expected = damage.imbalance_mass_kg * damage.imbalance_radius_m * omega ** 2 / QuadrotorParameters().mass / G
    for axis in (0, 1):  # in the rotor plane: the body's x and y
        signal = record.log["acc_unfiltered"][keep, axis] / 2048
        basis = np.column_stack([np.cos(angle), np.sin(angle), np.ones(len(angle))])
        c = np.linalg.lstsq(basis, signal, rcond=None)[0]
        assert math.hypot(c[0], c[1]) == pytest.approx(expected, rel=0.03)  # ~0.2 g at 176 Hz
    # the reading is the specific force's counts, within the chip's noise (6 sigma) and half a count
    sigma = 70e-6 * math.sqrt(4000.0)
    np.testing.assert_allclose(record.log["acc_unfiltered"][keep, 0] / 2048,
                               record.log["specific_force"][keep, 0] / G, atol=6 * sigma + 0.5 / 2048)


def test_the_accelerometer_does_not_act_on_the_flight():
    config = FlightConfig(trajectory="lemniscate", duration_s=0.3)
    base = fly_compiled(config, 5, chain=IndiflightProfile())
    other = fly_compiled(config, 5, chain=IndiflightProfile(
        accelerometer=Accelerometer(range_g=0.5, rpm_filter=True, rate_hz=1000.0, noise_density_g=1e-2)))
    changed = {"acc_unfiltered", "acc_after_rpm", "acc_filtered"}
    for name in base.log:
        if name not in changed:
            np.testing.assert_array_equal(base.log[name], other.log[name], err_msg=name)
    assert not np.array_equal(base.log["acc_unfiltered"], other.log["acc_unfiltered"])


def test_the_twins_log_carries_the_accelerometer_and_the_reader_gives_it_back(tmp_path):
    from mjcsd.studies.real_craft.config import RealCraftCondition
    from mjcsd.studies.twin.study import TWIN_PROFILE

    condition = RealCraftCondition(task="hover", duration_s=1.0, chain="indiflight-3inch")
    record = fly_compiled(condition.flight_config(), 2, chain=TWIN_PROFILE, parameters=TUDELFT_3INCH,
                          trajectory=condition.trajectory())
    fields = blackbox_fields(record, TUDELFT_3INCH, TWIN_PROFILE)
    for name, key in (("accSmooth", "acc_filtered"), ("accUnfiltered", "acc_unfiltered"),
                      ("accADCafterRpm", "acc_after_rpm")):
        for i in range(3):
            np.testing.assert_array_equal(fields[f"{name}[{i}]"], np.rint(record.log[key][:, i]))
    path = write_blackbox(tmp_path / "twin.BFL", fields, header=accelerometer_header(TWIN_PROFILE))
    log = read_log(path)[0]
    assert log.header["acc_1G"] == 2048 and log.header["acc_lpf_hz"] == 2500  # the real logs' lines
    for name in ("accSmooth[2]", "accUnfiltered[0]", "accADCafterRpm[1]"):
        assert log.unit(name) == "m/s^2"
        np.testing.assert_array_equal(log.raw(name), fields[name])
        np.testing.assert_allclose(log.column(name), fields[name] * G / 2048, rtol=1e-15)
    z = log.column("accUnfiltered[2]")[len(log) // 2:]
    assert np.median(z) == pytest.approx(9.81, abs=0.02)  # +1 g up (the model's 9.81 m/s^2), within 2 mg
    assert abs(np.median(log.column("accUnfiltered[0]"))) < 0.05


class _Log:
    """The column model's interface (`fields`, `time_s`, `column`) over given SI columns."""

    def __init__(self, time_s, columns):
        self.time_s, self._columns, self.fields = np.asarray(time_s), columns, tuple(columns)

    def column(self, name):
        return np.asarray(self._columns[name], float)


def test_the_twin_statistics_read_a_known_accelerometer_and_ignore_how_the_imu_is_mounted():
    from mjcsd.studies.twin import analysis

    rng = np.random.default_rng(7)
    n = 5000
    time = np.arange(n) / 500.0
    alias = 500.0 - 2000.0 / (2 * math.pi)  # the 1P line of 2000 rad/s in a 500 Hz log
    amplitude = 0.3  # g, rotating in the rotor plane
    acc = np.column_stack([amplitude * np.cos(2 * math.pi * alias * time), amplitude * np.sin(2 * math.pi * alias * time),
                           np.ones(n)]) + rng.normal(0, 1e-3, (n, 3))
    angle = 0.7
    rotation = np.array([[1, 0, 0], [0, math.cos(angle), -math.sin(angle)], [0, math.sin(angle), math.cos(angle)]])
    results = []
    for name, values in (("accUnfiltered", acc), ("accADCafterRpm", acc @ rotation.T)):
        columns = {f"omega[{i}]": 2000.0 + 0.1 * rng.standard_normal(n) for i in range(4)}
        columns.update({f"omegaUnfiltered[{i}]": 2000.0 + rng.standard_normal(n) for i in range(4)})
        columns.update({f"gyroADCafterRpm[{i}]": rng.standard_normal(n) for i in range(3)})
        columns.update({f"{name}[{i}]": values[:, i] * G for i in range(3)})
        columns.update({f"accSmooth[{i}]": np.full(n, G * (i == 2)) for i in range(3)})
        log = _Log(time, columns)
        assert analysis.accelerometer_field(log) == name
        results.append(analysis.segment_statistics(log, np.ones(n, bool)))
    level, rotated = results
    assert level["acc_rms_g"] == pytest.approx(amplitude, rel=1e-3)
    assert level["acc_mean_g"] == pytest.approx(1.0, abs=1e-4) and level["acc_smooth_rms_g"] == 0.0
    assert level["acc_line_fraction"] > 0.95
    assert level["acc_line_rms_g_axis0"] == pytest.approx(amplitude / math.sqrt(2), rel=0.05)
    assert level["acc_line_rms_g_axis2"] < 0.01
    for key in ("acc_rms_g", "acc_mean_g", "acc_floor_psd", "acc_line_psd", "acc_line_fraction"):
        assert rotated[key] == pytest.approx(level[key], rel=1e-9), key
