"""Offscreen videos of episodes and logs: replayed MuJoCo frames with live panels beneath.

Simulation runs at full speed without rendering; a video is made afterwards by *replay*: for each
video frame at time t = start + k * speed / fps, the model's `qpos` is set to the record's
latest step at or before t (`EpisodeRecord.log["qpos"]`), `mj_forward` places bodies and
tracking cameras, and MuJoCo's renderer draws the scene offscreen.  Beneath the scene, panels
drawn with Pillow show the indicator and the vibration up to t: the AC1 of each monitored
channel (one lane per channel or overlaid, the warm-up left blank), the time, the fault, an
early-warning monitor's threshold and alarm and, once it happens, the outcome; optionally the
spectrogram of the gyro or rotor speed with the damaged rotor's 1P lines and their aliases.

Layout: `mjcsd.render.panels` (the time axis and the AC1 panel, no GL), `.spectrum` (the
spectrogram panel), `.scene` (the MuJoCo scene and its decorations), `.video` (views side by
side, the worker processes that render on every core, the encoder, the atomic write),
`.replay` (a blackbox log as a record the same videos replay).  The command line is in
`mjcsd.cli.render` (``python -m mjcsd.cli.render``), `mjcsd.cli.replay` and `mjcsd.cli.side_by_side`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from mjcsd._gl import RenderUnavailable, render_available
from mjcsd.render.panels import (_COLOURS, _FAILURE, AC1_LAYOUTS, AC1_RANGE, DEFAULT_FPS, IndicatorPanel,  # noqa: F401
                                 _outcome_banner, frame_times, indicator_times, panel_frame, record_span, step_at)
from mjcsd.render.scene import OrbitCamera, SceneDecorations, check_scene, effectiveness_rgba, fast_visual, render_frames
from mjcsd.render.spectrum import SpectrogramPanel, harmonic_lines, sample_rate
from mjcsd.render.video import (DEFAULT_SIZE, PANEL_FRACTION, AC1Panel, SpectrumPanel, View, _layout,  # noqa: F401
                                ensure_ffmpeg, panel_heights, render_episode, render_side_by_side, render_views,
                                usable_cores)

__all__ = [
    "AC1Panel", "AC1_LAYOUTS", "AC1_RANGE", "DEFAULT_FPS", "DEFAULT_SIZE", "IndicatorPanel", "MAX_FPS",
    "MAX_VIDEO_SIDE", "OrbitCamera", "PANEL_FRACTION", "RenderUnavailable", "SceneDecorations", "SpectrogramPanel",
    "SpectrumPanel", "View", "check_scene", "effectiveness_rgba", "ensure_ffmpeg", "fast_visual", "frame_times",
    "harmonic_lines", "indicator_times", "panel_frame", "panel_heights", "record_span", "render_available",
    "render_episode", "render_frames", "render_side_by_side", "render_views", "renders_dir", "sample_rate",
    "step_at", "usable_cores", "video_path", "write_test_clip",
]

MAX_VIDEO_SIDE = 4096  # [px] a frame of 4096x4096 RGB is 48 MiB; larger ones exhaust memory at any length
MAX_FPS = 240.0  # [frames/s] each frame is a render of its own; more is a typing mistake


# --------------------------------------------------------------------------------------------
# Where videos go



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
