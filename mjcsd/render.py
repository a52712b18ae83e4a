"""Offscreen videos of episodes: replayed MuJoCo frames with a live resilience-indicator panel.

Simulation runs at full speed without rendering; a video is made afterwards by *replay*: for each
video frame at simulated time t = k * speed / fps, the model's `qpos` is set to the record's
latest step at or before t (`EpisodeRecord.log["qpos"]`), `mj_forward` places bodies and
tracking cameras, and MuJoCo's renderer draws the scene offscreen through the backend chosen by
`mjcsd._gl` (EGL, else OSMesa, never a window).  Beneath the scene a panel drawn with Pillow
shows the AC1 trace of each monitored channel up to t (the warm-up left blank), the time, the
fault, an early-warning monitor's threshold and alarm (a marker and a banner once it sounds,
where the record's metadata has ``alarm_time_s``) and, once it happens, the outcome, so a viewer
sees the indicator rise as resilience drains
away.  Scene decorations (a reference path, the path flown so far, geom colours such as a damaged
rotor's) are user geoms and colour overrides on a copy of the model.  Frames stream to an H.264
MP4 through mediapy (ffmpeg from imageio-ffmpeg where the system has none), written under a temp
name and renamed at the end.  Speed settings (no shadows, reflections or multisampling) follow
from `fast_visual`; see `benchmarks/bench_render.py`.

The quadrotor's propellers are translucent discs in its MJCF, which is what a spinning propeller
looks like on camera; nothing spins them, so there is no stroboscopic aliasing at 30 frames/s.

Length: over 600 lines because the replay, the scene decorations and the live indicator panel draw
one frame together; the command line is in mjcsd/cli/render.py.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import pickle
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from mjcsd import _gl
from mjcsd._gl import RenderUnavailable, render_available

__all__ = [
    "DEFAULT_FPS",
    "DEFAULT_SIZE",
    "IndicatorPanel",
    "OrbitCamera",
    "RenderUnavailable",
    "SceneDecorations",
    "effectiveness_rgba",
    "ensure_ffmpeg",
    "frame_times",
    "panel_frame",
    "render_available",
    "render_episode",
    "render_frames",
    "renders_dir",
    "video_path",
]

DEFAULT_FPS = 30.0  # video frames per second of video; real time when speed = 1
DEFAULT_SIZE = (640, 480)  # [px] width, height of the whole video frame (scene + panel)
PANEL_FRACTION = 0.3  # share of the frame height given to the indicator panel
AC1_RANGE = (-0.5, 1.0)  # fixed y range of the panel's AC1 axis
# x264 "veryfast" in one thread: about twice the frames/s of the default preset for a few per
# cent more bytes, and it leaves the other cores to the simulations.
_ENCODER_ARGUMENTS = ["-preset", "veryfast", "-threads", "1"]

# Channel colours (RGB), the matplotlib "tab10" sequence so videos match the figures.
_COLOURS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]
_BACKGROUND = (18, 20, 26)
_AXIS = (90, 94, 104)
_TEXT = (225, 228, 235)
_DIM = (140, 144, 152)
_FAILURE = (235, 64, 52)
_SUCCESS = (80, 200, 120)
_ALARM = (250, 176, 40)  # the early-warning monitor's alarm: marker, banner and threshold line


# --------------------------------------------------------------------------------------------
# Frame timing and replay


def frame_times(record, fps: float = DEFAULT_FPS, *, speed: float = 1.0) -> np.ndarray:
    """Simulated times [s] of the video frames: k * speed / fps for k = 0, 1, ... up to the record's end.

    At ``speed = 1`` the video plays in real time: `fps` frames per simulated second.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps!r}")
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be positive, got {speed!r}")
    end = float(record.time[-1]) if len(record.time) else 0.0
    count = int(math.floor(end * fps / speed + 1e-9)) + 1
    return np.arange(count) * (speed / fps)


def step_at(record, t: float | np.ndarray) -> np.ndarray:
    """Index of the record's latest step at or before time `t` (the first step before it starts).

    Causal, like the indicator: the frame at t shows nothing the monitor had not seen by t.
    """
    index = np.searchsorted(record.time, np.asarray(t) + 1e-9, side="right") - 1
    return np.clip(index, 0, len(record.time) - 1)


