"""Where a sampled signal shows a frequency: a tone above half the sample rate folds back into
[0, f_s / 2] (aliasing), so a rotor's once-per-revolution line at 330 Hz in a 500 Hz log
appears at 170 Hz.  Shared by the vibration studies and the video's spectrogram."""

from __future__ import annotations

import numpy as np

__all__ = ["aliased_frequency"]


def aliased_frequency(frequency_hz, sample_rate_hz):
    """Where a line at `frequency_hz` appears when sampled at `sample_rate_hz`: |f - k f_s| for
    the nearest whole k, in [0, f_s / 2].  Scalars give a float, arrays an array."""
    frequency = np.asarray(frequency_hz, dtype=float)
    rate = np.asarray(sample_rate_hz, dtype=float)
    if np.any(~(rate > 0)):
        raise ValueError(f"sample_rate_hz must be positive, got {sample_rate_hz!r}")
    folded = np.abs(frequency - rate * np.round(frequency / rate))
    return float(folded) if folded.ndim == 0 else folded
