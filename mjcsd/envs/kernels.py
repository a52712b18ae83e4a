"""Compiled (numba) kernels of the environments' step: the streaming indicator and the quadrotor plant.

Both are ports of the Python code the environments otherwise run, operation for operation and in
the same order, so that an env with the compiled step gives the same observations, rewards and
``info`` to the bit (tests/test_envs_kernels.py runs both and compares them):

- `indicator_push` is `mjcsd.envs.indicator.StepIndicators.push`: the package's
  `mjcsd.indicators.AC1Monitor` (its `_ChannelMonitor`: running detrend sum, running window
  sums about a reference, re-referenced with `math.fsum` every ``max(D, W, 32)`` samples, the
  exact two-pass window where the sums cancel), the env's `_DetrendedVariance` (Python's
  left-to-right `sum`) and `mjcsd.indicators.AlarmMonitor` (channel an index or ``"max"``).
  `fsum` is CPython's `math.fsum` (Shewchuk's partials with its half-even correction), so the
  refreshes round as the Python monitor's do.  The compiled flight monitor
  (`mjcsd.flight.monitor.monitor_push`) is not used: it is a different streaming form (direct
  detrend, plain two-pass refreshes, another cancellation test) that agrees with
  `AC1Monitor` to ~1e-14, not to the bit.
- `plant_step` is `mjcsd.systems.quadrotor.QuadrotorPlant.step` without vibration and without
  physics-rate sensing stages (the env's plants unless a blade is cut): it calls the compiled
  flight loop's own plant kernels (`mjcsd.flight.kernel.start_plant_step`, MuJoCo's `mj_step`,
  `end_plant_step`, `_plant_ok`, `true_state_of`), which that loop's tests hold to the Python
  plant to the bit, and then the plant's measurement chain (the paper's white noise, the ESC
  telemetry of `mjcsd.maths.dshot.esc_reported_speeds`, the rotation rebuilt from the measured
  angles) as `QuadrotorPlant._measure` and its stages compute it.

The kernels are compiled without numba's reference counts (``_nrt=False``: they allocate
nothing, every working array is the caller's), which makes a call with a dozen arrays cost
about 1 us instead of 3 us.  Layouts of the packed state arrays are the ``I_*``/``F_*`` and
``P_*`` constants below; `mjcsd.envs.indicator` and `mjcsd.envs.compiled_plant` build them.
"""

from __future__ import annotations

import math

from mjcsd.maths._jit import NUMBA_AVAILABLE, numba


def _kernel(function):
    if not NUMBA_AVAILABLE:
        return function
    return numba.njit(cache=True, _nrt=False)(function)


# ---------------------------------------------------------------------------------------------
# CPython's math.fsum

FSUM_PARTIALS = 64  # more than the ~40 partials a sum of doubles can need


@_kernel
def fsum(terms, n, partials):
    """`math.fsum(terms[0:n])` (CPython's algorithm: exact partials, then the correctly rounded
    sum with the half-even fix-up); `partials` is scratch of FSUM_PARTIALS.  A non-finite term
    gives the special sum (inf or NaN) where Python would return it; an intermediate overflow,
    where Python raises, gives NaN."""
    count = 0
    special = 0.0
    inf_sum = 0.0
    for k in range(n):
        x = terms[k]
        xsave = x
        i = 0
        for j in range(count):
            y = partials[j]
            if abs(x) < abs(y):
                x, y = y, x
            hi = x + y
            yr = hi - x
            lo = y - yr
            if lo != 0.0:
                partials[i] = lo
                i += 1
            x = hi
        count = i
        if x != 0.0:
            if not math.isfinite(x):
                if math.isfinite(xsave):
                    return math.nan
                if math.isinf(xsave):
                    inf_sum += xsave
                special += xsave
                count = 0
            else:
                partials[count] = x
                count += 1
    if special != 0.0:
        return special
    hi = 0.0
    lo = 0.0
    if count > 0:
        count -= 1
        hi = partials[count]
        while count > 0:
            x = hi
            count -= 1
            y = partials[count]
            hi = x + y
            yr = hi - x
            lo = y - yr
            if lo != 0.0:
                break
        if count > 0 and ((lo < 0.0 and partials[count - 1] < 0.0) or (lo > 0.0 and partials[count - 1] > 0.0)):
            y = lo * 2.0
            x = hi + y
            yr = x - hi
            if y == yr:
                hi = x
    return hi


# ---------------------------------------------------------------------------------------------
# The indicator: layout of the int state `iv` and the float state `fv`