# --------------------------------------------------------------------------------------------
# The indicator panel (pure: record + time -> image; no GL)


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


class IndicatorPanel:
    """The live panel under the scene: AC1 so far, time, fault, the monitor's alarm and outcome.

    Built once per video (axes, labels and pixel coordinates of every AC1 sample are
    precomputed); `draw(t)` then costs a few line draws.  The time axis spans the episode's
    asked duration, so a run that failed early shows its trace stopping where it failed.
    """

    def __init__(self, record, width: int, height: int, *, fault: str | None = None,
                 title: str | None = None, ac1_range: tuple[float, float] = AC1_RANGE) -> None:
        from PIL import Image, ImageDraw

        if width < 64 or height < 40:
            raise ValueError(f"panel size {width}x{height} is too small (at least 64x40 px)")
        low, high = ac1_range
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise ValueError(f"ac1_range must be an increasing pair of numbers, got {ac1_range!r}")
        self.record = record
        self.width, self.height = int(width), int(height)
        self.fault, self.title = fault, title
        ac1 = np.asarray(record.ac1, dtype=float)
        self._ac1 = ac1.reshape(len(ac1), -1)
        self._channels = list(record.indicator.channels)
        self._font = _font(max(9, self.height // 11))
        self._small = _font(max(8, self.height // 13))
        line = self._font.getbbox("Ag")[3] + 2
        left, right = 34, 8
        self._heading = self.height >= 80  # a short panel keeps the trace and drops the heading line
        top = (2 * line + 4) if self._heading else line + 2
        bottom = self.height - (self._small.getbbox("0")[3] + 3)
        if bottom - top < 12:
            raise ValueError(f"panel height {height} px leaves no room for the trace")
        self._box = (left, top, self.width - right, bottom)
        self._line = line
        self._t_end = max(float(record.duration_s), float(record.time[-1]) if len(record.time) else 0.0, 1e-9)

        # Pixel coordinates of every sample, and the finite runs (NaN = warm-up / undefined).
        x0, y0, x1, y1 = self._box
        self._x = x0 + (np.asarray(record.time, dtype=float) / self._t_end) * (x1 - x0)
        clipped = np.clip(self._ac1, low, high)
        self._y = y1 - (clipped - low) / (high - low) * (y1 - y0)
        self._finite = np.isfinite(self._ac1)
        self._range = (low, high)

        image = Image.new("RGB", (self.width, self.height), _BACKGROUND)
        draw = ImageDraw.Draw(image)
        for value in (low, 0.0, 0.5, high):
            if low <= value <= high:
                y = y1 - (value - low) / (high - low) * (y1 - y0)
                draw.line([(x0, y), (x1, y)], fill=_AXIS if value in (0.0, high) else (45, 48, 56), width=1)
                draw.text((2, y - self._small.getbbox("0")[3] / 2 - 1), f"{value:g}", font=self._small, fill=_DIM)
        draw.rectangle([x0, y0, x1, y1], outline=_AXIS)
        warm = np.flatnonzero(self._finite.any(axis=1)) if self._ac1.size else np.array([], int)
        self._x_warm = float(self._x[warm[0]]) if warm.size else float(x1)
        if self._x_warm > x0 + 40:
            draw.text((x0 + 4, y1 - self._small.getbbox("w")[3] - 3), "warm-up", font=self._small, fill=_DIM)
        seconds = _nice_ticks(self._t_end)
        for tick in seconds:
            x = x0 + tick / self._t_end * (x1 - x0)
            draw.line([(x, y1), (x, y1 + 3)], fill=_AXIS)
            label = f"{tick:g} s" if tick == seconds[-1] else f"{tick:g}"
            w = draw.textlength(label, font=self._small)
            draw.text((min(max(x - w / 2, x0), self.width - w - 1), y1 + 3), label, font=self._small, fill=_DIM)
        settings = record.indicator
        heading = f"AC1 (D={settings.detrend_window}, W={settings.window}, {settings.estimator}):"
        self._legend_x = 4.0
        if self._heading:
            draw.text((4, line + 2), heading, font=self._font, fill=_DIM)
            self._legend_x = 4 + draw.textlength(heading, font=self._font)
        self._alarm_time, self._alarm_threshold = _alarm_of(record)
        if self._alarm_threshold is not None and low <= self._alarm_threshold <= high:
            # The monitor's threshold as a dashed line, so a viewer sees the trace cross it.
            y = y1 - (self._alarm_threshold - low) / (high - low) * (y1 - y0)
            for xa in range(int(x0), int(x1), 8):
                draw.line([(xa, y), (min(xa + 4, x1), y)], fill=_ALARM, width=1)
        self._background = image
        # Traces are drawn in fixed blocks of samples: whole blocks accumulate on a cached canvas,
        # so a frame late in a long run costs no more than an early one, and the image depends
        # only on t (a block always joins the next at a shared sample), never on the draw order.
        self._canvas, self._blocks = image.copy(), 0

    _BLOCK = 64  # samples per cached block of trace

    def _draw_traces(self, draw, start: int, stop: int) -> None:
        """Draw samples [start, stop) of every channel's trace (the NaN gaps left blank)."""
        for j in range(self._ac1.shape[1]):
            colour = _COLOURS[j % len(_COLOURS)]
            for run_start, run_stop in _finite_runs(self._finite[start:stop, j]):
                a, b = start + run_start, start + run_stop
                points = list(zip(self._x[a:b].tolist(), self._y[a:b, j].tolist()))
                draw.line(points * 2 if len(points) == 1 else points, fill=colour, width=2)

    def draw(self, t: float) -> np.ndarray:
        """The panel at simulated time `t` [s] as an (height, width, 3) uint8 array."""
        from PIL import ImageDraw

        record = self.record
        x0, y0, x1, y1 = self._box
        n = int(step_at(record, t)) + 1 if len(record.time) and t >= record.time[0] - 1e-9 else 0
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
            xf = x0 + failure / self._t_end * (x1 - x0)
            draw.line([(xf, y0), (xf, y1)], fill=_FAILURE, width=2)
        alarm = self._alarm_time
        if alarm is not None and t >= alarm - 1e-9:
            xa = x0 + min(alarm, self._t_end) / self._t_end * (x1 - x0)
            draw.line([(xa, y0), (xa, y1)], fill=_ALARM, width=2)
            draw.polygon([(xa - 5, y0), (xa + 5, y0), (xa, y0 + 8)], fill=_ALARM)
        xt = x0 + min(t, self._t_end) / self._t_end * (x1 - x0)
        draw.line([(xt, y0), (xt, y1)], fill=(200, 200, 200), width=1)

        # First line: time, title, fault; second: each channel's current AC1 in its colour (on the
        # first line too when the panel is short); the outcome banner once it has happened.
        x = self._text(draw, 4.0, 1, f"t = {t:5.2f} s", _TEXT)
        if self.title:
            x = self._text(draw, x + 12, 1, self.title, _DIM)
        if self.fault:
            x = self._text(draw, x + 12, 1, self.fault, (245, 190, 90))
        y = self._line + 2 if self._heading else 1
        x = self._legend_x if self._heading else x + 4
        for j, (name, value) in enumerate(zip(self._channels, values)):
            shown = "--" if not math.isfinite(value) else f"{value:+.2f}"
            x = self._text(draw, x + 8, y, f"{name} {shown}", _COLOURS[j % len(_COLOURS)])
        if alarm is not None and t >= alarm - 1e-9:
            text = f"ALARM at {alarm:.2f} s"
            w = draw.textlength(text, font=self._font)
            draw.rectangle([x0 + 4, y0 + 2, x0 + w + 12, y0 + self._line + 4], fill=_ALARM)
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
        """Draw `text` at (x, y) unless it would run off the panel; return where the next text starts."""
        end = x + draw.textlength(text, font=self._font)
        if end <= self.width:
            draw.text((x, y), text, font=self._font, fill=colour)
        return end


def _finite_runs(mask: np.ndarray) -> Iterator[tuple[int, int]]:
    if mask.size == 0:
        return
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    yield from zip(edges[::2].tolist(), edges[1::2].tolist())


def _nice_ticks(end: float) -> list[float]:
    step = 10 ** math.floor(math.log10(end / 2)) if end > 0 else 1.0
    for factor in (1, 2, 5, 10):
        if end / (step * factor) <= 8:
            step *= factor
            break
    return [k * step for k in range(int(math.floor(end / step + 1e-9)) + 1)]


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
                title: str | None = None) -> np.ndarray:
    """The indicator panel of `record` at simulated time `t`, as an (height, width, 3) uint8 image.

    A pure function of its arguments (no GL); `render_episode` uses the same `IndicatorPanel`.
    """
    width, height = size
    return IndicatorPanel(record, width, height, fault=fault, title=title).draw(t)


# --------------------------------------------------------------------------------------------
# Scene


def effectiveness_rgba(effectiveness: float, healthy=(0.85, 0.85, 0.9, 0.55)) -> np.ndarray:
    """Colour of a rotor's propeller disc for thrust effectiveness lambda in [0, 1].

    Healthy (lambda = 1) keeps the model's colour; a loss of effectiveness 1 - lambda blends
    linearly to opaque red at a total loss, so the damaged rotor is plain to see.
    """
    if not (math.isfinite(effectiveness) and 0.0 <= effectiveness <= 1.0):
        raise ValueError(f"effectiveness must be in [0, 1], got {effectiveness!r}")
    loss = 1.0 - effectiveness
    red = np.array([0.95, 0.1, 0.05, 0.95])
    return (1.0 - loss) * np.asarray(healthy, dtype=float) + loss * red if loss > 0 else np.asarray(healthy, float)


@dataclasses.dataclass
class SceneDecorations:
    """What is drawn into the scene besides the model.

    `reference_path`: (n, 3) points in MuJoCo world coordinates [m], drawn whole as a line.
    `trail`: (steps, 3) positions [m] aligned with the record's steps, drawn up to the frame's time.
    `geom_rgba`: colour overrides by geom name (RGBA in [0, 1]), e.g. a damaged rotor's disc.
    `marker_body`: a body ringed by a translucent sphere of `marker_radius` [m], so that a small
    robot stays visible in a wide shot (a 3-inch quadrotor is a few pixels at 10 m).
    """

    reference_path: np.ndarray | None = None
    trail: np.ndarray | None = None
    geom_rgba: Mapping[str, Sequence[float]] = dataclasses.field(default_factory=dict)
    reference_rgba: tuple[float, float, float, float] = (1.0, 0.85, 0.2, 0.9)
    trail_rgba: tuple[float, float, float, float] = (0.2, 0.85, 1.0, 0.9)
    marker_body: str | None = None
    marker_radius: float = 0.3  # [m]
    marker_rgba: tuple[float, float, float, float] = (1.0, 0.35, 0.2, 0.3)
    line_width: float = 2.0  # [px]
    max_segments: int = 120  # each polyline is thinned to about this many segments (each costs ~15 us)


def fast_visual(model, width: int, height: int):
    """A copy of `model` set up for fast offscreen frames of `width` x `height`.

    No multisampling, no shadow map, the offscreen buffer just large enough: on Mesa's software
    rasteriser these are what cost (see `benchmarks/bench_render.py`).
    """
    model = copy.copy(model)
    model.vis.global_.offwidth = max(int(width), 1)
    model.vis.global_.offheight = max(int(height), 1)
    model.vis.quality.offsamples = 0
    model.vis.quality.shadowsize = 0
    return model


def _apply_geom_colours(model, geom_rgba: Mapping[str, Sequence[float]]) -> None:
    import mujoco

    for name, rgba in geom_rgba.items():
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if geom < 0:
            raise ValueError(f"no geom named {name!r} in the model")
        rgba = np.asarray(rgba, dtype=float)
        if rgba.shape != (4,):
            raise ValueError(f"colour of {name!r} must be RGBA (4 numbers), got {rgba.tolist()}")
        model.geom_rgba[geom] = rgba
        model.geom_matid[geom] = -1  # a material's colour would win over geom_rgba


def _thin(points: np.ndarray, count: int) -> np.ndarray:
    if len(points) <= count + 1:
        return points
    keep = np.unique(np.linspace(0, len(points) - 1, count + 1).round().astype(int))
    return points[keep]


def _add_polyline(scene, points: np.ndarray, rgba, width: float) -> None:
    import mujoco

    points = np.asarray(points, dtype=float)
    points = points[np.all(np.isfinite(points), axis=1)]
    for a, b in zip(points[:-1], points[1:]):
        if scene.ngeom >= scene.maxgeom:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1


@dataclasses.dataclass(frozen=True)
class OrbitCamera:
    """A camera defined in code rather than in the MJCF: it looks at `lookat` [m, world] from
    `distance` [m], `azimuth` and `elevation` [deg] (MuJoCo's free-camera convention), or, with
    `track_body`, keeps that view of the named body as it moves.  Picklable, unlike MjvCamera."""

    lookat: tuple[float, float, float] = (0.0, 0.0, 0.0)
    distance: float = 10.0
    azimuth: float = 90.0
    elevation: float = -30.0
    track_body: str | None = None

    def to_mjv(self, model):
        import mujoco

        camera = mujoco.MjvCamera()
        camera.lookat[:] = self.lookat
        camera.distance, camera.azimuth, camera.elevation = self.distance, self.azimuth, self.elevation
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        if self.track_body is not None:
            body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.track_body)
            if body < 0:
                raise ValueError(f"no body named {self.track_body!r} to track")
            camera.type, camera.trackbodyid = mujoco.mjtCamera.mjCAMERA_TRACKING, body
        return camera


def _camera(model, camera):
    import mujoco

    if isinstance(camera, mujoco.MjvCamera):
        return camera
    if isinstance(camera, OrbitCamera):
        return camera.to_mjv(model)
    if isinstance(camera, str):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"no camera named {camera!r} in the model (it has {', '.join(names) or 'none'})")
    elif isinstance(camera, (int, np.integer)) and not -1 <= camera < model.ncam:
        raise ValueError(f"camera index {camera} out of range [-1, {model.ncam})")
    return camera


def render_frames(record, model, *, camera, times: Sequence[float], size: tuple[int, int],
                  decorations: SceneDecorations | None = None) -> Iterator[np.ndarray]:
    """Yield the scene (no panel) at each simulated time in `times` as (height, width, 3) uint8 frames.

    Needs GL (raises `RenderUnavailable` otherwise) and renders in this process.
    """
    status = _gl.require_rendering()
    if not status.in_process:
        raise RenderUnavailable(f"frames cannot be rendered in this process ({status.reason}); "
                                "use render_episode, which renders in a child process")
    import mujoco

    width, height = _check_size(size)
    if "qpos" not in record.log:
        raise ValueError("the record has no 'qpos' log: the plant's log_row must include MuJoCo's qpos")
    qpos = np.asarray(record.log["qpos"], dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"record qpos has shape {qpos.shape}, the model has nq={model.nq}")
    decorations = decorations or SceneDecorations()
    model = fast_visual(model, width, height)
    _apply_geom_colours(model, decorations.geom_rgba)
    camera = _camera(model, camera)
    data = mujoco.MjData(model)
    reference = None
    if decorations.reference_path is not None:
        reference = _thin(np.asarray(decorations.reference_path, dtype=float).reshape(-1, 3), decorations.max_segments)
    trail = None if decorations.trail is None else np.asarray(decorations.trail, dtype=float).reshape(-1, 3)
    # A fixed stride keeps the trail's vertices where they were as it grows (no shimmer).
    trail_stride = 1 if trail is None else max(1, math.ceil(len(trail) / max(decorations.max_segments, 1)))
    marker = -1
    if decorations.marker_body is not None:
        marker = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, decorations.marker_body)
        if marker < 0:
            raise ValueError(f"no body named {decorations.marker_body!r} in the model")
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        flags = renderer.scene.flags
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            flags[flag] = 0
        for t in times:
            k = int(step_at(record, t))
            data.qpos[:] = qpos[k]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera)
            if reference is not None:
                _add_polyline(renderer.scene, reference, decorations.reference_rgba, decorations.line_width)
            if trail is not None:
                shown = trail[: min(k, len(trail) - 1) + 1]
                _add_polyline(renderer.scene, np.concatenate([shown[::trail_stride], shown[-1:]]),
                              decorations.trail_rgba, decorations.line_width)
            if marker >= 0 and renderer.scene.ngeom < renderer.scene.maxgeom:
                mujoco.mjv_initGeom(renderer.scene.geoms[renderer.scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                    np.full(3, decorations.marker_radius), data.xpos[marker], np.eye(3).ravel(),
                                    np.asarray(decorations.marker_rgba, dtype=np.float32))
                renderer.scene.ngeom += 1
            yield renderer.render()


# --------------------------------------------------------------------------------------------
# Videos


def _check_size(size) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height) in pixels, got {size!r}") from None
    if width < 16 or height < 16:
        raise ValueError(f"size must be at least 16x16 px, got {width}x{height}")
    return width, height


