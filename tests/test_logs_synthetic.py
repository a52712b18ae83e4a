"""The blackbox decoder on logs written here (tests/_blackbox_writer.py, from Betaflight's writer)
that use every field encoding and predictor the format defines: every value read back exactly;
equal to orangebox where orangebox implements the encodings; the compiled decoder equal to its
plain-Python source; the variable-byte and tag readers on bytes worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

import _log_oracle as oracle
from _blackbox_writer import BlackboxWriter, Field
from mjcsd import logs
from mjcsd.logs import _blackbox_kernel as kernel
from mjcsd.logs import blackbox

HEADER = {"I interval": 32, "P interval": "1/2", "minthrottle": 1070, "vbatref": 4095, "motorOutput": "48,2047",
          "acc_1G": 2048, "gyro_scale": "0x3f800000", "Firmware revision": "Betaflight 4.5.0"}


def _main_fields(full: bool) -> list[Field]:
    fields = [Field("loopIteration", 0, 1, 6, 9, signed=0), Field("time", 0, 1, 2, 0, signed=0)]
    fields += [Field(f"a[{i}]", 0, 0, 1, 7) for i in range(3)]  # previous, tag2_3s32
    fields += [Field(f"b[{i}]", 0, 0, 3, 10 if full else 7) for i in range(3)]  # average2, tag2_3svariable
    fields += [Field(f"rcCommand[{i}]", 8, 0, 1, 8) for i in range(3)]  # 1500, tag8_4s16
    fields += [Field("rcCommand[3]", 4, 1, 1, 8, signed=0)]  # minthrottle
    fields += [Field("vbatLatest", 9, 3, 1, 0, signed=0)]  # vbatref, negative 14-bit
    fields += [Field("motor[0]", 11, 1, 3, 6, signed=0)]  # minimum motor output; tag8_8svb
    fields += [Field(f"motor[{i}]", 5, 0, 3, 6, signed=0) for i in range(1, 4)]  # motor[0]
    fields += [Field(f"c[{i}]", 0, 0, 2, 6) for i in range(6)]  # straight line; groups of 8 and 2
    fields += [Field("d", 0, 0, 1, 0), Field("e", 0, 0, 1, 6), Field("f", 0, 1, 0, 1, signed=0)]  # a group of 1
    if full:  # a tag8_8svb group that ends at the frame's last field (orangebox reads one field short)
        fields += [Field("g[0]", 0, 0, 1, 6), Field("g[1]", 0, 0, 1, 6)]
    return fields


SLOW = [Field("flightModeFlags", 0, 1, signed=0), Field("stateFlags", 0, 1, signed=0),
        Field("failsafePhase", 0, 7, signed=0), Field("rxSignalReceived", 0, 7, signed=0),
        Field("rxFlightChannelsValid", 0, 7, signed=0)]
HOME = [Field("GPS_home[0]", 0, 0), Field("GPS_home[1]", 0, 0)]
GPS = [Field("time", 10, 1, signed=0), Field("GPS_numSat", 0, 1, signed=0), Field("GPS_coord[0]", 7, 0),
       Field("GPS_coord[1]", 7, 0), Field("GPS_altitude", 0, 1, signed=0)]


def _step(rng, scale_choices=(0, 1, 3, 7, 30, 120, 2000, 40000, 3_000_000)):
    return int(rng.choice(scale_choices) * rng.choice([-1, 1]) * rng.random())


def write_log(seed: int = 0, *, full: bool = True, data_version: int = 2, frames: int = 600, jump_at: int | None = None):
    """A log's bytes and what it holds: {"main": rows, "kind": 0/1 per row, "slow": per row, "gps": per row}."""
    rng = np.random.default_rng(seed)
    fields = _main_fields(full)
    names = [f.name for f in fields]
    writer = BlackboxWriter(fields, slow=SLOW, gps=GPS, home=HOME, data_version=data_version, header=HEADER)
    out = bytearray(writer.header_bytes())
    if full:  # orangebox needs an I frame right after the header (it reads the header up to one)
        out += writer.event_sync_beep(123456)
    values = {name: 0 for name in names}
    values.update({"time": 5_000_000, "vbatLatest": 4000, "motor[0]": 1000, "rcCommand[3]": 1500})
    truth = {"main": [], "kind": [], "slow": [], "gps": []}
    slow = gps = None
    iteration = 0
    for n in range(frames):
        if n == 1 and not full:
            out += writer.event_sync_beep(123456)
        if n == 1:
            out += writer.gps_home([int(rng.integers(-900_000_000, 900_000_000)) for _ in HOME])
        if n % 37 == 3:
            slow = [int(rng.integers(0, 2**31)), int(rng.integers(0, 2**20)), int(rng.integers(0, 3)),
                    int(rng.integers(0, 2)), int(rng.integers(0, 200))]
            out += writer.slow(slow)
        if n % 23 == 5:
            gps = [writer.last_main_time + int(rng.integers(0, 500)), int(rng.integers(0, 30)),
                   writer.home_values[0] + _step(rng), writer.home_values[1] + _step(rng), int(rng.integers(0, 10**5))]
            out += writer.gps(gps)
        if n == 300:
            out += writer.event_flight_mode(5, 1)
            out += writer.event_adjustment_float(3, 0.25)
        if n == jump_at:  # a pause in the log without its resume event: iteration and time jump
            iteration += 32 * 1000
            values["time"] += 60_000_000
        values["loopIteration"] = iteration
        values["time"] += 1000 + int(rng.integers(-40, 40))
        for name in names[2:]:
            if name in ("vbatLatest",):
                values[name] = 4095 - int(rng.integers(0, 4000))
            elif name == "f":
                values[name] = int(rng.integers(0, 2**32))
            elif name == "rcCommand[3]":  # unsigned; below minthrottle its I-frame residual wraps
                values[name] = int(np.clip(values[name] + _step(rng, (0, 1, 5, 60, 400)), 1000, 2000))
            elif name.startswith("rcCommand"):
                values[name] = int(np.clip(values[name] + _step(rng, (0, 1, 5, 60, 900, 9000)), -30000, 30000))
            elif name.startswith("motor"):
                values[name] = int(np.clip(values[name] + _step(rng, (0, 1, 5, 60, 400)), 48, 2047))
            else:
                values[name] = int(np.clip(values[name] + _step(rng), -2**30, 2**30))
        row = [values[name] for name in names]
        intra = iteration % HEADER["I interval"] == 0
        out += writer.intra(row) if intra else writer.inter(row)
        truth["main"].append(row)
        truth["kind"].append(0 if intra else 1)
        truth["slow"].append(slow)
        truth["gps"].append(None if gps is None else gps[1:])
        iteration += 2  # P interval 1/2: every other loop iteration is logged
    out += writer.event_log_end()
    return bytes(out), names, truth


