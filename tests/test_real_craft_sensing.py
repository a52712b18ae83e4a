"""The real craft's sensing kernels (`mjcsd.systems.sensing`) and profile (`mjcsd.systems.indiflight`).

References are independent of the kernels: the stage responses of `mjcsd.maths.filters` (themselves
tested against scipy), scipy.signal / numpy, the Python ESC model `EscTelemetry`, and the firmware
rules written out here in plain Python.
"""

import dataclasses
import math

import numpy as np
import pytest
from scipy import interpolate, signal

from mjcsd.maths import filters
from mjcsd.systems import sensing
from mjcsd.systems.indiflight import PAPER_CHAIN, IndiflightProfile, SoftMount, profile
from mjcsd.parameters.quadrotor import EscTelemetry

PHYSICS_HZ = 8000.0
MOTOR_HZ = np.array([168.0, 171.0, 181.0, 186.0])  # four rotors near the paper's 176 Hz hover


def run_chain(prof, rates, motor_hz, physics_hz=PHYSICS_HZ):
    """Feed `rates` (n, 3) one physics step at a time; return (step indices, outputs (m, 9))."""
    params = sensing.pack_gyro_chain(prof, physics_hz)
    state = sensing.new_gyro_chain_state(params)
    out = np.zeros(sensing.GYRO_OUT_SIZE)
    steps, rows = [], []
    motor_hz = np.asarray(motor_hz, dtype=float)
    for j in range(rates.shape[0]):
        if sensing.gyro_chain_step(params, state, rates[j], motor_hz, out):
            steps.append(j)
            rows.append(out.copy())
    return np.array(steps), np.array(rows)


def phasors(t, y, freqs):
    """Least-squares complex amplitudes c_k of y = Re(sum c_k exp(j 2 pi f_k t)) + offset."""
    columns = [np.ones_like(t)]
    for f in freqs:
        columns += [np.cos(2 * np.pi * f * t), -np.sin(2 * np.pi * f * t)]
    coef = np.linalg.lstsq(np.column_stack(columns), y, rcond=None)[0]
    return np.array([coef[1 + 2 * k] + 1j * coef[2 + 2 * k] for k in range(len(freqs))])


@pytest.mark.parametrize("mount", [None, SoftMount(150.0, 0.08), SoftMount(350.0, 0.2)])
@pytest.mark.parametrize("lpf_type", ["pt1", "pt2", "pt3", "biquad"])
def test_chain_gain_and_phase_equal_the_product_of_stage_responses(mount, lpf_type):
    prof = IndiflightProfile(soft_mount=mount, gyro_lpf1_type=lpf_type)
    freqs = [176.0, 7.0]  # the propeller line and a slow manoeuvre
    n = int(1.5 * PHYSICS_HZ)
    t = np.arange(n) / PHYSICS_HZ
    amplitudes = np.array([0.8, 2.0])  # [rad/s], well inside the 34.9 rad/s full scale
    rates = np.zeros((n, 3))
    for axis, phase in enumerate((0.0, 1.0, 2.0)):
        rates[:, axis] = amplitudes[0] * np.cos(2 * np.pi * freqs[0] * t + phase) \
            + amplitudes[1] * np.cos(2 * np.pi * freqs[1] * t - phase) + 0.1 * axis
    steps, out = run_chain(prof, rates, MOTOR_HZ)
    settled = t[steps] > 0.5
    stages = sensing.gyro_chain_response(prof, freqs, MOTOR_HZ, PHYSICS_HZ)
    to_rpm = stages["soft_mount"] * stages["average"] * stages["rpm_notches"]
    for axis, phase in enumerate((0.0, 1.0, 2.0)):
        given = amplitudes * np.exp(1j * np.array([phase, -phase]))
        for column, expected in ((axis, stages["soft_mount"] * stages["average"]),
                                 (3 + axis, to_rpm), (6 + axis, stages["total"])):
            measured = phasors(t[steps][settled], out[settled, column], freqs)
            np.testing.assert_allclose(measured, given * expected, rtol=1e-6, atol=1e-9)
    # the notch bank does what it is for: the 176 Hz line loses most of its amplitude
    assert abs(stages["rpm_notches"][0]) < 0.5 and abs(abs(stages["rpm_notches"][1]) - 1) < 0.01