I_CHANNELS = 0
I_DETREND = 1
I_WINDOW = 2
I_PEARSON = 3
I_PERIOD = 4  # the AC1 monitor's refresh period, max(D, W, 32)
I_VARIANCE_PERIOD = 5  # the variance's, max(4 W, 64)
I_ALARM_ON = 6
I_ALARM_CHANNEL = 7  # -1: "max", else the channel index
I_CONSECUTIVE = 8
I_SAMPLES = 9  # rows pushed (StepIndicators.samples)
I_ROWS = 10  # the alarm monitor's rows
I_RUN = 11
I_ACTIVE = 12
I_ONSETS = 13
I_ALARM_INDEX = 14  # -1: none
I_VRAW_COUNT = 15
I_VCOUNT = 16
I_VSINCE = 17
I_HEADER = 20
# per channel, at I_HEADER + 5 c
C_SINCE_REFRESH = 0
C_RAW_INDEX = 1
C_RAW_COUNT = 2
C_VALUE_INDEX = 3
C_VALUE_COUNT = 4
C_INTS = 5

F_ROUNDOFF = 0
F_THRESHOLD = 1
F_HEADER = 8
# per channel, at F_HEADER + 7 c
CF_RAW_REFERENCE = 0
CF_RAW_SUM = 1
CF_REFERENCE = 2
CF_TOTAL = 3
CF_SQUARES = 4
CF_PEAK = 5
CF_PRODUCTS = 6
C_FLOATS = 7


@_kernel
def _layout(channels, detrend, window):
    """The float state's offsets for a monitor of these sizes: raw, values, vraw, vvalues,
    vreference, vsum, vsquares, ac1, variance, terms, partials."""
    raw = F_HEADER + C_FLOATS * channels
    values = raw + channels * detrend
    vraw = values + channels * window
    vvalues = vraw + detrend * channels
    vreference = vvalues + window * channels
    vsum = vreference + channels
    vsquares = vsum + channels
    ac1 = vsquares + channels
    variance = ac1 + channels
    terms = variance + channels
    partials = terms + max(detrend, window) + 1
    return raw, values, vraw, vvalues, vreference, vsum, vsquares, ac1, variance, terms, partials


_LAYOUT_NAMES = ("raw", "values", "vraw", "vvalues", "vreference", "vsum", "vsquares", "ac1", "variance", "terms",
                 "partials")


def indicator_layout(channels: int, detrend: int, window: int) -> dict[str, int]:
    """Offsets into the float state of a monitor of these sizes (`_layout`), and the two arrays' lengths."""
    offsets = dict(zip(_LAYOUT_NAMES, getattr(_layout, "py_func", _layout)(channels, detrend, window)))
    offsets.update(floats=offsets["partials"] + FSUM_PARTIALS, ints=I_HEADER + C_INTS * channels)
    return offsets


@_kernel
def _offsets(iv):
    return _layout(iv[I_CHANNELS], iv[I_DETREND], iv[I_WINDOW])


@_kernel
def _ac1_refresh(c, iv, fv, raw, values, terms, partials):
    """`_ChannelMonitor.refresh` of channel c."""
    detrend = iv[I_DETREND]
    window = iv[I_WINDOW]
    ci = I_HEADER + C_INTS * c
    cf = F_HEADER + C_FLOATS * c
    iv[ci + C_SINCE_REFRESH] = 0
    if iv[ci + C_RAW_COUNT] == detrend:
        index = iv[ci + C_RAW_INDEX]
        latest = fv[raw + c * detrend + (index - 1 if index > 0 else detrend - 1)]
        for k in range(detrend):
            fv[terms + k] = fv[raw + c * detrend + k] - latest
        fv[cf + CF_RAW_SUM] = fsum(fv[terms:], detrend, fv[partials:])
        fv[cf + CF_RAW_REFERENCE] = latest
    if iv[ci + C_VALUE_COUNT] == window:
        base = values + c * window
        reference = fv[cf + CF_REFERENCE]
        for k in range(window):
            fv[base + k] = fv[base + k] + reference
        reference = fsum(fv[base:], window, fv[partials:]) / window
        for k in range(window):
            fv[base + k] = fv[base + k] - reference
        fv[cf + CF_REFERENCE] = reference
        fv[cf + CF_TOTAL] = fsum(fv[base:], window, fv[partials:])
        for k in range(window):
            v = fv[base + k]
            fv[terms + k] = v * v
        squares = fsum(fv[terms:], window, fv[partials:])
        fv[cf + CF_SQUARES] = squares
        fv[cf + CF_PEAK] = squares
        oldest = iv[ci + C_VALUE_INDEX]
        for k in range(window - 1):
            fv[terms + k] = fv[base + (oldest + k) % window] * fv[base + (oldest + k + 1) % window]
        fv[cf + CF_PRODUCTS] = fsum(fv[terms:], window - 1, fv[partials:])


