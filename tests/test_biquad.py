"""`mjcsd.maths.biquad` (the paper chain's Butterworth low-pass) against scipy, and its users."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from mjcsd.maths import biquad, filters


@pytest.mark.parametrize(("cutoff", "rate"), [(20.0, 250.0), (100.0, 4000.0), (120.0, 250.0), (1.0, 8000.0)])
def test_the_design_is_scipys_butterworth(cutoff, rate):
    b, a = signal.butter(2, cutoff, fs=rate)
    b0, b1, b2, a1, a2 = biquad.butterworth_bilinear(cutoff, rate)
    np.testing.assert_allclose([b0, b1, b2], b, rtol=1e-12)
    np.testing.assert_allclose([1.0, a1, a2], a, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("cutoff", [0.0, -1.0, 125.0, 200.0])
def test_the_design_refuses_cutoffs_outside_zero_to_nyquist(cutoff):
    with pytest.raises(ValueError, match="Nyquist"):
        biquad.butterworth_bilinear(cutoff, 250.0)


def test_the_bank_is_lfilter_and_both_settled_starts_are_the_steady_state():
    coefficients = biquad.butterworth_bilinear(30.0, 250.0)
    b0, b1, b2, a1, a2 = coefficients
    inputs = np.random.default_rng(5).normal(1000.0, 20.0, (400, 3))
    for settle in ("settle", "settle_summed"):
        bank = biquad.BiquadBank(coefficients, channels=3)
        getattr(bank, settle)(inputs[0].tolist())
        # At rest on the first sample: a constant input passes unchanged.
        np.testing.assert_allclose(bank(inputs[0].tolist()), inputs[0], rtol=1e-13)
        getattr(bank, settle)(inputs[0].tolist())
        outputs = np.array([bank(x.tolist()) for x in inputs])
        zi = signal.lfilter_zi([b0, b1, b2], [1.0, a1, a2])[:, None] * inputs[0]
        expected, _ = signal.lfilter([b0, b1, b2], [1.0, a1, a2], inputs, axis=0, zi=zi)
        np.testing.assert_allclose(outputs, expected, rtol=1e-12)


def test_plant_controller_and_filters_share_the_design():
    from mjcsd.control import indi
    from mjcsd.systems.quadrotor import GyroFilter

    assert filters.butterworth_bilinear is biquad.butterworth_bilinear
    assert filters.BiquadBank is biquad.BiquadBank
    assert GyroFilter(150.0).coefficients(4000.0) == biquad.butterworth_bilinear(150.0, 4000.0)
    b, a = indi.butterworth_lowpass(20.0, 250.0)
    b0, b1, b2, a1, a2 = biquad.butterworth_bilinear(20.0, 250.0)
    assert b.tolist() == [b0, b1, b2] and a.tolist() == [1.0, a1, a2]
    assert isinstance(indi._Biquad(b, a, channels=7), biquad.BiquadBank)