def _check_against_truth(log, names, truth):
    assert log.damage.clean and log.damage.ended, log.damage
    assert len(log) == len(truth["main"])
    np.testing.assert_array_equal(np.stack([log.raw(n) for n in names], 1), np.array(truth["main"], np.int64))
    np.testing.assert_array_equal(log.frame_kinds, truth["kind"])
    for k, field in enumerate(SLOW):
        expected = np.array([row[k] if row else 0 for row in truth["slow"]], np.int64)
        np.testing.assert_array_equal(log.raw(field.name), expected)
        np.testing.assert_array_equal(log.defined(field.name), [row is not None for row in truth["slow"]])
    for k, field in enumerate(GPS[1:]):
        expected = np.array([row[k] if row else 0 for row in truth["gps"]], np.int64)
        np.testing.assert_array_equal(log.raw(field.name), expected)


@pytest.mark.parametrize("data_version", [1, 2])
@pytest.mark.parametrize("seed", [0, 1])
def test_every_encoding_and_predictor_reads_back(tmp_path, seed, data_version):
    data, names, truth = write_log(seed, full=True, data_version=data_version)
    path = tmp_path / "LOG.BBL"
    path.write_bytes(data)
    (log,) = logs.read_log(path)
    _check_against_truth(log, names, truth)
    assert [event["name"] for event in log.events] == ["sync beep", "flight mode", "inflight adjustment", "log end"]
    assert log.events[0]["row"] == 0 and log.events[1]["row"] == 300
    assert log.events[2]["value"] == 0.25 and log.events[2]["function"] == 3
    assert log.events[1]["flags"] == 5 and log.events[0]["beep_time_s"] == pytest.approx(0.123456)
    # units from the header: time in s; motors as the fraction of motorOutput's range
    np.testing.assert_allclose(log.time_s, np.array(truth["main"])[:, 1] * 1e-6)
    np.testing.assert_allclose(log.column("motor[2]"), (log.raw("motor[2]") - 48) / (2047 - 48))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_synthetic_log_equals_orangebox(tmp_path, seed):
    data, names, truth = write_log(seed, full=False, data_version=2, frames=300)
    path = tmp_path / "LOG.BFL"
    path.write_bytes(data)
    (log,) = logs.read_log(path)
    _check_against_truth(log, names, truth)
    field_names, expected, offsets, ending = oracle.orangebox_decode(path)
    assert ending == "end marker"
    assert list(field_names) == list(log.fields)
    ours = np.stack([log.raw(n) for n in field_names], 1)
    np.testing.assert_array_equal(ours, expected.astype(np.int64))
    np.testing.assert_array_equal(log.frame_offsets, offsets)