def ensure_ffmpeg() -> None:
    """Point mediapy at imageio-ffmpeg's binary where the system has no ffmpeg."""
    import mediapy

    if shutil.which("ffmpeg") is None:
        import imageio_ffmpeg

        mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


def render_episode(record, model, path, *, camera, fps: float = DEFAULT_FPS,
                   size: tuple[int, int] = DEFAULT_SIZE, speed: float = 1.0, overlay: bool = True,
                   fault: str | None = None, title: str | None = None,
                   decorations: SceneDecorations | None = None, hold_s: float = 1.0,
                   progress: bool = True) -> Path:
    """Replay `record` on `model` and write an H.264 MP4 to `path`; returns the path.

    `size` is the whole frame (width, height) in pixels, both even (H.264's 4:2:0 needs it);
    with `overlay` the bottom `PANEL_FRACTION` of it is the indicator panel. `fps` frames per
    second of video, each `speed / fps` simulated seconds apart (real time at speed 1); then the
    record's last step (the failure, if any) is held `hold_s` seconds so the outcome can be read.
    The file appears under its name only when complete.  Raises `RenderUnavailable` (one line)
    when no GL backend works.
    """
    width, height = _check_size(size)
    if width % 2 or height % 2:
        raise ValueError(f"H.264 needs an even width and height, got {width}x{height}")
    if not (math.isfinite(hold_s) and hold_s >= 0):
        raise ValueError(f"hold_s must be >= 0, got {hold_s!r}")
    if len(record.time) == 0:
        raise ValueError("the record has no steps to render")
    frame_times(record, fps, speed=speed)  # validates fps and speed before any work
    _layout(width, height, overlay)
    path = Path(path)
    status = _gl.require_rendering()
    ensure_ffmpeg()
    arguments = dict(record=record, model=model, path=path, camera=camera, fps=fps, size=(width, height),
                     speed=speed, overlay=overlay, fault=fault, title=title, decorations=decorations,
                     hold_s=hold_s, progress=progress)
    if not status.in_process:
        _render_in_child(status.backend, arguments)
    else:
        _render_episode_here(**arguments)
    return path


