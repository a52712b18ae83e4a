"""Videos of every kind, decoded and looked into: the parallel render equals the serial one,
the spectrogram, two records side by side, a log replayed (a synthetic one always, a real one
where the logs are present), Ctrl-C mid-render.  GL tests carry the `render` marker and skip
with the reason where no backend works; frames are tiny to keep the cost small."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mjcsd import render
from mjcsd.maths.sampling import aliased_frequency
from mjcsd.render import panels as panel_module
from mjcsd.render.replay import ReplaySettings, log_record

sys.path.insert(0, str(Path(__file__).parent))
from test_render import box_model, colour_pixels, decode, make_record, needs_gl  # noqa: E402

REPOSITORY = Path(__file__).resolve().parents[1]


def vibrating_record(n_steps=200, dt=0.005, tone_hz=37.0, rotor_hz=137.0, channels=("a", "b", "c", "d")):
    """A box record whose 'gyro' holds one tone and whose rotor 3 turns at `rotor_hz`."""
    record = make_record(n_steps=n_steps, dt=dt, channels=channels, x_of_t=lambda t: t - 0.5)
    rng = np.random.default_rng(0)
    record.log["body_rates"] = (np.sin(2 * np.pi * tone_hz * record.time)[:, None]
                                + 0.01 * rng.standard_normal((n_steps, 3)))
    record.log["rotor_speeds"] = np.full((n_steps, 4), 2 * np.pi * rotor_hz)
    return record


# ------------------------------------------------------------------------------------------
# Without GL


def test_aliased_frequency_is_where_an_fft_of_the_samples_peaks():
    rate = 250.0
    for frequency in (12.0, 137.0, 176.0, 330.0, 612.0):
        n = 1000
        samples = np.sin(2 * np.pi * frequency * np.arange(n) / rate)
        peak = np.fft.rfftfreq(n, 1 / rate)[np.argmax(np.abs(np.fft.rfft(samples)))]
        assert aliased_frequency(frequency, rate) == pytest.approx(peak, abs=rate / n)
        assert 0 <= aliased_frequency(frequency, rate) <= rate / 2
    np.testing.assert_allclose(aliased_frequency(np.array([100.0, 150.0, 260.0]), 250.0), [100.0, 100.0, 10.0])
    with pytest.raises(ValueError):
        aliased_frequency(10.0, 0.0)


def test_harmonic_lines_say_which_are_folded():
    lines = render.harmonic_lines(np.array([2 * np.pi * 100.0]), 250.0, (1, 2, 3))
    assert [bool(folded[0]) for _, _, folded in lines] == [False, True, True]
    assert [float(shown[0]) for _, shown, _ in lines] == pytest.approx([100.0, 50.0, 50.0])


def test_spectrogram_panel_shows_the_tone_where_it_is_and_the_rotor_line_folded():
    record = vibrating_record(n_steps=400, dt=0.005, tone_hz=60.0, rotor_hz=137.0)  # fs 200 Hz, 1P folds to 63
    panel = render.SpectrogramPanel(record, 320, 120, rotor=3, harmonics=(1,))
    assert panel.rate_hz == pytest.approx(200.0)
    image = panel.draw(2.0)
    x0, y0, x1, y1 = panel._box
    body = image[int(y0) + 2:int(y1) - 1, int(x0) + 2:int(x1) - 1].astype(int)
    # The brightest row of the spectrogram is the 60 Hz tone: rows map 0 .. 100 Hz bottom to top.
    brightness = body.sum(axis=2)[:, body.shape[1] // 2]
    row = int(np.argmax(brightness)) + int(y0) + 2
    frequency = (y1 - row) / (y1 - y0) * 100.0
    assert frequency == pytest.approx(60.0, abs=100.0 / 32 + 2)
    # The 1P line is drawn (its colour) near 200 - 137 = 63 Hz, and only after its first column.
    colour = (80, 230, 255)
    assert colour_pixels(image[int(y0):int(y1), int(x0):int(x1)], colour, 20) > 10
    assert colour_pixels(panel.draw(0.1)[int(y0):int(y1), int(x0):int(x1)], colour, 20) == 0
    np.testing.assert_array_equal(panel.draw(2.0), image)  # a function of t alone


def test_side_by_side_spectrograms_share_one_colour_scale():
    from mjcsd.render import video

    quiet, loud = vibrating_record(), vibrating_record()
    loud.log["body_rates"] = 100 * loud.log["body_rates"]
    views = [render.View(record, None, "side", panels=(render.SpectrumPanel(),)) for record in (quiet, loud)]
    shared = video._shared_colour_scale(views)
    tops = [view.panels[0].top_db for view in shared]
    assert tops[0] == tops[1] == pytest.approx(render.SpectrogramPanel(loud, 64, 40).top_db)
    assert render.SpectrogramPanel(quiet, 64, 40).top_db == pytest.approx(tops[0] - 40, abs=0.5)  # 100x: 40 dB
    assert video._shared_colour_scale(views[:1]) == views[:1]  # alone: its own scale


def test_spectrogram_panel_refuses_a_missing_signal():
    with pytest.raises(ValueError, match="no 'nope' log"):
        render.SpectrogramPanel(vibrating_record(), 320, 120, signal="nope")


def test_lanes_give_each_channel_its_own_strip():
    record = make_record(n_steps=100, channels=("a", "b", "c", "d"), ac1=np.full((100, 4), 0.5))
    panel = render.IndicatorPanel(record, 320, 160, layout="lanes")
    image = panel.draw(1.0)
    rows = [np.median(np.nonzero(np.all(np.abs(image.astype(int) - panel_module._COLOURS[j]) <= 30, axis=-1)
                                 [int(panel._box[1]):int(panel._box[3])])[0]) for j in range(4)]
    assert rows == sorted(rows) and min(np.diff(rows)) > 10  # four strips, top to bottom


class FakeLog:
    """A FlightLog-like log: hovering 1 m above the floor (NED z = -1), yawed 90 degrees, with a gap."""

    def __init__(self):
        t = np.concatenate([np.arange(0, 1.0, 0.002), np.arange(1.5, 2.5, 0.002)]) + 100.0
        self.time_s = t
        rng = np.random.default_rng(1)
        n = len(t)
        yaw = math.pi / 2
        self._columns = {"extPos[0]": np.full(n, 0.5), "extPos[1]": np.full(n, 0.2), "extPos[2]": np.full(n, -1.0),
                         "quat[0]": np.full(n, math.cos(yaw / 2)), "quat[1]": np.zeros(n), "quat[2]": np.zeros(n),
                         "quat[3]": np.full(n, math.sin(yaw / 2))}
        for i in range(4):
            self._columns[f"omega[{i}]"] = 1900 + 20 * rng.standard_normal(n)
        for i in range(3):
            self._columns[f"gyroADC[{i}]"] = np.sin(2 * np.pi * 80 * t) + 0.1 * rng.standard_normal(n)
        self.fields = tuple(self._columns)
        self.source, self.index = "fake.BFL", 0

    def column(self, name):
        return self._columns[name]

    def defined(self, name):
        return np.ones(len(self.time_s), dtype=bool)


def test_a_log_becomes_a_record_in_its_own_seconds_with_its_gap():
    record = log_record(FakeLog())
    assert record.time[0] == pytest.approx(100.0) and record.time[-1] == pytest.approx(102.498, abs=0.003)
    assert record.metadata["start_time_s"] == pytest.approx(100.0)
    (gap,) = record.metadata["gaps_s"]
    assert gap[0] == pytest.approx(100.998, abs=0.003) and gap[1] == pytest.approx(101.5)
    np.testing.assert_allclose(np.diff(record.time[record.time < 101]), 1 / 500)
    # NED 1 m up is world z = +1; north stays x, east becomes -y; yaw 90 deg about NED's down axis
    # is a quarter turn about the world's up axis the other way: S q S = (w, x, -y, -z).
    np.testing.assert_allclose(record.log["qpos"][0], [0.5, -0.2, 1.0, math.cos(math.pi / 4), 0, 0,
                                                      -math.sin(math.pi / 4)], atol=1e-12)
    # The indicator warms up again after the gap (D + W - 2 samples of NaN).
    after = record.time >= 101.5
    first = np.flatnonzero(after)[0]
    warm = 6 + 48 - 2
    assert np.isnan(record.ac1[first:first + warm]).all() and np.isfinite(record.ac1[first + warm]).all()
    assert record.outcome == "end of log" and record.log["spectrum"].shape == (len(record.time), 3)
    cropped = log_record(FakeLog(), ReplaySettings(start_s=101.6, alarm_threshold=-0.9))
    assert cropped.time[0] >= 101.6 and not cropped.metadata["gaps_s"]
    assert cropped.metadata["alarm_time_s"] == pytest.approx(cropped.time[warm])  # AC1 > -0.9 at once
    with pytest.raises(ValueError, match="no pos\\[0\\]"):
        log_record(FakeLog(), ReplaySettings(position="pos"))


# ------------------------------------------------------------------------------------------
# With GL


def panel_area_has(frame, top, colour, tolerance=30, minimum=5):
    return colour_pixels(frame[top:], colour, tolerance) >= minimum


@pytest.mark.render
def test_parallel_render_writes_the_serial_file(tmp_path):
    needs_gl()
    record = vibrating_record(n_steps=120, dt=0.01)
    options = dict(camera="side", fps=10, size=(128, 192), hold_s=0.2, progress=False,
                   spectrum=render.SpectrumPanel(rotor=3))
    serial = render.render_episode(record, box_model(), tmp_path / "serial.mp4", workers=1, **options)
    parallel = render.render_episode(record, box_model(), tmp_path / "parallel.mp4", workers=3, **options)
    serial_frames, _ = decode(serial)
    parallel_frames, meta = decode(parallel)
    assert len(serial_frames) == len(parallel_frames) == 13 + 2 and meta["size"] == (128, 192)
    for a, b in zip(serial_frames, parallel_frames):
        np.testing.assert_array_equal(a, b)
    assert serial.read_bytes() == parallel.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parallel.mp4", "serial.mp4"]
    with pytest.raises(ValueError, match="workers"):
        render.render_episode(record, box_model(), tmp_path / "x.mp4", workers=0, **options)


@pytest.mark.render
def test_spectrogram_video_draws_both_panels(tmp_path):
    needs_gl()
    record = vibrating_record(n_steps=200, dt=0.005)
    target = render.render_episode(record, box_model(), tmp_path / "spectrum.mp4", camera="side", fps=10,
                                   size=(160, 192), hold_s=0, progress=False, spectrum=render.SpectrumPanel(rotor=3))
    frames, meta = decode(target)
    assert len(frames) == 11 and meta["size"] == (160, 192)
    heights = render.panel_heights(192, 2)
    scene, ac1_top = 192 - sum(heights), 192 - sum(heights)
    spectrum_top = ac1_top + heights[0]
    last = frames[-1]
    assert panel_area_has(last[:spectrum_top], ac1_top, panel_module._COLOURS[3], 70, 3)  # the AC1 trace drawn last
    assert not panel_area_has(last[:spectrum_top], ac1_top, (80, 230, 255), 25)
    magma_bright = colour_pixels(last[spectrum_top:], (251, 252, 191), 60)  # the tone's bright line
    assert magma_bright > 5 and colour_pixels(frames[0][spectrum_top:], (251, 252, 191), 60) < magma_bright
    assert scene > 16


@pytest.mark.render
def test_side_by_side_shares_one_time_axis(tmp_path):
    needs_gl()
    short = make_record(n_steps=50, dt=0.01, x_of_t=lambda t: t - 0.5)  # 0.5 s
    long = make_record(n_steps=100, dt=0.01, x_of_t=lambda t: 0.5 - t)  # 1.0 s
    views = [render.View(record, box_model(), "side", label=name) for name, record in (("short", short), ("long", long))]
    target = render.render_side_by_side(*views, tmp_path / "pair.mp4", fps=10, size=(256, 128), hold_s=0,
                                        progress=False, workers=2)
    frames, meta = decode(target)
    assert len(frames) == 11 and meta["size"] == (256, 128)  # 0 .. 1.0 s: the longer record
    top = 128 - render.panel_heights(128, 1)[0]
    for half in (slice(0, 128), slice(128, 256)):
        assert panel_area_has(frames[-1][:, half], top, panel_module._COLOURS[0])
    # The short record holds its last step: its half stops changing after 0.5 s; the long one moves.
    left = [f[:top, :128].astype(int) for f in frames]
    right = [f[:top, 128:].astype(int) for f in frames]
    assert np.abs(left[10] - left[6]).mean() < 1.0 < np.abs(right[10] - right[6]).mean()


@pytest.mark.render
def test_a_replayed_log_video(tmp_path):
    needs_gl()
    import mujoco

    from mjcsd.assets import model_path
    from mjcsd.render.replay import replay_view

    record = log_record(FakeLog())
    model = mujoco.MjModel.from_xml_path(str(model_path("quadrotor")))
    target = render.render_views([replay_view(record, model)], tmp_path / "replay.mp4", fps=4, size=(160, 192),
                                 hold_s=0, progress=False, workers=2)
    frames, meta = decode(target)
    assert len(frames) == 10 and meta["size"] == (160, 192)  # 100.0 .. 102.25 s at 4 frames/s
    heights = render.panel_heights(192, 2)
    ac1_top = 192 - sum(heights)
    assert panel_area_has(frames[-1][:ac1_top + heights[0]], ac1_top, panel_module._COLOURS[2])  # rotor 3 lane
    gap = panel_module._GAP
    assert panel_area_has(frames[-1], ac1_top, gap, 4, 20)  # the gap is shaded


def real_logs() -> Path | None:
    for folder in (os.environ.get("MJCSD_REAL_LOGS"), REPOSITORY.parent / "shared" / "real-logs"):
        if folder and (Path(folder) / "LOG00262.BFL").is_file():
            return Path(folder)
    return None


def test_the_real_log_frames_are_ned():
    """Position z is negative in flight (NED, z down) and the replay puts the craft above the floor."""
    folder = real_logs()
    if folder is None:
        pytest.skip("real logs absent (../shared/real-logs or $MJCSD_REAL_LOGS)")
    from mjcsd.logs import read_log

    log = max(read_log(folder / "LOG00262.BFL"), key=len)
    omega = np.stack([log.column(f"omega[{i}]") for i in range(4)], axis=1)
    flying = omega.mean(axis=1) > 800
    assert np.median(log.column("extPos[2]")[flying]) < -0.5
    record = log_record(log, ReplaySettings(start_s=300.0, end_s=302.0))
    assert np.median(record.log["qpos"][:, 2]) > 0.5
    np.testing.assert_allclose(np.linalg.norm(record.log["qpos"][:, 3:], axis=1), 1.0, atol=1e-12)
    finite = record.ac1[np.isfinite(record.ac1)]
    assert finite.size and np.median(finite) > 0.9  # the logs' filtered omega: AC1 near 0.98 in flight


INTERRUPTED = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    import test_render as t
    from mjcsd import render
    record = t.make_record(n_steps=3000, dt=0.01)
    render.render_episode(record, t.box_model(), {target!r}, camera="side", fps=30, size=(64, 48),
                          overlay=False, hold_s=0, progress=False, workers=2)
""")


@pytest.mark.render
def test_ctrl_c_leaves_no_file(tmp_path):
    needs_gl()
    target = tmp_path / "long.mp4"
    script = INTERRUPTED.format(tests=str(Path(__file__).parent), target=str(target))
    child = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not any(p.name.endswith(".partial.mp4") for p in tmp_path.iterdir()):
        assert child.poll() is None and time.monotonic() < deadline, child.stderr.read() if child.poll() else "slow"
        time.sleep(0.05)
    time.sleep(0.5)
    child.send_signal(signal.SIGINT)
    child.wait(timeout=60)
    assert child.returncode != 0
    assert list(tmp_path.iterdir()) == []
