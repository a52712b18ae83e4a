"""The blackbox frame decoder: one pass over a log's bytes, compiled with numba where it loads.

`decode_frames` walks the frame stream of one log (the bytes after its header) and writes every
frame it accepts into preallocated tables; `mjcsd.logs.blackbox` builds the definitions it reads
and turns the tables into a `FlightLog`.  The functions are plain Python over numpy arrays and
integers, so without numba they run unchanged (slowly): the same source is the plain reference
the tests compare the compiled decoder against, value for value.

The format, as Betaflight writes it (``src/main/blackbox/blackbox.c``, ``blackbox_encoding.c``)
and as its reference readers read it (blackbox-log-viewer's ``flightlog_parser.js`` and
``decoders.js``; blackbox-tools' ``parser.c``): a frame is one marker byte (``I`` intra, ``P``
inter, ``S`` slow, ``G`` GPS, ``H`` GPS home, ``E`` event) and its fields, each read with its
field's encoding and then corrected by its predictor (``docs/logs.md`` lists both).  Each value
is then wrapped to 32 bits, signed or unsigned as its field's ``signed`` header says, as the
firmware's int32_t/uint32_t arithmetic does (a throttle below ``minthrottle`` is written as a
wrapped unsigned residual; without the wrap it would read back as 2^32 too much).

What counts as a good frame (the reference viewer's rules, plus two stricter ones, marked *):

- it decodes without running past the end of the data, is at most `MAX_FRAME_BYTES` long, and
  the byte after it starts a frame (a marker) or is the end of the data;
- * no variable-byte integer in it is longer than 32 bits (a writer never emits one) and no
  negative-14-bit value exceeds 14 bits;
- an I frame's loop iteration and time do not go back and do not jump forward by more than
  `MAX_ITERATION_JUMP` / `MAX_TIME_JUMP_US` from the last good main frame; * unless the I frame
  before it was rejected so and the two agree (then the jump is real, or the old anchor wrong);
- a P frame is only good in an unbroken chain of good frames back to a good I frame (its
  predictors need the two frames before it) and within the same jumps;
- * a G frame whose fields are predicted from the GPS home needs a good H frame before it.

A frame that fails the first two rules is corrupt: the decoder resumes the search one byte after
its marker (so that a cut-short frame does not hide the start of the next one), and the main
stream is broken until the next good I frame.  Bytes that start no frame are skipped, counted.

Length: about 700 lines in one file on purpose: numba caches each kernel keyed on its own file
only, so the decoder and every field reader it calls stay in this file, where a change to any of
them recompiles `decode_frames` (`mjcsd.flight.kernel`, "Caching").
"""

from __future__ import annotations

import numpy as np

try:  # numba is a dependency, but a broken install must not break the package: fall back to Python
    import numba

    NUMBA_AVAILABLE = True
except Exception:  # pragma: no cover - exercised only without numba
    numba = None
    NUMBA_AVAILABLE = False


def _njit(function):
    return numba.njit(cache=True)(function) if NUMBA_AVAILABLE else function


# Frame kinds, the row index into the definition tables.
KIND_I, KIND_P, KIND_S, KIND_G, KIND_H = 0, 1, 2, 3, 4
KIND_E = 5
MARKERS = b"IPSGHE"  # the marker byte of each kind, in that order

# Field encodings (Betaflight's FLIGHT_LOG_FIELD_ENCODING_*).
ENC_SIGNED_VB = 0
ENC_UNSIGNED_VB = 1
ENC_NEG_14BIT = 3
ENC_TAG8_8SVB = 6
ENC_TAG2_3S32 = 7
ENC_TAG8_4S16 = 8
ENC_NULL = 9
ENC_TAG2_3SVARIABLE = 10
ENCODINGS = {
    ENC_SIGNED_VB: "signed variable byte",
    ENC_UNSIGNED_VB: "unsigned variable byte",
    ENC_NEG_14BIT: "negative 14-bit",
    ENC_TAG8_8SVB: "tag8_8svb",
    ENC_TAG2_3S32: "tag2_3s32",
    ENC_TAG8_4S16: "tag8_4s16",
    ENC_NULL: "null",
    ENC_TAG2_3SVARIABLE: "tag2_3svariable",
}
GROUP_SIZE = {ENC_TAG2_3S32: 3, ENC_TAG2_3SVARIABLE: 3, ENC_TAG8_4S16: 4}  # fixed groups

