"""The early-warning monitor and the safe mode of the compiled flight loop.

`FlightMonitor` (what `mjcsd.flight.fly_compiled(..., monitor=...)` computes at every monitored
sample: every log row on the paper chain, the 500 Hz blackbox rotor speeds on the real one) and
`SafeMode` (what the flight does after the monitor's alarm), and the numba kernels the loop
skeleton of both chains (`mjcsd.flight.kernel`, "One loop") calls for them.

The monitor.  The paper's resilience indicator (Section II; `mjcsd.indicators.resilience_indicator`
with its default estimator) of each of the four monitored rotor-speed channels, streamed: a
trailing moving-average detrend over D samples, then the Pearson lag-1 autocorrelation of the
W - 1 lagged pairs of the last W detrended values, stamped at the newest sample (NaN during the
D + W - 2 samples of warm-up and for windows without variation).  Then the alarm rule
(`mjcsd.indicators.AlarmRule`): the watched series is one channel's AC1, or the maximum or the
mean over the channels that are finite (NaN if none is); the alarm is raised at the first sample
that ends k consecutive finite values above the threshold, and latched.  The record's AC1 is computed
afterwards by the batch function on the same samples; the tests hold the two to 1e-9 and the
alarm row to `AlarmRule.first_alarm` of the batch AC1.

Numerics of the streaming AC1 (as `mjcsd.indicators.AC1Monitor`'s `_ChannelMonitor`, and
tighter): the detrended value is the batch's own direct form, sum_{i=1}^{D-1} (x_t - x_{t-i}) / D,
differences of nearby samples, exact under any offset (the rotor speeds sit near 1100 rad/s);
the window's running sums (sum, sum of squares, sum of lagged products) are kept on the values
minus a reference, and recomputed in two passes from the ring buffer, with the window's mean as
the new reference, every max(W, 32) samples, so round-off does not accumulate; a window whose
centred sums cancel past the batch's tolerance is recomputed from its samples in two passes:
the round-off is estimated as eps (period + W) times the largest sum of squares since the last
refresh (not the present one, which `_ChannelMonitor` takes: after a burst the sums still carry
the burst's round-off), and a window where it exceeds 1e-11 of a centred sum of squares (a
nearly constant window, e.g. repeated quantised speeds) is recomputed.  O(1) work per sample and channel
(plus O(D) for the detrend); measured against the batch to ~1e-14 on flights
(tests/test_flight_monitor.py).

The safe mode.  From the controller step after the alarm on, the reference runs on a warped
time tau(t): tau(t_a) = t_a at the alarm time t_a, and its rate tau' falls linearly from 1 to
`speed_fraction` f over `transition_s` T, then stays f:

    s = t - t_a <= T:  tau' = 1 - (1 - f) s / T,  tau = t_a + s - (1 - f) s^2 / (2 T),  tau'' = -(1 - f) / T
    s > T:             tau' = f,  tau = t_a + T (1 + f) / 2 + f (s - T),  tau'' = 0

and the reference is the trajectory's along it (chain rule): position p(tau), velocity p'(tau) tau',
acceleration p''(tau) tau'^2 + p'(tau) tau'', jerk p'''(tau) tau'^3 + 3 p''(tau) tau' tau''
(tau''' = 0 but at the ramp's two ends), yaw yaw(tau), yaw rate yaw'(tau) tau'.  f = 0 stops the
reference on the path at tau = t_a + T / 2 and hovers there.  tau <= t, so p and its derivatives at
tau lie in the flight's reference table (rows at k dt, `mjcsd.trajectories.sample_table`); they
are interpolated there by cubic Hermite interpolation with the table's own derivatives (position
with velocity, velocity with acceleration, acceleration with jerk, yaw with yaw rate), whose
error is at most dt^4 / 384 max |f''''| (de Boor, "A Practical Guide to Splines", 2001, ch. II),
~1e-12 m on the paper's trajectories at dt = 4 ms; jerk and yaw rate, which have no derivative in
the table, linearly (error <= dt^2 / 8 max |f''|, ~1e-4 m/s^3); measured on the lemniscate and the
spiral: 1e-11 m, 2e-11 m/s, 6e-11 m/s^2, 3e-5 m/s^3.  The yaw is interpolated as a continuous
angle (the trajectories hold it constant; a table whose yaw wraps at +-pi would need unwrapping
first).  The tests check these bounds against the trajectories' analytic samples at tau and the
chain rule against finite differences.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from mjcsd.flight._jit import njit
from mjcsd.indicators.rolling import _EPS, _ROUNDOFF_TOLERANCE  # the batch's round-off bound, shared

# The paper's windows at the 250 Hz log rate (Section III-B-3; `mjcsd.tasks.quadrotor.ROTOR_INDICATOR`).
DETREND_WINDOW = 3
AC1_WINDOW = 24
CHANNELS = 4
CHANNEL_MAX = -1  # the kernel's codes for the rule's channels "max" and "mean"
CHANNEL_MEAN = -2

_REFRESH_MIN = 32

# Alarm settings, `alarm_settings[...]` (float) and `alarm_flags[...]` (int).
A_THRESHOLD = 0
A_SPEED_FRACTION = 1
A_TRANSITION = 2
A_ROUNDOFF_FACTOR = 3  # eps (period + W) / tolerance: the cancellation test's factor
N_ALARM_SETTINGS = 4
AF_ON = 0  # 1: the monitor runs
AF_DETREND = 1  # D
AF_WINDOW = 2  # W
AF_PEARSON = 3  # 1: Pearson (the default), 0: "acf"
AF_CONSECUTIVE = 4  # k
AF_CHANNEL = 5  # 0..3, or CHANNEL_MAX
AF_SAFE_MODE = 6  # 1: the safe mode acts on the alarm
AF_PERIOD = 7  # samples between exact refreshes of the running sums
N_ALARM_FLAGS = 8

# Monitor state, `counters[...]` (shared by the four channels, which are pushed together).
C_SAMPLES = 0  # samples pushed
C_RAW_INDEX = 1  # next slot of the raw ring
C_VALUE_INDEX = 2  # next slot of the detrended ring (its oldest value once full)
C_VALUES = 3  # detrended values in the window (up to W)
C_SINCE_REFRESH = 4
C_RUN = 5  # consecutive samples above the threshold
C_ALARM = 6  # the alarm's sample index (-1: none)
N_COUNTERS = 7
# Per channel, `sums[channel, ...]`.
M_REFERENCE = 0
M_TOTAL = 1
M_SQUARES = 2
M_PRODUCTS = 3
M_PEAK = 4  # the largest sum of squares since the last refresh (the scale of the sums' round-off)
N_SUMS = 5

# Columns of the monitor's log (one row per logged step).
MONITOR_LOG_WIDTH = CHANNELS + 1  # the four channels' AC1, then the rule's watched value


@dataclasses.dataclass(frozen=True)
class FlightMonitor:
    """The streaming resilience indicator of the four monitored rotor speeds and its alarm rule.

    `rule`: a `mjcsd.indicators.AlarmRule` (threshold, consecutive samples k, channel: a rotor
    index 0..3 (rotor number - 1), "max" or "mean"); `detrend_window` D and `window` W in log
    samples (the paper's 3 and 24 at 250 Hz); `estimator` "pearson" (the paper's, default) or
    "acf" (`mjcsd.indicators.rolling_ac1`).
    """

    rule: Any
    detrend_window: int = DETREND_WINDOW
    window: int = AC1_WINDOW
    estimator: str = "pearson"

    def __post_init__(self) -> None:
        from mjcsd.indicators import AlarmRule

        if not isinstance(self.rule, AlarmRule):  # (it checks its threshold, k and channel)
            raise ValueError(f"rule must be a mjcsd.indicators.AlarmRule, got {type(self.rule).__name__}")
        channel = self.rule.channel
        if not isinstance(channel, str) and not 0 <= channel < CHANNELS:
            raise ValueError(f"the alarm channel must be a rotor index 0..3, 'max' or 'mean', got {channel!r}")
        for name, minimum in (("detrend_window", 1), ("window", 3)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
                raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
        if self.estimator not in ("pearson", "acf"):
            raise ValueError(f"estimator must be 'pearson' or 'acf', got {self.estimator!r}")

    @property
    def channel_code(self) -> int:
        """The rule's channel as the kernel takes it: 0..3, `CHANNEL_MAX` or `CHANNEL_MEAN`."""
        codes = {"max": CHANNEL_MAX, "mean": CHANNEL_MEAN}
        return codes[self.rule.channel] if isinstance(self.rule.channel, str) else int(self.rule.channel)

    def describe(self) -> dict[str, Any]:
        """Flat, JSON-ready settings (the record's ``metadata["monitor"]``)."""
        return {"threshold": float(self.rule.threshold), "consecutive": int(self.rule.consecutive),
                "channel": self.rule.channel if isinstance(self.rule.channel, str) else int(self.rule.channel),
                "detrend_window": int(self.detrend_window), "window": int(self.window),
                "estimator": self.estimator}


