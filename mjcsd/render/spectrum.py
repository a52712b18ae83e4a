"""The vibration itself, as a live spectrogram panel under a video's scene (Pillow, no GL).

AC1 shows vibration only through its effect on the indicator; this panel shows the signal's
power spectrum over time, 0 to the signal's Nyquist rate f_s / 2, and over it the damaged
rotor's once-per-revolution line (1P = omega / 2 pi, from the logged rotor speed) and its
harmonics.  Where a line lies above f_s / 2 the sampled signal shows it folded back
(`mjcsd.maths.sampling.aliased_frequency`), and it is drawn there, dashed: a 3-inch rotor's
1P (~180-330 Hz) sits above the Nyquist rate of a 250 Hz or 500 Hz loop, so only its alias can
be seen.  Each column is a Hann-windowed FFT of the `segment_s` seconds ending at its time
(causal, like the indicator; a window that would span a gap in the record is left blank), the
power summed over the signal's channels (e.g. gyro p, q, r), in dB over a fixed range below the
record's 99.5th percentile.  Like `IndicatorPanel`, `draw(t)` is a pure function of t.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from mjcsd.maths.sampling import aliased_frequency
from mjcsd.render.panels import (_AXIS, _BACKGROUND, _DIM, _FAULT, _NOW, _TEXT, TimeAxis, _font, _text, gaps_of,
                                 record_span)

__all__ = ["SpectrogramPanel", "harmonic_lines", "sample_rate"]

# Line colours of the harmonics 1P, 2P, 3P, ... (RGB): bright on the magma map's dark end.
_HARMONIC_COLOURS = [(80, 230, 255), (140, 255, 140), (255, 255, 255), (255, 160, 230)]


def sample_rate(time: np.ndarray) -> float:
    """The sample rate [Hz] of a record's time stamps: 1 / the median step (gaps do not move it)."""
    steps = np.diff(np.asarray(time, dtype=float))
    steps = steps[np.isfinite(steps) & (steps > 0)]
    if not steps.size:
        raise ValueError("a spectrum needs at least two increasing time stamps")
    return 1.0 / float(np.median(steps))


def harmonic_lines(rotor_speed_rad_s, rate_hz: float, harmonics: Sequence[int] = (1, 2, 3)):
    """For each harmonic h: (true frequency h omega / 2 pi [Hz], where a signal sampled at `rate_hz`
    shows it [Hz], whether that is a fold from above the Nyquist rate), arrays like `rotor_speed_rad_s`."""
    omega = np.asarray(rotor_speed_rad_s, dtype=float)
    lines = []
    for h in harmonics:
        frequency = h * omega / (2 * math.pi)
        lines.append((frequency, aliased_frequency(frequency, rate_hz), frequency > rate_hz / 2))
    return lines


def _magma():
    """256 RGB colours of matplotlib's magma map (dark: no power; bright: the most)."""
    from matplotlib import colormaps

    return (np.asarray(colormaps["magma"](np.linspace(0, 1, 256)))[:, :3] * 255).round().astype(np.uint8)


def _broken_line(draw, points, colour, *, dotted: bool) -> None:
    """A polyline drawn broken, so the spectrum's own line shows through: 4 px dashes every 8 px
    where the line is where it is, 1 px dots every 4 px where it is folded from above f_s / 2."""
    xy = np.asarray(points, dtype=float)
    length = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    on, period = (1.0, 4.0) if dotted else (4.0, 8.0)
    for start in np.arange(0.0, length[-1], period):
        stop = min(start + on, length[-1])
        a = (np.interp(start, length, xy[:, 0]), np.interp(start, length, xy[:, 1]))
        b = (np.interp(stop, length, xy[:, 0]), np.interp(stop, length, xy[:, 1]))
        draw.line([a, b], fill=colour, width=1)


