"""Digital filters as a Betaflight-family flight controller designs them, with compiled kernels.

This module is the one place the project's filters are designed.  Designs are Python functions
returning coefficient arrays; responses are computed from those arrays; per-sample kernels
(`@numba.njit(cache=True)`, plain loops) run them on caller-owned state arrays, so a compiled
flight loop can hold hundreds of filters in one flat float64 array.

Coefficient convention
    A second-order section is a float64 array ``[b0, b1, b2, a1, a2]`` of

        H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2),

    (a0 normalised to 1, the layout of Betaflight's ``biquadFilter_t``).  A first-order filter is
    a section with ``b1 = b2 = a2 = 0``.  A cascade is a 2-D array of shape (n, 5), sections
    applied in row order.  `to_sos` converts to scipy's (n, 6) ``sos`` layout.

Designs and their sources (read, not copied: ``src/main/common/filter.c`` in
``tudelft/indiflight`` and ``betaflight/betaflight``; their PT1 and biquad formulas agree, and
the stored Betaflight version predates PT2/PT3, which are read from Indiflight's)
- `pt1_gain` / `pt1_lowpass`: Betaflight's PT1, ``state += k (input - state)`` with
  ``k = dT / (RC + dT)``, ``RC = 1 / (2 pi f_cut)``.  This is the backward-Euler discretisation
  of 1 / (1 + s RC) (tested against scipy's ``cont2discrete(..., method="backward_diff")``); its
  -3 dB point is therefore a little below f_cut (exact formula in `pt1_cutoff_3db_hz`).
- `pt_lowpass(order=2|3)`: Betaflight's PT2 / PT3, ``order`` identical PT1 stages in cascade,
  each with its cut-off raised by 1 / sqrt(2^(1/order) - 1) so the cascade of the *analogue*
  stages is -3 dB at f_cut.  (Indiflight's INDI synchronous low-pass does not use these: it is
  the biquad below; they are here for gyro low-pass types other than the profile's PT1.)
- `biquad_lowpass`: Betaflight's ``biquadFilterInitLPF`` / ``FILTER_LPF`` (the TI slaa447 /
  RBJ-cookbook section: ``alpha = sin(w0) / (2 Q)``, ``w0 = 2 pi f / fs``, Q = 1/sqrt(2) gives
  the 2nd-order Butterworth).  The cookbook section is the bilinear transform of
  1 / (s^2 / w^2 + s / (Q w) + 1) pre-warped at the cut-off, so with Q = 1/sqrt(2) it equals
  ``scipy.signal.butter(2, f, fs=fs)`` (tested).
- `biquad_notch`: Betaflight's ``FILTER_NOTCH`` (same cookbook, numerator 1 - 2 cos(w0) z^-1 +
  z^-2): the bilinear transform of (s^2 + w^2) / (s^2 + s w / Q + w^2) pre-warped at the
  centre.  It equals ``scipy.signal.iirnotch`` only when iirnotch is handed the Q whose
  digital bandwidth matches (`iirnotch_equivalent_q`); with the same Q number they differ
  (iirnotch defines Q through the digital -3 dB bandwidth, Betaflight through the analogue one).
- `crossfade`: Betaflight's ``biquadFilterApplyDF1Weighted``, output ``w y + (1 - w) x``, used
  by the RPM filter's fade and harmonic weights; as a transfer function it is the section with
  numerator ``w b + (1 - w) a``.
- `soft_mount_resonance`: not firmware; the IMU on a soft (rubber) mount as a base-excited
  mass-spring-damper: the rate the gyro feels is the frame's through the transmissibility
  T(s) = (2 zeta wn s + wn^2) / (s^2 + 2 zeta wn s + wn^2) (unit gain at DC, a peak of
  ~1 / (2 zeta) near wn, -40 -> -20 dB/decade roll-off above).  Discretised by the bilinear
  transform pre-warped at the natural frequency, so the digital response equals the analogue
  one exactly at wn (tested against ``scipy.signal.bilinear`` of the pre-warped prototype).

- `butterworth_bilinear`: the 2nd-order Butterworth low-pass by the bilinear transform with
  the cut-off pre-warped, k = tan(pi f / fs) (the textbook form, the same filter as
  `biquad_lowpass` at Q = 1/sqrt(2) and ``scipy.signal.butter(2, f, fs=fs)``, in other
  floating-point operations).  It is the paper chain's filter: the INDI controller's angular
  acceleration and specific force filters and the quadrotor plant's `GyroFilter`.
  `BiquadBank` runs one such section on a few channels of Python floats (the Python reference
  plant and controller); the compiled kernels carry the same operations in the same order.
  Both live in `mjcsd.maths.biquad` (no numba, which imports scipy: the controller imports
  them) and are re-exported here.

Betaflight computes sin/cos with polynomial approximations (``sin_approx``) in float32; here they
are exact float64, a relative difference of about 1e-6 in the coefficients.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mjcsd.maths.biquad import BiquadBank, butterworth_bilinear  # noqa: F401  (re-exported)

BUTTERWORTH_Q = 1.0 / math.sqrt(2.0)  # Q of a 2nd-order Butterworth section (filter.c BIQUAD_Q)

# Betaflight's biquadFilter_t holds b0, b1, b2, a1, a2 (a0 = 1); one section is five numbers.
SECTION_SIZE = 5


# ---------------------------------------------------------------------------------------------
# validation


def _positive_finite(name: str, value) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _below_nyquist(name: str, frequency_hz, sample_rate_hz) -> tuple[float, float]:
    sample_rate_hz = _positive_finite("sample_rate_hz", sample_rate_hz)
    frequency_hz = _positive_finite(name, frequency_hz)
    if frequency_hz >= 0.5 * sample_rate_hz:
        raise ValueError(f"{name} {frequency_hz!r} Hz must be below the Nyquist frequency "
                         f"{0.5 * sample_rate_hz!r} Hz of {sample_rate_hz!r} Hz sampling")
    return frequency_hz, sample_rate_hz


def as_sections(coefficients) -> np.ndarray:
    """`coefficients` as a float64 (n, 5) cascade; a single (5,) section becomes (1, 5)."""
    sections = np.asarray(coefficients, dtype=np.float64)
    if sections.ndim == 1:
        sections = sections[None, :]
    if sections.ndim != 2 or sections.shape[1] != SECTION_SIZE or sections.shape[0] < 1:
        raise ValueError(f"filter coefficients must have shape (5,) or (n, 5), got {sections.shape}")
    if not np.all(np.isfinite(sections)):
        raise ValueError("filter coefficients must be finite")
    return sections


# ---------------------------------------------------------------------------------------------
# coefficient kernels (compiled; the Python designs call them, so there is one formula)


@numba.njit(cache=True)
def pt1_gain_kernel(cutoff_hz, sample_period_s):
    """Betaflight's ``pt1FilterGain``: k = dT / (RC + dT), RC = 1 / (2 pi f_cut)."""
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return sample_period_s / (rc + sample_period_s)