@_kernel
def _ac1_exact(c, iv, fv, values, terms, partials):
    """`_ChannelMonitor.exact` of channel c (the window in ring order, shifted, centred)."""
    window = iv[I_WINDOW]
    ci = I_HEADER + C_INTS * c
    base = values + c * window
    index = iv[ci + C_VALUE_INDEX]
    start = fv[base + index]
    shifted = terms  # the shifted window, oldest first (the sums below recompute it from the ring)
    for k in range(window):
        fv[shifted + k] = fv[base + (index + k) % window] - start
    if iv[I_PEARSON] != 0:
        pairs = window - 1
        low_l = fv[shifted]
        high_l = low_l
        for k in range(1, pairs):
            v = fv[shifted + k]
            low_l = min(low_l, v)
            high_l = max(high_l, v)
        low_c = fv[shifted + 1]
        high_c = low_c
        for k in range(2, window):
            v = fv[shifted + k]
            low_c = min(low_c, v)
            high_c = max(high_c, v)
        if low_l == high_l or low_c == high_c:
            return math.nan
        mean_l = fsum(fv[shifted:], pairs, fv[partials:]) / pairs
        mean_c = fsum(fv[shifted + 1:], pairs, fv[partials:]) / pairs
        return _pearson_sums(fv, base, index, window, start, mean_l, mean_c, terms, partials)
    low = fv[shifted]
    high = low
    for k in range(1, window):
        v = fv[shifted + k]
        low = min(low, v)
        high = max(high, v)
    if low == high:
        return math.nan
    mean = fsum(fv[shifted:], window, fv[partials:]) / window
    return _acf_products(fv, base, index, window, start, mean, terms, partials)


@_kernel
def _pearson_sums(fv, base, index, window, start, mean_l, mean_c, terms, partials):
    """fsum(a b) / sqrt(fsum(a a) fsum(b b)) with a_k = (x_k - start) - mean_l, b_k = (x_{k+1} -
    start) - mean_c over the ring's pairs, oldest first."""
    pairs = window - 1
    for k in range(pairs):
        a = (fv[base + (index + k) % window] - start) - mean_l
        b = (fv[base + (index + k + 1) % window] - start) - mean_c
        fv[terms + k] = a * b
    cross = fsum(fv[terms:], pairs, fv[partials:])
    for k in range(pairs):
        a = (fv[base + (index + k) % window] - start) - mean_l
        fv[terms + k] = a * a
    square_l = fsum(fv[terms:], pairs, fv[partials:])
    for k in range(pairs):
        b = (fv[base + (index + k + 1) % window] - start) - mean_c
        fv[terms + k] = b * b
    square_c = fsum(fv[terms:], pairs, fv[partials:])
    return cross / math.sqrt(square_l * square_c)


@_kernel
def _acf_products(fv, base, index, window, start, mean, terms, partials):
    """fsum(d_k d_{k+1}) / fsum(d_k d_k), d_k = (x_k - start) - mean, over the ring, oldest first."""
    for k in range(window - 1):
        a = (fv[base + (index + k) % window] - start) - mean
        b = (fv[base + (index + k + 1) % window] - start) - mean
        fv[terms + k] = a * b
    cross = fsum(fv[terms:], window - 1, fv[partials:])
    for k in range(window):
        d = (fv[base + (index + k) % window] - start) - mean
        fv[terms + k] = d * d
    return cross / fsum(fv[terms:], window, fv[partials:])