# Field predictors (FLIGHT_LOG_FIELD_PREDICTOR_*).
PRED_ZERO = 0
PRED_PREVIOUS = 1
PRED_STRAIGHT_LINE = 2
PRED_AVERAGE_2 = 3
PRED_MINTHROTTLE = 4
PRED_MOTOR_0 = 5
PRED_INC = 6
PRED_HOME_COORD = 7
PRED_1500 = 8
PRED_VBATREF = 9
PRED_LAST_MAIN_FRAME_TIME = 10
PRED_MINMOTOR = 11
PREDICTORS = {
    PRED_ZERO: "none",
    PRED_PREVIOUS: "previous",
    PRED_STRAIGHT_LINE: "straight line",
    PRED_AVERAGE_2: "average of the previous two",
    PRED_MINTHROTTLE: "minthrottle",
    PRED_MOTOR_0: "motor[0]",
    PRED_INC: "increment",
    PRED_HOME_COORD: "GPS home coordinate",
    PRED_1500: "1500",
    PRED_VBATREF: "vbatref",
    PRED_LAST_MAIN_FRAME_TIME: "last main frame time",
    PRED_MINMOTOR: "minimum motor output",
}

# Event types (FLIGHT_LOG_EVENT_*) the decoder reads; any other is a corrupt frame.
EVENT_SYNC_BEEP = 0
EVENT_INFLIGHT_ADJUSTMENT = 13
EVENT_LOGGING_RESUME = 14
EVENT_DISARM = 15
EVENT_FLIGHT_MODE = 30
EVENT_LOG_END = 255
END_OF_LOG = b"End of log\x00"  # what follows a LOG_END event (blackbox.c writes the NUL too)

# The reference viewer's limits (flightlog_parser.js): longer frames, or jumps past these from the
# last good main frame, are damage.
MAX_FRAME_BYTES = 256
MAX_ITERATION_JUMP = 500 * 10
MAX_TIME_JUMP_US = 10 * 1000000

# Header constants handed to the decoder, by index.
C_MINTHROTTLE, C_VBATREF, C_MINMOTOR, C_MOTOR0_INDEX, C_I_INTERVAL, C_P_NUM, C_P_DENOM, C_DATA_VERSION = range(8)
C_MAX_FRAME, C_ITER_INDEX, C_TIME_INDEX, C_GPS_NEEDS_HOME, C_GPS_NEEDS_TIME = range(8, 13)
N_CONSTANTS = 13

# Damage counters, by index (mjcsd.logs.Damage names them).
D_CORRUPT, D_UNKNOWN_BYTES, D_INTRA_JUMP, D_INTER_JUMP, D_INTER_UNANCHORED = range(5)
D_GPS_UNANCHORED, D_ENDED, D_END_OFFSET = range(5, 8)
N_DAMAGE = 8

# Reader results below zero: why a read failed.
OVERRUN = -1  # the frame runs past the end of the data
OVERFLOW = -2  # an integer longer than the writer can emit


@_njit
def _read_unsigned_vb(data, pos, end):
    """An unsigned variable-byte integer (7 bits a byte, low first, high bit = more follow)."""
    result = np.int64(0)
    shift = 0
    for _ in range(5):
        if pos >= end:
            return np.int64(0), OVERRUN
        byte = np.int64(data[pos])
        pos += 1
        result |= (byte & 0x7F) << shift
        if byte < 128:
            if result > 0xFFFFFFFF:
                return np.int64(0), OVERFLOW
            return result, pos
        shift += 7
    return np.int64(0), OVERFLOW


@_njit
def _zigzag(value):
    return (value >> 1) ^ -(value & 1)


@_njit
def _sign_extend(value, bits):
    value &= (np.int64(1) << bits) - 1
    if value & (np.int64(1) << (bits - 1)):
        value -= np.int64(1) << bits
    return value


@_njit
def _read_byte(data, pos, end):
    if pos >= end:
        return np.int64(0), OVERRUN
    return np.int64(data[pos]), pos + 1


