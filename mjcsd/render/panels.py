"""The panels under a video's scene, drawn with Pillow and no GL: the time axis every panel
shares, and the live AC1 panel (`IndicatorPanel`).  A panel is built once per video (axes,
labels and the pixel coordinates of every sample precomputed) and `draw(t)` returns it at time
t as an (height, width, 3) uint8 image, a pure function of t (no state shows through, whatever
order the frames are drawn in, so frames can be drawn in any number of processes).  Times are
the record's own seconds: a simulated flight starts at 0, a replayed log at its first sample
(`record_span`); gaps a record marks (``metadata["gaps_s"]``) are shaded and never bridged.
"""

from __future__ import annotations

import math
from typing import Iterator, Sequence

import numpy as np

__all__ = ["AC1_RANGE", "AC1_LAYOUTS", "DEFAULT_FPS", "IndicatorPanel", "frame_times", "indicator_times",
           "panel_frame", "record_span", "step_at"]

DEFAULT_FPS = 30.0  # video frames per second of video; real time when speed = 1
AC1_RANGE = (-0.5, 1.0)  # fixed y range of the panel's AC1 axis
# "lanes": one strip per channel (four rotors' traces sit near 0.9 together and hide each
# other when overlaid); "overlay": all traces on one axis, the emphasised channel drawn bold.
AC1_LAYOUTS = ("lanes", "overlay")

# Channel colours (RGB), the matplotlib "tab10" sequence so videos match the figures.
_COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]
_BACKGROUND = (18, 20, 26)
_AXIS = (90, 94, 104)
_GRID = (45, 48, 56)
_GAP = (52, 40, 58)  # shading of a gap in the record (no samples)
_TEXT = (225, 228, 235)
_DIM = (140, 144, 152)
_FAULT = (245, 190, 90)
_FAILURE = (235, 64, 52)
_SUCCESS = (80, 200, 120)
ALARM_COLOUR = (250, 176, 40)  # the early-warning monitor's alarm: marker, banner and threshold line
_NOW = (200, 200, 200)  # the cursor at the frame's time


# --------------------------------------------------------------------------------------------
# Frame timing and replay


def record_span(record) -> tuple[float, float]:
    """(start, end) [s] of the record's time axis: 0 (or ``metadata["start_time_s"]``, a log's
    first second) to the asked duration or the last step, whichever is later."""
    metadata = getattr(record, "metadata", None) or {}
    start = float(metadata.get("start_time_s", 0.0))
    end = max(float(record.duration_s), float(record.time[-1]) if len(record.time) else start)
    return start, max(end, start + 1e-9)


def frame_times(record, fps: float = DEFAULT_FPS, *, speed: float = 1.0,
                span: tuple[float, float] | None = None) -> np.ndarray:
    """Times [s] of the video frames: start + k * speed / fps for k = 0, 1, ... up to the record's
    last step (or over `span`, e.g. the shared axis of several records).

    At ``speed = 1`` the video plays in real time: `fps` frames per second of the record.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps!r}")
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be positive, got {speed!r}")
    if span is None:
        start = record_span(record)[0]
        end = float(record.time[-1]) if len(record.time) else start
    else:
        start, end = (float(v) for v in span)
    count = int(math.floor(max(end - start, 0.0) * fps / speed + 1e-9)) + 1
    return start + np.arange(count) * (speed / fps)


def step_at(record, t: float | np.ndarray) -> np.ndarray:
    """Index of the record's latest step at or before time `t` (the first step before it starts).

    Causal, like the indicator: the frame at t shows nothing the monitor had not seen by t.
    """
    index = np.searchsorted(record.time, np.asarray(t) + 1e-9, side="right") - 1
    return np.clip(index, 0, len(record.time) - 1)


def indicator_times(record) -> np.ndarray:
    """Times [s] of the record's AC1 samples: its steps', or, where the indicator runs on its own
    grid (the real-craft chain monitors at ``metadata["monitored_rate_hz"]`` a log written
    faster), the first step plus k / that rate."""
    ac1 = np.asarray(record.ac1)
    time = np.asarray(record.time, dtype=float)
    if len(ac1) == len(time):
        return time
    rate = (getattr(record, "metadata", None) or {}).get("monitored_rate_hz")
    if not rate or not len(time):
        raise ValueError(f"the record has {len(ac1)} AC1 samples for {len(time)} steps and no "
                         "metadata['monitored_rate_hz'] saying when they were taken")
    return time[0] + np.arange(len(ac1)) / float(rate)


def gaps_of(record) -> list[tuple[float, float]]:
    """The record's gaps [s] (``metadata["gaps_s"]``: (from, to) pairs with no samples)."""
    gaps = (getattr(record, "metadata", None) or {}).get("gaps_s") or ()
    return [(float(a), float(b)) for a, b in gaps]


