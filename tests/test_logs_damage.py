"""Damaged blackbox logs (bits flipped, bytes cut out, frames cut short, junk inserted, the file
truncated): read up to and around the damage, skipped frames counted, never a traceback.

What "good" means here.  The format has no checksum, so no reader can tell a flipped bit inside a
value that leaves its frame well formed; what a reader can do is never let damage spread: this
one reports a frame only when it is well formed, followed by the start of another frame, and (for
a P frame) in an unbroken chain back to a good I frame.  orangebox, the oracle, resynchronises
more loosely: after damage it goes on decoding P frames against a history that lost frames.  So
the comparison is on the frames both report, at the same byte offset: there every value must be
equal (as 32-bit values: orangebox does not wrap them to the field's 32 bits), and this reader
must report no frame orangebox does not (up to where orangebox stopped).
Against the undamaged log, damage that only moves bytes (cuts, insertions, truncation) must not
change values except in the rare damaged frame that is itself well formed (bounded below)."""

from __future__ import annotations

import numpy as np
import pytest

import _log_oracle as oracle
from mjcsd import logs
from mjcsd.logs import blackbox
from test_logs_synthetic import write_log

KINDS = ("flip", "cut", "short", "junk", "truncate")
PREFIX_BYTES = 120_000  # of each real log in the orangebox comparisons (orangebox reads ~200 kB/s)


def damage(data: bytes, start: int, rng: np.random.Generator, how: str) -> bytes:
    """`data` with damage of kind `how` after byte `start` (the header is left alone)."""
    out = bytearray(data)
    if how == "flip":
        for position in rng.integers(start, len(out), 8):
            out[position] ^= 1 << int(rng.integers(0, 8))
    elif how == "cut":
        position = int(rng.integers(start, len(out) - 2000))
        del out[position:position + int(rng.integers(1, 1500))]
    elif how == "short":  # frames cut short by a few bytes
        for position in sorted(rng.integers(start, len(out) - 10, 4), reverse=True):
            del out[position:position + int(rng.integers(1, 6))]
    elif how == "junk":
        for position in sorted(rng.integers(start, len(out), 4), reverse=True):
            out[position:position] = rng.integers(0, 256, int(rng.integers(1, 40))).astype(np.uint8).tobytes()
    elif how == "truncate":
        out = out[:int(rng.integers(start + 100, len(out)))]
    return bytes(out)


def _main_table(log, names):
    return np.stack([log.raw(name) for name in names], axis=1)


def _compare_with_orangebox(path):
    (log,) = logs.read_log(path)
    names, expected, offsets, ending = oracle.orangebox_decode(path)
    main = list(log.header["Field I name"])
    ours = _main_table(log, main)
    theirs = expected[:, :len(main)].astype(np.int64)
    mine = {int(offset): row for row, offset in enumerate(log.frame_offsets)}
    oracle_rows = {int(offset): row for row, offset in enumerate(offsets)}
    both = sorted(set(mine) & set(oracle_rows))
    for offset in both:  # as 32-bit values: orangebox does not wrap an unsigned field's negative value
        np.testing.assert_array_equal(ours[mine[offset]] & 0xFFFFFFFF, theirs[oracle_rows[offset]] & 0xFFFFFFFF,
                                      err_msg=f"frame at byte {offset} of {path.name}")
    horizon = offsets[-1] if ending != "end marker" and len(offsets) else np.inf
    only_mine = [offset for offset in mine if offset not in oracle_rows and offset <= horizon]
    assert not only_mine, f"frames orangebox does not report: {only_mine[:5]}"
    return log, len(both), len(oracle_rows)


@pytest.mark.parametrize("how", KINDS)
def test_damaged_real_log_agrees_with_orangebox(tmp_path, how):
    sources = oracle.require_real_logs()
    rng = np.random.default_rng(sum(map(ord, how)))
    for source in (sources[0], sources[-1]):
        data = source.read_bytes()
        _, start = blackbox.parse_header(data, 0)
        damaged = damage(data[:start + PREFIX_BYTES], start, rng, how)
        path = tmp_path / f"{how}-{source.name}"
        path.write_bytes(damaged)
        log, shared, reported = _compare_with_orangebox(path)
        assert shared > 0.8 * reported  # the damage costs a few frames, not the log
        assert not log.damage.ended  # the prefix has no end marker
        assert how == "truncate" or not log.damage.clean


@pytest.mark.parametrize("how", KINDS)
def test_damaged_synthetic_log_agrees_with_orangebox(tmp_path, how):
    data, _, _ = write_log(11, full=False, frames=300)
    _, start = blackbox.parse_header(data, 0)
    for seed in range(3):
        path = tmp_path / f"{how}{seed}.BFL"
        path.write_bytes(damage(data, start, np.random.default_rng(seed), how))
        _compare_with_orangebox(path)


def test_moved_bytes_change_no_value_but_in_rare_well_formed_frames(tmp_path):
    # Cuts, insertions, frames cut short and truncation move bytes but rewrite none: every frame
    # reported is the undamaged log's frame of the same loop iteration, except where a damaged
    # frame happens to stay well formed (then its P-frame successors inherit the error until the
    # next I frame, as in every reader of the format); bounded here at 1 % of the frames.
    data, names, truth = write_log(21, full=True, frames=600)
    _, start = blackbox.parse_header(data, 0)
    clean = np.array(truth["main"], np.int64)
    by_iteration = {int(iteration): row for row, iteration in enumerate(clean[:, 0])}
    reported = wrong = 0
    for seed in range(80):
        how = ("cut", "short", "junk", "truncate")[seed % 4]
        path = tmp_path / "moved.BBL"
        path.write_bytes(damage(data, start, np.random.default_rng(seed), how))
        (log,) = logs.read_log(path)
        table = _main_table(log, names)
        for row in table:
            reported += 1
            match = by_iteration.get(int(row[0]))
            wrong += match is None or not np.array_equal(clean[match], row)
    assert reported > 0.7 * 80 * len(clean)
    assert wrong <= 0.01 * reported, f"{wrong} of {reported} frames differ from the undamaged log"


def test_truncated_anywhere_reads_or_refuses_in_one_line(tmp_path):
    data, names, truth = write_log(5, full=True, frames=120)
    _, start = blackbox.parse_header(data, 0)
    path = tmp_path / "cut.BFL"
    for end in list(range(0, start + 40, 7)) + list(range(start + 40, len(data), 53)):
        path.write_bytes(data[:end])
        try:
            read = logs.read_log(path)
        except logs.LogError as error:
            assert "\n" not in str(error) and end < start + 1  # only a cut header is refused
            continue
        (log,) = read
        assert len(log) <= len(truth["main"])
        np.testing.assert_array_equal(_main_table(log, names), np.array(truth["main"][:len(log)], np.int64).reshape(len(log), len(names)))
        assert not log.damage.ended


def test_damage_is_counted_and_summarised(tmp_path):
    data, names, truth = write_log(8, full=True, frames=200)
    _, start = blackbox.parse_header(data, 0)
    frames = data[start:]
    middle = len(frames) // 2
    damaged = data[:start] + frames[:middle] + b"\x00junk\x01" + frames[middle + 3:]
    path = tmp_path / "junk.BFL"
    path.write_bytes(damaged)
    (log,) = logs.read_log(path)
    assert log.damage.unknown_bytes > 0 and log.damage.skipped_frames > 0 and log.damage.ended
    assert 0 < len(truth["main"]) - len(log) <= 2 * 32  # at most the frames up to the next I frames
    assert log.damage.summary().startswith("skipped: ")
    assert "no damage" == logs.Damage().summary()