@dataclasses.dataclass(frozen=True)
class SafeMode:
    """What the flight does on the alarm: the reference slows down along its path.

    From the controller step after the alarm on, the reference runs on a warped time whose rate
    falls linearly from 1 to `speed_fraction` in [0, 1) over `transition_s` [s] (>= 0; 0: at
    once), then stays there; 0 stops the reference on the path and hovers there (module
    docstring).  Needs a `FlightMonitor`.
    """

    speed_fraction: float
    transition_s: float = 0.5

    def __post_init__(self) -> None:
        f = self.speed_fraction
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not (0.0 <= f < 1.0):
            raise ValueError(f"speed_fraction must be in [0, 1), got {f!r}")
        t = self.transition_s
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"transition_s must be a finite number of seconds >= 0, got {t!r}")

    def describe(self) -> dict[str, Any]:
        """JSON-ready settings (the record's ``metadata["safe_mode"]``)."""
        return {"speed_fraction": float(self.speed_fraction), "transition_s": float(self.transition_s)}

    def warp(self, elapsed_s: float) -> tuple[float, float, float]:
        """(tau - t_a, tau', tau'') at `elapsed_s` = t - t_a >= 0 after the alarm (module docstring)."""
        return time_warp(float(self.speed_fraction), float(self.transition_s), float(elapsed_s))


