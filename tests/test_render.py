"""Tests of mjcsd.render and mjcsd._gl: the panel and helpers without GL, frames and videos with it.

GL tests carry the `render` marker and skip with `render_available()`'s reason where no backend
works.  Videos are decoded with imageio-ffmpeg's reader, independently of the mediapy writer.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mjcsd import _gl, render
from mjcsd.cli import render as video_flags
from mjcsd.episode import EpisodeRecord, IndicatorSettings

REPOSITORY = Path(__file__).resolve().parents[1]

# A box on a free joint over a checker floor, seen by a fixed camera: enough to see motion.
BOX_SCENE = """
<mujoco>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".1 .2 .3" width="64" height="64"/>
    <material name="grid" texture="grid" texrepeat="4 4"/>
  </asset>
  <worldbody>
    <light pos="0 -1 3" dir="0 0.3 -1" diffuse="1 1 1"/>
    <geom type="plane" size="3 3 .1" material="grid"/>
    <body name="box" pos="0 0 0.3">
      <freejoint/>
      <geom name="box" type="box" size=".15 .15 .15" rgba="1 0.15 0.1 1"/>
    </body>
    <camera name="side" pos="0 -2.5 0.55" xyaxes="1 0 0 0 0.1 1"/>
  </worldbody>
</mujoco>
"""


def make_record(n_steps=100, dt=0.01, *, channels=("u",), ac1=None, failure_time_s=None,
                x_of_t=None, duration_s=None) -> EpisodeRecord:
    """A synthetic record: the box moves along x as `x_of_t(t)`; AC1 as given (default a ramp)."""
    t = dt * np.arange(1, n_steps + 1)
    qpos = np.zeros((n_steps, 7))
    qpos[:, 2] = 0.3
    qpos[:, 3] = 1.0
    qpos[:, 0] = x_of_t(t) if x_of_t is not None else 0.0
    if ac1 is None:
        ac1 = np.tile(np.linspace(-0.2, 0.9, n_steps)[:, None], (1, len(channels)))
        ac1[:20] = np.nan  # warm-up
    monitored = np.zeros((n_steps, len(channels)))
    failed = failure_time_s is not None
    return EpisodeRecord(
        outcome="escaped" if failed else "stable", nominal_outcome="stable", failure_time_s=failure_time_s,
        failure_reason="escaped" if failed else None, time=t, log={"qpos": qpos}, monitored=monitored,
        ac1=np.asarray(ac1, dtype=float), indicator=IndicatorSettings(2, 8, tuple(channels)), seed=0,
        duration_s=float(duration_s if duration_s is not None else t[-1]), wall_time_s=0.0)


def colour_pixels(image: np.ndarray, colour, tolerance=30) -> int:
    return int(np.sum(np.all(np.abs(image.astype(int) - np.asarray(colour)) <= tolerance, axis=-1)))


def red_mask(frame):
    f = frame.astype(int)
    return (f[..., 0] > 100) & (f[..., 0] > 2 * f[..., 1]) & (f[..., 0] > 2 * f[..., 2])


def blue_mask(frame):
    f = frame.astype(int)
    return (f[..., 2] > 100) & (f[..., 2] > 2 * f[..., 0])


def needs_gl():
    available, reason = render.render_available()
    if not available:
        pytest.skip(reason)
    if not _gl.backend_status().in_process:
        pytest.skip(f"frames render only in a child process here: {reason}")


def box_model():
    import mujoco

    return mujoco.MjModel.from_xml_string(BOX_SCENE)


def decode(path: Path):
    """Frames of a video and its metadata, decoded by imageio-ffmpeg (not by the writer)."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(chunk, dtype=np.uint8).reshape(height, width, 3) for chunk in reader]
    return frames, meta


# ------------------------------------------------------------------------------------------
# Without GL