def _check_arguments(record, width: int, height: int, signal: str, segment_s: float, dynamic_range_db: float,
                     harmonics: Sequence[int]) -> None:
    """Refuse a panel that cannot be drawn (the `SpectrogramPanel` arguments, before any work)."""
    if width < 64 or height < 40:
        raise ValueError(f"panel size {width}x{height} is too small (at least 64x40 px)")
    if signal not in record.log:
        raise ValueError(f"the record has no {signal!r} log to show the spectrum of "
                         f"(it has {', '.join(sorted(record.log))})")
    if not (math.isfinite(segment_s) and segment_s > 0):
        raise ValueError(f"segment_s must be a positive number of seconds, got {segment_s!r}")
    if not (math.isfinite(dynamic_range_db) and dynamic_range_db > 0):
        raise ValueError(f"dynamic_range_db must be positive, got {dynamic_range_db!r}")
    if any(not isinstance(h, (int, np.integer)) or h < 1 for h in harmonics):
        raise ValueError(f"harmonics must be whole numbers >= 1, got {list(harmonics)!r}")


class SpectrogramPanel:
    """Live spectrogram of `record.log[signal]` with `rotor`'s 1P lines (see the module docstring).

    `signal`: a log name of (steps,) or (steps, channels) samples on `record.time` (default the
    gyro, ``body_rates``); `rotor_speeds`: the log name of the rotor speeds [rad/s] whose column
    `rotor` (1-based; None: no lines) gives 1P; `harmonics` which multiples to draw;
    `segment_s` [s] the FFT window (rounded to a power of two of samples, at least 16);
    `dynamic_range_db` the colour scale's range below `top_db` (None: this record's 99.5th
    percentile; side by side, the views share one, so equal colours are equal power); `span` the
    shared time axis.
    """

    def __init__(self, record, width: int, height: int, *, signal: str = "body_rates",
                 rotor_speeds: str | None = "rotor_speeds", rotor: int | None = None,
                 harmonics: Sequence[int] = (1, 2, 3), segment_s: float = 0.25, dynamic_range_db: float = 50.0,
                 span: tuple[float, float] | None = None, label: str | None = None,
                 top_db: float | None = None) -> None:
        _check_arguments(record, width, height, signal, segment_s, dynamic_range_db, harmonics)
        self.record = record
        self.width, self.height = int(width), int(height)
        time = np.asarray(record.time, dtype=float)
        values = np.asarray(record.log[signal], dtype=float)
        values = values.reshape(len(values), -1)
        self.rate_hz = sample_rate(time)
        length = 2 ** max(4, int(round(math.log2(max(segment_s * self.rate_hz, 16)))))
        if length > len(time):
            length = 2 ** max(3, int(math.floor(math.log2(max(len(time), 8)))))
        hop = max(1, length // 4)
        self.segment = length
        self._lay_out(record, height, span)
        starts, scaled = self._columns(time, values, length, hop, dynamic_range_db, top_db)
        self._picture(scaled, length, hop)
        self._rotor_lines(record, time, starts, length, rotor, rotor_speeds, harmonics)
        self._hop_s = hop / self.rate_hz
        self._draw_background(record, signal, label, rotor, harmonics)

    def _lay_out(self, record, height: int, span: tuple[float, float] | None) -> None:
        """The fonts, the spectrogram's box and the time axis (over `span`, else the record's)."""
        self._font = _font(max(9, self.height // 11))
        self._small = _font(max(8, self.height // 13))
        line = self._font.getbbox("Ag")[3] + 2
        top, bottom = line + 2, self.height - (self._small.getbbox("0")[3] + 3)
        if bottom - top < 10:
            raise ValueError(f"panel height {height} px leaves no room for the spectrogram")
        left, right = 34, 8
        self._box = (left, top, self.width - right, bottom)
        x0, y0, x1, y1 = self._box
        self._span = span if span is not None else record_span(record)
        self._axis = TimeAxis(self._span, x0, x1)

    def _columns(self, time: np.ndarray, values: np.ndarray, length: int, hop: int, dynamic_range_db: float,
                 top_db: float | None) -> tuple[np.ndarray, np.ndarray]:
        """The STFT's columns: windows [i, i + length) with no gap inside, stamped at their last
        sample; returns their starts and their power scaled to [0, 1] of the colour range."""
        gap = np.diff(time) > 1.5 / self.rate_hz
        broken = np.concatenate([[0], np.cumsum(gap)])  # segment number of each sample
        starts = np.arange(0, max(len(time) - length + 1, 0), hop)
        starts = starts[broken[starts] == broken[starts + length - 1]] if starts.size else starts
        finite = np.all(np.isfinite(values), axis=1)
        starts = np.array([i for i in starts if finite[i:i + length].all()], dtype=int)
        window = np.hanning(length)
        if starts.size:
            chunks = values[starts[:, None] + np.arange(length)]  # (columns, length, channels)
            chunks = chunks - chunks.mean(axis=1, keepdims=True)
            power = (np.abs(np.fft.rfft(chunks * window[None, :, None], axis=1)) ** 2).sum(axis=2)
            decibels = 10 * np.log10(power + 1e-30)
            self.top_db = float(np.percentile(decibels, 99.5))
            top_db = self.top_db if top_db is None else float(top_db)
            scaled = np.clip((decibels - (top_db - dynamic_range_db)) / dynamic_range_db, 0, 1)
        else:
            self.top_db = -math.inf
            scaled = np.zeros((0, length // 2 + 1))
        self._column_time = time[starts + length - 1] if starts.size else np.empty(0)
        return starts, scaled

    def _picture(self, scaled: np.ndarray, length: int, hop: int) -> None:
        """The whole picture, one image column per pixel: the latest STFT column at or before the
        pixel's time (blank before the first, and where the last is older than a hop: a gap)."""
        x0, y0, x1, y1 = self._box
        nyquist = self.rate_hz / 2
        pixels = np.arange(int(math.ceil(x0)) + 1, int(math.floor(x1)))
        pixel_time = self._axis.start + (pixels - x0) / (x1 - x0) * (self._axis.end - self._axis.start)
        column = np.searchsorted(self._column_time, pixel_time + 1e-9, side="right") - 1
        valid = column >= 0
        valid[valid] &= pixel_time[valid] - self._column_time[column[valid]] <= 1.5 * hop / self.rate_hz
        rows = np.arange(int(math.ceil(y0)) + 1, int(math.floor(y1)))
        frequency = (y1 - rows) / (y1 - y0) * nyquist
        bins = np.clip(np.round(frequency / (self.rate_hz / length)).astype(int), 0, length // 2)
        lut = _magma()
        full = np.zeros((len(rows), len(pixels), 3), dtype=np.uint8)
        full[:] = _BACKGROUND
        if valid.any():
            full[:, valid] = lut[(scaled[column[valid]][:, bins].T * 255).round().astype(int)]
        self._rows, self._pixels = rows, pixels
        self._full = full
        # A pixel column appears once its STFT column has been computed (causal).
        self._available = np.full(len(pixels), np.inf)
        self._available[valid] = self._column_time[column[valid]]

    def _rotor_lines(self, record, time: np.ndarray, starts: np.ndarray, length: int, rotor: int | None,
                     rotor_speeds: str | None, harmonics: Sequence[int]) -> None:
        """The rotor's lines: its mean speed over each column's window, folded into [0, f_s / 2]."""
        x0, y0, x1, y1 = self._box
        nyquist = self.rate_hz / 2
        self._lines = []
        self.rotor = rotor
        if rotor is not None:
            if rotor_speeds is None or rotor_speeds not in record.log:
                raise ValueError(f"the record has no {rotor_speeds!r} log for the rotor's 1P lines")
            speeds = np.asarray(record.log[rotor_speeds], dtype=float).reshape(len(time), -1)
            if not 1 <= rotor <= speeds.shape[1]:
                raise ValueError(f"rotor must be in [1, {speeds.shape[1]}], got {rotor!r}")
            speed = speeds[:, rotor - 1]
            mean_speed = (np.array([speed[i:i + length].mean() for i in starts]) if starts.size else np.empty(0))
            for h, (true, shown, folded) in zip(harmonics, harmonic_lines(mean_speed, self.rate_hz, harmonics)):
                xs = self._axis.x(self._column_time)
                ys = y1 - shown / nyquist * (y1 - y0)
                self._lines.append((int(h), xs, ys, folded, true))

    def _draw_background(self, record, signal: str, label: str | None, rotor: int | None,
                         harmonics: Sequence[int]) -> None:
        """What every frame shares: the gaps, the box, the frequency and time ticks; the headings."""
        from PIL import Image, ImageDraw

        x0, y0, x1, y1 = self._box
        nyquist = self.rate_hz / 2
        image = Image.new("RGB", (self.width, self.height), _BACKGROUND)
        draw = ImageDraw.Draw(image)
        self._axis.draw_gaps(draw, gaps_of(record), y0, y1)
        draw.rectangle([x0, y0, x1, y1], outline=_AXIS)
        for value in (0.0, nyquist / 2, nyquist):
            y = y1 - value / nyquist * (y1 - y0)
            draw.line([(x0 - 3, y), (x0, y)], fill=_AXIS)
            text = f"{value:.0f}"
            draw.text((x0 - 4 - draw.textlength(text, font=self._small), y - self._small.getbbox("0")[3] / 2 - 1),
                      text, font=self._small, fill=_DIM)
        self._axis.draw_ticks(draw, y1, self.width, self._small)
        name = label or signal.replace("_", " ")
        heading = f"{name} spectrum, fs {self.rate_hz:.0f} Hz"
        if rotor is not None:
            heading += f"; rotor {rotor} " + " ".join(f"{h}P" for h in harmonics) + " (~ folded: dotted)"
        self._headings = (heading, f"{name}, fs {self.rate_hz:.0f} Hz" + ("; ~ folded" if rotor is not None else ""))
        self._background = image

    def _draw_lines(self, draw, t: float) -> None:
        n = int(np.searchsorted(self._column_time, t + 1e-9, side="right"))
        x0, y0, x1, y1 = self._box
        for h, xs, ys, folded, _ in self._lines:
            colour = _HARMONIC_COLOURS[(h - 1) % len(_HARMONIC_COLOURS)]
            points = []
            for k in range(n + 1):
                # A run breaks at a gap, at a fold (the line jumps) and at the end.
                brk = (k == n or (points and (folded[k] != folded[k - 1]
                                             or self._column_time[k] - self._column_time[k - 1] > 1.5 * self._hop_s)))
                if brk and len(points) > 1:
                    _broken_line(draw, points, colour, dotted=bool(folded[k - 1]))
                if brk:
                    points = []
                if k < n:
                    points.append((float(xs[k]), float(ys[k])))
            if n:
                label = f"{h}P" + ("~" if folded[n - 1] else "")
                draw.text((min(float(xs[n - 1]) + 3, x1 - 18), float(ys[n - 1]) - 6), label, font=self._small,
                          fill=colour)

    def draw(self, t: float) -> np.ndarray:
        """The panel at time `t` [s] as an (height, width, 3) uint8 array."""
        from PIL import Image, ImageDraw

        image = np.array(self._background)
        shown = self._available <= t + 1e-9
        if shown.any():
            upto = int(np.flatnonzero(shown)[-1]) + 1
            block = self._full[:, :upto]
            mask = shown[:upto]
            region = image[self._rows[0]:self._rows[-1] + 1, self._pixels[0]:self._pixels[0] + upto]
            region[:, mask] = block[:, mask]
        picture = Image.fromarray(image)
        draw = ImageDraw.Draw(picture)
        self._draw_lines(draw, t)
        x0, y0, x1, y1 = self._box
        xt = self._axis.clipped_x(t)
        draw.line([(xt, y0), (xt, y1)], fill=_NOW, width=1)
        x = _text(draw, self._font, self.width, 4.0, 1, f"t = {t:5.2f} s", _TEXT)
        if self._lines:
            n = int(np.searchsorted(self._column_time, t + 1e-9, side="right"))
            if n:
                x = _text(draw, self._font, self.width, x + 10, 1, f"1P {self._lines[0][4][n - 1]:.0f} Hz", _FAULT)
        for heading in self._headings:  # the long one where it fits, else the short one
            if x + 10 + draw.textlength(heading, font=self._font) <= self.width:
                draw.text((x + 10, 1), heading, font=self._font, fill=_DIM)
                break
        return np.asarray(picture, dtype=np.uint8)