def test_filters_run_at_the_indi_rate_on_the_mean_of_the_gyro_samples():
    prof = IndiflightProfile()
    for physics_hz, period in ((8000.0, 4), (16000.0, 8), (4000.0, 2)):
        rates = np.random.default_rng(1).standard_normal((64, 3))
        steps, out = run_chain(dataclasses.replace(prof, rpm_filter_harmonics=0, gyro_lpf1_hz=0), rates, MOTOR_HZ,
                               physics_hz)
        np.testing.assert_array_equal(steps, np.arange(period - 1, 64, period))
        divider = max(1, int(physics_hz // 8000))
        per_filter = period // divider
        samples = rates[divider - 1::divider]
        expected = samples[: (len(samples) // per_filter) * per_filter].reshape(-1, per_filter, 3).mean(axis=1)
        np.testing.assert_allclose(out[:, 0:3], expected, rtol=1e-14, atol=1e-15)
        np.testing.assert_array_equal(out[:, 3:6], out[:, 0:3])  # no notches
        np.testing.assert_array_equal(out[:, 6:9], out[:, 0:3])  # no low-pass
    with pytest.raises(ValueError):
        sensing.pack_gyro_chain(prof, 3000.0)


def test_gyro_is_clipped_at_full_scale_before_averaging():
    prof = dataclasses.replace(IndiflightProfile(), rpm_filter_harmonics=0, gyro_lpf1_hz=0)
    rates = np.tile([50.0, -50.0, 10.0], (4, 1))
    rates[0] = [20.0, -20.0, 10.0]
    _, out = run_chain(prof, rates, MOTOR_HZ)
    full = math.radians(2000.0)
    np.testing.assert_allclose(out[0, :3], [(20 + 3 * full) / 4, -(20 + 3 * full) / 4, 10.0], rtol=1e-14)


def firmware_notch(prof, motor_hz, harmonic):
    """Betaflight's rpmFilterUpdate for one notch, in plain Python (rpm_filter.c)."""
    fs = prof.filter_rate_hz
    centre = min(max(harmonic * motor_hz, prof.rpm_filter_min_hz), 0.48 * fs)
    margin = centre - prof.rpm_filter_min_hz
    weight = margin / prof.rpm_filter_fade_range_hz if margin < prof.rpm_filter_fade_range_hz else 1.0
    return filters.biquad_notch(centre, fs, prof.rpm_filter_q), weight * prof.rpm_filter_weights[harmonic - 1]


def notch_bank(state):
    coef = state[sensing.S_NOTCH_COEF:sensing.S_NOTCH_COEF + 60].reshape(4, 3, 5)
    weight = state[sensing.S_NOTCH_WEIGHT:sensing.S_NOTCH_WEIGHT + 12].reshape(4, 3)
    return coef, weight


def test_notch_centres_follow_the_telemetry_round_robin_six_per_iteration():
    prof = IndiflightProfile()
    assert prof.notch_updates_per_iteration == 6  # ceil(12 / (1 ms x 2 kHz))
    params = sensing.pack_gyro_chain(prof, PHYSICS_HZ)
    state = sensing.new_gyro_chain_state(params)
    out = np.zeros(9)
    rates = np.zeros(3)
    first, second = MOTOR_HZ, MOTOR_HZ * 1.3

    def iterate(motor_hz):
        for _ in range(4):
            sensing.gyro_chain_step(params, state, rates, motor_hz, out)

    iterate(first)  # the first iteration computes every notch
    coef, weight = notch_bank(state)
    for m in range(4):
        for h in range(3):
            c, w = firmware_notch(prof, first[m], h + 1)
            np.testing.assert_allclose(coef[m, h], c, rtol=1e-13)
            assert weight[m, h] == pytest.approx(w)
    expected_source = np.zeros((4, 3), dtype=int)  # which motor_hz each notch was computed from
    for iteration in range(1, 5):
        iterate(second)
        # the first iteration computed all 12, then (as every iteration) recomputed six, k = 0..5
        # (k motor-major), so the next one recomputes k = 6..11, the one after k = 0..5 ...
        for k in range(12):
            if (k // 6) == iteration % 2:
                expected_source[k // 3, k % 3] = 1
        coef, _ = notch_bank(state)
        for m in range(4):
            for h in range(3):
                source = second if expected_source[m, h] else first
                np.testing.assert_allclose(coef[m, h], firmware_notch(prof, source[m], h + 1)[0], rtol=1e-13)


def test_min_hz_clamp_fade_and_ceiling():
    prof = IndiflightProfile()
    params = sensing.pack_gyro_chain(prof, PHYSICS_HZ)
    state = sensing.new_gyro_chain_state(params)
    motor_hz = np.array([40.0, 80.0, 100.0, 500.0])
    for _ in range(4):
        sensing.gyro_chain_step(params, state, np.zeros(3), motor_hz, np.zeros(9))
    coef, weight = notch_bank(state)
    # motor 0: 40 Hz is below min 60 Hz -> centre 60 Hz, weight 0 (off); 2nd harmonic 80 Hz -> 20/50
    np.testing.assert_allclose(coef[0, 0], filters.biquad_notch(60.0, 2000.0, 5.0), rtol=1e-13)
    assert weight[0, 0] == 0.0 and weight[0, 1] == pytest.approx(0.4) and weight[0, 2] == pytest.approx(1.0)
    # motor 1: 80 Hz -> weight (80 - 60) / 50; motor 2: 100 Hz -> 40 / 50; higher harmonics full
    assert weight[1, 0] == pytest.approx(0.4) and weight[2, 0] == pytest.approx(0.8)
    assert weight[1, 1] == 1.0 and weight[2, 2] == 1.0
    # motor 3: 3 x 500 Hz is past the 0.48 x 2 kHz ceiling -> 960 Hz
    np.testing.assert_allclose(coef[3, 2], filters.biquad_notch(960.0, 2000.0, 5.0), rtol=1e-13)
    # a weight-0 notch passes everything: the bank equals the bank without it
    sections = sensing.rpm_notch_sections(prof, motor_hz)
    f = np.linspace(1, 990, 300)
    np.testing.assert_allclose(filters.frequency_response(sections[0], f, 2000.0), 1.0, atol=1e-12)


def test_notch_bank_output_equals_scipy_sosfilt_of_the_crossfaded_sections():
    """Constant motor frequencies: every notch is fixed from the first sample on, so the bank's
    output is scipy's sosfilt of the steady sections (weighted, weight-0 harmonics skipped)."""
    prof = IndiflightProfile(rpm_filter_weights=(1.0, 0.0, 0.5))
    motor_hz = np.array([70.0, 95.0, 181.0, 186.0])  # two notches in the fade range
    rates = np.random.default_rng(2).standard_normal((8000, 3))
    _, out = run_chain(prof, rates, motor_hz)
    sections = sensing.rpm_notch_sections(prof, motor_hz)
    assert sections.shape == (8, 5)
    for axis in range(3):
        np.testing.assert_allclose(out[:, 3 + axis], signal.sosfilt(filters.to_sos(sections), out[:, axis]),
                                   rtol=1e-9, atol=1e-11)
    params = sensing.pack_gyro_chain(prof, PHYSICS_HZ)
    state = sensing.new_gyro_chain_state(params)
    for _ in range(4):
        sensing.gyro_chain_step(params, state, np.zeros(3), motor_hz, np.zeros(9))
    _, weight = notch_bank(state)
    np.testing.assert_allclose(weight[:, 0], [0.2, 0.7, 1.0, 1.0])  # (f - 60) / 50 below 110 Hz
    np.testing.assert_allclose(weight[:, 2], 0.5)
    assert np.all(weight[:, 1] == 0.0)  # never computed, never applied


def test_chain_is_deterministic():
    prof = IndiflightProfile(soft_mount=SoftMount())
    rates = np.random.default_rng(3).standard_normal((2000, 3))
    motor_hz = np.linspace(150, 190, 4)
    a = run_chain(prof, rates, motor_hz)[1]
    b = run_chain(prof, rates, motor_hz)[1]
    np.testing.assert_array_equal(a, b)


# ----------------------------------------------------------------------------------- telemetry

def run_telemetry(prof, speeds, normals, uniforms):
    params = sensing.pack_telemetry(prof)
    state = sensing.new_telemetry_state(params)
    omega = np.zeros(8)
    motor_hz = np.zeros(4)
    rows, hz, lost = [], [], []
    for i in range(speeds.shape[0]):
        lost.append(sensing.telemetry_step(params, state, speeds[i], normals[i], uniforms[i], omega, motor_hz))
        rows.append(omega.copy())
        hz.append(motor_hz.copy())
    return np.array(rows), np.array(hz), np.array(lost)


def firmware_decode(reported, pole_pairs):
    """Period from the ESC model's speed, then dshot.c's eRPM/100 and indi_init.c's rad/s."""
    out = np.zeros_like(reported)
    for i, speed in np.ndenumerate(reported):
        if speed > 0:
            period = 2 * math.pi * 1e6 / pole_pairs / speed
            erpm = (600000 + period / 2) // period
            out[i] = erpm * 100 / 60 / pole_pairs * 2 * math.pi
    return out


def test_telemetry_equals_the_esc_model_then_the_firmware_decoding_and_its_lowpasses():
    prof = IndiflightProfile()
    rng = np.random.default_rng(4)
    n = 3000
    t = np.arange(n) / prof.indi_rate_hz
    speeds = 1104.0 + 80 * np.sin(2 * np.pi * 3 * t)[:, None] + rng.normal(0, 5, (n, 4))
    normals = rng.standard_normal((n, 4))
    rows, hz, lost = run_telemetry(prof, speeds, normals, np.ones((n, 4)))
    assert not lost.any()
    esc = EscTelemetry(pole_pairs=6, period_jitter_us=0.5)
    reported = np.array([esc.reported_speeds(list(s), list(z)) for s, z in zip(speeds, normals)])
    decoded = firmware_decode(reported, 6)
    np.testing.assert_allclose(rows[:, :4], decoded, rtol=1e-12)
    # the telemetry unit: 100 eRPM = 100 / 60 / 6 rev/s
    unit = 100 / 60 / 6 * 2 * math.pi
    np.testing.assert_allclose(rows[:, :4] / unit, np.round(rows[:, :4] / unit), atol=1e-9)
    # RPM filter's motor frequency: PT1 150 Hz at 2 kHz (backward Euler), settled at the first value
    k = filters.pt1_gain(150.0, 2000.0)
    x = decoded / (2 * math.pi)
    for m in range(4):
        expected = signal.lfilter([k], [1, k - 1], x[:, m], zi=[(1 - k) * x[0, m]])[0]
        np.testing.assert_allclose(hz[:, m], expected, rtol=1e-12)
        # INDI's omega_fs: Butterworth 15 Hz at 2 kHz, settled
        b, a = signal.butter(2, 15.0, fs=2000.0)
        expected = signal.lfilter(b, a, decoded[:, m], zi=signal.lfilter_zi(b, a) * decoded[0, m])[0]
        np.testing.assert_allclose(rows[:, 4 + m], expected, rtol=1e-10)


def test_lost_frames_hold_the_last_value_and_count():
    prof = IndiflightProfile(telemetry_dropout_probability=0.3)
    rng = np.random.default_rng(5)
    n = 400
    speeds = 1000.0 + np.cumsum(rng.normal(0, 3, (n, 4)), axis=0)
    normals = rng.standard_normal((n, 4))
    uniforms = rng.random((n, 4))
    rows, _, lost = run_telemetry(prof, speeds, normals, uniforms)
    fresh, _, _ = run_telemetry(dataclasses.replace(prof, telemetry_dropout_probability=0.0), speeds, normals,
                                np.ones((n, 4)))
    dropped = uniforms < 0.3
    dropped[0] = False  # the first call takes every frame
    np.testing.assert_array_equal(lost, dropped.sum(axis=1))
    for m in range(4):
        last = None
        for i in range(n):
            if dropped[i, m]:
                assert rows[i, m] == last
            else:
                assert rows[i, m] == fresh[i, m]
                last = rows[i, m]
    again, _, _ = run_telemetry(prof, speeds, normals, uniforms)
    np.testing.assert_array_equal(rows, again)


def test_stopped_rotor_reports_zero_and_unquantised_periods_still_decode():
    speeds = np.array([[0.0, 1104.0, 1500.0, 800.0]] * 3)
    rows, hz, _ = run_telemetry(IndiflightProfile(), speeds, np.zeros((3, 4)), np.ones((3, 4)))
    assert rows[-1, 0] == 0.0 and hz[-1, 0] == 0.0 and rows[-1, 4] == 0.0
    # no period quantisation and no jitter: only the firmware's eRPM/100 rounding is left
    exact = dataclasses.replace(IndiflightProfile(), telemetry_quantise=False, telemetry_period_jitter_us=0.0)
    rows, _, _ = run_telemetry(exact, speeds, np.zeros((3, 4)), np.ones((3, 4)))
    unit = 100 / 60 / 6 * 2 * math.pi
    np.testing.assert_allclose(rows[-1, 1:4], np.floor(speeds[0, 1:] / unit + 0.5) * unit, rtol=1e-12)


def test_log_rotor_speeds_choice_and_rounding():
    rows = np.array([[1.4, 2.5, 3.5, -0.2, 10.6, 11.5, 12.5, 13.4]])
    prof = IndiflightProfile()
    np.testing.assert_array_equal(sensing.log_rotor_speeds(rows, prof), [[11.0, 12.0, 12.0, 13.0]])
    raw = dataclasses.replace(prof, logged_rotor_speed="omega_unfiltered", log_round_rad_s=False)
    np.testing.assert_array_equal(sensing.log_rotor_speeds(rows, raw), rows[:, :4])


def test_indi_sync_lowpass_is_butterworth_15hz_at_2khz():
    b, a = signal.butter(2, 15.0, fs=2000.0)
    np.testing.assert_allclose(sensing.indi_sync_lowpass(IndiflightProfile()), np.r_[b, a[1:]], rtol=1e-10)


# ---------------------------------------------------------------------------------- resampling

def test_resample_decimate_and_average_equal_numpy_and_scipy():
    x = np.random.default_rng(6).standard_normal((1001, 4))
    np.testing.assert_array_equal(sensing.resample_log(x, 1000.0, 500.0, "decimate"), x[::2])
    averaged = sensing.resample_log(x, 1000.0, 500.0, "average")
    for j in range(4):
        reference = signal.upfirdn([0.5, 0.5], np.r_[0.0, x[:, j]], down=2)[1:501]
        np.testing.assert_allclose(averaged[:, j], reference, rtol=1e-14)
    assert averaged.shape == (500, 4)


def test_resample_interpolate_equals_scipy_interp1d_on_jittered_timestamps():
    rng = np.random.default_rng(7)
    t = np.arange(2000) / 1000.0 + rng.uniform(-2e-4, 2e-4, 2000)
    x = np.sin(2 * np.pi * 13 * t) + 0.1 * rng.standard_normal(2000)
    ours = sensing.resample_log(x, 1000.0, 500.0, "interpolate", timestamps_s=t)
    t_out = t[0] + np.arange(ours.shape[0]) / 500.0
    assert t_out[-1] <= t[-1] < t_out[-1] + 1 / 500
    np.testing.assert_allclose(ours, interpolate.interp1d(t, x)(t_out), rtol=1e-12, atol=1e-14)
    # on a regular log with a whole ratio it is decimation
    regular = rng.standard_normal(1000)
    np.testing.assert_allclose(sensing.resample_log(regular, 1000.0, 500.0, "interpolate"), regular[::2],
                               rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------------------- profile

def test_profile_numbers_and_names():
    prof = profile("indiflight-3inch")
    assert (prof.gyro_rate_hz, prof.indi_rate_hz, prof.attitude_rate_hz, prof.position_rate_hz) == (8000, 2000, 500, 500)
    assert prof.pole_pairs == 6 and prof.rpm_filter_max_hz == 960.0
    assert (prof.ac1_detrend_window, prof.ac1_window, prof.log_rate_hz, prof.resample_rate_hz) == (6, 48, 1000, 500)
    assert profile("paper") is PAPER_CHAIN
    assert (PAPER_CHAIN.control_rate_hz, PAPER_CHAIN.ac1_detrend_window, PAPER_CHAIN.ac1_window) == (250, 3, 24)
    assert prof.describe()["indi_rate_hz"] == 2000


@pytest.mark.parametrize("make", [
    lambda: profile("indiflight-5inch"),
    lambda: IndiflightProfile(gyro_lpf1_hz=1000.0),  # at the 2 kHz filter rate's Nyquist frequency
    lambda: IndiflightProfile(gyro_lpf1_hz=1500.0),
    lambda: IndiflightProfile(rpm_filter_lpf_hz=1000.0),
    lambda: IndiflightProfile(indi_sync_lowpass_hz=1200.0),
    lambda: IndiflightProfile(soft_mount=SoftMount(4000.0, 0.1)),
    lambda: SoftMount(200.0, -0.1),
    lambda: SoftMount(-200.0, 0.1),
    lambda: IndiflightProfile(rpm_filter_q=0.0),
    lambda: IndiflightProfile(rpm_filter_q=-5.0),
    lambda: IndiflightProfile(rpm_filter_min_hz=-60.0),
    lambda: IndiflightProfile(rpm_filter_fade_range_hz=-1.0),
    lambda: IndiflightProfile(motor_time_constant_s=-0.025),
    lambda: IndiflightProfile(telemetry_dropout_probability=-0.1),
    lambda: IndiflightProfile(telemetry_dropout_probability=1.0),
    lambda: IndiflightProfile(motor_poles=13),
    lambda: IndiflightProfile(rpm_filter_harmonics=4),
    lambda: IndiflightProfile(resampling="spline"),
    lambda: IndiflightProfile(logged_rotor_speed="rpm"),
    lambda: IndiflightProfile(gyro_lpf1_type="pt4"),
    lambda: IndiflightProfile(log_rate_hz=300.0),
    lambda: IndiflightProfile(resample_rate_hz=300.0),
    lambda: IndiflightProfile(indi_output_limit=1.5),
    lambda: IndiflightProfile(pid_process_denom=0),
    lambda: sensing.resample_log(np.zeros(10), 1000.0, 300.0, "average"),
    lambda: sensing.resample_log(np.zeros(10), 1000.0, 500.0, "nearest"),
    lambda: sensing.resample_log(np.zeros(10), 500.0, 1000.0, "decimate"),
    lambda: sensing.pack_gyro_chain(IndiflightProfile(), -8000.0),
    lambda: sensing.pack_gyro_chain(PAPER_CHAIN, 8000.0),
])
def test_bad_input_is_a_one_line_value_error(make):
    with pytest.raises(ValueError) as info:
        make()
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------------ rate-loop phase sweep

@pytest.mark.parametrize("mount", [None, SoftMount(120.0, 0.05)])
def test_measured_gyro_paths_equal_the_product_of_the_designs(mount):
    """The kernels' gain and phase, measured on sines, equal the stage designs multiplied
    (phases summed) on both of Indiflight's gyro paths."""
    prof = IndiflightProfile(soft_mount=mount)
    hover_hz = np.full(4, 1104.0 / (2 * math.pi))
    for f in (3.0, 25.0, 90.0):
        stages = sensing.rate_loop_stages(prof, f, hover_hz, PHYSICS_HZ)
        measured = sensing.measure_gyro_paths(prof, f, hover_hz, PHYSICS_HZ)
        inside = [n for n in sensing.RATE_ERROR_PATH if n not in ("inner_loop_offset", "output_hold")]
        np.testing.assert_allclose(measured["rate_error"], sensing.path_response(stages, inside), rtol=1e-8)
        inside = [n for n in sensing.INDI_PATH if n not in ("inner_loop_offset", "output_hold")]
        np.testing.assert_allclose(measured["indi"], sensing.path_response(stages, inside), rtol=1e-8)
        # the delays outside the kernels: 2 gyro samples at 8 kHz, half a 2 kHz period
        assert np.angle(stages["inner_loop_offset"]) == pytest.approx(-2 * math.pi * f * 250e-6)
        assert np.angle(stages["output_hold"]) == pytest.approx(-2 * math.pi * f * 250e-6)


def test_rate_loop_phase_script_prints_stages_and_checks_against_the_kernels():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "experiments" / "rate_loop_phase.py"
    done = subprocess.run([sys.executable, str(script), "--check", "--freqs", "2,20,60", "--soft-mount", "200,0.1"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    worst = float(next(line for line in lines if line.startswith("largest |measured - design|")).split("=")[1].split()[0])
    assert worst < 1e-6
    for line in lines:
        if "sum of stage phases" in line:
            assert float(line.split("<=")[1].split()[0]) < 1e-9
    bad = subprocess.run([sys.executable, str(script), "--freqs", "1500"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()[-1]) > 0


def test_notches_start_off_and_are_all_computed_once_motor_frequencies_arrive():
    prof = IndiflightProfile()
    params = sensing.pack_gyro_chain(prof, PHYSICS_HZ)
    state = sensing.new_gyro_chain_state(params)
    out = np.zeros(9)
    x = np.random.default_rng(8).standard_normal((8, 3))
    for j in range(8):  # two filter iterations before any telemetry: the notches pass everything
        sensing.gyro_chain_step(params, state, x[j], np.zeros(4), out)
    np.testing.assert_allclose(out[3:6], out[0:3], rtol=1e-15)
    for _ in range(4):
        sensing.gyro_chain_step(params, state, np.zeros(3), MOTOR_HZ, out)
    coef, weight = notch_bank(state)
    for m in range(4):
        for h in range(3):
            c, w = firmware_notch(prof, MOTOR_HZ[m], h + 1)
            np.testing.assert_allclose(coef[m, h], c, rtol=1e-13)
            assert weight[m, h] == pytest.approx(w)