# --------------------------------------------------------------------------------------------
# Drawing helpers shared by the panels


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _finite_runs(mask: np.ndarray) -> Iterator[tuple[int, int]]:
    if mask.size == 0:
        return
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    yield from zip(edges[::2].tolist(), edges[1::2].tolist())


def _nice_ticks(end: float, start: float = 0.0) -> list[float]:
    """Round tick values in [start, end], at most about 8 of them."""
    length = end - start
    step = 10 ** math.floor(math.log10(length / 2)) if length > 0 else 1.0
    for factor in (1, 2, 5, 10):
        if length / (step * factor) <= 8:
            step *= factor
            break
    first = math.ceil(start / step - 1e-9)
    return [k * step for k in range(first, int(math.floor(end / step + 1e-9)) + 1)]


class TimeAxis:
    """The x axis a panel shares with every other panel of the video: `span` [s] onto the pixel
    columns [x0, x1]."""

    def __init__(self, span: tuple[float, float], x0: float, x1: float) -> None:
        self.start, self.end = (float(v) for v in span)
        if not (math.isfinite(self.start) and math.isfinite(self.end) and self.end > self.start):
            raise ValueError(f"time span must be an increasing pair of seconds, got {span!r}")
        self.x0, self.x1 = float(x0), float(x1)

    def x(self, t):
        return self.x0 + (np.asarray(t, dtype=float) - self.start) / (self.end - self.start) * (self.x1 - self.x0)

    def clipped_x(self, t: float) -> float:
        return float(self.x(min(max(t, self.start), self.end)))

    def draw_ticks(self, draw, y: float, width: int, font) -> None:
        ticks = _nice_ticks(self.end, self.start)
        for tick in ticks:
            x = float(self.x(tick))
            draw.line([(x, y), (x, y + 3)], fill=_AXIS)
            label = f"{tick:g} s" if tick == ticks[-1] else f"{tick:g}"
            w = draw.textlength(label, font=font)
            draw.text((min(max(x - w / 2, self.x0), width - w - 1), y + 3), label, font=font, fill=_DIM)

    def draw_gaps(self, draw, gaps: Sequence[tuple[float, float]], y0: float, y1: float) -> None:
        for a, b in gaps:
            xa, xb = self.clipped_x(a), self.clipped_x(b)
            if xb > xa:
                draw.rectangle([xa, y0 + 1, xb, y1 - 1], fill=_GAP)


def _text(draw, font, width: int, x: float, y: float, text: str, colour) -> float:
    """Draw `text` at (x, y) unless it would run off the panel; return where the next text starts."""
    end = x + draw.textlength(text, font=font)
    if end <= width:
        draw.text((x, y), text, font=font, fill=colour)
    return end


def _dim(colour, amount: float = 0.45):
    return tuple(int(round(amount * c + (1 - amount) * b)) for c, b in zip(colour, _BACKGROUND))


# --------------------------------------------------------------------------------------------
# The indicator panel


