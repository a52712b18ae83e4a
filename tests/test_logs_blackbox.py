"""The blackbox reader against orangebox, an independent decoder, on the real logs: every field of
every frame equal, in order (the first frames of each log by default, every frame with -m slow),
and the reader's own promises: header typing, units, times, several logs in one file."""

from __future__ import annotations

import math

import numpy as np
import pytest

import _log_oracle as oracle
from mjcsd import logs

DEFAULT_FRAMES = 1200  # frames of each log compared in the default run (orangebox is slow)


def _compare(path, limit):
    names, expected, offsets, _ = oracle.orangebox_decode(path, limit=limit)
    (log,) = logs.read_log(path)
    assert list(log.fields) == list(names)
    count = len(expected)
    assert count > 0
    if limit is None:
        assert len(log) == count
    ours = np.stack([log.raw(name)[:count] for name in names], axis=1)
    assert ours.shape == expected.shape
    mismatch = np.argwhere(ours != expected.astype(np.int64))
    assert not len(mismatch), f"first mismatch at row {mismatch[0][0]}, field {names[mismatch[0][1]]}"
    np.testing.assert_array_equal(log.frame_offsets[:count], offsets)
    return log


@pytest.mark.parametrize("path", oracle.real_logs() or [None], ids=lambda p: p.name if p else "absent")
def test_real_log_equals_orangebox_on_its_first_frames(path):
    if path is None:
        oracle.require_real_logs()
    log = _compare(path, DEFAULT_FRAMES)
    assert log.damage.clean and log.damage.ended


@pytest.mark.slow
@pytest.mark.parametrize("path", oracle.real_logs() or [None], ids=lambda p: p.name if p else "absent")
def test_real_log_equals_orangebox_frame_for_frame(path):
    if path is None:
        oracle.require_real_logs()
    _compare(path, None)


def test_real_log_header_units_and_time():
    path = oracle.require_real_logs()[0]
    (log,) = logs.read_log(path)
    header = log.header
    assert header["Data version"] == 2 and header["I interval"] == 64 and header["P interval"] == 4
    assert header["gyro_scale"] == 1.0  # written as 0x3f800000, the bits of 1.0f
    assert header["motorOutput"] == [158, 2047] and isinstance(header["Firmware revision"], str)
    assert header["Field I name"][0] == "loopIteration"
    # time: microseconds over 1e6, increasing at about the logging rate
    np.testing.assert_array_equal(log.time_s, log.raw("time") * 1e-6)
    rate = 1.0 / np.median(np.diff(log.time_s))
    assert 480 < rate < 520
    # gyro: deg/s per count (gyro_scale 1), over 10 with blackbox_high_resolution
    high = 10.0 if header["blackbox_high_resolution"] else 1.0
    np.testing.assert_allclose(log.column("gyroADC[0]"), log.raw("gyroADC[0]") * math.pi / 180 / high)
    assert log.unit("gyroADC[0]") == "rad/s"
    # accelerometer: acc_1G counts are one standard gravity; in hover its norm is about 1 g
    acc = np.stack([log.column(f"accSmooth[{i}]") for i in range(3)], axis=1)
    assert log.unit("accSmooth[2]") == "m/s^2"
    omega = np.mean([log.column(f"omega[{i}]") for i in range(4)], axis=0)
    hover = omega > 800
    assert 8.0 < np.median(np.linalg.norm(acc[hover], axis=1)) < 12.0
    assert log.unit("omega[0]") == "rad/s" and 1800 < np.median(omega[hover]) < 2100
    # motors: fraction of the output range (negative for the stop command 0 a disarmed craft sends)
    motor = log.column("motor[0]")[hover]
    assert log.unit("motor[0]") == "1" and 0.2 < np.median(motor) < 0.9 and motor.max() <= 1.0
    # a field with no known scale is its raw value
    assert log.unit("loopIteration") == "raw"
    np.testing.assert_array_equal(log.column("loopIteration"), log.raw("loopIteration").astype(float))


def test_several_logs_in_one_file(tmp_path):
    paths = oracle.require_real_logs()[:2]
    data = [p.read_bytes() for p in paths]
    joined = tmp_path / "TWO.BFL"
    joined.write_bytes(data[0] + data[1])
    both = logs.read_log(joined)
    assert [log.index for log in both] == [0, 1]
    for log, path in zip(both, paths):
        (alone,) = logs.read_log(path)
        assert len(log) == len(alone) and log.damage.clean
        np.testing.assert_array_equal(log.raw("omega[0]"), alone.raw("omega[0]"))
    assert len(logs.select_log(joined, 1)) == len(both[1])
    with pytest.raises(logs.LogError, match="out of range"):
        logs.select_log(joined, 2)