def _layout(width: int, height: int, overlay: bool) -> tuple[int, int]:
    """(scene height, panel height) in pixels: the panel takes `PANEL_FRACTION`, at least 40 px, even."""
    if not overlay:
        return height, 0
    panel = max(40, 2 * int(round(height * PANEL_FRACTION / 2)))
    if width < 64 or height - panel < 16:
        raise ValueError(f"a {width}x{height} frame is too small for the indicator panel "
                         f"(at least 64x{panel + 16}); use overlay=False")
    return height - panel, panel


def _render_episode_here(*, record, model, path: Path, camera, fps, size, speed, overlay, fault, title,
                         decorations, hold_s, progress) -> None:
    import mediapy

    width, height = size
    scene_height, panel_height = _layout(width, height, overlay)
    panel = IndicatorPanel(record, width, panel_height, fault=fault, title=title) if overlay else None
    times = frame_times(record, fps, speed=speed)
    held = int(round(hold_s * fps))
    ensure_ffmpeg()
    path.parent.mkdir(parents=True, exist_ok=True)
    # ffmpeg creates the temp file itself, so the video gets the usual permissions (umask).
    temporary = str(path.with_name(f".{path.stem}.{os.getpid()}-{os.urandom(4).hex()}.partial.mp4"))
    # The held frames show the record's very end (the failing step, with the outcome banner),
    # which usually falls between two frame times.
    end = float(record.time[-1])
    frames = render_frames(record, model, camera=camera, times=list(times) + ([end] if held else []),
                           size=(width, scene_height), decorations=decorations)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(times) + held, desc=f"render {path.name}", unit="frame", leave=False)
    try:
        with mediapy.VideoWriter(temporary, shape=(height, width), fps=fps, codec="h264",
                                 ffmpeg_args=_ENCODER_ARGUMENTS) as writer:
            for k, (t, scene) in enumerate(zip(list(times) + [end], frames)):
                frame = scene if panel is None else np.concatenate([scene, panel.draw(float(t))], axis=0)
                for _ in range(1 if k < len(times) else held):
                    writer.add_image(frame)
                    if bar is not None:
                        bar.update()
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    finally:
        frames.close()
        if bar is not None:
            bar.close()