@numba.njit(cache=True)
def biquad_lowpass_into(cutoff_hz, sample_rate_hz, q, out, offset):
    """Betaflight's FILTER_LPF section written into out[offset:offset + 5] (no validation)."""
    omega = 2.0 * math.pi * cutoff_hz / sample_rate_hz
    sn = math.sin(omega)
    cs = math.cos(omega)
    alpha = sn / (2.0 * q)
    a0 = 1.0 + alpha
    b1 = 1.0 - cs
    out[offset + 0] = 0.5 * b1 / a0
    out[offset + 1] = b1 / a0
    out[offset + 2] = 0.5 * b1 / a0
    out[offset + 3] = -2.0 * cs / a0
    out[offset + 4] = (1.0 - alpha) / a0


@numba.njit(cache=True)
def biquad_notch_into(centre_hz, sample_rate_hz, q, out, offset):
    """Betaflight's FILTER_NOTCH section written into out[offset:offset + 5] (no validation)."""
    omega = 2.0 * math.pi * centre_hz / sample_rate_hz
    sn = math.sin(omega)
    cs = math.cos(omega)
    alpha = sn / (2.0 * q)
    a0 = 1.0 + alpha
    out[offset + 0] = 1.0 / a0
    out[offset + 1] = -2.0 * cs / a0
    out[offset + 2] = 1.0 / a0
    out[offset + 3] = -2.0 * cs / a0
    out[offset + 4] = (1.0 - alpha) / a0