@_njit
def _read_little(data, pos, end, count):
    """`count` bytes, little-endian, sign-extended."""
    value = np.int64(0)
    for k in range(count):
        byte, pos = _read_byte(data, pos, end)
        if pos < 0:
            return value, pos
        value |= byte << (8 * k)
    return _sign_extend(value, 8 * count), pos


@_njit
def _read_tag2_3s32(data, pos, end, values):
    lead, pos = _read_byte(data, pos, end)
    if pos < 0:
        return pos
    selector = lead >> 6
    if selector == 0:  # three 2-bit fields in the lead byte
        values[0] = _sign_extend(lead >> 4, 2)
        values[1] = _sign_extend(lead >> 2, 2)
        values[2] = _sign_extend(lead, 2)
    elif selector == 1:  # 4-bit fields: one in the lead byte, two in the next
        values[0] = _sign_extend(lead, 4)
        byte, pos = _read_byte(data, pos, end)
        if pos < 0:
            return pos
        values[1] = _sign_extend(byte >> 4, 4)
        values[2] = _sign_extend(byte, 4)
    elif selector == 2:  # 6-bit fields, one a byte
        values[0] = _sign_extend(lead, 6)
        byte, pos = _read_byte(data, pos, end)
        if pos < 0:
            return pos
        values[1] = _sign_extend(byte, 6)
        byte, pos = _read_byte(data, pos, end)
        if pos < 0:
            return pos
        values[2] = _sign_extend(byte, 6)
    else:  # 8, 16, 24 or 32 bits each, sizes in the lead byte's low 6 bits, first field lowest
        for k in range(3):
            value, pos = _read_little(data, pos, end, ((lead >> (2 * k)) & 0x03) + 1)
            if pos < 0:
                return pos
            values[k] = value
    return pos


@_njit
def _read_tag2_3svariable(data, pos, end, values):
    lead, pos = _read_byte(data, pos, end)
    if pos < 0:
        return pos
    selector = lead >> 6
    if selector == 0:  # 2 bits each
        values[0] = _sign_extend(lead >> 4, 2)
        values[1] = _sign_extend(lead >> 2, 2)
        values[2] = _sign_extend(lead, 2)
    elif selector == 1:  # 5, 5 and 4 bits: ss11 1112 2222 3333
        byte, pos = _read_byte(data, pos, end)
        if pos < 0:
            return pos
        values[0] = _sign_extend(lead >> 1, 5)
        values[1] = _sign_extend(((lead & 0x01) << 4) | (byte >> 4), 5)
        values[2] = _sign_extend(byte, 4)
    elif selector == 2:  # 8, 7 and 7 bits: ss11 1111 1122 2222 2333 3333
        byte2, pos = _read_byte(data, pos, end)
        if pos < 0:
            return pos
        byte3, pos = _read_byte(data, pos, end)
        if pos < 0:
            return pos
        values[0] = _sign_extend(((lead & 0x3F) << 2) | (byte2 >> 6), 8)
        values[1] = _sign_extend(((byte2 & 0x3F) << 1) | (byte3 >> 7), 7)
        values[2] = _sign_extend(byte3, 7)
    else:
        for k in range(3):
            value, pos = _read_little(data, pos, end, ((lead >> (2 * k)) & 0x03) + 1)
            if pos < 0:
                return pos
            values[k] = value
    return pos


@_njit
def _read_tag8_4s16(data, pos, end, values, data_version):
    """Four fields after a selector byte (2 bits each: 0, 4, 8 or 16 bits): the data version's layout."""
    selector, pos = _read_byte(data, pos, end)
    if pos < 0:
        return pos
    if data_version < 2:
        return _read_tag8_4s16_v1(data, pos, end, values, selector)
    return _read_tag8_4s16_v2(data, pos, end, values, selector)


@_njit
def _read_tag8_4s16_v1(data, pos, end, values, selector):
    # Version 1: 4-bit fields come in pairs in one byte (low nibble first), 16-bit little-endian.
    k = 0
    while k < 4:
        kind = selector & 0x03
        if kind == 0:
            values[k] = 0
        elif kind == 1:
            byte, pos = _read_byte(data, pos, end)
            if pos < 0:
                return pos
            values[k] = _sign_extend(byte, 4)
            k += 1
            selector >>= 2
            if k < 4:
                values[k] = _sign_extend(byte >> 4, 4)
        elif kind == 2:
            byte, pos = _read_byte(data, pos, end)
            if pos < 0:
                return pos
            values[k] = _sign_extend(byte, 8)
        else:
            value, pos = _read_little(data, pos, end, 2)
            if pos < 0:
                return pos
            values[k] = value
        selector >>= 2
        k += 1
    return pos


