"""Videos: one or more records replayed side by side, each scene above its panels, encoded once.

A video is a list of `View`s (a record, its model, camera, decorations and panels: the AC1
panel `AC1Panel`, the spectrogram `SpectrumPanel`) on one shared time axis; one view is the
usual flight video (`render_episode`), two are a comparison (`render_side_by_side`: healthy
and cut blade, paper chain and real chain, a log and its twin).  A frame at time t is every
view's scene at its record's latest step at or before t (a record that ended holds its last
step) over its panels drawn at t, the views placed left to right.

Every core: frames are pure functions of their time, so with `workers` = n > 1 this process
renders every n-th frame and n - 1 worker processes the others (each its own Python, MuJoCo and
GL context: EGL or OSMesa as `mjcsd._gl` chose), streaming their raw frames through a pipe; this
process takes them in order and is the only encoder.  Encoding once, in order, makes the file the serial render's byte for byte
(x264 in one thread is deterministic), which a chunked encode joined afterwards could not be
(each chunk would restart the rate control and the group of pictures).  The same worker runs
alone when this process has no GL but a fresh one with the other backend does.  The file is
written under a temporary name and renamed when complete; an error or Ctrl-C stops the workers
and removes it.  Frames stream to an H.264 MP4 through mediapy (ffmpeg from imageio-ffmpeg
where the system has none).
"""

from __future__ import annotations

import dataclasses
import math
import os
import pickle
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from mjcsd import _gl
from mjcsd.render.panels import (_AXIS, _TEXT, AC1_LAYOUTS, DEFAULT_FPS, IndicatorPanel, _font, frame_times,
                                 record_span)
from mjcsd.render.scene import SceneDecorations, _check_size, check_scene, render_frames
from mjcsd.render.spectrum import SpectrogramPanel

__all__ = ["AC1Panel", "DEFAULT_SIZE", "PANEL_FRACTION", "SpectrumPanel", "View", "ensure_ffmpeg", "render_episode",
           "render_side_by_side", "render_views", "usable_cores"]

DEFAULT_SIZE = (640, 480)  # [px] width, height of the whole video frame (scene + panel)
PANEL_FRACTION = 0.3  # share of the frame height given to one panel (two share SPLIT_PANELS_FRACTION)
SPLIT_PANELS_FRACTION = 0.5  # share of the frame height that two or more panels share
# x264 "veryfast" in one thread: about twice the frames/s of the default preset for a few per
# cent more bytes, deterministic, and it leaves the other cores to the renderers.
_ENCODER_ARGUMENTS = ["-preset", "veryfast", "-threads", "1"]
_SEPARATOR = 2  # [px] the line between two views
_QUEUED_FRAMES = 3  # frames a worker may have rendered ahead of the encoder


# --------------------------------------------------------------------------------------------
# What a video shows


@dataclasses.dataclass(frozen=True)
class AC1Panel:
    """The live AC1 panel (`IndicatorPanel`): `layout` "lanes" or "overlay", `emphasis` a channel
    index drawn bold (the damaged rotor's), `fault` and `title` its text."""

    layout: str = "lanes"
    emphasis: int | None = None
    fault: str | None = None
    title: str | None = None

    def __post_init__(self) -> None:
        if self.layout not in AC1_LAYOUTS:
            raise ValueError(f"layout must be one of {', '.join(AC1_LAYOUTS)}, got {self.layout!r}")

    def build(self, record, width: int, height: int, span: tuple[float, float]) -> IndicatorPanel:
        return IndicatorPanel(record, width, height, fault=self.fault, title=self.title, span=span,
                              layout=self.layout, emphasis=self.emphasis)


@dataclasses.dataclass(frozen=True)
class SpectrumPanel:
    """The live spectrogram (`SpectrogramPanel`) of the log `signal`, with `rotor`'s (1-based)
    1P and its `harmonics` from the log `rotor_speeds` [rad/s]."""

    signal: str = "body_rates"
    rotor: int | None = None
    rotor_speeds: str = "rotor_speeds"
    harmonics: tuple[int, ...] = (1, 2, 3)
    segment_s: float = 0.25  # [s]
    label: str | None = None
    top_db: float | None = None  # [dB] top of the colour scale (None: the record's own; see render_views)

    def build(self, record, width: int, height: int, span: tuple[float, float]) -> SpectrogramPanel:
        return SpectrogramPanel(record, width, height, signal=self.signal, rotor_speeds=self.rotor_speeds,
                                rotor=self.rotor, harmonics=self.harmonics, segment_s=self.segment_s, span=span,
                                label=self.label, top_db=self.top_db)