def alarm_arrays(monitor: FlightMonitor | None, safe_mode: SafeMode | None) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's `alarm_settings` and `alarm_flags` (`A_*`, `AF_*`) for these settings (all 0:
    no monitor)."""
    settings = np.zeros(N_ALARM_SETTINGS)
    flags = np.zeros(N_ALARM_FLAGS, dtype=np.int64)
    if monitor is None:
        if safe_mode is not None:
            raise ValueError("a safe mode needs a monitor (its alarm switches it on)")
        return settings, flags
    if not isinstance(monitor, FlightMonitor):
        raise ValueError(f"monitor must be a FlightMonitor or None, got {type(monitor).__name__}")
    if safe_mode is not None and not isinstance(safe_mode, SafeMode):
        raise ValueError(f"safe_mode must be a SafeMode or None, got {type(safe_mode).__name__}")
    period = max(int(monitor.window), _REFRESH_MIN)
    settings[A_THRESHOLD] = float(monitor.rule.threshold)
    settings[A_ROUNDOFF_FACTOR] = _EPS * (period + monitor.window) / _ROUNDOFF_TOLERANCE
    flags[AF_ON] = 1
    flags[AF_DETREND] = monitor.detrend_window
    flags[AF_WINDOW] = monitor.window
    flags[AF_PEARSON] = 1 if monitor.estimator == "pearson" else 0
    flags[AF_CONSECUTIVE] = monitor.rule.consecutive
    flags[AF_CHANNEL] = monitor.channel_code
    flags[AF_PERIOD] = period
    if safe_mode is not None:
        flags[AF_SAFE_MODE] = 1
        settings[A_SPEED_FRACTION] = safe_mode.speed_fraction
        settings[A_TRANSITION] = safe_mode.transition_s
    return settings, flags


# ---------------------------------------------------------------------------------------------
# Kernels: the streaming AC1 and the alarm


@njit
def new_monitor_state(alarm_flags):
    """The monitor's working arrays: `raw` (4, D) the last D samples, `values` (4, W) the last
    W detrended values (rings), `sums` (4, N_SUMS) the running sums, `counters` (N_COUNTERS)."""
    detrend = max(alarm_flags[AF_DETREND], 1)
    window = max(alarm_flags[AF_WINDOW], 1)
    counters = np.zeros(N_COUNTERS, dtype=np.int64)
    counters[C_ALARM] = -1
    return np.zeros((CHANNELS, detrend)), np.zeros((CHANNELS, window)), np.zeros((CHANNELS, N_SUMS)), counters


@njit
def _refresh(values, sums, channel, window, oldest):
    """The channel's running sums recomputed in two passes from its ring (oldest value at
    `oldest`), referenced to the window's mean."""
    total = 0.0
    for i in range(window):
        total += values[channel, i]
    reference = total / window
    total = 0.0
    squares = 0.0
    products = 0.0
    previous = values[channel, oldest] - reference
    for i in range(window):
        y = values[channel, (oldest + i) % window] - reference
        total += y
        squares += y * y
        if i > 0:
            products += previous * y
        previous = y
    sums[channel, M_REFERENCE] = reference
    sums[channel, M_TOTAL] = total
    sums[channel, M_SQUARES] = squares
    sums[channel, M_PRODUCTS] = products
    sums[channel, M_PEAK] = squares