def test_frame_times_are_real_time_and_cover_the_record():
    record = make_record(n_steps=200, dt=0.01)  # ends at 2.0 s
    times = render.frame_times(record, 30)
    assert len(times) == 61 and times[0] == 0 and times[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(np.diff(times), 1 / 30)
    assert np.diff(render.frame_times(record, 30, speed=2.0))[0] == pytest.approx(2 / 30)
    with pytest.raises(ValueError, match="fps"):
        render.frame_times(record, 0)


def test_replay_picks_the_latest_step_at_or_before_the_frame_time():
    record = make_record(n_steps=10, dt=0.1)  # steps end at 0.1, 0.2, ... 1.0 s
    np.testing.assert_array_equal(render.step_at(record, [0.0, 0.1, 0.15, 0.2, 0.99, 5.0]), [0, 0, 0, 1, 8, 9])


def test_panel_is_a_pure_function_of_record_and_time():
    record = make_record(channels=("a", "b"))
    first = render.panel_frame(record, 0.5, (320, 96), fault="rotor 3 LOE 20 %")
    again = render.panel_frame(record, 0.5, (320, 96), fault="rotor 3 LOE 20 %")
    assert first.shape == (96, 320, 3) and first.dtype == np.uint8
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, render.panel_frame(record, 0.9, (320, 96), fault="rotor 3 LOE 20 %"))


def test_panel_does_not_depend_on_the_order_frames_are_drawn():
    # The panel caches whole blocks of trace; a frame must still depend on t alone.
    rng = np.random.default_rng(3)
    ac1 = np.clip(0.5 + 0.3 * rng.standard_normal((700, 2)), -1, 1)
    ac1[:30] = np.nan
    ac1[300:340, 1] = np.nan  # a gap inside the run
    record = make_record(n_steps=700, dt=0.004, channels=("a", "b"), ac1=ac1)
    times = render.frame_times(record, 30)
    panel = render.IndicatorPanel(record, 320, 96)
    in_order = [panel.draw(float(t)) for t in times]
    for k in (0, 3, 40, len(times) - 1, 10):  # fresh panels, and the same panel going back in time
        np.testing.assert_array_equal(render.IndicatorPanel(record, 320, 96).draw(float(times[k])), in_order[k])
        np.testing.assert_array_equal(panel.draw(float(times[k])), in_order[k])


def test_panel_trace_grows_with_time_and_is_blank_in_the_warm_up():
    record = make_record(channels=("u",))  # AC1 NaN for the first 20 steps (0.2 s)
    colour = render._COLOURS[0]
    panel = render.IndicatorPanel(record, 320, 120)
    x0, y0, x1, y1 = panel._box

    def trace(t):
        return colour_pixels(panel.draw(t)[y0 + 1:y1, x0 + 1:x1], colour)

    assert trace(0.15) == 0  # the legend's value is '--' and the plot is empty
    counts = [trace(t) for t in (0.3, 0.6, 1.0)]
    assert 0 < counts[0] < counts[1] < counts[2]


def test_panel_axis_is_linear_in_ac1():
    # Constant AC1 levels equally spaced in value must land equally spaced in pixel rows.
    rows = []
    for level in (-0.2, 0.3, 0.8):
        record = make_record(ac1=np.full((100, 1), level))
        image = render.panel_frame(record, 1.0, (320, 120))
        ys, _ = np.nonzero(np.all(np.abs(image.astype(int) - render._COLOURS[0]) <= 30, axis=-1)[40:])
        rows.append(np.median(ys))
    assert rows[0] > rows[1] > rows[2]  # higher AC1 is higher up
    assert rows[0] - rows[1] == pytest.approx(rows[1] - rows[2], abs=1.5)


def test_outcome_banner_appears_only_once_the_outcome_is_known():
    failed = make_record(failure_time_s=0.6, n_steps=60, duration_s=1.0)
    assert render._outcome_banner(failed, 0.5) is None
    text, colour = render._outcome_banner(failed, 0.6)
    assert text == "ESCAPED at 0.60 s" and colour == render._FAILURE
    red_before = colour_pixels(render.panel_frame(failed, 0.5, (320, 96)), render._FAILURE, 10)
    red_after = colour_pixels(render.panel_frame(failed, 0.6, (320, 96)), render._FAILURE, 10)
    assert red_after > red_before + 50
    stable = make_record(n_steps=50)
    assert render._outcome_banner(stable, 0.3) is None
    assert render._outcome_banner(stable, 0.5)[0] == "STABLE"


def test_panel_refuses_sizes_it_cannot_draw():
    with pytest.raises(ValueError, match="too small"):
        render.panel_frame(make_record(), 0.5, (30, 20))