class IndicatorPanel:
    """The live panel under the scene: AC1 so far, time, fault, the monitor's alarm and outcome.

    Built once per video (axes, labels and pixel coordinates of every AC1 sample are
    precomputed); `draw(t)` then costs a few line draws.  The time axis spans the episode's
    asked duration (or `span`, shared with other panels), so a run that failed early shows its
    trace stopping where it failed.  `layout` "lanes" gives each channel a strip of its own (the
    four rotors' AC1 near 0.9 no longer hide each other), "overlay" one axis for all; `emphasis`
    (a channel index, e.g. the damaged rotor's) draws that channel bold and the others dimmed.
    """

    _BLOCK = 64  # samples per cached block of trace

    def __init__(self, record, width: int, height: int, *, fault: str | None = None,
                 title: str | None = None, ac1_range: tuple[float, float] = AC1_RANGE,
                 span: tuple[float, float] | None = None, layout: str = "overlay",
                 emphasis: int | None = None) -> None:
        if width < 64 or height < 40:
            raise ValueError(f"panel size {width}x{height} is too small (at least 64x40 px)")
        low, high = ac1_range
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"ac1_range must be an increasing pair of numbers, got {ac1_range!r}")
        if layout not in AC1_LAYOUTS:
            raise ValueError(f"layout must be one of {', '.join(AC1_LAYOUTS)}, got {layout!r}")
        self.record = record
        self.width, self.height = int(width), int(height)
        self.fault, self.title = fault, title
        ac1 = np.asarray(record.ac1, dtype=float)
        self._ac1 = ac1.reshape(len(ac1), -1)
        channels = self._ac1.shape[1]
        if emphasis is not None and not (isinstance(emphasis, (int, np.integer)) and 0 <= emphasis < channels):
            raise ValueError(f"emphasis must be a channel index in [0, {channels}), got {emphasis!r}")
        self._emphasis = None if emphasis is None else int(emphasis)
        self._channels = list(record.indicator.channels)
        self._lay_out(record, height, span, layout, channels)
        self._sample_coordinates(record, low, high, channels)
        self._draw_background(record, low, high)
        # Traces are drawn in fixed blocks of samples: whole blocks accumulate on a cached canvas,
        # so a frame late in a long run costs no more than an early one, and the image depends
        # only on t (a block always joins the next at a shared sample), never on the draw order.
        self._canvas, self._blocks = self._background.copy(), 0

    def _lay_out(self, record, height: int, span: tuple[float, float] | None, layout: str, channels: int) -> None:
        """The fonts, the trace's box and its lanes (one strip per channel where they fit), the axis."""
        self._font = _font(max(9, self.height // 11))
        self._small = _font(max(8, self.height // 13))
        line = self._font.getbbox("Ag")[3] + 2
        left, right = 34, 8
        self._heading = self.height >= 80  # a short panel keeps the trace and drops the heading line
        top = (2 * line + 4) if self._heading else line + 2
        bottom = self.height - (self._small.getbbox("0")[3] + 3)
        lanes = channels if layout == "lanes" and channels > 1 else 1
        if bottom - top < 12 * lanes:
            if lanes > 1:  # too short for a strip per channel: one axis for all
                lanes = 1
            if bottom - top < 12:
                raise ValueError(f"panel height {height} px leaves no room for the trace")
        self._box = (left, top, self.width - right, bottom)
        self._line = line
        self._span = span if span is not None else record_span(record)
        x0, y0, x1, y1 = self._box
        self._axis = TimeAxis(self._span, x0, x1)
        self._times = indicator_times(record)
        self._lanes = lanes

    def _sample_coordinates(self, record, low: float, high: float, channels: int) -> None:
        """Pixel coordinates of every sample, and the finite runs (NaN = warm-up / undefined).
        Lane j (0 at the top) spans rows [y0 + j h, y0 + (j + 1) h] of height h."""
        x0, y0, x1, y1 = self._box
        lanes = self._lanes
        lane_height = (y1 - y0) / lanes
        self._lane_box = [(y0 + j * lane_height, y0 + (j + 1) * lane_height) for j in range(lanes)]
        self._x = self._axis.x(self._times)
        clipped = np.clip(self._ac1, low, high)
        self._y = np.empty_like(clipped)
        for j in range(channels):
            top_j, bottom_j = self._lane_box[j if lanes > 1 else 0]
            self._y[:, j] = bottom_j - (clipped[:, j] - low) / (high - low) * (bottom_j - top_j - 2) - 1
        self._finite = np.isfinite(self._ac1)
        self._range = (low, high)

    def _draw_background(self, record, low: float, high: float) -> None:
        """What every frame shares: the gaps, each lane's grid and labels, the box, the warm-up
        note, the time ticks, the heading and the monitor's threshold."""
        from PIL import Image, ImageDraw

        x0, y0, x1, y1 = self._box
        lanes, line = self._lanes, self._line
        image = Image.new("RGB", (self.width, self.height), _BACKGROUND)
        draw = ImageDraw.Draw(image)
        self._axis.draw_gaps(draw, gaps_of(record), y0, y1)
        for lane, (top_j, bottom_j) in enumerate(self._lane_box):
            values = (low, 0.0, 0.5, high) if lanes == 1 else (0.0, high)
            for value in values:
                if low <= value <= high:
                    y = bottom_j - (value - low) / (high - low) * (bottom_j - top_j - 2) - 1
                    draw.line([(x0, y), (x1, y)], fill=_AXIS if value in (0.0, high) else _GRID, width=1)
                    if lanes == 1 or lane == lanes - 1 or value == high:
                        draw.text((2, y - self._small.getbbox("0")[3] / 2 - 1), f"{value:g}", font=self._small,
                                  fill=_DIM)
            if lane:
                draw.line([(x0, top_j), (x1, top_j)], fill=_AXIS)
        draw.rectangle([x0, y0, x1, y1], outline=_AXIS)
        warm = np.flatnonzero(self._finite.any(axis=1)) if self._ac1.size else np.array([], int)
        self._x_warm = float(self._x[warm[0]]) if warm.size else float(x1)
        if self._x_warm > x0 + 40:
            draw.text((x0 + 4, y1 - self._small.getbbox("w")[3] - 3), "warm-up", font=self._small, fill=_DIM)
        self._axis.draw_ticks(draw, y1, self.width, self._small)
        settings = record.indicator
        heading = f"AC1 (D={settings.detrend_window}, W={settings.window}, {settings.estimator}):"
        self._legend_x = 4.0
        if self._heading:
            draw.text((4, line + 2), heading, font=self._font, fill=_DIM)
            self._legend_x = 4 + draw.textlength(heading, font=self._font)
        self._alarm_time, self._alarm_threshold = _alarm_of(record)
        if self._alarm_threshold is not None and low <= self._alarm_threshold <= high:
            # The monitor's threshold as a dashed line, so a viewer sees the trace cross it.
            for top_j, bottom_j in self._lane_box:
                y = bottom_j - (self._alarm_threshold - low) / (high - low) * (bottom_j - top_j - 2) - 1
                for xa in range(int(x0), int(x1), 8):
                    draw.line([(xa, y), (min(xa + 4, x1), y)], fill=ALARM_COLOUR, width=1)
        self._background = image

    def _style(self, j: int) -> tuple[tuple[int, int, int], int]:
        colour = _COLOURS[j % len(_COLOURS)]
        if self._emphasis is None:
            return colour, 2 if self._lanes > 1 or self._ac1.shape[1] < 3 else 1
        if self._lanes > 1:  # each trace has its lane: the others stay readable
            return (colour, 2) if j == self._emphasis else (_dim(colour, 0.8), 1)
        return (colour, 3) if j == self._emphasis else (_dim(colour), 1)

    def _draw_traces(self, draw, start: int, stop: int) -> None:
        """Draw samples [start, stop) of every channel's trace (the NaN gaps left blank)."""
        order = [j for j in range(self._ac1.shape[1]) if j != self._emphasis]
        order += [] if self._emphasis is None else [self._emphasis]  # the emphasised trace on top
        for j in order:
            colour, width = self._style(j)
            for run_start, run_stop in _finite_runs(self._finite[start:stop, j]):
                a, b = start + run_start, start + run_stop
                points = list(zip(self._x[a:b].tolist(), self._y[a:b, j].tolist()))
                draw.line(points * 2 if len(points) == 1 else points, fill=colour, width=width)

    def draw(self, t: float) -> np.ndarray:
        """The panel at time `t` [s] as an (height, width, 3) uint8 array."""
        from PIL import ImageDraw

        record = self.record
        x0, y0, x1, y1 = self._box
        times = self._times
        n = int(np.searchsorted(times, t + 1e-9, side="right")) if len(times) else 0
        whole = max(n - 1, 0) // self._BLOCK  # blocks [b*B, (b+1)*B] complete by sample n - 1
        if whole < self._blocks:
            self._canvas, self._blocks = self._background.copy(), 0
        canvas = ImageDraw.Draw(self._canvas)
        for block in range(self._blocks, whole):
            self._draw_traces(canvas, block * self._BLOCK, (block + 1) * self._BLOCK + 1)
        self._blocks = whole
        image = self._canvas.copy()
        draw = ImageDraw.Draw(image)
        self._draw_traces(draw, whole * self._BLOCK, n)
        values = [self._ac1[n - 1, j] if n else math.nan for j in range(self._ac1.shape[1])]
        failure = record.failure_time_s
        if failure is not None and t >= failure - 1e-9:
            xf = self._axis.clipped_x(failure)
            draw.line([(xf, y0), (xf, y1)], fill=_FAILURE, width=2)
        alarm = self._alarm_time
        if alarm is not None and t >= alarm - 1e-9:
            xa = self._axis.clipped_x(alarm)
            draw.line([(xa, y0), (xa, y1)], fill=ALARM_COLOUR, width=2)
            draw.polygon([(xa - 5, y0), (xa + 5, y0), (xa, y0 + 8)], fill=ALARM_COLOUR)
        xt = self._axis.clipped_x(t)
        draw.line([(xt, y0), (xt, y1)], fill=_NOW, width=1)

        # First line: time, title, fault; second: each channel's current AC1 in its colour (on the
        # first line too when the panel is short); the outcome banner once it has happened.
        x = self._text(draw, 4.0, 1, f"t = {t:5.2f} s", _TEXT)
        if self.title:
            x = self._text(draw, x + 12, 1, self.title, _DIM)
        if self.fault:
            x = self._text(draw, x + 12, 1, self.fault, _FAULT)
        y = self._line + 2 if self._heading else 1
        x = self._legend_x if self._heading else x + 4
        for j, (name, value) in enumerate(zip(self._channels, values)):
            shown = "--" if not math.isfinite(value) else f"{value:+.2f}"
            colour = _COLOURS[j % len(_COLOURS)] if self._emphasis in (None, j) else _dim(_COLOURS[j % len(_COLOURS)], 0.8)
            x = self._text(draw, x + 8, y, f"{name} {shown}", colour)
        if self._lanes > 1:  # each lane names its channel at its right end
            for j, (top_j, _) in enumerate(self._lane_box):
                label = self._channels[j] if j < len(self._channels) else str(j)
                w = draw.textlength(label, font=self._small)
                draw.text((x1 - w - 3, top_j + 1), label, font=self._small, fill=self._style(j)[0])
        if alarm is not None and t >= alarm - 1e-9:
            text = f"ALARM at {alarm:.2f} s"
            w = draw.textlength(text, font=self._font)
            draw.rectangle([x0 + 4, y0 + 2, x0 + w + 12, y0 + self._line + 4], fill=ALARM_COLOUR)
            draw.text((x0 + 8, y0 + 3), text, font=self._font, fill=(20, 20, 20))
        banner = _outcome_banner(record, t)
        if banner is not None:
            text, colour = banner
            w = draw.textlength(text, font=self._font)
            bx = self.width - w - 10
            draw.rectangle([bx - 4, y0 + 2, self.width - 6, y0 + self._line + 4], fill=colour)
            draw.text((bx, y0 + 3), text, font=self._font, fill=(255, 255, 255))
        return np.asarray(image, dtype=np.uint8)

    def _text(self, draw, x: float, y: float, text: str, colour) -> float:
        return _text(draw, self._font, self.width, x, y, text, colour)


def _alarm_of(record) -> tuple[float | None, float | None]:
    """The early-warning monitor's alarm time [s] and threshold from the record's metadata
    (``alarm_time_s``, ``alarm_threshold``; `mjcsd.flight.fly_compiled` and `run_episode` with a
    monitor record the first), or None where the run had no monitor or no alarm."""
    metadata = getattr(record, "metadata", None) or {}
    values = []
    for name in ("alarm_time_s", "alarm_threshold"):
        value = metadata.get(name)
        values.append(float(value) if isinstance(value, (int, float)) and not isinstance(value, bool)
                      and math.isfinite(value) else None)
    return values[0], values[1]


def _outcome_banner(record, t: float) -> tuple[str, tuple[int, int, int]] | None:
    """The outcome text once it is known at time t: at the failure, or at the end of a good run."""
    if record.failure_time_s is not None:
        if t >= record.failure_time_s - 1e-9:
            return f"{record.outcome.replace('_', ' ').upper()} at {record.failure_time_s:.2f} s", _FAILURE
        return None
    end = float(record.time[-1]) if len(record.time) else 0.0
    if t >= end - 1e-9:
        return record.outcome.replace("_", " ").upper(), _SUCCESS
    return None


def panel_frame(record, t: float, size: tuple[int, int], *, fault: str | None = None,
                title: str | None = None, **options) -> np.ndarray:
    """The indicator panel of `record` at time `t`, as an (height, width, 3) uint8 image.

    A pure function of its arguments (no GL); `render_episode` uses the same `IndicatorPanel`
    (`options`: its `layout`, `emphasis`, `span`, `ac1_range`).
    """
    width, height = size
    return IndicatorPanel(record, width, height, fault=fault, title=title, **options).draw(t)
