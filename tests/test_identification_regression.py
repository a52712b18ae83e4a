"""Least squares with Newey-West standard errors (mjcsd.identification.regression): properties.

Independent references: the plain-loop Bartlett sum for the FFT one, numpy's lstsq for the
coefficients, and the sampling distribution itself (repeated AR(1)-noise regressions) for the
standard errors: HAC intervals must cover the true value about 95 % of the time where the
textbook (white-noise) ones cover far less.
"""

from __future__ import annotations

import numpy as np
import pytest

from mjcsd.identification.regression import (_newey_west_meat, block_bootstrap, least_squares, normal_quantile,
                                             nrmse, r_squared, residual_correlation_length)


def _ar1(rng, n, phi, sigma=1.0):
    e = np.empty(n)
    e[0] = rng.standard_normal() * sigma / np.sqrt(1 - phi * phi)
    shocks = rng.standard_normal(n) * sigma
    for t in range(1, n):
        e[t] = phi * e[t - 1] + shocks[t]
    return e


def _smooth_regressors(rng, n):
    # Slowly varying regressors, as low-passed flight signals are (their products with AR(1)
    # noise are what makes OLS errors too small).
    x = np.column_stack([_ar1(rng, n, 0.95), _ar1(rng, n, 0.9)])
    return np.column_stack([x, np.ones(n)])


def test_noise_free_data_is_recovered_exactly():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((200, 3)) * np.array([1e6, 1e3, 1.0])  # very different scales, as omega^2 and omega-dot
    beta = np.array([2.5e-5, -1e-3, 0.7])
    fit = least_squares(X, X @ beta)
    np.testing.assert_allclose(fit.coefficients, beta, rtol=1e-10)
    assert fit.r2 == pytest.approx(1.0) and fit.nrmse == pytest.approx(0.0, abs=1e-9)


def test_coefficients_equal_numpy_lstsq_and_scale_with_the_regressors():
    rng = np.random.default_rng(2)
    X = rng.standard_normal((300, 4))
    y = X @ np.array([1.0, -2.0, 0.5, 3.0]) + rng.standard_normal(300)
    fit = least_squares(X, y)
    np.testing.assert_allclose(fit.coefficients, np.linalg.lstsq(X, y, rcond=None)[0], rtol=1e-10)
    scaled = least_squares(X * np.array([10.0, 1.0, 1.0, 0.1]), y, hac_lags=fit.hac_lags)
    np.testing.assert_allclose(scaled.coefficients * np.array([10.0, 1.0, 1.0, 0.1]), fit.coefficients, rtol=1e-9)
    np.testing.assert_allclose(scaled.standard_errors * np.array([10.0, 1.0, 1.0, 0.1]), fit.standard_errors, rtol=1e-9)


def test_fft_bartlett_sum_equals_the_plain_loop():
    rng = np.random.default_rng(3)
    scores = np.cumsum(rng.standard_normal((400, 3)), axis=0)
    for lags in (0, 1, 7, 60):
        reference = scores.T @ scores
        for lag in range(1, lags + 1):
            cross = scores[lag:].T @ scores[:-lag]
            reference = reference + (1 - lag / (lags + 1)) * (cross + cross.T)
        np.testing.assert_allclose(_newey_west_meat(scores, lags), reference, rtol=1e-10, atol=1e-8 * np.abs(reference).max())


def test_hac_intervals_cover_the_truth_where_white_ones_do_not():
    rng = np.random.default_rng(4)
    beta = np.array([1.0, -0.5, 0.2])
    # n = 2000 with AR(1) 0.8 noise on AR(1) 0.9 / 0.95 regressors: ~100 correlation lengths, as a
    # flight's 10-20 s at 500 Hz after a 20 Hz low-pass.  Newey-West under-covers somewhat at
    # this length (measured ~0.90 at the nominal 0.95; 0.81 at n = 600), which the bounds allow.
    hac_hits, white_hits, trials = 0, 0, 200
    z = normal_quantile(0.95)
    for _ in range(trials):
        X = _smooth_regressors(rng, 2000)
        y = X @ beta + _ar1(rng, 2000, 0.8)
        hac = least_squares(X, y)
        white = least_squares(X, y, hac_lags=0)
        hac_hits += abs(hac.coefficients[0] - beta[0]) <= z * hac.standard_errors[0]
        white_hits += abs(white.coefficients[0] - beta[0]) <= z * white.standard_errors[0]
    assert 0.85 <= hac_hits / trials <= 0.99, hac_hits / trials
    assert white_hits / trials < 0.7, white_hits / trials


def test_hac_errors_agree_with_a_block_bootstrap():
    rng = np.random.default_rng(5)
    X = _smooth_regressors(rng, 3000)
    y = X @ np.array([1.0, 2.0, 0.0]) + _ar1(rng, 3000, 0.8)
    fit = least_squares(X, y)
    replicates = block_bootstrap(X, y, block=100, replicates=300, rng=np.random.default_rng(6))
    ratio = replicates.std(axis=0)[:2] / fit.standard_errors[:2]
    assert np.all((ratio > 0.6) & (ratio < 1.6)), ratio


def test_residual_correlation_length_of_white_and_ar1_noise():
    rng = np.random.default_rng(7)
    assert residual_correlation_length(rng.standard_normal(5000)) <= 2
    # AR(1) with phi 0.9: acf phi^l drops below 0.05 at l = log 0.05 / log 0.9 = 28.4.
    assert 20 <= residual_correlation_length(_ar1(rng, 20000, 0.9)) <= 40


def test_fit_quality_measures():
    rng = np.random.default_rng(8)
    y = rng.standard_normal(500)
    yhat = y + 0.3 * rng.standard_normal(500)
    assert nrmse(y, yhat) ** 2 == pytest.approx(1.0 - r_squared(y, yhat))
    assert r_squared(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    assert r_squared(y, -y) < 0


def test_normal_quantile():
    assert normal_quantile(0.95) == pytest.approx(1.959964, abs=1e-6)
    assert normal_quantile(0.6827) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("call, message", [
    (lambda: least_squares(np.ones((5, 2)), np.ones(4)), "shapes"),
    (lambda: least_squares(np.ones((2, 3)), np.ones(2)), "more samples"),
    (lambda: least_squares(np.column_stack([np.arange(9.0), 2 * np.arange(9.0)]), np.ones(9)), "collinear"),
    (lambda: least_squares(np.column_stack([np.arange(9.0), np.zeros(9)]), np.ones(9)), "all zero"),
    (lambda: least_squares(np.array([[1.0], [np.nan], [2.0]]), np.ones(3)), "finite"),
    (lambda: least_squares(np.random.default_rng(0).standard_normal((9, 1)), np.ones(9), hac_lags=-1), "hac_lags"),
    (lambda: block_bootstrap(np.ones((9, 1)), np.ones(9), block=0, replicates=5, rng=np.random.default_rng()), "block"),
    (lambda: normal_quantile(1.0), "level"),
])
def test_nonsense_is_refused_with_one_line(call, message):
    with pytest.raises(ValueError, match=message) as error:
        call()
    assert "\n" not in str(error.value)