def test_a_jump_without_its_event_costs_one_i_interval(tmp_path):
    # The I frame after the jump is rejected (it jumps too far from the last good frame) with its
    # P frames; the next I frame agrees with it, and the log goes on from there.
    data, names, truth = write_log(6, full=True, frames=200, jump_at=96)
    path = tmp_path / "JUMP.BBL"
    path.write_bytes(data)
    (log,) = logs.read_log(path)
    assert log.damage.intra_jumps == 1 and log.damage.unanchored == 15 and log.damage.corrupt == 0
    expected = np.array(truth["main"], np.int64)
    kept = np.r_[0:96, 112:200]
    np.testing.assert_array_equal(np.stack([log.raw(n) for n in names], 1), expected[kept])


def test_several_synthetic_logs_in_a_txt_file(tmp_path):
    parts = [write_log(seed, frames=80) for seed in (3, 4, 5)]
    path = tmp_path / "LOG00001.TXT"
    path.write_bytes(b"".join(data for data, _, _ in parts))
    read = logs.read_log(path)
    assert len(read) == 3
    for log, (_, names, truth) in zip(read, parts):
        _check_against_truth(log, names, truth)


_PLAIN_DECODE = """
import sys, numpy as np
from mjcsd.logs import blackbox
samples = np.load(sys.argv[1], allow_pickle=False)
out = {}
for key in samples.files:
    data = samples[key].tobytes()
    header, start = blackbox.parse_header(data, 0)
    decoded = blackbox.decode(data[start:], header)
    for name, value in decoded.items():
        if name != "definitions":
            out[f"{key}/{name}"] = value
np.savez(sys.argv[2], **out)
"""