@_njit
def _read_tag8_4s16_v2(data, pos, end, values, selector):
    # Version 2: nibble-packed, high nibble first, 16-bit values high byte first.
    nibble = 0
    buffer = np.int64(0)
    for k in range(4):
        kind = selector & 0x03
        if kind == 0:
            values[k] = 0
        elif kind == 1:
            if nibble == 0:
                buffer, pos = _read_byte(data, pos, end)
                if pos < 0:
                    return pos
                values[k] = _sign_extend(buffer >> 4, 4)
                nibble = 1
            else:
                values[k] = _sign_extend(buffer, 4)
                nibble = 0
        elif kind == 2:
            if nibble == 0:
                byte, pos = _read_byte(data, pos, end)
                if pos < 0:
                    return pos
                values[k] = _sign_extend(byte, 8)
            else:
                high = (buffer & 0x0F) << 4
                buffer, pos = _read_byte(data, pos, end)
                if pos < 0:
                    return pos
                values[k] = _sign_extend(high | (buffer >> 4), 8)
        else:
            if nibble == 0:
                byte1, pos = _read_byte(data, pos, end)
                if pos < 0:
                    return pos
                byte2, pos = _read_byte(data, pos, end)
                if pos < 0:
                    return pos
                values[k] = _sign_extend((byte1 << 8) | byte2, 16)
            else:
                byte1, pos = _read_byte(data, pos, end)
                if pos < 0:
                    return pos
                byte2, pos = _read_byte(data, pos, end)
                if pos < 0:
                    return pos
                values[k] = _sign_extend(((buffer & 0x0F) << 12) | (byte1 << 4) | (byte2 >> 4), 16)
                buffer = byte2
        selector >>= 2
    return pos


@_njit
def _read_signed_vb(data, pos, end):
    value, pos = _read_unsigned_vb(data, pos, end)
    return _zigzag(value), pos