@njit
def _exact_ac1(values, channel, window, oldest, pearson):
    """AC1 of the channel's window from its samples: shifted by the first, centred in two
    passes (as the batch's exact path); NaN for a window without variation."""
    start = values[channel, oldest]
    pairs = window - 1
    if pearson:
        sum_lagged = 0.0
        sum_current = 0.0
        low_l = math.inf
        high_l = -math.inf
        low_c = math.inf
        high_c = -math.inf
        for i in range(pairs):
            a = values[channel, (oldest + i) % window] - start
            b = values[channel, (oldest + i + 1) % window] - start
            sum_lagged += a
            sum_current += b
            low_l = min(low_l, a)
            high_l = max(high_l, a)
            low_c = min(low_c, b)
            high_c = max(high_c, b)
        if low_l == high_l or low_c == high_c:
            return math.nan
        mean_l = sum_lagged / pairs
        mean_c = sum_current / pairs
        cross = 0.0
        square_l = 0.0
        square_c = 0.0
        for i in range(pairs):
            a = values[channel, (oldest + i) % window] - start - mean_l
            b = values[channel, (oldest + i + 1) % window] - start - mean_c
            cross += a * b
            square_l += a * a
            square_c += b * b
        return cross / math.sqrt(square_l * square_c)
    total = 0.0
    low = math.inf
    high = -math.inf
    for i in range(window):
        v = values[channel, i] - start
        total += v
        low = min(low, v)
        high = max(high, v)
    if low == high:
        return math.nan
    mean = total / window
    cross = 0.0
    square = 0.0
    previous = values[channel, oldest] - start - mean
    for i in range(window):
        d = values[channel, (oldest + i) % window] - start - mean
        square += d * d
        if i > 0:
            cross += previous * d
        previous = d
    return cross / square


