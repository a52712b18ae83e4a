"""`mjcsd.identification.vibration`: the lever-arm test of a log's thrust-axis vibration.

References: synthetic signals with a known lever arm, sampled like the logs (the lines above the log's
Nyquist rate, so they alias), from which the coupling must recover the lever arm with coherence ~1;
and the shared real logs, where present."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from mjcsd.identification.vibration import coupling_from_arrays, one_p_coupling


def _synthetic(lever, seconds=80.0, rate=8000.0, log_every=16, seed=0, coupled=True):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * rate)) / rate
    lines = 2 * np.pi * np.array([302.0, 314.0, 307.0, 319.0])  # [rad/s of phase] each rotor's 1P

    def narrowband(amplitude):
        """Each line with a phase that wanders (a random walk, 2 rad after 1 s), as a real line's does."""
        return sum(amplitude * np.sin(w * t + np.cumsum(rng.normal(0.0, 2.0 / math.sqrt(rate), len(t))))
                   for w in lines)

    p = narrowband(0.3) + 0.01 * rng.standard_normal(len(t))
    q = narrowband(0.3) + 0.01 * rng.standard_normal(len(t))
    alpha_x, alpha_y = np.gradient(p, t), np.gradient(q, t)
    rx, ry = lever
    z = (alpha_x * ry - alpha_y * rx) if coupled else narrowband(3.0)
    z = z + 0.05 * rng.standard_normal(len(t))
    keep = slice(None, None, log_every)  # a 500 Hz log's point samples
    gyro = np.column_stack([p, q, np.zeros_like(p)])[keep]
    acc = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])[keep]
    speeds = np.tile(lines, (len(t), 1))[keep]
    return t[keep], gyro, acc, speeds


def test_a_lever_arm_is_recovered_with_coherence_near_one():
    found = coupling_from_arrays(*_synthetic((0.012, -0.007)))
    for line in found:
        assert line.coherence > 0.95
        assert line.lever_arm_m[0] == pytest.approx(0.007, rel=0.1)  # |H_x| / w = |r_y|
        assert line.lever_arm_m[1] == pytest.approx(0.012, rel=0.1)  # |H_y| / w = |r_x|
        assert abs(abs(line.phase_deg[0]) - 90.0) < 15.0 and abs(abs(line.phase_deg[1]) - 90.0) < 15.0
        assert line.alias_hz == pytest.approx(abs(((line.frequency_hz + 250.0) % 500.0) - 250.0), abs=0.6)


def test_a_z_vibration_of_its_own_is_not_coherent_with_the_rates():
    found = coupling_from_arrays(*_synthetic((0.0, 0.0), coupled=False))
    coherences = [line.coherence for line in found]
    assert np.median(coherences) < 0.2 and max(coherences) < 0.4  # (Welch's bias over ~78 segments: ~0.03)


def _real_logs():
    folder = Path(os.environ.get("MJCSD_REAL_LOGS", Path(__file__).resolve().parents[2] / "shared" / "real-logs"))
    logs = sorted(folder.glob("LOG002*.BFL"))
    if not logs:
        pytest.skip(f"the public real logs are not at {folder} (set MJCSD_REAL_LOGS)")
    return logs


def test_the_real_logs_z_lines_are_not_a_rigid_lever_arm():
    """On the IROS 2024 logs the z accelerometer's 1P lines are mostly incoherent with the roll and
    pitch rates at the same lines, and the lever arms they would imply disagree from rotor to rotor
    and exceed the craft's own size: a rigid IMU offset does not explain them."""
    from mjcsd.logs import read_log

    coherences, arms = [], []
    for path in _real_logs():
        for line in one_p_coupling(read_log(path)[0]):
            coherences.append(line.coherence)
            arms.append(max(line.lever_arm_m))
    assert np.median(coherences) < 0.5
    assert np.median(arms) > 0.1  # [m]: a "lever arm" longer than the 127 mm motor spacing
    assert np.percentile(arms, 90) / np.percentile(arms, 10) > 3


def test_arrays_of_the_wrong_shape_are_refused_in_one_line():
    t, gyro, acc, speeds = _synthetic((0.01, 0.0), seconds=5.0)
    with pytest.raises(ValueError, match="speeds must have shape"):
        coupling_from_arrays(t, gyro, acc, speeds[:, :2])
    with pytest.raises(ValueError, match="acc must have shape"):
        coupling_from_arrays(t, gyro, acc[:-1], speeds)