def _render_in_child(backend: str, arguments: dict[str, Any]) -> None:
    """Render in a fresh Python process whose MUJOCO_GL is `backend` (this one's cannot render)."""
    with tempfile.TemporaryDirectory(prefix="mjcsd-render-") as folder:
        job = Path(folder) / "job.pickle"
        job.write_bytes(pickle.dumps(arguments))
        environment = dict(os.environ, MUJOCO_GL=backend)
        environment.pop("PYOPENGL_PLATFORM", None)
        done = subprocess.run([sys.executable, "-c", "import sys, mjcsd.render as r; r._child_main(sys.argv[1])",
                               str(job)], env=environment)
        if done.returncode != 0:
            error = job.with_suffix(".error")
            why = error.read_text() if error.exists() else f"exit code {done.returncode}"
            raise RuntimeError(f"rendering with {backend} in a child process failed: {why}")


def _child_main(job: str) -> None:
    """Entry point of the child process of `_render_in_child`: its one-line error goes to a file."""
    try:
        arguments = pickle.loads(Path(job).read_bytes())
        _gl.require_rendering()
        _render_episode_here(**arguments)
    except Exception as error:
        Path(job).with_suffix(".error").write_text(_gl._one_line(error))
        sys.exit(1)


# --------------------------------------------------------------------------------------------
# Where videos go (the command ``python -m mjcsd.cli.render`` reports what renders here)