@njit
def monitor_push(samples, raw, values, sums, counters, alarm_settings, alarm_flags, ac1):
    """Push one sample of each channel (`samples` (4,)); `ac1` (4,) gets each channel's AC1 at
    it (NaN in the warm-up).  The streaming resilience indicator of the module docstring."""
    # One function: split into a per-channel push and a per-channel AC1 (two njit helpers, the same
    # operations), a push took 225-244 -> 306-566 ns (3 alternated runs of 200k pushes, D 6, W 48).
    detrend = alarm_flags[AF_DETREND]
    window = alarm_flags[AF_WINDOW]
    pearson = alarm_flags[AF_PEARSON] != 0
    n = counters[C_SAMPLES]
    raw_index = counters[C_RAW_INDEX]
    for c in range(CHANNELS):
        raw[c, raw_index] = samples[c]
    counters[C_SAMPLES] = n + 1
    counters[C_RAW_INDEX] = raw_index + 1 if raw_index + 1 < detrend else 0
    if n + 1 < detrend:  # the detrend's warm-up
        for c in range(CHANNELS):
            ac1[c] = math.nan
        return
    index = counters[C_VALUE_INDEX]  # the slot of the new value: the oldest one's once full
    count = counters[C_VALUES]
    following = index + 1 if index + 1 < window else 0
    previous = index - 1 if index > 0 else window - 1
    for c in range(CHANNELS):
        # the batch's direct detrend: (x_t - x_{t-1}) + sum_{lag >= 2} (x_t - x_{t-lag}), / D
        x = samples[c]
        if detrend == 1:
            value = 0.0
        else:
            total = x - raw[c, (raw_index - 1) % detrend]
            for lag in range(2, detrend):
                total += x
                total -= raw[c, (raw_index - lag) % detrend]
            value = total * (1.0 / detrend)
        if count == 0:
            sums[c, M_REFERENCE] = value
        reference = sums[c, M_REFERENCE]
        y = value - reference
        if count < window:
            if count > 0:
                sums[c, M_PRODUCTS] += (values[c, previous] - reference) * y
            sums[c, M_TOTAL] += y
            sums[c, M_SQUARES] += y * y
            sums[c, M_PEAK] = max(sums[c, M_PEAK], sums[c, M_SQUARES])
        else:
            oldest = values[c, index] - reference
            second = values[c, following] - reference
            sums[c, M_PRODUCTS] += (values[c, previous] - reference) * y - oldest * second
            sums[c, M_TOTAL] += y - oldest
            sums[c, M_SQUARES] += y * y - oldest * oldest
            sums[c, M_PEAK] = max(sums[c, M_PEAK], sums[c, M_SQUARES])
        values[c, index] = value
    counters[C_VALUE_INDEX] = following
    if count < window:
        counters[C_VALUES] = count + 1
        if count + 1 < window:
            for c in range(CHANNELS):
                ac1[c] = math.nan
            return
    oldest_slot = following  # the window's oldest value, now that the ring is full
    newest_slot = index
    counters[C_SINCE_REFRESH] += 1
    refresh = counters[C_SINCE_REFRESH] >= alarm_flags[AF_PERIOD]
    if refresh:
        counters[C_SINCE_REFRESH] = 0
    factor = alarm_settings[A_ROUNDOFF_FACTOR]
    pairs = window - 1
    for c in range(CHANNELS):
        if refresh:
            _refresh(values, sums, c, window, oldest_slot)
        reference = sums[c, M_REFERENCE]
        last = values[c, newest_slot] - reference
        first = values[c, oldest_slot] - reference
        total = sums[c, M_TOTAL]
        squares = sums[c, M_SQUARES]
        if pearson:
            lagged = total - last
            current = total - first
            centred_lagged = (squares - last * last) - lagged * lagged / pairs
            centred_current = (squares - first * first) - current * current / pairs
            bound = sums[c, M_PEAK] * factor
            if bound < centred_lagged and bound < centred_current:
                ac1[c] = (sums[c, M_PRODUCTS] - lagged * current / pairs) / math.sqrt(
                    centred_lagged * centred_current)
            else:
                ac1[c] = _exact_ac1(values, c, window, oldest_slot, True)
        else:
            mean = total / window
            spread = squares - total * mean
            if sums[c, M_PEAK] * factor < spread:
                ac1[c] = (sums[c, M_PRODUCTS] - mean * (2.0 * total - last - first) + pairs * mean * mean) / spread
            else:
                ac1[c] = _exact_ac1(values, c, window, oldest_slot, False)