@_kernel
def _ac1_push(c, sample, iv, fv, raw, values, terms, partials):
    """`_ChannelMonitor.push` of channel c (a finite sample); returns its AC1 (NaN in warm-up)."""
    detrend = iv[I_DETREND]
    window = iv[I_WINDOW]
    ci = I_HEADER + C_INTS * c
    cf = F_HEADER + C_FLOATS * c
    if detrend == 1:
        value = 0.0
    else:
        ring = raw + c * detrend
        index = iv[ci + C_RAW_INDEX]
        if iv[ci + C_RAW_COUNT] < detrend:
            if iv[ci + C_RAW_COUNT] == 0:
                fv[cf + CF_RAW_REFERENCE] = sample
            fv[cf + CF_RAW_SUM] = fv[cf + CF_RAW_SUM] + (sample - fv[cf + CF_RAW_REFERENCE])
            iv[ci + C_RAW_COUNT] += 1
        else:
            fv[cf + CF_RAW_SUM] = fv[cf + CF_RAW_SUM] + (sample - fv[ring + index])
        fv[ring + index] = sample
        iv[ci + C_RAW_INDEX] = index + 1 if index + 1 < detrend else 0
        if iv[ci + C_RAW_COUNT] < detrend:
            return math.nan
        value = (sample - fv[cf + CF_RAW_REFERENCE]) - fv[cf + CF_RAW_SUM] / detrend

    base = values + c * window
    index = iv[ci + C_VALUE_INDEX]
    previous = index - 1 if index > 0 else window - 1
    if iv[ci + C_VALUE_COUNT] == 0:
        fv[cf + CF_REFERENCE] = value
    y = value - fv[cf + CF_REFERENCE]
    if iv[ci + C_VALUE_COUNT] < window:
        if iv[ci + C_VALUE_COUNT] != 0:
            fv[cf + CF_PRODUCTS] = fv[cf + CF_PRODUCTS] + fv[base + previous] * y
        fv[cf + CF_TOTAL] = fv[cf + CF_TOTAL] + y
        fv[cf + CF_SQUARES] = fv[cf + CF_SQUARES] + y * y
        fv[base + index] = y
        iv[ci + C_VALUE_COUNT] += 1
        index = index + 1 if index + 1 < window else 0
        iv[ci + C_VALUE_INDEX] = index
        if iv[ci + C_VALUE_COUNT] < window:
            return math.nan
    else:
        oldest = fv[base + index]
        following = index + 1 if index + 1 < window else 0
        fv[cf + CF_PRODUCTS] = fv[cf + CF_PRODUCTS] + (fv[base + previous] * y - oldest * fv[base + following])
        fv[cf + CF_TOTAL] = fv[cf + CF_TOTAL] + (y - oldest)
        fv[cf + CF_SQUARES] = fv[cf + CF_SQUARES] + (y * y - oldest * oldest)
        fv[base + index] = y
        index = following
        iv[ci + C_VALUE_INDEX] = index
    if fv[cf + CF_SQUARES] > fv[cf + CF_PEAK]:
        fv[cf + CF_PEAK] = fv[cf + CF_SQUARES]
    iv[ci + C_SINCE_REFRESH] += 1
    if iv[ci + C_SINCE_REFRESH] >= iv[I_PERIOD]:
        _ac1_refresh(c, iv, fv, raw, values, terms, partials)
        y = fv[base + (index - 1 if index > 0 else window - 1)]
    first = fv[base + index]
    total = fv[cf + CF_TOTAL]
    squares = fv[cf + CF_SQUARES]
    peak = fv[cf + CF_PEAK]
    pairs = window - 1
    factor = fv[F_ROUNDOFF]
    if iv[I_PEARSON] != 0:
        lagged = total - y
        current = total - first
        squares_lagged = squares - y * y
        squares_current = squares - first * first
        centred_lagged = squares_lagged - lagged * lagged / pairs
        centred_current = squares_current - current * current / pairs
        bound = peak * factor
        if not (bound < centred_lagged and bound < centred_current):
            return _ac1_exact(c, iv, fv, values, terms, partials)
        return (fv[cf + CF_PRODUCTS] - lagged * current / pairs) / math.sqrt(centred_lagged * centred_current)
    mean = total / window
    spread = squares - total * mean
    if not peak * factor < spread:
        return _ac1_exact(c, iv, fv, values, terms, partials)
    return (fv[cf + CF_PRODUCTS] - mean * (2.0 * total - y - first) + pairs * mean * mean) / spread