@_njit
def _predict(predictor, value, index, current, previous, previous2, has_previous, constants, home,
             last_time):
    if predictor == PRED_ZERO:
        return value
    if predictor == PRED_PREVIOUS:
        return value + previous[index] if has_previous else value
    if predictor == PRED_STRAIGHT_LINE:
        return value + 2 * previous[index] - previous2[index] if has_previous else value
    if predictor == PRED_AVERAGE_2:
        if not has_previous:
            return value
        total = previous[index] + previous2[index]
        return value + (total // 2 if total >= 0 else -((-total) // 2))  # C's division: toward zero
    if predictor == PRED_MINTHROTTLE:
        return value + constants[C_MINTHROTTLE]
    if predictor == PRED_MOTOR_0:
        return value + current[constants[C_MOTOR0_INDEX]]
    if predictor == PRED_HOME_COORD:
        return value + home[index]
    if predictor == PRED_1500:
        return value + 1500
    if predictor == PRED_VBATREF:
        return value + constants[C_VBATREF]
    if predictor == PRED_LAST_MAIN_FRAME_TIME:
        return value + last_time
    if predictor == PRED_MINMOTOR:
        return value + constants[C_MINMOTOR]
    return value  # not reached: the header check refuses unknown predictors


@_njit
def _wrap32(value, signed):
    value &= 0xFFFFFFFF
    if signed and value >= 0x80000000:
        value -= 0x100000000
    return value


@_njit
def _read_fields(data, pos, end, count, encoding, predictor, signed, current, previous, previous2, has_previous,
                 skipped, constants, home, last_time, values):
    """Decode one frame's `count` fields into `current`; the position after it, or a failure code."""
    data_version = constants[C_DATA_VERSION]
    i = 0
    while i < count:
        if predictor[i] == PRED_INC:  # not stored: one more than the previous frame's, plus skipped ones
            current[i] = _wrap32(skipped + 1 + (previous[i] if has_previous else 0), signed[i])
            i += 1
            continue
        kind = encoding[i]
        group = 1
        if kind == ENC_SIGNED_VB:
            value, pos = _read_unsigned_vb(data, pos, end)
            values[0] = _zigzag(value)
        elif kind == ENC_UNSIGNED_VB:
            value, pos = _read_unsigned_vb(data, pos, end)
            values[0] = value
        elif kind == ENC_NEG_14BIT:
            value, pos = _read_unsigned_vb(data, pos, end)
            if pos >= 0 and value >= (1 << 14):
                pos = OVERFLOW
            values[0] = -_sign_extend(value, 14)
        elif kind == ENC_TAG8_8SVB:
            j = i + 1
            while j < i + 8 and j < count and encoding[j] == ENC_TAG8_8SVB:
                j += 1
            group = j - i
            if group == 1:
                value, pos = _read_unsigned_vb(data, pos, end)
                values[0] = _zigzag(value)
            else:
                header, pos = _read_byte(data, pos, end)
                for k in range(group):
                    values[k] = 0
                    if pos >= 0 and (header >> k) & 1:
                        value, pos = _read_unsigned_vb(data, pos, end)
                        values[k] = _zigzag(value)
        elif kind == ENC_TAG2_3S32:
            group = 3
            pos = _read_tag2_3s32(data, pos, end, values)
        elif kind == ENC_TAG2_3SVARIABLE:
            group = 3
            pos = _read_tag2_3svariable(data, pos, end, values)
        elif kind == ENC_TAG8_4S16:
            group = 4
            pos = _read_tag8_4s16(data, pos, end, values, data_version)
        else:  # ENC_NULL (the header check refuses unknown encodings)
            values[0] = 0
        if pos < 0:
            return pos
        for k in range(group):
            current[i + k] = _wrap32(_predict(predictor[i + k], values[k], i + k, current, previous, previous2,
                                              has_previous, constants, home, last_time), signed[i + k])
        i += group
    return pos


@_njit
def _is_marker(byte):
    return byte == 73 or byte == 80 or byte == 83 or byte == 71 or byte == 72 or byte == 69


@_njit
def _kind_of(byte):
    if byte == 73:
        return KIND_I
    if byte == 80:
        return KIND_P
    if byte == 83:
        return KIND_S
    if byte == 71:
        return KIND_G
    if byte == 72:
        return KIND_H
    if byte == 69:
        return KIND_E
    return -1


@_njit
def _should_have_frame(iteration, constants):
    return ((iteration % constants[C_I_INTERVAL] + constants[C_P_NUM] - 1) % constants[C_P_DENOM]
            < constants[C_P_NUM])


@_njit
def _skipped_frames(last_iteration, constants):
    """Iterations the logging rate skips on purpose after `last_iteration` (the viewer's rule)."""
    if last_iteration < 0:
        return 0
    index = last_iteration + 1
    count = 0
    while not _should_have_frame(index, constants) and count < MAX_ITERATION_JUMP:
        index += 1
        count += 1
    return count


@_njit
def _read_event(data, pos, end, out):
    """One event frame's payload into `out` (type, value, value); the position after it or a code."""
    kind, pos = _read_byte(data, pos, end)
    if pos < 0:
        return pos
    out[0] = kind
    out[1] = 0
    out[2] = 0
    if kind == EVENT_SYNC_BEEP or kind == EVENT_DISARM:
        value, pos = _read_unsigned_vb(data, pos, end)
        out[1] = value
    elif kind == EVENT_FLIGHT_MODE or kind == EVENT_LOGGING_RESUME:
        value, pos = _read_unsigned_vb(data, pos, end)
        out[1] = value
        if pos >= 0:
            value, pos = _read_unsigned_vb(data, pos, end)
            out[2] = value
    elif kind == EVENT_INFLIGHT_ADJUSTMENT:
        function, pos = _read_byte(data, pos, end)
        out[1] = function
        if pos >= 0:
            if function & 0x80:  # a float's bits follow
                value = np.int64(0)
                for k in range(4):
                    byte, pos = _read_byte(data, pos, end)
                    if pos < 0:
                        return pos
                    value |= byte << (8 * k)
                out[2] = value
            else:
                value, pos = _read_unsigned_vb(data, pos, end)
                out[2] = _zigzag(value)
    elif kind == EVENT_LOG_END:
        if pos + 11 > end:
            return OVERRUN
        # "End of log\0"
        if not (data[pos] == 69 and data[pos + 1] == 110 and data[pos + 2] == 100 and data[pos + 3] == 32
                and data[pos + 4] == 111 and data[pos + 5] == 102 and data[pos + 6] == 32
                and data[pos + 7] == 108 and data[pos + 8] == 111 and data[pos + 9] == 103
                and data[pos + 10] == 0):
            return OVERFLOW
        pos += 11
    else:
        return OVERFLOW  # an event type this decoder does not know: treat the frame as corrupt
    return pos


@_njit
def _anchors(iteration, time_us, last_iteration, last_time, candidate_iteration, candidate_time):
    """Whether a good-looking I frame at `iteration`, `time_us` anchors the main stream: it follows
    the last good main frame within the jump limits (or there is none yet), or, failing that, it
    follows the rejected I frame before it (`candidate_*`, -1: none): two I frames in a row that
    agree with each other but not with the last good main frame mean the jump is the log's (a
    pause whose resume event was lost) or the last good frame's; the later one is the new anchor
    rather than the log being lost."""
    good = True
    if last_iteration >= 0:
        good = (iteration >= last_iteration and iteration < last_iteration + MAX_ITERATION_JUMP
                and time_us >= last_time and time_us < last_time + MAX_TIME_JUMP_US)
    if not good and candidate_iteration >= 0:
        good = (iteration >= candidate_iteration and iteration < candidate_iteration + MAX_ITERATION_JUMP
                and time_us >= candidate_time and time_us < candidate_time + MAX_TIME_JUMP_US)
    return good


@_njit
def _store(table, offsets, row, values, count, start):
    """A good frame's `count` fields into row `row` of `table`, its byte offset into `offsets`."""
    for k in range(count):
        table[row, k] = values[k]
    offsets[row] = start


@_njit
def _set_home(home, values, gps_predictors, gps_count, home_count):
    """The G fields predicted from the home take the H frame's values in order (GPS_coord[0], [1])."""
    h = 0
    for k in range(gps_count):
        if gps_predictors[k] == PRED_HOME_COORD and h < home_count:
            home[k] = values[h]
            h += 1


@_njit
def decode_frames(data, counts, encodings, predictors, signed, constants, main_out, main_offset, main_kind,
                  main_slow, main_gps, slow_out, slow_offset, gps_out, gps_offset, home_out, home_offset,
                  event_out, event_offset, event_row, damage):
    """Decode the frame stream `data` (one log, after its header) into the preallocated tables.

    `counts[k]`, `encodings[k]`, `predictors[k]`, `signed[k]`: the field count and per-field
    encoding, predictor and signedness of frame kind k (I, P, S, G, H; count 0 = not defined).  Fills `main_out` (one row
    per good I/P frame, with its byte offset, kind 0/1, and the index of the latest good S and G
    frame before it, -1 for none), the S, G, H and event tables, and `damage`; returns the number
    of rows of each table: (main, slow, gps, home, events).  The tables must hold as many rows as
    there can be frames (each good frame takes at least its kind's minimum bytes).
    """
    # One function of ~120 lines: one state machine over a dozen scalars (the validity of the main
    # stream, the last good and the candidate anchor, five table counters) that would have to move
    # into arrays to be shared with helpers; the anchor check and the table stores are helpers
    # (bench_logs.py, whole log: 0.107-0.108 s before these helpers, 0.110-0.114 s after, alternated runs).
    end = len(data)
    width = encodings.shape[1]
    current = np.zeros(width, np.int64)
    previous = np.zeros(width, np.int64)
    previous2 = np.zeros(width, np.int64)
    scratch = np.zeros(width, np.int64)
    home = np.zeros(width, np.int64)  # GPS home, indexed by the G field it predicts
    values = np.zeros(8, np.int64)
    event = np.zeros(3, np.int64)
    it = constants[C_ITER_INDEX]
    tm = constants[C_TIME_INDEX]
    max_frame = constants[C_MAX_FRAME]
    n_main = 0
    n_slow = 0
    n_gps = 0
    n_home = 0
    n_event = 0
    valid = False  # an unbroken chain of good main frames back to a good I frame
    have_home = False
    last_iteration = np.int64(-1)
    last_time = np.int64(-1)
    candidate_iteration = np.int64(-1)  # a rejected I frame's iteration and time (-1: none)
    candidate_time = np.int64(-1)
    pos = 0
    while pos < end:
        start = pos
        kind = _kind_of(data[pos])
        pos += 1
        if kind < 0 or (kind < KIND_E and counts[kind] == 0):
            damage[D_UNKNOWN_BYTES] += 1
            valid = False
            continue
        if kind == KIND_I or kind == KIND_P:
            skipped = _skipped_frames(last_iteration, constants) if kind == KIND_P else 0
            pos = _read_fields(data, pos, end, counts[kind], encodings[kind], predictors[kind], signed[kind], current,
                               previous, previous2, valid, skipped, constants, home, last_time, values)
        elif kind == KIND_E:
            pos = _read_event(data, pos, end, event)
        else:
            pos = _read_fields(data, pos, end, counts[kind], encodings[kind], predictors[kind], signed[kind], scratch,
                               scratch, scratch, False, 0, constants, home, last_time, values)
        complete = pos >= 0 and pos - start <= max_frame and (pos == end or _is_marker(data[pos]))
        if kind == KIND_E and pos >= 0 and event[0] == EVENT_LOG_END:
            complete = True  # the log ends here, whatever follows
        if not complete:
            damage[D_CORRUPT] += 1
            valid = False
            pos = start + 1
            continue
        if kind == KIND_I:
            if not _anchors(current[it], current[tm], last_iteration, last_time, candidate_iteration, candidate_time):
                damage[D_INTRA_JUMP] += 1
                valid = False
                candidate_iteration = current[it]
                candidate_time = current[tm]
                continue
            candidate_iteration = np.int64(-1)
            valid = True
            for k in range(counts[KIND_I]):
                previous[k] = current[k]
                previous2[k] = current[k]
        elif kind == KIND_P:
            if not valid:
                damage[D_INTER_UNANCHORED] += 1
                continue
            if current[tm] > last_time + MAX_TIME_JUMP_US or current[it] > last_iteration + MAX_ITERATION_JUMP:
                damage[D_INTER_JUMP] += 1
                valid = False
                continue
            for k in range(counts[KIND_P]):
                previous2[k] = previous[k]
                previous[k] = current[k]
        if kind == KIND_I or kind == KIND_P:
            last_iteration = current[it]
            last_time = current[tm]
            for k in range(counts[KIND_I]):
                main_out[n_main, k] = current[k]
            main_offset[n_main] = start
            main_kind[n_main] = kind
            main_slow[n_main] = n_slow - 1
            main_gps[n_main] = n_gps - 1
            n_main += 1
        elif kind == KIND_S:
            _store(slow_out, slow_offset, n_slow, scratch, counts[KIND_S], start)
            n_slow += 1
        elif kind == KIND_G:
            if (constants[C_GPS_NEEDS_HOME] and not have_home) or (constants[C_GPS_NEEDS_TIME] and last_time < 0):
                damage[D_GPS_UNANCHORED] += 1
                continue
            _store(gps_out, gps_offset, n_gps, scratch, counts[KIND_G], start)
            n_gps += 1
        elif kind == KIND_H:
            _store(home_out, home_offset, n_home, scratch, counts[KIND_H], start)
            n_home += 1
            have_home = True
            _set_home(home, scratch, predictors[KIND_G], counts[KIND_G], counts[KIND_H])
        else:  # an event
            event_out[n_event, 0] = event[0]
            event_out[n_event, 1] = event[1]
            event_out[n_event, 2] = event[2]
            event_offset[n_event] = start
            event_row[n_event] = n_main
            n_event += 1
            if event[0] == EVENT_LOGGING_RESUME:  # the logging paused; its iteration and time resume here
                last_iteration = event[1]
                last_time = event[2]
            if event[0] == EVENT_LOG_END:
                damage[D_ENDED] = 1
                damage[D_END_OFFSET] = pos
                break
    return n_main, n_slow, n_gps, n_home, n_event
