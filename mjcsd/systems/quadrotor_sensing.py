"""The quadrotor plant's measurement chain: composable stages between the true state and the
measurement the controller sees.

The Python reference plant (`mjcsd.systems.quadrotor.QuadrotorPlant`) is given a sequence of
stages and knows none of them by name.  Each control step it builds the reading of the true
state, 16 Python floats in the order of `READING_FIELDS` (NED position, NED velocity, ZYX Euler
angles, FRD body rates, rotor speeds), draws one batch of standard normals (`noise_size` of each
stage, in stage order; a Generator's normals do not depend on how they are batched), and hands
the reading and its share of the draws to each stage in order; the rotation matrix it reports
is rebuilt from the resulting Euler angles.  A stage that samples at the physics rate
(`substep_sampling`) is also fed the MuJoCo free joint's velocity after every physics substep.

Stages (`paper_chain` builds them in this order from the plant's options):
- `GyroLowPassStage`: the optional gyro low-pass (`GyroFilter`, not in the paper) at the physics
  rate; it replaces the body rates (and, if asked, the velocity) with its filtered outputs.
- `WhiteNoiseStage`: the paper's white noise (Section III-B-2, `QuadrotorSensing`); 12 draws.
- `EscTelemetryStage`: the rotor speeds as a bidirectional-DShot ESC reports them
  (`EscTelemetry`); 4 draws.  Without it the rotor speeds are exact.

The compiled flight loop (`mjcsd.flight`) runs the same chain with the same floating-point
operations in the same order (the tests compare the two to the bit).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol, runtime_checkable

import numpy as np

from mjcsd.maths.biquad import BiquadBank, butterworth_bilinear
from mjcsd.parameters.quadrotor import EscTelemetry, QuadrotorSensing

READING_FIELDS = ("north", "east", "down", "v_north", "v_east", "v_down", "roll", "pitch", "yaw",
                  "p", "q", "r", "omega1", "omega2", "omega3", "omega4")


@runtime_checkable
class MeasurementStage(Protocol):
    """One stage of the measurement chain (see the module docstring).  A stage may keep state
    (a filter), so each plant is given stages of its own."""

    noise_size: int  # standard normals the stage uses per control step
    substep_sampling: bool  # True: `sample` is called after every physics substep

    def reset(self, qvel: list[float]) -> None:
        """Start at the plant's reset state (MuJoCo free-joint velocity `qvel`, world / body FLU)."""

    def sample(self, qvel: list[float]) -> None:
        """One physics-rate sample (only when `substep_sampling`)."""

    def apply(self, reading: list[float], noise: list[float]) -> None:
        """Transform the 16-float reading in place at the control step, with its `noise` draws."""

    def log_row(self) -> dict:
        """Extra columns for the plant's log row (may be empty)."""


@dataclasses.dataclass(frozen=True)
class GyroFilter:
    """Low-pass filter on the body rates, run at the physics rate before the control-rate sample.

    Not in the paper (its model point-samples the state at 250 Hz).  A real flight controller
    samples its gyro at kHz rates and low-pass filters it before the control loop uses it
    (Betaflight and Indiflight: a gyro low-pass plus RPM-tracking notch filters), so that a
    propeller's vibration above the control loop's Nyquist rate (a 3-inch rotor turns at
    ~176 Hz at hover; the loop's Nyquist rate is 125 Hz) is attenuated instead of aliasing
    into the controller (176 Hz shows up at 250 - 176 = 74 Hz).  This is a second-order
    Butterworth low-pass with cut-off `cutoff_hz` (default 100 Hz: Betaflight's default gyro
    low-pass 1 is a first-order 250 Hz filter on 5-inch craft; 100 Hz is a choice for a loop
    that samples at 250 Hz, not a measured value), discretised with the bilinear transform
    with the cut-off pre-warped (what `scipy.signal.butter(2, cutoff_hz, fs=rate)` gives).
    At 175.7 Hz, sampled at 4 kHz, it passes 31 % of the amplitude (-10 dB); at low frequency
    it delays the signal by its group delay sqrt(2) / (2 pi cutoff_hz) (2.25 ms at 100 Hz).
    No notch filter is modelled.

    `filter_velocity` also filters the NED velocity handed to the controller (in Indiflight the
    velocity comes from an estimator fed by the same filtered IMU); attitude and position stay
    point samples.  The paper's white noise is added after the filter, at the control rate.
    """

    cutoff_hz: float = 100.0  # f_c [Hz], the -3 dB frequency
    filter_velocity: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise ValueError(f"cutoff_hz must be a positive number of Hz, got {self.cutoff_hz!r}")

    def coefficients(self, sample_rate_hz: float) -> tuple[float, float, float, float, float]:
        """(b0, b1, b2, a1, a2) of H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)."""
        if not (math.isfinite(sample_rate_hz) and self.cutoff_hz < sample_rate_hz / 2.0):
            raise ValueError(
                f"cutoff_hz {self.cutoff_hz!r} must be below the Nyquist rate of {sample_rate_hz!r} Hz sampling")
        return butterworth_bilinear(self.cutoff_hz, sample_rate_hz)

    def gain(self, frequency_hz, sample_rate_hz: float) -> np.ndarray:
        """|H| of the discrete filter at `frequency_hz` (array-like) when run at `sample_rate_hz`."""
        b0, b1, b2, a1, a2 = self.coefficients(sample_rate_hz)
        z = np.exp(-2j * np.pi * np.asarray(frequency_hz, dtype=float) / sample_rate_hz)  # z^-1
        return np.abs((b0 + b1 * z + b2 * z * z) / (1.0 + a1 * z + a2 * z * z))