def _shared_colour_scale(views: Sequence["View"]) -> list["View"]:
    """Views whose spectrograms share one colour scale (the loudest view's top), so that side by
    side the same colour is the same power; a scale given explicitly is kept."""
    if len(views) < 2:
        return list(views)
    tops = {}
    for view in views:
        for spec in view.panels:
            if isinstance(spec, SpectrumPanel) and spec.top_db is None:
                probe = spec.build(view.record, 64, 40, record_span(view.record))
                tops[spec.signal] = max(tops.get(spec.signal, -math.inf), probe.top_db)
    if not tops:
        return list(views)
    return [dataclasses.replace(view, panels=tuple(
        dataclasses.replace(spec, top_db=tops[spec.signal])
        if isinstance(spec, SpectrumPanel) and spec.top_db is None and math.isfinite(tops[spec.signal]) else spec
        for spec in view.panels)) for view in views]


@dataclasses.dataclass
class View:
    """One record in a video: replayed on `model` from `camera` with `decorations`, above its
    `panels` (top to bottom), `label` written in the scene's corner."""

    record: Any
    model: Any
    camera: Any
    decorations: SceneDecorations | None = None
    panels: Sequence[Any] = (AC1Panel(),)
    label: str | None = None


def panel_heights(height: int, count: int) -> list[int]:
    """Pixel heights of `count` panels under a scene in a frame `height` px tall (even, >= 40)."""
    if count == 0:
        return []
    share = PANEL_FRACTION if count == 1 else SPLIT_PANELS_FRACTION / count
    return [max(40, 2 * int(round(height * share / 2)))] * count


def _layout(width: int, height: int, overlay: bool) -> tuple[int, int]:
    """(scene height, panel height) in pixels of a one-panel frame (no panel without `overlay`)."""
    heights = panel_heights(height, 1 if overlay else 0)
    _check_view_size(width, height, heights)
    return height - sum(heights), sum(heights)


def _check_view_size(width: int, height: int, heights: Sequence[int]) -> None:
    if heights and (width < 64 or height - sum(heights) < 16):
        raise ValueError(f"a {width}x{height} frame is too small for the indicator panel{'s' if len(heights) > 1 else ''} "
                         f"(at least 64x{sum(heights) + 16}); use overlay=False")


def _view_widths(width: int, count: int) -> list[int]:
    base, extra = divmod(width, count)
    return [base + (1 if i < extra else 0) for i in range(count)]


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask; the count of CPUs where there is none)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS, Windows
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------------------------
# Frames (the same code in this process and in every worker)


def _shared_span(views: Sequence[View]) -> tuple[float, float]:
    spans = [record_span(view.record) for view in views]
    return min(s for s, _ in spans), max(e for _, e in spans)


def _job_times(views, fps: float, speed: float, hold_s: float) -> tuple[list[float], list[int]]:
    """The frame times [s] to render and how many times each is written (the last held `hold_s`)."""
    span = _shared_span(views)
    last = max(float(view.record.time[-1]) for view in views)
    times = list(frame_times(views[0].record, fps, speed=speed, span=(span[0], last)))
    counts = [1] * len(times)
    held = int(round(hold_s * fps))
    if held:
        # The held frames show the records' very end (a failing step and its outcome banner),
        # which usually falls between two frame times.
        times.append(last)
        counts.append(held)
    return times, counts


def _build_view(view: View, width: int, height: int, span) -> tuple[int, list]:
    heights = panel_heights(height, len(view.panels))
    _check_view_size(width, height, heights)
    panels = [spec.build(view.record, width, h, span) for spec, h in zip(view.panels, heights)]
    return height - sum(heights), panels


def _caption(scene: np.ndarray, label: str, font) -> np.ndarray:
    from PIL import Image, ImageDraw

    image = Image.fromarray(scene)
    draw = ImageDraw.Draw(image)
    w = draw.textlength(label, font=font)
    h = font.getbbox("Ag")[3]
    draw.rectangle([3, 3, w + 11, h + 9], fill=(18, 20, 26))
    draw.text((7, 5), label, font=font, fill=_TEXT)
    return np.asarray(image)