@numba.njit(cache=True)
def rpm_notch_centre_and_weight(frequency_hz, min_hz, max_hz, fade_hz):
    """Betaflight's rpmFilterUpdate for one notch: its centre, `frequency_hz` clamped to
    [min_hz, max_hz], and its weight, faded linearly from 1 to 0 over the `fade_hz` above min_hz."""
    centre = frequency_hz
    if centre < min_hz:
        centre = min_hz
    if centre > max_hz:
        centre = max_hz
    margin = centre - min_hz
    weight = 1.0
    if margin < fade_hz:
        weight = margin / fade_hz
    return centre, weight


# ---------------------------------------------------------------------------------------------
# designs


def pt1_gain(cutoff_hz: float, sample_rate_hz: float) -> float:
    """Betaflight's PT1 gain k for cut-off `cutoff_hz` [Hz] run at `sample_rate_hz` [Hz]."""
    cutoff_hz, sample_rate_hz = _below_nyquist("cutoff_hz", cutoff_hz, sample_rate_hz)
    return float(pt1_gain_kernel(cutoff_hz, 1.0 / sample_rate_hz))


def pt1_lowpass(cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    """Betaflight's PT1 low-pass as a section: y_n = y_{n-1} + k (x_n - y_{n-1})."""
    k = pt1_gain(cutoff_hz, sample_rate_hz)
    return np.array([k, 0.0, 0.0, k - 1.0, 0.0])


def pt1_cutoff_3db_hz(cutoff_hz: float, sample_rate_hz: float) -> float:
    """The true -3 dB frequency [Hz] of `pt1_lowpass` (a little below `cutoff_hz`).

    |H|^2 = k^2 / (1 - 2 (1 - k) cos w + (1 - k)^2) = 1/2 solved for w = 2 pi f / fs.
    """
    k = pt1_gain(cutoff_hz, sample_rate_hz)
    p = 1.0 - k
    cos_w = (1.0 + p * p - 2.0 * k * k) / (2.0 * p)
    return math.acos(cos_w) * sample_rate_hz / (2.0 * math.pi)


def pt_lowpass(cutoff_hz: float, sample_rate_hz: float, order: int) -> np.ndarray:
    """Betaflight's PT1 / PT2 / PT3 (`order` 1..3): `order` PT1 stages, cut-off corrected.

    Each stage's cut-off is f_cut / sqrt(2^(1/order) - 1) (filter.c ``orderCutoffCorrection``),
    so `order` analogue stages in cascade are -3 dB at `cutoff_hz`.  Returns shape (order, 5).
    """
    if order not in (1, 2, 3):
        raise ValueError(f"PT filter order must be 1, 2 or 3, got {order!r}")
    cutoff_hz, sample_rate_hz = _below_nyquist("cutoff_hz", cutoff_hz, sample_rate_hz)
    correction = 1.0 / math.sqrt(2.0 ** (1.0 / order) - 1.0)
    k = float(pt1_gain_kernel(cutoff_hz * correction, 1.0 / sample_rate_hz))
    return np.tile(np.array([k, 0.0, 0.0, k - 1.0, 0.0]), (order, 1))


def biquad_lowpass(cutoff_hz: float, sample_rate_hz: float, q: float = BUTTERWORTH_Q) -> np.ndarray:
    """Betaflight's biquad low-pass (``FILTER_LPF``); Q = 1/sqrt(2) is 2nd-order Butterworth."""
    cutoff_hz, sample_rate_hz = _below_nyquist("cutoff_hz", cutoff_hz, sample_rate_hz)
    q = _positive_finite("q", q)
    out = np.empty(SECTION_SIZE)
    biquad_lowpass_into(cutoff_hz, sample_rate_hz, q, out, 0)
    return out


def biquad_notch(centre_hz: float, sample_rate_hz: float, q: float) -> np.ndarray:
    """Betaflight's biquad notch (``FILTER_NOTCH``) at `centre_hz` [Hz] with quality factor `q`."""
    centre_hz, sample_rate_hz = _below_nyquist("centre_hz", centre_hz, sample_rate_hz)
    q = _positive_finite("q", q)
    out = np.empty(SECTION_SIZE)
    biquad_notch_into(centre_hz, sample_rate_hz, q, out, 0)
    return out


def iirnotch_equivalent_q(centre_hz: float, sample_rate_hz: float, q: float) -> float:
    """The Q to hand ``scipy.signal.iirnotch`` for the same filter as `biquad_notch(..., q)`.

    iirnotch uses beta = tan(w0 / (2 Q')) where Betaflight uses alpha = sin(w0) / (2 Q); equal
    coefficients need beta = alpha, i.e. Q' = w0 / (2 atan(sin(w0) / (2 Q))).
    """
    centre_hz, sample_rate_hz = _below_nyquist("centre_hz", centre_hz, sample_rate_hz)
    q = _positive_finite("q", q)
    w0 = 2.0 * math.pi * centre_hz / sample_rate_hz
    return w0 / (2.0 * math.atan(math.sin(w0) / (2.0 * q)))


def crossfade(coefficients, weight: float) -> np.ndarray:
    """The section equal to ``weight * H + (1 - weight) * 1`` (Betaflight's weighted DF1 apply)."""
    section = as_sections(coefficients)
    if section.shape[0] != 1:
        raise ValueError("crossfade takes one section of shape (5,)")
    weight = float(weight)
    if not (math.isfinite(weight) and 0.0 <= weight <= 1.0):
        raise ValueError(f"weight must be in [0, 1], got {weight!r}")
    b0, b1, b2, a1, a2 = section[0]
    return np.array([weight * b0 + (1.0 - weight),
                     weight * b1 + (1.0 - weight) * a1,
                     weight * b2 + (1.0 - weight) * a2, a1, a2])


def soft_mount_resonance(natural_hz: float, damping: float, sample_rate_hz: float) -> np.ndarray:
    """Base-excitation transmissibility of a soft-mounted IMU, bilinear with pre-warping at wn.

    T(s) = (2 zeta wn s + wn^2) / (s^2 + 2 zeta wn s + wn^2); with c = 1 / tan(pi fn / fs) the
    substitution s = wn c (1 - z^-1) / (1 + z^-1) gives numerator [1 + 2 zeta c, 2, 1 - 2 zeta c]
    and denominator [c^2 + 2 zeta c + 1, 2 - 2 c^2, c^2 - 2 zeta c + 1] (normalised by a0).
    Typical soft mounts: natural frequency 80-400 Hz, damping 0.05-0.2 (see
    `mjcsd.systems.indiflight.SoftMount`).
    """
    natural_hz, sample_rate_hz = _below_nyquist("natural_hz", natural_hz, sample_rate_hz)
    damping = _positive_finite("damping", damping)
    c = 1.0 / math.tan(math.pi * natural_hz / sample_rate_hz)
    a0 = c * c + 2.0 * damping * c + 1.0
    return np.array([(1.0 + 2.0 * damping * c) / a0, 2.0 / a0, (1.0 - 2.0 * damping * c) / a0,
                     (2.0 - 2.0 * c * c) / a0, (c * c - 2.0 * damping * c + 1.0) / a0])


def soft_mount_peak(damping: float) -> tuple[float, float]:
    """(frequency ratio f_peak / fn, peak gain) of the analogue transmissibility T(s).

    d|T|^2/dr = 0 gives r^2 = (sqrt(1 + 8 zeta^2) - 1) / (4 zeta^2).
    """
    damping = _positive_finite("damping", damping)
    z2 = damping * damping
    r2 = (math.sqrt(1.0 + 8.0 * z2) - 1.0) / (4.0 * z2)
    gain2 = (1.0 + 4.0 * z2 * r2) / ((1.0 - r2) ** 2 + 4.0 * z2 * r2)
    return math.sqrt(r2), math.sqrt(gain2)


# ---------------------------------------------------------------------------------------------
# responses


def frequency_response(coefficients, f_hz, fs_hz: float) -> np.ndarray:
    """Complex response of a section (5,) or cascade (n, 5) at `f_hz` [Hz] (array-like), run at `fs_hz`."""
    sections = as_sections(coefficients)
    fs_hz = _positive_finite("fs_hz", fs_hz)
    f = np.asarray(f_hz, dtype=np.float64)
    z1 = np.exp(-2j * np.pi * f / fs_hz)  # z^-1 on the unit circle
    response = np.ones(f.shape, dtype=np.complex128)
    for b0, b1, b2, a1, a2 in sections:
        response = response * (b0 + z1 * (b1 + z1 * b2)) / (1.0 + z1 * (a1 + z1 * a2))
    return response


def gain_db(coefficients, f_hz, fs_hz: float) -> np.ndarray:
    """20 log10 |H| at `f_hz` [Hz]."""
    return 20.0 * np.log10(np.abs(frequency_response(coefficients, f_hz, fs_hz)))


def phase_deg(coefficients, f_hz, fs_hz: float) -> np.ndarray:
    """Phase of H at `f_hz` [Hz] in degrees, in (-180, 180]."""
    return np.degrees(np.angle(frequency_response(coefficients, f_hz, fs_hz)))


def delay_response(delay_s: float, f_hz) -> np.ndarray:
    """exp(-j 2 pi f delay): a pure time delay of `delay_s` [s]."""
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise ValueError(f"delay_s must be >= 0, got {delay_s!r}")
    return np.exp(-2j * np.pi * np.asarray(f_hz, dtype=np.float64) * delay_s)


def moving_average_response(samples: int, f_hz, fs_hz: float) -> np.ndarray:
    """Response of the mean of the last `samples` inputs taken at `fs_hz` [Hz] (the gyro's
    downsampling average): (1/N) sum_k exp(-j 2 pi f k / fs), a delay of (N - 1) / (2 fs)."""
    if int(samples) != samples or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    fs_hz = _positive_finite("fs_hz", fs_hz)
    f = np.asarray(f_hz, dtype=np.float64)
    k = np.arange(int(samples))
    return np.exp(-2j * np.pi * np.multiply.outer(f, k) / fs_hz).mean(axis=-1)


def zero_order_hold_response(f_hz, fs_hz: float) -> np.ndarray:
    """A value held for one period 1/fs: sinc(f / fs) exp(-j pi f / fs) (half a period's delay)."""
    fs_hz = _positive_finite("fs_hz", fs_hz)
    f = np.asarray(f_hz, dtype=np.float64)
    return np.sinc(f / fs_hz) * np.exp(-1j * np.pi * f / fs_hz)


def to_sos(coefficients) -> np.ndarray:
    """scipy's (n, 6) ``sos`` layout [b0, b1, b2, 1, a1, a2] of a section or cascade."""
    sections = as_sections(coefficients)
    return np.column_stack([sections[:, :3], np.ones(sections.shape[0]), sections[:, 3:]])


# ---------------------------------------------------------------------------------------------
# per-sample kernels on caller-owned state (compiled)


@numba.njit(cache=True)
def pt1_apply(k, state, index, x):
    """Betaflight's pt1FilterApply: state[index] += k (x - state[index]); returns it."""
    y = state[index] + k * (x - state[index])
    state[index] = y
    return y


@numba.njit(cache=True)
def biquad_df2t_apply(coefficients, c_offset, state, s_offset, x):
    """One sample through the section coefficients[c_offset:+5], transposed direct form II.

    Betaflight's ``biquadFilterApply`` (static filters); state[s_offset:+2].
    """
    b0 = coefficients[c_offset]
    b1 = coefficients[c_offset + 1]
    b2 = coefficients[c_offset + 2]
    a1 = coefficients[c_offset + 3]
    a2 = coefficients[c_offset + 4]
    y = b0 * x + state[s_offset]
    state[s_offset] = b1 * x - a1 * y + state[s_offset + 1]
    state[s_offset + 1] = b2 * x - a2 * y
    return y


@numba.njit(cache=True)
def biquad_df1_apply(coefficients, c_offset, state, s_offset, x):
    """One sample through a section in direct form I (Betaflight's ``biquadFilterApplyDF1``,
    used where coefficients change while running); state[s_offset:+4] = x1, x2, y1, y2."""
    y = (coefficients[c_offset] * x + coefficients[c_offset + 1] * state[s_offset]
         + coefficients[c_offset + 2] * state[s_offset + 1]
         - coefficients[c_offset + 3] * state[s_offset + 2]
         - coefficients[c_offset + 4] * state[s_offset + 3])
    state[s_offset + 1] = state[s_offset]
    state[s_offset] = x
    state[s_offset + 3] = state[s_offset + 2]
    state[s_offset + 2] = y
    return y


@numba.njit(cache=True)
def biquad_df1_weighted_apply(coefficients, c_offset, weight, state, s_offset, x):
    """``biquadFilterApplyDF1Weighted``: weight * DF1 output + (1 - weight) * input."""
    y = biquad_df1_apply(coefficients, c_offset, state, s_offset, x)
    return weight * y + (1.0 - weight) * x


@numba.njit(cache=True)
def _cascade_df2t(sections, x, out):
    n_sections = sections.shape[0]
    flat = sections.ravel()
    state = np.zeros(2 * n_sections)
    for i in range(x.shape[0]):
        v = x[i]
        for s in range(n_sections):
            v = biquad_df2t_apply(flat, 5 * s, state, 2 * s, v)
        out[i] = v


@numba.njit(cache=True)
def _cascade_df1(sections, x, out):
    n_sections = sections.shape[0]
    flat = sections.ravel()
    state = np.zeros(4 * n_sections)
    for i in range(x.shape[0]):
        v = x[i]
        for s in range(n_sections):
            v = biquad_df1_apply(flat, 5 * s, state, 4 * s, v)
        out[i] = v


def apply(coefficients, x, form: str = "df2t") -> np.ndarray:
    """Filter the 1-D signal `x` through a section or cascade from rest (zero state).

    `form` "df2t" (Betaflight's static filters) or "df1" (its RPM notches); they differ only by
    round-off.  Returns a new float64 array.
    """
    sections = np.ascontiguousarray(as_sections(coefficients))
    signal = np.ascontiguousarray(np.asarray(x, dtype=np.float64))
    if signal.ndim != 1:
        raise ValueError(f"x must be 1-D, got shape {signal.shape}")
    out = np.empty_like(signal)
    if form == "df2t":
        _cascade_df2t(sections, signal, out)
    elif form == "df1":
        _cascade_df1(sections, signal, out)
    else:
        raise ValueError(f"form must be 'df2t' or 'df1', got {form!r}")
    return out