@_kernel
def _variance_push(row, iv, fv, vraw, vvalues, vreference, vsum, vsquares, out):
    """`mjcsd.envs.indicator._DetrendedVariance.push` (plain left-to-right sums, as Python's `sum`)
    of one finite row; the variance per channel into `out` (NaN in warm-up)."""
    channels = iv[I_CHANNELS]
    d = iv[I_DETREND]
    window = iv[I_WINDOW]
    slot = iv[I_VRAW_COUNT] % d
    for j in range(channels):
        fv[vraw + slot * channels + j] = row[j]
    iv[I_VRAW_COUNT] += 1
    if iv[I_VRAW_COUNT] < d:
        for j in range(channels):
            out[j] = math.nan
        return
    slot = iv[I_VCOUNT] % window
    at = vvalues + slot * channels
    for j in range(channels):
        if d > 1:
            total = 0.0
            for k in range(d):
                total += fv[vraw + k * channels + j]
            detrended = row[j] - total / d
        else:
            detrended = row[j]
        old = fv[at + j]
        fv[at + j] = detrended
        out[j] = old  # (the old value, kept until the running update below)
    iv[I_VCOUNT] += 1
    iv[I_VSINCE] += 1
    count = iv[I_VCOUNT]
    if count <= window or iv[I_VSINCE] >= iv[I_VARIANCE_PERIOD]:
        filled = min(count, window)
        for j in range(channels):
            total = 0.0
            for k in range(filled):
                total += fv[vvalues + k * channels + j]
            reference = total / filled
            total = 0.0
            squares = 0.0
            for k in range(filled):
                total += fv[vvalues + k * channels + j] - reference
            for k in range(filled):
                v = fv[vvalues + k * channels + j] - reference
                squares += v * v
            fv[vreference + j] = reference
            fv[vsum + j] = total
            fv[vsquares + j] = squares
        iv[I_VSINCE] = 0
    else:
        for j in range(channels):
            reference = fv[vreference + j]
            new_value = fv[at + j] - reference
            old_value = out[j] - reference
            fv[vsum + j] = fv[vsum + j] + (new_value - old_value)
            fv[vsquares + j] = fv[vsquares + j] + (new_value * new_value - old_value * old_value)
    if count < window:
        for j in range(channels):
            out[j] = math.nan
        return
    n = window
    for j in range(channels):
        total = fv[vsum + j]
        squares = fv[vsquares + j]
        variance = (squares - total * total / n) / (n - 1)
        if squares == 0.0:
            variance = 0.0
        elif not variance > 1e-6 * squares:
            mean_total = 0.0
            for k in range(window):
                mean_total += fv[vvalues + k * channels + j]
            mean = mean_total / window
            spread = 0.0
            for k in range(window):
                v = fv[vvalues + k * channels + j] - mean
                spread += v * v
            variance = spread / (window - 1)
        out[j] = variance


@_kernel
def indicator_push(row, iv, fv, shown, valid):
    """`StepIndicators.push` of one monitored row (`row`, the channels' values): nothing for a row
    with a non-finite value; else the AC1 and variance rows (in `fv`, NaN where undefined; in
    `shown` (2, channels) with 0.0 there, and `valid` (2, channels) whether they are defined, as
    ``info`` gives them) and the alarm.  Returns 1 when the alarm is first raised at this row,
    else 0."""
    channels = iv[I_CHANNELS]
    total = 0.0
    for j in range(channels):
        total += row[j]
    if not math.isfinite(total):
        return 0
    raw, values, vraw, vvalues, vreference, vsum, vsquares, ac1, variance, terms, partials = _offsets(iv)
    for j in range(channels):
        fv[ac1 + j] = _ac1_push(j, row[j], iv, fv, raw, values, terms, partials)
    _variance_push(row, iv, fv, vraw, vvalues, vreference, vsum, vsquares, fv[variance:variance + channels])
    for j in range(channels):
        for k in range(2):
            v = fv[(ac1 if k == 0 else variance) + j]
            ok = math.isfinite(v)
            valid[k, j] = ok
            shown[k, j] = v if ok else 0.0
    iv[I_SAMPLES] += 1
    if iv[I_ALARM_ON] == 0:
        return 0
    # AlarmMonitor.push on the AC1 row
    channel = iv[I_ALARM_CHANNEL]
    if channels == 1 or channel >= 0:
        selected = fv[ac1 + (0 if channels == 1 else channel)]
        if not math.isfinite(selected):
            selected = math.nan
    else:
        selected = math.nan
        for j in range(channels):
            v = fv[ac1 + j]
            if math.isfinite(v) and (selected != selected or v > selected):
                selected = v
    if selected > fv[F_THRESHOLD] and math.isfinite(selected):
        iv[I_RUN] += 1
    else:
        iv[I_RUN] = 0
    active = iv[I_RUN] >= iv[I_CONSECUTIVE]
    raised = 0
    if active and iv[I_ACTIVE] == 0:
        iv[I_ONSETS] += 1
        if iv[I_ALARM_INDEX] < 0:
            iv[I_ALARM_INDEX] = iv[I_ROWS]
            raised = 1
    iv[I_ACTIVE] = 1 if active else 0
    iv[I_ROWS] += 1
    return raised


@_kernel
def clip_unit(values):
    """An env's action check and clipping in one call: False (nothing changed) if `values` holds
    NaN or inf, else `values` clipped to [-1, 1] in place (np.minimum(np.maximum(v, -1), 1))."""
    for i in range(values.shape[0]):
        if not math.isfinite(values[i]):
            return False
    for i in range(values.shape[0]):
        v = values[i]
        values[i] = -1.0 if v < -1.0 else (1.0 if v > 1.0 else v)
    return True