def test_effectiveness_colour_goes_from_healthy_to_red():
    healthy = (0.8, 0.8, 0.8, 0.5)
    np.testing.assert_allclose(render.effectiveness_rgba(1.0, healthy), healthy)
    full_loss = render.effectiveness_rgba(0.0, healthy)
    assert full_loss[0] > 0.9 and full_loss[1] < 0.2
    half = render.effectiveness_rgba(0.5, healthy)
    np.testing.assert_allclose(half, (np.asarray(healthy) + full_loss) / 2)
    with pytest.raises(ValueError):
        render.effectiveness_rgba(1.2)


def test_video_path_names_experiment_parameters_and_seed():
    path = render.video_path("quad_lemniscate", {"loe": 0.2, "rotor": 3}, 7)
    assert path.name == "quad_lemniscate_loe0.2_rotor3_seed7.mp4"
    assert path.parent == REPOSITORY / "renders"
    odd = render.video_path("cart pole", {"d/x": "a b"}, 0)
    assert odd.name == "cart-pole_d-xa-b_seed0.mp4"
    assert render.video_path("x", {}, 1, override="elsewhere/v.mp4") == Path("elsewhere/v.mp4")


def test_video_arguments_for_single_runs_and_sweeps():
    single = argparse.ArgumentParser()
    video_flags.add_video_arguments(single, default_on=True, cameras=("chase", "wide"), default_camera="chase")
    args = single.parse_args([])
    assert video_flags.video_request(args) and args.size == (640, 480) and args.fps == 30 and args.camera == "chase"
    args = single.parse_args(["--no-video", "--size", "320x240", "--fps", "24", "--video", "a.mp4"])
    assert not video_flags.video_request(args) and args.size == (320, 240) and args.video == "a.mp4"
    for bad in (["--size", "641x480"], ["--size", "big"], ["--fps", "0"], ["--camera", "nope"]):
        with pytest.raises(SystemExit) as exit_info:
            single.parse_args(bad)
        assert exit_info.value.code == 2
    sweep = argparse.ArgumentParser()
    video_flags.add_video_arguments(sweep, default_on=False)
    assert video_flags.video_seeds(sweep.parse_args([]), [4, 5, 6]) == []
    assert video_flags.video_seeds(sweep.parse_args(["--video-seeds", "2"]), [4, 5, 6]) == [4, 5]


def test_backend_fallback_logic(monkeypatch):
    """EGL failing here: OSMesa is tried in a child only when MUJOCO_GL was ours to choose."""
    monkeypatch.setattr(_gl, "_probe_here", lambda: "EGLError: no display")
    monkeypatch.setattr(_gl, "probe_in_subprocess", lambda backend: None if backend == "osmesa" else "no")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    try:
        monkeypatch.setattr(_gl, "ASKED", None)
        _gl.backend_status.cache_clear()
        status = _gl.backend_status()
        assert status.available and status.backend == "osmesa" and not status.in_process
        monkeypatch.setattr(_gl, "ASKED", "egl")  # the user's explicit choice: no other backend
        _gl.backend_status.cache_clear()
        available, reason = _gl.render_available()
        assert not available and "libosmesa6" in reason and "\n" not in reason
        with pytest.raises(_gl.RenderUnavailable, match="libegl1 libopengl0 libgl1-mesa-dri"):
            render.render_episode(make_record(), None, "never.mp4", camera=0)
    finally:
        _gl.backend_status.cache_clear()


NO_GL_SCRIPT = textwrap.dedent("""
    import sys
    import mjcsd
    from mjcsd import render
    available, reason = render.render_available()
    assert not available, reason
    import mujoco  # simulation still works
    model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size=".1"/></body></worldbody></mujoco>')
    data = mujoco.MjData(model)
    for _ in range(10):
        mujoco.mj_step(model, data)
    assert data.qpos[2] < 0
    print("REASON", reason)
""")


def run_without_gl(**environment):
    env = dict(os.environ, **environment)
    env.pop("PYOPENGL_PLATFORM", None)
    return subprocess.run([sys.executable, "-c", NO_GL_SCRIPT], env=env, capture_output=True, text=True,
                          timeout=120, cwd=REPOSITORY)