@njit
def alarm_step(ac1, counters, alarm_settings, alarm_flags):
    """The alarm rule on this sample's AC1 (`ac1` (4,), after `monitor_push`): returns the
    watched value (one channel's, or the maximum or the mean of the finite ones, NaN if none) and whether
    the alarm is raised at this sample (the k-th consecutive finite value above the threshold;
    once: the alarm is latched, `counters[C_ALARM]` its sample index)."""
    channel = alarm_flags[AF_CHANNEL]
    if channel == CHANNEL_MAX:
        value = math.nan
        for c in range(CHANNELS):
            v = ac1[c]
            if v == v and not (v <= value):  # finite and larger, or the first finite (value NaN)
                value = v
    elif channel == CHANNEL_MEAN:
        total = 0.0
        count = 0
        for c in range(CHANNELS):
            if math.isfinite(ac1[c]):
                total += ac1[c]
                count += 1
        value = total / count if count > 0 else math.nan
    else:
        value = ac1[channel]
    if math.isfinite(value) and value > alarm_settings[A_THRESHOLD]:
        counters[C_RUN] += 1
    else:
        counters[C_RUN] = 0
    if counters[C_ALARM] < 0 and counters[C_RUN] >= alarm_flags[AF_CONSECUTIVE]:
        counters[C_ALARM] = counters[C_SAMPLES] - 1
        return value, True
    return value, False


# ---------------------------------------------------------------------------------------------
# Kernels: the safe mode's time warp


@njit
def time_warp(speed_fraction, transition, elapsed):
    """(tau - t_a, tau', tau'') at `elapsed` = t - t_a >= 0 (module docstring)."""
    slow = 1.0 - speed_fraction
    if transition > 0.0 and elapsed < transition:
        return elapsed - slow * elapsed * elapsed / (2.0 * transition), 1.0 - slow * elapsed / transition, \
            -slow / transition
    return transition - 0.5 * slow * transition + speed_fraction * (elapsed - transition), speed_fraction, 0.0


@njit
def _hermite(f0, d0, f1, d1, u, h):
    """Cubic Hermite interpolation at u in [0, 1] of a step h with values f and slopes d."""
    u2 = u * u
    u3 = u2 * u
    return ((2.0 * u3 - 3.0 * u2 + 1.0) * f0 + (u3 - 2.0 * u2 + u) * h * d0
            + (3.0 * u2 - 2.0 * u3) * f1 + (u3 - u2) * h * d1)


@njit
def warped_reference(references, dt, alarm_row, row, speed_fraction, transition, out):
    """The safe mode's reference at t = row dt (row >= alarm_row, t_a = alarm_row dt) into
    `out` (14,): the table `references` (rows at k dt: position, velocity, acceleration, jerk,
    yaw, yaw rate) read at tau(t) and chained with tau', tau'' (module docstring)."""
    sigma, rate, rate_dot = time_warp(speed_fraction, transition, (row - alarm_row) * dt)
    x = sigma / dt
    j = math.floor(x)
    u = x - j
    base = alarm_row + int(j)
    last = references.shape[0] - 1
    if base >= last:  # (tau <= t keeps it in the table; the last row itself is u = 0)
        base = last - 1
        u = 1.0
    r0 = references[base]
    r1 = references[base + 1]
    for i in range(3):
        p = _hermite(r0[i], r0[3 + i], r1[i], r1[3 + i], u, dt)
        v = _hermite(r0[3 + i], r0[6 + i], r1[3 + i], r1[6 + i], u, dt)
        a = _hermite(r0[6 + i], r0[9 + i], r1[6 + i], r1[9 + i], u, dt)
        jerk = r0[9 + i] + u * (r1[9 + i] - r0[9 + i])
        out[i] = p
        out[3 + i] = v * rate
        out[6 + i] = a * rate * rate + v * rate_dot
        out[9 + i] = jerk * rate * rate * rate + 3.0 * a * rate * rate_dot
    out[12] = _hermite(r0[12], r0[13], r1[12], r1[13], u, dt)
    out[13] = (r0[13] + u * (r1[13] - r0[13])) * rate