class GyroLowPassStage:
    """`GyroFilter` at the physics rate: the FRD body rates (and, with `filter_velocity`, the NED
    velocity) sampled after every physics substep and low-pass filtered; the control step takes
    the filter's latest outputs in place of the point samples.  It draws no noise.

    Raises ValueError if the cut-off is not below the Nyquist rate of `physics_rate_hz`.
    """

    noise_size = 0
    substep_sampling = True

    def __init__(self, gyro_filter: GyroFilter, physics_rate_hz: float) -> None:
        self.gyro_filter = gyro_filter
        self.physics_rate_hz = float(physics_rate_hz)
        # (b0, b1, b2, a1, a2) at the physics rate; raises if the cut-off is past its Nyquist rate.
        self.coefficients = gyro_filter.coefficients(self.physics_rate_hz)
        self._bank = BiquadBank(self.coefficients, channels=6 if gyro_filter.filter_velocity else 3)
        self._output: list[float] = []

    def _input(self, qvel: list[float]) -> list[float]:
        """What the filter sees: FRD body rates, then (if filtered) the NED velocity."""
        if self.gyro_filter.filter_velocity:
            return [qvel[3], -qvel[4], -qvel[5], qvel[0], -qvel[1], -qvel[2]]
        return [qvel[3], -qvel[4], -qvel[5]]

    def reset(self, qvel: list[float]) -> None:
        """Start in the steady state for the present rates (no start-up transient)."""
        x = self._input(qvel)
        # Direct form II transposed at rest with input = output = x (unit DC gain).
        self._bank.settle_summed(x)
        self._output = x

    def sample(self, qvel: list[float]) -> None:
        self._output = self._bank(self._input(qvel))  # direct form II transposed, per channel

    def apply(self, reading: list[float], noise: list[float]) -> None:
        output = self._output
        reading[9:12] = output[0:3]
        if self.gyro_filter.filter_velocity:
            reading[3:6] = output[3:6]

    def log_row(self) -> dict:
        filtered = np.array(self._output)
        row = {"body_rates_filtered": filtered[0:3]}
        if self.gyro_filter.filter_velocity:
            row["velocity_filtered_ned"] = filtered[3:6]
        return row


class WhiteNoiseStage:
    """The paper's white Gaussian noise (Section III-B-2) on position (none by default),
    velocity, each ZYX Euler angle (yaw wrapped to [-pi, pi)) and each body rate; 12 draws in
    that order."""

    noise_size = 12
    substep_sampling = False

    def __init__(self, sensing: QuadrotorSensing) -> None:
        self.sensing = sensing

    def reset(self, qvel: list[float]) -> None:
        pass

    def sample(self, qvel: list[float]) -> None:
        pass

    def apply(self, reading: list[float], noise: list[float]) -> None:
        sensing = self.sensing
        sp, sv, sa, sr = (sensing.sigma_position, sensing.sigma_velocity,
                          sensing.sigma_attitude, sensing.sigma_rate)
        for i in range(3):
            reading[i] = reading[i] + sp * noise[i]
            reading[3 + i] = reading[3 + i] + sv * noise[3 + i]
            reading[9 + i] = reading[9 + i] + sr * noise[9 + i]
        reading[6] = reading[6] + sa * noise[6]
        reading[7] = reading[7] + sa * noise[7]
        reading[8] = (reading[8] + sa * noise[8] + math.pi) % (2.0 * math.pi) - math.pi

    def log_row(self) -> dict:
        return {}


class EscTelemetryStage:
    """Rotor speeds as the ESCs report them (`EscTelemetry`: DShot period quantisation and
    jitter); 4 draws, one per rotor."""

    noise_size = 4
    substep_sampling = False

    def __init__(self, telemetry: EscTelemetry) -> None:
        self.telemetry = telemetry

    def reset(self, qvel: list[float]) -> None:
        pass

    def sample(self, qvel: list[float]) -> None:
        pass

    def apply(self, reading: list[float], noise: list[float]) -> None:
        reading[12:16] = self.telemetry.reported_speeds(reading[12:16], noise)

    def log_row(self) -> dict:
        return {}


def paper_chain(sensing: QuadrotorSensing | None, rotor_speed_noise: EscTelemetry | None,
                gyro_filter: GyroFilter | None, physics_rate_hz: float) -> tuple[MeasurementStage, ...]:
    """The plant's chain from its options: gyro low-pass (if any), white noise (if any), ESC
    telemetry (if any), in that order."""
    stages: list[MeasurementStage] = []
    if gyro_filter is not None:
        stages.append(GyroLowPassStage(gyro_filter, physics_rate_hz))
    if sensing is not None:
        stages.append(WhiteNoiseStage(sensing))
    if rotor_speed_noise is not None:
        stages.append(EscTelemetryStage(rotor_speed_noise))
    return tuple(stages)