def test_disabled_gl_still_imports_and_simulates_and_says_what_to_install():
    done = run_without_gl(MUJOCO_GL="disable")
    assert done.returncode == 0, done.stderr
    assert "libegl1 libopengl0 libgl1-mesa-dri" in done.stdout and "libosmesa6" in done.stdout
    assert "Traceback" not in done.stdout + done.stderr


def test_backend_check_command_exits_1_with_the_reason_when_nothing_renders():
    env = dict(os.environ, MUJOCO_GL="disable")
    done = subprocess.run([sys.executable, "-m", "mjcsd.cli.render"], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 1
    assert done.stdout.startswith("cannot render: ") and "libosmesa6" in done.stdout and not done.stderr


@pytest.mark.skipif(not _gl.missing_libraries("osmesa"), reason="libOSMesa is installed here")
def test_a_missing_backend_library_does_not_break_import_mujoco():
    # Without mjcsd's guard, MUJOCO_GL=osmesa and no libOSMesa make `import mujoco` fail in PyOpenGL.
    done = run_without_gl(MUJOCO_GL="osmesa")
    assert done.returncode == 0, done.stderr
    assert "cannot load libOSMesa" in done.stdout


def test_invalid_backend_name_is_a_reason_not_a_crash():
    env = dict(os.environ, MUJOCO_GL="invalid")
    script = "import mjcsd.render as r; print(r.render_available())"
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "False" in done.stdout and "invalid" in done.stdout and "unset MUJOCO_GL" in done.stdout


# ------------------------------------------------------------------------------------------
# With GL


@pytest.mark.render
def test_frames_are_not_blank_and_follow_the_body():
    needs_gl()
    model = box_model()
    record = make_record(x_of_t=lambda t: 1.5 * (t - 0.5))
    frames = list(render.render_frames(record, model, camera="side", times=[0.0, 0.5, 1.0], size=(96, 64)))
    for frame in frames:
        assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
        assert frame.std() > 5 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
    assert np.abs(frames[0].astype(int) - frames[2]).mean() > 2
    # The red box is left of centre at the start and right of it at the end.
    columns = [np.nonzero(red_mask(f))[1].mean() for f in frames]
    assert columns[0] < columns[1] < columns[2]
    again = next(render.render_frames(record, model, camera="side", times=[0.0], size=(96, 64)))
    np.testing.assert_array_equal(again, frames[0])


@pytest.mark.render
def test_orbit_camera_tracking_a_body_keeps_it_in_view():
    needs_gl()
    import pickle

    model = box_model()
    record = make_record(x_of_t=lambda t: 1.5 * (t - 0.5))
    follow = render.OrbitCamera(distance=2.0, azimuth=90, elevation=-10, track_body="box")
    assert pickle.loads(pickle.dumps(follow)) == follow  # can travel to a child process
    frames = list(render.render_frames(record, model, camera=follow, times=[0.0, 1.0], size=(96, 64)))
    columns = [np.nonzero(red_mask(f))[1].mean() for f in frames]
    assert abs(columns[0] - columns[1]) < 3  # the camera moved with the box
    fixed = render.OrbitCamera(lookat=(0, 0, 0.3), distance=2.0, azimuth=90, elevation=-10)
    frames = list(render.render_frames(record, model, camera=fixed, times=[0.0, 1.0], size=(96, 64)))
    columns = [np.nonzero(red_mask(f))[1].mean() for f in frames]
    assert columns[1] - columns[0] > 20
    with pytest.raises(ValueError, match="no body named 'nope'"):
        next(render.render_frames(record, model, camera=render.OrbitCamera(track_body="nope"), times=[0.0],
                                  size=(96, 64)))


@pytest.mark.render
def test_decorations_are_drawn():
    needs_gl()
    model = box_model()
    record = make_record()
    plain = next(render.render_frames(record, model, camera="side", times=[0.5], size=(96, 64)))
    path = np.stack([np.linspace(-1.5, 1.5, 30), np.zeros(30), np.full(30, 1.0)], axis=1)
    decorations = render.SceneDecorations(reference_path=path, geom_rgba={"box": (0.1, 0.2, 1.0, 1.0)},
                                          reference_rgba=(0.0, 1.0, 0.0, 1.0), line_width=3)
    decorated = next(render.render_frames(record, model, camera="side", times=[0.5], size=(96, 64),
                                          decorations=decorations))
    green = lambda f: int(np.sum((f[..., 1] > 150) & (f[..., 0] < 90) & (f[..., 2] < 90)))
    assert red_mask(decorated).sum() < red_mask(plain).sum() - 50  # the red box is now blue
    assert blue_mask(decorated).sum() > blue_mask(plain).sum() + 50
    assert green(decorated) > green(plain) + 30
    marked = next(render.render_frames(record, model, camera="side", times=[0.5], size=(96, 64),
                                       decorations=render.SceneDecorations(marker_body="box", marker_radius=0.4)))
    assert np.abs(marked.astype(int) - plain).sum(axis=-1).astype(bool).sum() > 200  # a halo round the box
    with pytest.raises(ValueError, match="no body named"):
        next(render.render_frames(record, model, camera="side", times=[0.5], size=(96, 64),
                                  decorations=render.SceneDecorations(marker_body="nope")))
    with pytest.raises(ValueError, match="no geom named"):
        next(render.render_frames(record, model, camera="side", times=[0.5], size=(96, 64),
                                  decorations=render.SceneDecorations(geom_rgba={"nope": (1, 0, 0, 1)})))
    with pytest.raises(ValueError, match="no camera named 'nope'.*side"):
        next(render.render_frames(record, model, camera="nope", times=[0.5], size=(96, 64)))


@pytest.mark.render
def test_video_has_the_asked_frame_count_and_size(tmp_path):
    needs_gl()
    record = make_record(n_steps=100, dt=0.01, x_of_t=lambda t: t - 0.5)  # 1.0 s
    target = tmp_path / "clip.mp4"
    out = render.render_episode(record, box_model(), target, camera="side", fps=10, size=(128, 96), hold_s=0.5,
                                progress=False)
    assert out == target and target.exists()
    frames, meta = decode(target)
    assert meta["codec"] == "h264" and meta["size"] == (128, 96) and meta["fps"] == pytest.approx(10)
    assert len(frames) == 11 + 5  # 0, 0.1, ..., 1.0 s, then the last frame held 0.5 s
    assert np.abs(frames[0].astype(int) - frames[10]).mean() > 1  # the box moved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]  # no temp file left


@pytest.mark.render
def test_held_end_shows_the_outcome_of_a_failure_between_frames(tmp_path):
    needs_gl()
    record = make_record(n_steps=53, dt=0.01, failure_time_s=0.53, duration_s=1.0)  # frames at 0.5, 0.6 s
    target = tmp_path / "failed.mp4"
    render.render_episode(record, box_model(), target, camera="side", fps=10, size=(256, 192), hold_s=0.3,
                          progress=False)
    frames, _ = decode(target)
    assert len(frames) == 6 + 3
    panel_top = 192 - render._layout(256, 192, True)[1]
    banner = [colour_pixels(f[panel_top:], render._FAILURE, 40) for f in frames]
    assert banner[5] < 20 < min(banner[6:])  # at 0.5 s not yet failed; the held end says so
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.render
def test_video_is_written_whole_or_not_at_all(tmp_path):
    needs_gl()
    target = tmp_path / "clip.mp4"
    with pytest.raises(ValueError, match="even"):
        render.render_episode(make_record(), box_model(), target, camera="side", size=(127, 96))
    record = make_record()
    record.log["qpos"] = record.log["qpos"][:, :3]  # wrong shape: fails after the writer opened
    with pytest.raises(ValueError, match="nq=7"):
        render.render_episode(record, box_model(), target, camera="side", size=(64, 64), overlay=False,
                              progress=False)
    with pytest.raises(ValueError, match="too small for the indicator panel"):
        render.render_episode(make_record(), box_model(), target, camera="side", size=(64, 48))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.render
def test_rendering_in_a_child_process(tmp_path, monkeypatch):
    """The fallback path: this process cannot render, a child with another MUJOCO_GL can."""
    needs_gl()
    backend = os.environ["MUJOCO_GL"]
    monkeypatch.setattr(_gl, "backend_status", lambda: _gl.BackendStatus(True, backend, False, "test"))
    target = tmp_path / "child.mp4"
    render.render_episode(make_record(n_steps=50), box_model(), target, camera="side", fps=10, size=(64, 48),
                          hold_s=0, overlay=False, progress=False)
    frames, meta = decode(target)
    assert len(frames) == 6 and meta["size"] == (64, 48)
    broken = make_record(n_steps=50)
    broken.log["qpos"] = broken.log["qpos"][:, :3]
    with pytest.raises(ValueError, match="record qpos has shape"):  # checked here, before any child starts
        render.render_episode(broken, box_model(), tmp_path / "broken.mp4", camera="side", size=(64, 48),
                              overlay=False, progress=False)
    # An error only the child meets comes back as one line naming the backend.
    from mjcsd.render import video

    monkeypatch.setattr(video, "check_scene", lambda *args, **kwargs: None)
    with pytest.raises(RuntimeError, match="child process failed: ValueError: record qpos has shape"):
        render.render_episode(broken, box_model(), tmp_path / "broken.mp4", camera="side", size=(64, 48),
                              overlay=False, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["child.mp4"]


SCENES = {"assets/quadrotor/scene.xml": ("chase", "wide"), "assets/cartpole/scene.xml": ("fixed", "track")}


@pytest.mark.render
@pytest.mark.parametrize("scene", sorted(SCENES))
def test_the_project_scenes_render_from_each_camera(scene):
    needs_gl()
    import mujoco

    if not (REPOSITORY / scene).exists():
        pytest.skip(f"{scene} is not in this checkout")
    model = mujoco.MjModel.from_xml_path(str(REPOSITORY / scene))
    keyframe = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, keyframe, 0)
    record = make_record(n_steps=10)
    record.log["qpos"] = np.tile(keyframe.qpos, (10, 1))
    for camera in SCENES[scene]:
        frame = next(render.render_frames(record, model, camera=camera, times=[0.0], size=(80, 60)))
        assert frame.std() > 3, f"{scene} from {camera} is blank"


def test_a_healthy_rotor_keeps_the_propeller_colour_of_the_quadrotor_model():
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(REPOSITORY / "assets" / "quadrotor" / "scene.xml"))
    prop = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "rotor3_prop")
    material = model.geom_matid[prop]
    colour = model.mat_rgba[material] if material >= 0 else model.geom_rgba[prop]
    np.testing.assert_allclose(render.effectiveness_rgba(1.0), colour, atol=1e-6)


