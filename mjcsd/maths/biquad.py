"""The paper chain's second-order Butterworth low-pass on Python floats (no numba, no scipy).

`butterworth_bilinear` designs it (the bilinear transform with the cut-off pre-warped) and
`BiquadBank` runs it on a few channels.  The INDI controller (its angular-acceleration and
specific-force filters) and the quadrotor plant (its `GyroFilter`) both use these; the compiled
INDI kernel and flight loop carry the same floating-point operations in the same order, and the
tests compare the two paths to the bit, so the operations here are not to be reordered.  The
firmware filter designs (Betaflight's biquads, PT1..PT3, notches) and the compiled kernels are in
`mjcsd.maths.filters`, which re-exports these two.
"""

from __future__ import annotations

import math


def butterworth_bilinear(cutoff_hz: float, sample_rate_hz: float
                         ) -> tuple[float, float, float, float, float]:
    """(b0, b1, b2, a1, a2) of the 2nd-order Butterworth low-pass, bilinear transform with the
    cut-off pre-warped: k = tan(pi f / fs), b = k^2 (1, 2, 1) / n, a1 = 2 (k^2 - 1) / n,
    a2 = (1 - sqrt(2) k + k^2) / n, n = 1 + sqrt(2) k + k^2 (``scipy.signal.butter(2, f, fs=fs)``).

    Python floats, the operations in this order (the controller, the plant and the compiled
    kernels agree to the bit on them); callers check the cut-off (below the Nyquist frequency)
    with their own messages, and this function checks it again.
    """
    if not (0.0 < cutoff_hz < 0.5 * sample_rate_hz):
        raise ValueError(f"cutoff_hz {cutoff_hz!r} Hz must lie in (0, Nyquist = {0.5 * sample_rate_hz} Hz)")
    k = math.tan(math.pi * cutoff_hz / sample_rate_hz)  # pre-warped analogue cut-off
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    return b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm


class BiquadBank:
    """One second-order section (transposed direct form II) on `channels` channels of Python
    floats, all with the same coefficients (b0, b1, b2, a1, a2) of unit DC gain.

    For the Python reference plant and controller, which filter a handful of numbers per step:
    as plain floats in a loop this is faster than numpy's elementwise calls on arrays that
    small.  Per channel and sample: y = b0 x + s1; s1 = b1 x - a1 y + s2; s2 = b2 x - a2 y.
    """

    def __init__(self, coefficients, channels: int) -> None:
        self.b0, self.b1, self.b2, self.a1, self.a2 = (float(v) for v in coefficients)
        self.s1 = [0.0] * channels
        self.s2 = [0.0] * channels

    def settle(self, x: list[float]) -> None:
        """The steady state at the constant input x (output x): s2 = (b2 - a2) x,
        s1 = (b1 - a1) x + s2 (the INDI controller's start)."""
        b1, b2, a1, a2 = self.b1, self.b2, self.a1, self.a2
        self.s2 = [(b2 - a2) * v for v in x]
        self.s1 = [(b1 - a1) * v + s2 for v, s2 in zip(x, self.s2)]

    def settle_summed(self, x: list[float]) -> None:
        """The same steady state as `settle` with s1 = (b1 - a1 + b2 - a2) x, one rounding
        fewer (the plant's gyro filter start; the compiled flight loop starts it so too)."""
        b1, b2, a1, a2 = self.b1, self.b2, self.a1, self.a2
        self.s1 = [(b1 - a1 + b2 - a2) * v for v in x]
        self.s2 = [(b2 - a2) * v for v in x]

    def __call__(self, x: list[float]) -> list[float]:
        """Filter one sample per channel; returns the outputs (a new list)."""
        b0, b1, b2, a1, a2 = self.b0, self.b1, self.b2, self.a1, self.a2
        s1, s2 = self.s1, self.s2
        out = []
        for i, v in enumerate(x):
            y = b0 * v + s1[i]
            s1[i] = b1 * v - a1 * y + s2[i]
            s2[i] = b2 * v - a2 * y
            out.append(y)
        return out
