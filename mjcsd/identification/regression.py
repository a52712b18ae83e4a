"""Least squares with honest standard errors for regressions on filtered, autocorrelated flight data.

Identification from a flight log regresses one low-passed signal on others, so the residuals are
strongly autocorrelated (a 20 Hz low-pass at 500 Hz correlates about 10-20 neighbouring samples)
and the textbook OLS standard errors, which assume white residuals, are too small by the square
root of that correlation length.  `least_squares` therefore reports Newey-West (heteroskedasticity
and autocorrelation consistent, HAC) standard errors with a Bartlett kernel: the covariance of the
coefficients is (X'X)^-1 S (X'X)^-1 with S = sum over lags |l| <= L of (1 - |l| / (L + 1)) times
the lag-l cross products of the scores x_t e_t (Newey and West 1987, Econometrica 55(3)).  The lag
window L, when not given, is twice the first lag at which the residuals' autocorrelation falls
below 0.05 (at least 1, at most a quarter of the samples): the kernel must reach past the
correlation the filter put there.  `block_bootstrap` is the independent check: a moving-block
bootstrap (Kuensch 1989, Ann. Statist. 17(3)) whose blocks are longer than that correlation.
Confidence intervals are normal: coefficient +- z SE.  They are approximate: with ~100
correlation lengths of data (a 10-20 s flight at 500 Hz after a 20 Hz low-pass) Newey-West
intervals cover ~90 % at the nominal 95 % (measured in the tests; 81 % with a sixth of that),
the known small-sample under-coverage of HAC errors under strong dependence.  Fit quality: R^2 = 1 - SS_res / SS_tot
about the measured mean, and NRMSE = RMSE / standard deviation of the measured signal (so
NRMSE^2 = 1 - R^2 for the same data; 1 means no better than the mean, 0 a perfect fit).
numpy only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["LeastSquaresFit", "block_bootstrap", "least_squares", "nrmse", "r_squared", "residual_correlation_length",
           "normal_quantile"]

ACF_THRESHOLD = 0.05  # residual autocorrelation below this counts as gone (sets the HAC lag window)


def normal_quantile(level: float) -> float:
    """z with P(|Z| <= z) = `level` for a standard normal Z (two-sided), by bisection on erf."""
    if not (0.0 < level < 1.0):
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    lo, hi = 0.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if math.erf(mid / math.sqrt(2.0)) < level:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclasses.dataclass(frozen=True)
class LeastSquaresFit:
    """An ordinary least-squares fit y ~ X beta with HAC standard errors."""

    names: tuple[str, ...]
    coefficients: np.ndarray  # (p,) beta
    covariance: np.ndarray  # (p, p) Newey-West covariance of beta
    residuals: np.ndarray  # (n,) y - X beta
    hac_lags: int  # Bartlett window L used for the covariance
    r2: float  # in-sample R^2 of the fit
    nrmse: float  # in-sample RMSE / std(y)
    n: int  # samples

    @property
    def standard_errors(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    def interval(self, level: float = 0.95) -> np.ndarray:
        """(p, 2) normal confidence intervals beta +- z SE at two-sided `level`."""
        z = normal_quantile(level)
        se = self.standard_errors
        return np.column_stack([self.coefficients - z * se, self.coefficients + z * se])

    def coefficient(self, name: str) -> float:
        return float(self.coefficients[self.names.index(name)])

    def standard_error(self, name: str) -> float:
        return float(self.standard_errors[self.names.index(name)])

    def predict(self, regressors: np.ndarray) -> np.ndarray:
        return np.asarray(regressors, float) @ self.coefficients


def _check_design(regressors, target) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(regressors, dtype=float)
    y = np.asarray(target, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2 or y.ndim != 1 or X.shape[0] != y.shape[0]:
        raise ValueError(f"need regressors (n, p) and target (n,), got shapes {X.shape} and {y.shape}")
    if X.shape[0] <= X.shape[1]:
        raise ValueError(f"need more samples than regressors, got {X.shape[0]} samples for {X.shape[1]} regressors")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
        raise ValueError("regressors and target must be finite")
    return X, y


def residual_correlation_length(residuals: np.ndarray, threshold: float = ACF_THRESHOLD) -> int:
    """First lag at which the sample autocorrelation of `residuals` drops below `threshold` (>= 1)."""
    e = np.asarray(residuals, float) - np.mean(residuals)
    n = e.size
    if n < 4:
        return 1
    denominator = float(e @ e)
    if denominator == 0.0:
        return 1
    # FFT autocorrelation (zero-padded, so no wrap-around).
    size = 1 << (2 * n - 1).bit_length()
    spectrum = np.fft.rfft(e, size)
    acf = np.fft.irfft(spectrum * np.conj(spectrum), size)[:n] / denominator
    below = np.nonzero(acf[1:] < threshold)[0]
    return int(below[0] + 1) if below.size else n - 1


def _newey_west_meat(scores: np.ndarray, lags: int) -> np.ndarray:
    """sum over |l| <= lags of (1 - |l| / (lags + 1)) sum_t s_{t+l} s_t' (Bartlett-weighted).

    Through the FFT (zero-padded, so no wrap-around): the cross-correlations of every pair of
    score columns at every lag at once, O(p^2 n log n) however long the window."""
    n, p = scores.shape
    if lags == 0:
        return scores.T @ scores
    size = 1 << (n + lags).bit_length()
    spectrum = np.fft.rfft(scores, size, axis=0)
    # cross[l, a, b] = sum_t s_a(t + l) s_b(t) for l >= 0; index size - l holds lag -l.
    cross = np.fft.irfft(spectrum[:, :, None] * np.conj(spectrum[:, None, :]), size, axis=0)
    weights = 1.0 - np.arange(1, lags + 1) / (lags + 1.0)
    positive = np.tensordot(weights, cross[1:lags + 1], axes=(0, 0))
    negative = np.tensordot(weights, cross[size - lags:][::-1], axes=(0, 0))
    return cross[0] + positive + negative


def least_squares(regressors, target, names=None, *, hac_lags: int | None = None) -> LeastSquaresFit:
    """OLS fit of `target` (n,) on `regressors` (n, p) with Newey-West standard errors.

    `hac_lags` None picks twice the residuals' correlation length (see the module docstring);
    0 gives White's heteroskedasticity-consistent errors (white residuals).  A rank-deficient
    design raises ValueError (the parameters would not be identified).
    """
    X, y = _check_design(regressors, target)
    n, p = X.shape
    names = tuple(f"x{i}" for i in range(p)) if names is None else tuple(names)
    if len(names) != p:
        raise ValueError(f"need {p} names, got {len(names)}")
    # Scale columns before solving so that very different units (omega^2 ~ 1e6, omega-dot ~ 1e3)
    # do not cost precision; the scaling is undone on the coefficients and covariance.
    scale = np.sqrt(np.mean(X * X, axis=0))
    if np.any(scale == 0.0):
        raise ValueError(f"regressor(s) {[names[i] for i in np.nonzero(scale == 0.0)[0]]} are all zero")
    Xs = X / scale
    rank = np.linalg.matrix_rank(Xs)
    if rank < p:
        raise ValueError(f"the regressors are collinear (rank {rank} < {p}): the parameters are not identified")
    beta_s, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    residuals = y - Xs @ beta_s
    if hac_lags is None:
        hac_lags = min(max(2 * residual_correlation_length(residuals), 1), n // 4)
    elif int(hac_lags) != hac_lags or hac_lags < 0 or hac_lags >= n:
        raise ValueError(f"hac_lags must be an integer in [0, n), got {hac_lags!r}")
    hac_lags = int(hac_lags)
    bread = np.linalg.inv(Xs.T @ Xs)
    meat = _newey_west_meat(Xs * residuals[:, None], hac_lags)
    covariance_s = bread @ meat @ bread
    # Small-sample factor n / (n - p), as for the usual unbiased residual variance.
    covariance_s *= n / (n - p)
    coefficients = beta_s / scale
    covariance = covariance_s / np.outer(scale, scale)
    return LeastSquaresFit(names=names, coefficients=coefficients, covariance=covariance, residuals=residuals,
                           hac_lags=hac_lags, r2=r_squared(y, y - residuals), nrmse=nrmse(y, y - residuals), n=n)


def block_bootstrap(regressors, target, *, block: int, replicates: int, rng: np.random.Generator) -> np.ndarray:
    """(replicates, p) OLS coefficients refitted on moving-block resamples of the rows.

    Blocks of `block` consecutive rows are drawn with replacement (start uniform over the
    n - block + 1 possible starts) until n rows are collected; the standard deviation of the
    replicates over axis 0 estimates the coefficients' standard errors.
    """
    X, y = _check_design(regressors, target)
    n = X.shape[0]
    if int(block) != block or not (1 <= block <= n):
        raise ValueError(f"block must be an integer in [1, {n}], got {block!r}")
    if int(replicates) != replicates or replicates < 2:
        raise ValueError(f"replicates must be an integer >= 2, got {replicates!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy Generator")
    blocks = -(-n // block)
    offsets = np.arange(block)
    out = np.empty((int(replicates), X.shape[1]))
    for r in range(int(replicates)):
        starts = rng.integers(0, n - block + 1, size=blocks)
        rows = (starts[:, None] + offsets[None, :]).ravel()[:n]
        out[r], *_ = np.linalg.lstsq(X[rows], y[rows], rcond=None)
    return out


def r_squared(measured, predicted) -> float:
    """1 - SS_res / SS_tot about the mean of `measured` (can be negative: worse than the mean)."""
    y = np.asarray(measured, float)
    yhat = np.asarray(predicted, float)
    if y.shape != yhat.shape or y.size < 2:
        raise ValueError(f"need two equal-shaped series of >= 2 samples, got {y.shape} and {yhat.shape}")
    total = float(np.sum((y - y.mean()) ** 2))
    residual = float(np.sum((y - yhat) ** 2))
    return 1.0 - residual / total if total > 0.0 else float("nan")


def nrmse(measured, predicted) -> float:
    """RMSE of `predicted` against `measured`, over the standard deviation of `measured`."""
    y = np.asarray(measured, float)
    yhat = np.asarray(predicted, float)
    if y.shape != yhat.shape or y.size < 2:
        raise ValueError(f"need two equal-shaped series of >= 2 samples, got {y.shape} and {yhat.shape}")
    spread = float(np.std(y))
    rmse = float(np.sqrt(np.mean((y - yhat) ** 2)))
    return rmse / spread if spread > 0.0 else float("nan")