@pytest.mark.render
def test_mujoco_imported_before_mjcsd_still_renders(tmp_path):
    """MUJOCO_GL unset and mujoco first: its default (GLFW) has no display here, so a child renders."""
    needs_gl()
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    script = textwrap.dedent(f"""
        import mujoco
        import sys
        sys.path.insert(0, {str(REPOSITORY / 'tests')!r})
        import test_render as t
        from mjcsd import render
        print(render.render_available())
        render.render_episode(t.make_record(n_steps=20), t.box_model(), {str(tmp_path / 'first.mp4')!r},
                              camera="side", fps=10, size=(64, 48), overlay=False, hold_s=0, progress=False)
    """)
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=180,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    frames, _ = decode(tmp_path / "first.mp4")
    assert len(frames) == 3


def test_an_invalid_mujoco_gl_still_simulates_and_says_what_to_set():
    done = run_without_gl(MUJOCO_GL="nonsense")
    assert done.returncode == 0, done.stderr
    assert "MUJOCO_GL='nonsense' is not a backend MuJoCo knows" in done.stdout
    assert "unset MUJOCO_GL, or set it to egl or osmesa" in done.stdout
    assert "Traceback" not in done.stdout + done.stderr


def test_missing_libraries_are_named_once(monkeypatch):
    """When the start-up check found every backend's libraries missing, they are not probed (and named) again."""
    problem = "egl: cannot load libEGL, libGL/libOpenGL; osmesa: cannot load libOSMesa"
    monkeypatch.setattr(_gl, "_STARTUP_PROBLEM", problem)
    monkeypatch.setattr(_gl, "ASKED", None)
    monkeypatch.setenv("MUJOCO_GL", "disable")

    def probed(backend):
        raise AssertionError(f"{backend} probed again")

    monkeypatch.setattr(_gl, "probe_in_subprocess", probed)
    try:
        _gl.backend_status.cache_clear()
        available, reason = _gl.render_available()
    finally:
        _gl.backend_status.cache_clear()
    assert not available
    assert reason.count("libOSMesa") == 1 and reason.count("libEGL") == 1 and "libosmesa6" in reason
