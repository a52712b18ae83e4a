"""The rate loop's phase budget: the complex response of every stage of the real craft's rate-loop feedback.

`rate_loop_stages` gives each stage's response (the sensing chain's `gyro_chain_response`, INDI's
backward difference, its synchronous low-pass, the inner loop's offset and the command's hold;
and the paper chain's), `path_response` a path's product, and `measure_gyro_paths` the same two
paths measured by running the compiled gyro chain on a cosine (the check of the analysis, in
tests/test_real_craft_sensing.py).  `experiments/rate_loop_phase.py` prints and plots it.
Re-exported from `mjcsd.systems.sensing`, where the chain itself is.
"""

from __future__ import annotations

import math

import numpy as np

from mjcsd.maths import filters
from mjcsd.systems.indiflight import IndiflightProfile
from mjcsd.systems.sensing import (GYRO_OUT_SIZE, MOTORS, _check_profile, gyro_chain_response, gyro_chain_step,
                                   gyro_sample_plan, indi_sync_lowpass, new_gyro_chain_state, pack_gyro_chain)


RATE_ERROR_PATH = ("soft_mount", "gyro_average", "rpm_notches", "gyro_lowpass", "inner_loop_offset", "output_hold")
INDI_PATH = ("soft_mount", "gyro_average", "rpm_notches", "derivative_lag", "indi_sync_lowpass",
             "inner_loop_offset", "output_hold")
PAPER_PATH = ("paper_derivative_lag", "paper_rate_filter", "paper_output_hold")


def rate_loop_stages(profile: IndiflightProfile, f_hz, motor_hz, physics_rate_hz: float,
                     paper_control_rate_hz: float = 250.0, paper_rate_filter_hz: float = 20.0) -> dict:
    """Complex response of every stage of the rate loop's feedback path at `f_hz` [Hz].

    Real craft (the profile): "soft_mount" (physics rate), "gyro_average" (mean of the gyro
    samples per filter iteration), "rpm_notches" (steady state at `motor_hz`), "gyro_lowpass",
    "derivative_lag" (INDI's backward difference at the INDI rate over the ideal derivative:
    sinc(f T) exp(-j pi f T)), "indi_sync_lowpass", "inner_loop_offset" (the inner loop starts pid_process_denom / 2
    gyro samples after the filter task), "output_hold" (the motor command held one INDI period).
    The rate error uses `RATE_ERROR_PATH`, INDI's angular-acceleration feedback `INDI_PATH`.
    Paper chain (this project's `CascadedINDI` at `paper_control_rate_hz`, point samples):
    "paper_derivative_lag", "paper_rate_filter" (its `paper_rate_filter_hz` Butterworth on the
    rate derivative) and "paper_output_hold" (`PAPER_PATH`).
    """
    stages = gyro_chain_response(profile, f_hz, motor_hz, physics_rate_hz)
    stages.pop("total")
    stages["gyro_average"] = stages.pop("average")
    f = np.asarray(f_hz, dtype=np.float64)
    indi_rate = profile.indi_rate_hz
    _, per_filter, sample_rate = gyro_sample_plan(profile, physics_rate_hz)
    stages["derivative_lag"] = _backward_difference_over_derivative(f, indi_rate)
    stages["indi_sync_lowpass"] = filters.frequency_response(np.array(indi_sync_lowpass(profile)), f, indi_rate)
    stages["inner_loop_offset"] = filters.delay_response((per_filter // 2) / sample_rate, f)
    stages["output_hold"] = filters.zero_order_hold_response(f, indi_rate)
    stages["paper_derivative_lag"] = _backward_difference_over_derivative(f, paper_control_rate_hz)
    stages["paper_rate_filter"] = filters.frequency_response(
        filters.biquad_lowpass(paper_rate_filter_hz, paper_control_rate_hz), f, paper_control_rate_hz)
    stages["paper_output_hold"] = filters.zero_order_hold_response(f, paper_control_rate_hz)
    return stages


def _backward_difference_over_derivative(f, rate_hz):
    """(1 - z^-1) rate / (j w): half a period's delay times sinc(f / rate) (1 at f = 0)."""
    return np.sinc(f / rate_hz) * np.exp(-1j * np.pi * f / rate_hz)


def path_response(stages: dict, path) -> np.ndarray:
    """The product of `stages[name]` over the names in `path`."""
    total = 1.0
    for name in path:
        total = total * stages[name]
    return total


def measure_gyro_paths(profile: IndiflightProfile, f_hz: float, motor_hz, physics_rate_hz: float,
                       duration_s: float = 1.5, settle_s: float = 0.5) -> dict:
    """Measured complex gain, from the frame's rate to each kernel output, of a `f_hz` [Hz] sine.

    Runs `gyro_chain_step` on a unit cosine at the physics rate (notches fixed at `motor_hz`), then
    INDI's backward difference and `indi_sync_lowpass` at the INDI rate on the after-RPM gyro,
    and fits the output phasors after `settle_s`.  Keys: "rate_error" (gyroADCf over the rate),
    "indi" (the filtered derivative over the ideal derivative j 2 pi f x rate), each dated at the
    filter iteration's last gyro sample (so the two delays of `rate_loop_stages` that happen
    outside the kernels, the inner-loop offset and the output hold, are not in them).
    """
    _check_profile(profile)
    params = pack_gyro_chain(profile, physics_rate_hz)
    state = new_gyro_chain_state(params)
    sync = np.array(indi_sync_lowpass(profile))
    sync_state = np.zeros(2)
    motor_hz = np.asarray(motor_hz, dtype=np.float64).reshape(MOTORS)
    out = np.zeros(GYRO_OUT_SIZE)
    rates = np.zeros(3)
    steps = int(round(duration_s * physics_rate_hz))
    times, rate_error, indi = [], [], []
    previous = None
    for j in range(1, steps + 1):
        t = j / physics_rate_hz
        rates[0] = math.cos(2.0 * math.pi * f_hz * t)
        if gyro_chain_step(params, state, rates, motor_hz, out):
            derivative = 0.0 if previous is None else (out[3] - previous) * profile.indi_rate_hz
            previous = out[3]
            times.append(t)
            rate_error.append(out[6])
            indi.append(filters.biquad_df2t_apply(sync, 0, sync_state, 0, derivative))
    t = np.array(times)
    keep = t > settle_s
    w = 2.0 * math.pi * f_hz
    basis = np.column_stack([np.ones(keep.sum()), np.cos(w * t[keep]), -np.sin(w * t[keep])])

    def phasor(y):
        c = np.linalg.lstsq(basis, np.asarray(y)[keep], rcond=None)[0]
        return complex(c[1], c[2])

    return {"rate_error": phasor(rate_error), "indi": phasor(indi) / (1j * w)}
