"""Filter designs of `mjcsd.maths.filters` against scipy.signal and their analytic properties."""

import math

import numpy as np
import pytest
from scipy import signal

from mjcsd.maths import filters

FREQS = np.linspace(1.0, 3990.0, 400)  # [Hz], below the Nyquist frequency of 8 kHz


def freqz(b, a, f, fs):
    return signal.freqz(b, a, worN=f, fs=fs)[1]


def random_signal(n=4000, seed=0):
    return np.random.default_rng(seed).standard_normal(n)


def assert_same_response(ours, reference):
    np.testing.assert_allclose(np.abs(ours), np.abs(reference), rtol=1e-9, atol=1e-12)
    # phase compared where the gain is not vanishingly small (the notch centre)
    big = np.abs(reference) > 1e-6
    np.testing.assert_allclose(np.angle(ours[big] / reference[big]), 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------------- PT1

def test_pt1_is_the_backward_euler_discretisation_of_the_rc_lowpass():
    fs, fc = 2000.0, 150.0
    rc = 1.0 / (2 * math.pi * fc)
    num, den, _ = signal.cont2discrete(([1.0], [rc, 1.0]), 1.0 / fs, method="backward_diff")
    ours = filters.pt1_lowpass(fc, fs)
    assert_same_response(filters.frequency_response(ours, FREQS / 4, fs), freqz(num.ravel(), den, FREQS / 4, fs))


def test_pt1_kernel_equals_lfilter_and_its_3db_point_is_analytic():
    fs, fc = 8000.0, 100.0
    k = filters.pt1_gain(fc, fs)
    x = random_signal()
    state = np.zeros(1)
    ours = np.array([filters.pt1_apply(k, state, 0, v) for v in x])
    np.testing.assert_allclose(ours, signal.lfilter([k], [1.0, k - 1.0], x), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(filters.apply(filters.pt1_lowpass(fc, fs), x), ours, rtol=1e-12, atol=1e-13)
    f3 = filters.pt1_cutoff_3db_hz(fc, fs)
    assert f3 < fc and f3 > 0.95 * fc
    assert abs(filters.gain_db(filters.pt1_lowpass(fc, fs), f3, fs) + 10 * math.log10(2)) < 1e-9


@pytest.mark.parametrize("order", [2, 3])
def test_pt2_pt3_are_cascaded_corrected_pt1_and_near_3db_at_cutoff(order):
    fs, fc = 8000.0, 100.0
    sections = filters.pt_lowpass(fc, fs, order)
    corrected = fc / math.sqrt(2.0 ** (1.0 / order) - 1.0)
    rc = 1.0 / (2 * math.pi * corrected)
    num, den, _ = signal.cont2discrete(([1.0], [rc, 1.0]), 1.0 / fs, method="backward_diff")
    reference = freqz(num.ravel(), den, FREQS, fs) ** order
    assert_same_response(filters.frequency_response(sections, FREQS, fs), reference)
    # the analogue cascade is -3 dB at fc; backward Euler's error shrinks as fc / fs does
    half_power_db = -10 * math.log10(2)
    assert abs(filters.gain_db(sections, fc, fs) - half_power_db) < 0.5
    assert abs(filters.gain_db(filters.pt_lowpass(fc, 100 * fs, order), fc, 100 * fs) - half_power_db) < 0.01
    x = random_signal()
    np.testing.assert_allclose(filters.apply(sections, x), signal.sosfilt(filters.to_sos(sections), x),
                               rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------------- biquad LPF

@pytest.mark.parametrize("fc,fs", [(15.0, 2000.0), (100.0, 8000.0), (450.0, 1000.0)])
def test_biquad_lowpass_equals_scipy_butter(fc, fs):
    ours = filters.biquad_lowpass(fc, fs)
    b, a = signal.butter(2, fc, fs=fs)
    np.testing.assert_allclose(ours, np.r_[b, a[1:]], rtol=1e-10, atol=1e-14)
    f = np.linspace(0.5, 0.499 * fs, 300)
    assert_same_response(filters.frequency_response(ours, f, fs), freqz(b, a, f, fs))
    # -3 dB at the cut-off exactly (the bilinear transform is pre-warped there)
    assert abs(filters.gain_db(ours, fc, fs) + 10 * math.log10(2)) < 1e-9
    x = random_signal()
    np.testing.assert_allclose(filters.apply(ours, x), signal.lfilter(b, a, x), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(filters.apply(ours, x, form="df1"), signal.lfilter(b, a, x), rtol=1e-9, atol=1e-12)


def test_biquad_lowpass_with_q_is_the_prewarped_bilinear_prototype():
    fc, fs, q = 120.0, 2000.0, 2.0
    wa = 2 * fs * math.tan(math.pi * fc / fs)
    b, a = signal.bilinear([1.0], [1.0 / wa**2, 1.0 / (q * wa), 1.0], fs=fs)
    ours = filters.biquad_lowpass(fc, fs, q)
    np.testing.assert_allclose(ours, np.r_[b / a[0], a[1:] / a[0]], rtol=1e-10, atol=1e-14)


# ------------------------------------------------------------------------------------- notch

@pytest.mark.parametrize("f0,fs,q", [(176.0, 2000.0, 5.0), (527.0, 2000.0, 5.0), (333.0, 8000.0, 2.5)])
def test_biquad_notch_equals_prewarped_bilinear_and_iirnotch(f0, fs, q):
    ours = filters.biquad_notch(f0, fs, q)
    wa = 2 * fs * math.tan(math.pi * f0 / fs)
    b, a = signal.bilinear([1.0, 0.0, wa**2], [1.0, wa / q, wa**2], fs=fs)
    np.testing.assert_allclose(ours, np.r_[b / a[0], a[1:] / a[0]], rtol=1e-10, atol=1e-14)
    b2, a2 = signal.iirnotch(f0, filters.iirnotch_equivalent_q(f0, fs, q), fs=fs)
    np.testing.assert_allclose(ours, np.r_[b2, a2[1:]], rtol=1e-10, atol=1e-14)
    f = np.linspace(1.0, 0.499 * fs, 500)
    assert_same_response(filters.frequency_response(ours, f, fs), freqz(b2, a2, f, fs))
    # infinite depth at the centre, unit gain at DC and Nyquist
    assert abs(filters.frequency_response(ours, f0, fs)) < 1e-9
    assert abs(abs(filters.frequency_response(ours, 0.0, fs)) - 1.0) < 1e-12
    assert abs(abs(filters.frequency_response(ours, fs / 2, fs)) - 1.0) < 1e-12
    x = random_signal()
    np.testing.assert_allclose(filters.apply(ours, x, form="df1"), signal.lfilter(b2, a2, x), rtol=1e-9, atol=1e-12)


def test_notch_3db_edges_follow_q_in_the_prewarped_analogue_domain():
    """The -3 dB edges of (s^2 + w^2) / (s^2 + s w / Q + w^2) satisfy w2 - w1 = w / Q, w1 w2 = w^2;
    mapped through the pre-warp they are the digital edges."""
    f0, fs, q = 176.0, 2000.0, 5.0
    wa = 2 * fs * math.tan(math.pi * f0 / fs)
    bw = wa / q
    w1 = -bw / 2 + math.sqrt(bw**2 / 4 + wa**2)
    w2 = w1 + bw
    for w in (w1, w2):
        f = fs / math.pi * math.atan(w / (2 * fs))
        assert abs(filters.gain_db(filters.biquad_notch(f0, fs, q), f, fs) + 10 * math.log10(2)) < 1e-9


def test_crossfade_equals_weighted_kernel_and_response():
    f0, fs, q, w = 200.0, 2000.0, 5.0, 0.3
    notch = filters.biquad_notch(f0, fs, q)
    faded = filters.crossfade(notch, w)
    f = np.linspace(1.0, 999.0, 200)
    np.testing.assert_allclose(filters.frequency_response(faded, f, fs),
                               w * filters.frequency_response(notch, f, fs) + (1 - w), rtol=1e-12, atol=1e-14)
    # depth at the centre is 1 - w
    assert abs(abs(filters.frequency_response(faded, f0, fs)) - (1 - w)) < 1e-9
    x = random_signal()
    state = np.zeros(4)
    ours = np.array([filters.biquad_df1_weighted_apply(notch, 0, w, state, 0, v) for v in x])
    np.testing.assert_allclose(ours, signal.lfilter(faded[:3], np.r_[1.0, faded[3:]], x), rtol=1e-9, atol=1e-12)


# -------------------------------------------------------------------------------- soft mount

@pytest.mark.parametrize("fn,zeta", [(80.0, 0.05), (200.0, 0.1), (400.0, 0.2)])
def test_soft_mount_is_prewarped_bilinear_transmissibility_with_analytic_peak(fn, zeta):
    fs = 8000.0
    ours = filters.soft_mount_resonance(fn, zeta, fs)
    wn = 2 * fs * math.tan(math.pi * fn / fs)
    b, a = signal.bilinear([2 * zeta * wn, wn**2], [1.0, 2 * zeta * wn, wn**2], fs=fs)
    np.testing.assert_allclose(ours, np.r_[b / a[0], a[1:] / a[0]], rtol=1e-10, atol=1e-14)
    # unit DC gain; at fn exactly the analogue |T(j wn)| = sqrt(1 + 4 zeta^2) / (2 zeta)
    assert abs(abs(filters.frequency_response(ours, 0.0, fs)) - 1.0) < 1e-12
    assert abs(abs(filters.frequency_response(ours, fn, fs)) - math.sqrt(1 + 4 * zeta**2) / (2 * zeta)) < 1e-9
    # the discrete peak where the analogue one is (the warp is small at fn / fs <= 1/20)
    ratio, peak = filters.soft_mount_peak(zeta)
    f = np.linspace(0.5 * fn, 1.5 * fn, 20001)
    g = np.abs(filters.frequency_response(ours, f, fs))
    assert abs(f[np.argmax(g)] / (ratio * fn) - 1) < 0.01
    assert abs(g.max() / peak - 1) < 0.01
    x = random_signal()
    np.testing.assert_allclose(filters.apply(ours, x), signal.lfilter(b, a, x), rtol=1e-9, atol=1e-11)


# --------------------------------------------------------------------------- helper responses

def test_average_and_hold_responses():
    f = np.linspace(1.0, 900.0, 50)
    # mean of 4 samples at 8 kHz: the FIR [1/4]*4
    np.testing.assert_allclose(filters.moving_average_response(4, f, 8000.0), freqz(np.full(4, 0.25), [1.0], f, 8000.0),
                               rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.angle(filters.delay_response(1e-3, 100.0)), -2 * math.pi * 0.1, atol=1e-12)
    zoh = filters.zero_order_hold_response(f, 2000.0)
    np.testing.assert_allclose(np.angle(zoh), -math.pi * f / 2000.0, atol=1e-12)


# ------------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("call", [
    lambda: filters.biquad_lowpass(1000.0, 2000.0),
    lambda: filters.biquad_lowpass(1500.0, 2000.0),
    lambda: filters.biquad_notch(176.0, 2000.0, 0.0),
    lambda: filters.biquad_notch(176.0, 2000.0, -5.0),
    lambda: filters.pt1_lowpass(-1.0, 2000.0),
    lambda: filters.pt_lowpass(100.0, 2000.0, 4),
    lambda: filters.soft_mount_resonance(4000.0, 0.1, 8000.0),
    lambda: filters.soft_mount_resonance(200.0, 0.0, 8000.0),
    lambda: filters.crossfade(filters.biquad_notch(100.0, 2000.0, 5.0), 1.5),
    lambda: filters.frequency_response(np.zeros(4), 1.0, 2000.0),
    lambda: filters.apply(np.zeros(5), np.zeros(3), form="df3"),
])
def test_bad_input_is_a_one_line_value_error(call):
    with pytest.raises(ValueError) as info:
        call()
    assert "\n" not in str(info.value)