def renders_dir() -> Path:
    """The repository's ``renders/`` folder (beside the package), else ``./renders``."""
    import mjcsd

    beside = Path(mjcsd.__file__).resolve().parents[1] / "renders"
    return beside if beside.is_dir() else Path.cwd() / "renders"


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "-", str(text)).strip("-.") or "x"


def _format_value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def video_path(experiment: str, parameters: Mapping[str, Any], seed: int, override=None) -> Path:
    """Where a video goes: `override` if given, else ``renders/<experiment>_<k1v1_k2v2>_seed<k>.mp4``.

    Keys and values are made file-name safe; floats are written short (0.2, not 0.20000000001).
    """
    if override is not None:
        return Path(override)
    if not experiment:
        raise ValueError("experiment name must not be empty")
    parts = [_safe(experiment)]
    parts += [f"{_safe(key)}{_safe(_format_value(value))}" for key, value in parameters.items()]
    parts.append(f"seed{int(seed)}")
    return renders_dir() / ("_".join(parts) + ".mp4")


MAX_VIDEO_SIDE = 4096  # [px] a frame of 4096x4096 RGB is 48 MiB; larger ones exhaust memory at any length
MAX_FPS = 240.0  # [frames/s] each frame is a render of its own; more is a typing mistake

def write_test_clip(path) -> Path:
    """A 2-second test video of the quadrotor scene (a 1 m circle, a made-up AC1 trace) at `path`."""
    import mujoco

    from mjcsd.assets import model_path
    from mjcsd.episode import EpisodeRecord, IndicatorSettings

    scene = model_path("quadrotor")
    model = mujoco.MjModel.from_xml_path(str(scene))
    t = np.arange(1, 501) / 250.0
    qpos = np.tile([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (len(t), 1))
    qpos[:, 0], qpos[:, 1] = np.cos(np.pi * t) - 1.0, np.sin(np.pi * t)  # a 1 m circle in 2 s
    ac1 = np.full((len(t), 1), np.nan)
    ac1[26:, 0] = np.linspace(0.2, 0.9, len(t) - 26)
    record = EpisodeRecord("tracked", "tracked", None, None, t, {"qpos": qpos}, np.zeros((len(t), 1)), ac1,
                           IndicatorSettings(3, 24, ("test",)), 0, 2.0, 0.0)
    return render_episode(record, model, path, camera="chase", fault="test clip (not a flight)",
                          decorations=SceneDecorations(trail=qpos[:, :3]), hold_s=0.0)