@pytest.mark.skipif(not kernel.NUMBA_AVAILABLE, reason="numba is not installed: only the Python decoder runs")
def test_compiled_decoder_equals_its_python_source(tmp_path):
    # The reference: the same source run as plain Python, every helper too (NUMBA_DISABLE_JIT in
    # a fresh interpreter), on a clean, a damaged and a truncated log.
    import os
    import subprocess
    import sys

    data, names, truth = write_log(7, frames=200)
    damaged = bytearray(data)
    rng = np.random.default_rng(7)
    for position in rng.integers(len(data) // 4, len(data), 12):
        damaged[position] ^= 1 << int(rng.integers(0, 8))
    samples = {"clean": data, "damaged": bytes(damaged), "cut": data[: len(data) * 2 // 3]}
    np.savez(tmp_path / "in.npz", **{k: np.frombuffer(v, np.uint8) for k, v in samples.items()})
    subprocess.run([sys.executable, "-c", _PLAIN_DECODE, str(tmp_path / "in.npz"), str(tmp_path / "out.npz")],
                   check=True, timeout=300, env={**os.environ, "NUMBA_DISABLE_JIT": "1"})
    plain = np.load(tmp_path / "out.npz")
    for key, sample in samples.items():
        header, start = blackbox.parse_header(sample, 0)
        compiled = blackbox.decode(sample[start:], header)
        assert compiled["damage"].any() or key == "clean"
        for name, value in compiled.items():
            if name != "definitions":
                np.testing.assert_array_equal(value, plain[f"{key}/{name}"], err_msg=f"{key}: {name}")


def _read(function, *data):
    buffer = np.frombuffer(bytes(data), np.uint8)
    return function(buffer, 0, len(buffer))


def test_variable_byte_integers_by_hand():
    assert _read(kernel._read_unsigned_vb, 0x96, 0x01) == (150, 2)  # 0x16 + (1 << 7)
    assert _read(kernel._read_unsigned_vb, 0xFF, 0xFF, 0xFF, 0xFF, 0x0F) == (0xFFFFFFFF, 5)
    assert _read(kernel._read_unsigned_vb, 0xFF, 0xFF, 0xFF, 0xFF, 0x1F)[1] == kernel.OVERFLOW  # 33 bits
    assert _read(kernel._read_unsigned_vb, 0x80, 0x80, 0x80, 0x80, 0x80)[1] == kernel.OVERFLOW  # 6 bytes
    assert _read(kernel._read_unsigned_vb, 0x80)[1] == kernel.OVERRUN
    assert [kernel._zigzag(v) for v in (0, 1, 2, 3, 0xFFFFFFFF)] == [0, -1, 1, -2, -2**31]


def test_tag_encodings_by_hand():
    values = np.zeros(8, np.int64)

    def tag(function, *data, **kw):
        buffer = np.frombuffer(bytes(data), np.uint8)
        end = function(buffer, 0, len(buffer), values, *kw.values())
        return end, list(values[:4])

    # tag2_3s32: 2-bit fields 01 11 10 -> 1, -1, -2; 4-bit (ss=01) 0x47, 0x9F -> 7, -7, -1
    assert tag(kernel._read_tag2_3s32, 0b00011110)[0] == 1 and list(values[:3]) == [1, -1, -2]
    assert tag(kernel._read_tag2_3s32, 0x47, 0x9F)[0] == 2 and list(values[:3]) == [7, -7, -1]
    # 32-bit form: sizes 1, 2, 4 bytes (selector bits 00, 01, 11 from the low end) -> -1, 0x1234, -2
    end, _ = tag(kernel._read_tag2_3s32, 0xC0 | 0b110100, 0xFF, 0x34, 0x12, 0xFE, 0xFF, 0xFF, 0xFF)
    assert end == 8 and list(values[:3]) == [-1, 0x1234, -2]
    # tag8_4s16 v2: selector fields 4-bit, 8-bit, 16-bit, zero (01 10 11 00 from the low end):
    # nibble 0x3 then the 8-bit 0x9C split over two bytes, then 16-bit 0x1234 nibble-shifted
    end, got = tag(kernel._read_tag8_4s16, 0b00111001, 0x39, 0xC1, 0x23, 0x40, data_version=2)
    assert end == 5 and got == [3, -100, 0x1234, 0]
    # tag2_3svariable 5/5/4 bits: a = -3, b = 9, c = -8
    a, b, c = -3, 9, -8
    first = 0x40 | ((a & 0x1F) << 1) | ((b & 0x1F) >> 4)
    second = ((b & 0x0F) << 4) | (c & 0x0F)
    assert tag(kernel._read_tag2_3svariable, first, second)[0] == 2 and list(values[:3]) == [a, b, c]


@pytest.mark.parametrize("line, message", [
    ("H Field P encoding:", "uses encoding 4"),  # Cleanflight's Elias delta: not read
    ("H Field I predictor:", "uses predictor 12"),
])
def test_a_header_this_reader_cannot_follow_is_refused_in_one_line(tmp_path, line, message):
    data, names, _ = write_log(1, frames=20)
    head, rest = data.split(line.encode(), 1)
    values, tail = rest.split(b"\n", 1)
    values = values.split(b",")
    values[3] = b"4" if "encoding" in line else b"12"
    path = tmp_path / "odd.BFL"
    path.write_bytes(head + line.encode() + b",".join(values) + b"\n" + tail)
    with pytest.raises(logs.LogError, match=message) as error:
        logs.read_log(path)
    assert "\n" not in str(error.value)