def _frames(job: dict[str, Any], indices: Sequence[int]) -> Iterator[np.ndarray]:
    """The whole frames `indices` (increasing) of `job`, each (height, width, 3) uint8."""
    views, times = job["views"], job["times"]
    width, height = job["size"]
    widths = _view_widths(width, len(views))
    wanted = [times[i] for i in indices]
    scenes, panels, fonts = [], [], []
    for view, view_width in zip(views, widths):
        scene_height, built = _build_view(view, view_width, height, job["span"])
        scenes.append(render_frames(view.record, view.model, camera=view.camera, times=wanted,
                                    size=(view_width, scene_height), decorations=view.decorations))
        panels.append(built)
        fonts.append(_font(max(10, scene_height // 18)))
    try:
        for t in wanted:
            columns = []
            for j, view in enumerate(views):
                scene = next(scenes[j])
                if view.label:
                    scene = _caption(scene, view.label, fonts[j])
                column = np.concatenate([scene] + [panel.draw(float(t)) for panel in panels[j]], axis=0)
                if j:
                    column = column.copy()
                    column[:, :_SEPARATOR] = _AXIS
                columns.append(column)
            yield columns[0] if len(columns) == 1 else np.concatenate(columns, axis=1)
    finally:
        for generator in scenes:
            generator.close()


def _check_job(job: dict[str, Any]) -> None:
    """The job's one-line errors, raised here before any worker starts (no GL needed)."""
    width, height = job["size"]
    for view, view_width in zip(job["views"], _view_widths(width, len(job["views"]))):
        if len(view.record.time) == 0:
            raise ValueError("the record has no steps to render")
        scene_height, _ = _build_view(view, view_width, height, job["span"])
        check_scene(view.record, view.model, camera=view.camera, decorations=view.decorations)


# --------------------------------------------------------------------------------------------
# Workers


class _Worker:
    """A Python process rendering frames first, first + step, ... of a job and writing them raw
    to its stdout; a thread here keeps up to `_QUEUED_FRAMES` of them read ahead."""

    def __init__(self, job_file: Path, first: int, step: int, frame_bytes: int, environment) -> None:
        self.error_file = job_file.with_suffix(f".error{first}")
        code = "import sys, mjcsd.render.video as v; v._worker_main(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))"
        # A session of its own: Ctrl-C reaches this process only, which stops the workers itself.
        self.process = subprocess.Popen([sys.executable, "-c", code, str(job_file), str(first), str(step)],
                                        stdout=subprocess.PIPE, env=environment, start_new_session=True)
        self.frames: queue.Queue = queue.Queue(maxsize=_QUEUED_FRAMES)
        self._bytes = frame_bytes
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        stream = self.process.stdout
        while True:
            chunk = stream.read(self._bytes)
            if len(chunk) < self._bytes:
                self.frames.put(None)  # the worker finished or failed
                return
            self.frames.put(chunk)

    def next_frame(self) -> bytes:
        chunk = self.frames.get()
        if chunk is None:
            code = self.process.wait()
            why = self.error_file.read_text() if self.error_file.exists() else f"exit code {code}"
            raise RuntimeError(why)
        return chunk

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        self.process.stdout.close()


def _worker_main(job_file: str, first: int, step: int) -> None:
    """Entry point of a worker process (see `_Worker`): its one-line error goes to a file."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    out = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)  # anything printed goes to stderr, never into the frame stream
    try:
        job = pickle.loads(Path(job_file).read_bytes())
        _gl.require_rendering()
        for frame in _frames(job, range(first, len(job["times"]), step)):
            out.write(np.ascontiguousarray(frame).data)
    except BrokenPipeError:  # the parent stopped reading (it failed or was interrupted)
        sys.exit(1)
    except Exception as error:
        Path(job_file).with_suffix(f".error{first}").write_text(_gl._one_line(error))
        sys.exit(1)


def _worker_frames(job: dict[str, Any], workers: int, backend: str, in_process: bool) -> Iterator[np.ndarray]:
    """All frames of `job` in order, rendered by `workers` renderers using `backend`: where this
    process can render, it is one of them (frames 0, n, 2n, ...: one process fewer to start, one
    stream of frames fewer through a pipe) and `workers` - 1 processes draw the rest; else
    `workers` child processes draw them all."""
    width, height = job["size"]
    environment = dict(os.environ, MUJOCO_GL=backend)
    environment.pop("PYOPENGL_PLATFORM", None)  # mujoco sets it to match the backend
    here = _frames(job, range(0, len(job["times"]), workers)) if in_process else None
    with tempfile.TemporaryDirectory(prefix="mjcsd-render-") as folder:
        job_file = Path(folder) / "job.pickle"
        job_file.write_bytes(pickle.dumps(job))
        pool = {w: _Worker(job_file, w, workers, width * height * 3, environment)
                for w in range(1 if in_process else 0, workers)}
        try:
            for k in range(len(job["times"])):
                if k % workers == 0 and here is not None:
                    yield next(here)
                    continue
                try:
                    chunk = pool[k % workers].next_frame()
                except RuntimeError as error:
                    where = "a worker process" if in_process else "a child process"
                    raise RuntimeError(f"rendering with {backend} in {where} failed: {error}") from None
                yield np.frombuffer(chunk, dtype=np.uint8).reshape(height, width, 3)
        finally:
            if here is not None:
                here.close()
            for worker in pool.values():
                worker.stop()


# --------------------------------------------------------------------------------------------
# Videos


def ensure_ffmpeg() -> None:
    """Point mediapy at imageio-ffmpeg's binary where the system has no ffmpeg."""
    import mediapy

    if shutil.which("ffmpeg") is None:
        import imageio_ffmpeg

        mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


def render_views(views: Sequence[View], path, *, fps: float = DEFAULT_FPS, size: tuple[int, int] = DEFAULT_SIZE,
                 speed: float = 1.0, hold_s: float = 1.0, progress: bool = True, workers: int = 1) -> Path:
    """Replay `views` side by side on one time axis and write an H.264 MP4 to `path`; returns the path.

    `size` is the whole frame (width, height) in pixels, both even (H.264's 4:2:0 needs it),
    shared by the views left to right. `fps` frames per second of video, each `speed / fps`
    seconds of the records apart (real time at speed 1), from the earliest record's start to the
    latest one's last step, which is then held `hold_s` seconds so the outcome can be read.
    `workers` processes render the frames (1: this process); the file is the same whatever
    their number.  The file appears under its name only when complete.  Raises
    `RenderUnavailable` (one line) when no GL backend works.
    """
    views = list(views)
    if not views:
        raise ValueError("a video needs at least one view")
    width, height = _check_size(size)
    if width % 2 or height % 2:
        raise ValueError(f"H.264 needs an even width and height, got {width}x{height}")
    if not (math.isfinite(hold_s) and hold_s >= 0):
        raise ValueError(f"hold_s must be >= 0, got {hold_s!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    for view in views:
        if len(view.record.time) == 0:
            raise ValueError("the record has no steps to render")
    if width < 64 * len(views) and any(view.panels for view in views):
        raise ValueError(f"a {width} px wide frame is too narrow for {len(views)} views with panels (64 px each)")
    frame_times(views[0].record, fps, speed=speed)  # validates fps and speed before any work
    views = _shared_colour_scale(views)
    times, counts = _job_times(views, fps, speed, hold_s)
    job = {"views": views, "times": times, "size": (width, height), "span": _shared_span(views)}
    status = _gl.require_rendering()
    _check_job(job)
    path = Path(path)
    ensure_ffmpeg()
    workers = int(min(workers, len(times)))
    if status.in_process and workers == 1:
        frames = _frames(job, range(len(times)))
    else:
        frames = _worker_frames(job, workers, status.backend, status.in_process)
    _encode(frames, counts, path, fps=fps, size=(width, height), progress=progress,
            label=f"render {path.name}" + (f" ({workers} workers)" if workers > 1 else ""))
    return path


def _encode(frames: Iterator[np.ndarray], counts: Sequence[int], path: Path, *, fps: float, size, progress: bool,
            label: str) -> None:
    import mediapy

    width, height = size
    path.parent.mkdir(parents=True, exist_ok=True)
    # ffmpeg creates the temp file itself, so the video gets the usual permissions (umask).
    temporary = str(path.with_name(f".{path.stem}.{os.getpid()}-{os.urandom(4).hex()}.partial.mp4"))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=int(sum(counts)), desc=label, unit="frame", leave=False)
    try:
        with mediapy.VideoWriter(temporary, shape=(height, width), fps=fps, codec="h264",
                                 ffmpeg_args=_ENCODER_ARGUMENTS) as writer:
            for count, frame in zip(counts, frames):
                for _ in range(count):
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


def render_episode(record, model, path, *, camera, fps: float = DEFAULT_FPS,
                   size: tuple[int, int] = DEFAULT_SIZE, speed: float = 1.0, overlay: bool = True,
                   fault: str | None = None, title: str | None = None,
                   decorations: SceneDecorations | None = None, hold_s: float = 1.0,
                   progress: bool = True, workers: int = 1, ac1: AC1Panel | None = None,
                   spectrum: SpectrumPanel | None = None) -> Path:
    """Replay `record` on `model` and write an H.264 MP4 to `path`; returns the path.

    With `overlay` the bottom `PANEL_FRACTION` of the frame is the AC1 panel (`ac1`'s layout and
    emphasis; `fault` and `title` its text), and with `spectrum` the spectrogram beneath it (the
    two share `SPLIT_PANELS_FRACTION`).  The rest as `render_views`.
    """
    panels = []
    if overlay:
        panels.append(dataclasses.replace(ac1 or AC1Panel(), fault=fault, title=title))
        if spectrum is not None:
            panels.append(spectrum)
    view = View(record, model, camera, decorations, tuple(panels))
    return render_views([view], path, fps=fps, size=size, speed=speed, hold_s=hold_s, progress=progress,
                        workers=workers)


def render_side_by_side(left: View, right: View, path, **options) -> Path:
    """Two views in one video, left and right, synchronised on one time axis (`render_views`)."""
    return render_views([left, right], path, **options)
