"""A blackbox log writer for the tests, written from Betaflight's writer (``blackbox.c``,
``blackbox_encoding.c``): header lines, then frames whose fields are the residuals of their
predictors, each written with its field's encoding.  It writes what the decoder must read back,
for every encoding and predictor the format defines, including the ones no real log here uses
(negative 14-bit, tag2_3s32 in P frames, tag2_3svariable, the data-version-1 tag8_4s16, the
minthrottle / 1500 / vbatref / GPS predictors).
"""

from __future__ import annotations

import dataclasses
import struct

PRODUCT = "Blackbox flight data recorder by Nicholas Sherlock"


def unsigned_vb(value: int) -> bytes:
    value &= 0xFFFFFFFF
    out = bytearray()
    while value > 127:
        out.append((value | 0x80) & 0xFF)
        value >>= 7
    out.append(value)
    return bytes(out)


def signed_vb(value: int) -> bytes:
    return unsigned_vb(((value << 1) ^ (value >> 31)) & 0xFFFFFFFF)  # zigzag, as int32


def neg_14bit(value: int) -> bytes:
    return unsigned_vb(-value & 0x3FFF)


def tag8_8svb(values: list[int]) -> bytes:
    if len(values) == 1:
        return signed_vb(values[0])
    header = 0
    for i, value in enumerate(values):
        if value:
            header |= 1 << i
    return bytes([header]) + b"".join(signed_vb(v) for v in values if v)


def _bytes_for(value: int) -> int:
    if -128 <= value < 128:
        return 0
    if -32768 <= value < 32768:
        return 1
    if -8388608 <= value < 8388608:
        return 2
    return 3


def _wide(values: list[int]) -> bytes:
    selector = 0
    for i in reversed(range(3)):
        selector = (selector << 2) | _bytes_for(values[i])
    out = bytearray([0xC0 | selector])
    for i, value in enumerate(values):
        count = ((selector >> (2 * i)) & 3) + 1
        out += (value & 0xFFFFFFFF).to_bytes(4, "little")[:count]
    return bytes(out)


def tag2_3s32(values: list[int]) -> bytes:
    if any(v >= 32 or v < -32 for v in values):
        return _wide(values)
    if any(v >= 8 or v < -8 for v in values):
        return bytes([0x80 | (values[0] & 0x3F), values[1] & 0xFF, values[2] & 0xFF])
    if any(v >= 2 or v < -2 for v in values):
        return bytes([0x40 | (values[0] & 0x0F), ((values[1] << 4) | (values[2] & 0x0F)) & 0xFF])
    return bytes([((values[0] & 3) << 4) | ((values[1] & 3) << 2) | (values[2] & 3)])


def tag2_3svariable(values: list[int]) -> bytes:
    # Betaflight's writer picks the 8/7/7-bit form for a in [-256, 256) and b, c in [-128, 128),
    # which those bits cannot hold (its readers sign-extend 8 and 7 bits); this writer uses the
    # ranges that fit, so that what it writes is what a reader must get back.
    a, b, c = values
    if a >= 128 or a < -128 or b >= 64 or b < -64 or c >= 64 or c < -64:
        return _wide(values)
    if a >= 16 or a < -16 or b >= 16 or b < -16 or c >= 8 or c < -8:
        return bytes([0x80 | ((a & 0xFF) >> 2), (((a & 3) << 6) | ((b & 0x7F) >> 1)) & 0xFF,
                      (((b & 1) << 7) | (c & 0x7F)) & 0xFF])
    if a >= 2 or a < -2 or b >= 2 or b < -2 or c >= 2 or c < -2:
        return bytes([0x40 | ((a & 0x1F) << 1) | ((b & 0x1F) >> 4), (((b & 0x0F) << 4) | (c & 0x0F)) & 0xFF])
    return bytes([((a & 3) << 4) | ((b & 3) << 2) | (c & 3)])


def _kind_4s16(value: int) -> int:
    if value == 0:
        return 0
    if -8 <= value < 8:
        return 1
    if -128 <= value < 128:
        return 2
    return 3


def tag8_4s16_v2(values: list[int]) -> bytes:
    selector = 0
    for i in reversed(range(4)):
        selector = (selector << 2) | _kind_4s16(values[i])
    out = bytearray([selector])
    nibble, buffer = 0, 0
    for i, value in enumerate(values):
        kind = (selector >> (2 * i)) & 3
        if kind == 1:
            if nibble == 0:
                buffer, nibble = (value << 4) & 0xFF, 1
            else:
                out.append(buffer | (value & 0x0F))
                nibble = 0
        elif kind == 2:
            if nibble == 0:
                out.append(value & 0xFF)
            else:
                out.append(buffer | ((value >> 4) & 0x0F))
                buffer = (value << 4) & 0xFF
        elif kind == 3:
            if nibble == 0:
                out += bytes([(value >> 8) & 0xFF, value & 0xFF])
            else:
                out += bytes([buffer | ((value >> 12) & 0x0F), (value >> 4) & 0xFF])
                buffer = (value << 4) & 0xFF
    if nibble:
        out.append(buffer)
    return bytes(out)


def tag8_4s16_v1(values: list[int]) -> bytes:
    """Data version 1 (Cleanflight's first writer): 4-bit fields in pairs, 16-bit little-endian."""
    kinds = [_kind_4s16(v) for v in values]
    for pair in (0, 2):  # a 4-bit field takes a byte with its partner: both become 4-bit
        if 1 in kinds[pair:pair + 2] and all(k <= 1 for k in kinds[pair:pair + 2]):
            kinds[pair] = kinds[pair + 1] = 1
        elif 1 in kinds[pair:pair + 2]:
            kinds[pair:pair + 2] = [max(k, 2) if k == 1 else k for k in kinds[pair:pair + 2]]
    selector = sum(kind << (2 * i) for i, kind in enumerate(kinds))
    out = bytearray([selector])
    i = 0
    while i < 4:
        if kinds[i] == 1:
            out.append((values[i] & 0x0F) | ((values[i + 1] & 0x0F) << 4))
            i += 2
            continue
        if kinds[i] == 2:
            out.append(values[i] & 0xFF)
        elif kinds[i] == 3:
            out += (values[i] & 0xFFFF).to_bytes(2, "little")
        i += 1
    return bytes(out)


@dataclasses.dataclass
class Field:
    name: str
    predictor_i: int
    encoding_i: int
    predictor_p: int = 0
    encoding_p: int = 0
    signed: int = 1


GROUPS = {6: 8, 7: 3, 8: 4, 10: 3}


class BlackboxWriter:
    """Write one log: `header_bytes()`, then frames through `intra`, `inter`, `slow`, `gps`, ..."""

    def __init__(self, main: list[Field], *, slow: list[Field] = (), gps: list[Field] = (), home: list[Field] = (),
                 data_version: int = 2, header: dict | None = None):
        self.main, self.slow_fields, self.gps_fields, self.home_fields = list(main), list(slow), list(gps), list(home)
        self.data_version = data_version
        self.extra = dict(header or {})
        self.previous: list[int] | None = None
        self.previous2: list[int] | None = None
        self.home_values = [0, 0]
        self.last_main_time = 0
        self.out = bytearray()

    # --- header ---
    def header_bytes(self) -> bytes:
        lines = [f"H Product:{PRODUCT}", f"H Data version:{self.data_version}"]

        def fields(kind, defs, predictor, encoding, names=True):
            if not defs:
                return
            if names:
                lines.append(f"H Field {kind} name:" + ",".join(f.name for f in defs))
                lines.append(f"H Field {kind} signed:" + ",".join(str(f.signed) for f in defs))
            lines.append(f"H Field {kind} predictor:" + ",".join(str(getattr(f, predictor)) for f in defs))
            lines.append(f"H Field {kind} encoding:" + ",".join(str(getattr(f, encoding)) for f in defs))

        fields("I", self.main, "predictor_i", "encoding_i")
        fields("P", self.main, "predictor_p", "encoding_p", names=False)
        fields("H", self.home_fields, "predictor_i", "encoding_i")
        fields("G", self.gps_fields, "predictor_i", "encoding_i")
        fields("S", self.slow_fields, "predictor_i", "encoding_i")
        for key, value in self.extra.items():
            lines.append(f"H {key}:{value}")
        return ("\n".join(lines) + "\n").encode()

    # --- frames ---
    def _prediction(self, predictor: int, index: int, current: list[int], previous, previous2, main_names) -> int:
        header = self.extra
        if predictor == 0:
            return 0
        if predictor == 1:
            return previous[index] if previous else 0
        if predictor == 2:
            return 2 * previous[index] - previous2[index] if previous else 0
        if predictor == 3:
            return int((previous[index] + previous2[index]) / 2) if previous else 0
        if predictor == 4:
            return int(header.get("minthrottle", 0))
        if predictor == 5:
            return current[main_names.index("motor[0]")]
        if predictor == 7:
            coords = [i for i, f in enumerate(self.gps_fields) if f.predictor_i == 7]
            return self.home_values[coords.index(index)]
        if predictor == 8:
            return 1500
        if predictor == 9:
            return int(header.get("vbatref", 0))
        if predictor == 10:
            return self.last_main_time
        if predictor == 11:
            return int(str(header.get("motorOutput", "0,0")).split(",")[0])
        raise ValueError(predictor)

    def _encode(self, defs: list[Field], values: list[int], inter: bool, previous=None, previous2=None) -> bytes:
        names = [f.name for f in self.main]
        predictors = [f.predictor_p if inter else f.predictor_i for f in defs]
        encodings = [f.encoding_p if inter else f.encoding_i for f in defs]
        residuals = []
        for i, predictor in enumerate(predictors):
            if predictor == 6:
                residuals.append(None)
                continue
            residuals.append(values[i] - self._prediction(predictor, i, values, previous, previous2, names))
        out = bytearray()
        i = 0
        while i < len(defs):
            if predictors[i] == 6:
                i += 1
                continue
            encoding = encodings[i]
            if encoding == 6:
                j = i + 1
                while j < i + 8 and j < len(defs) and encodings[j] == 6:
                    j += 1
                out += tag8_8svb(residuals[i:j])
                i = j
                continue
            if encoding in (7, 8, 10):
                group = residuals[i:i + GROUPS[encoding]]
                out += {7: tag2_3s32, 10: tag2_3svariable,
                        8: tag8_4s16_v2 if self.data_version >= 2 else tag8_4s16_v1}[encoding](group)
                i += GROUPS[encoding]
                continue
            out += {0: signed_vb, 1: unsigned_vb, 3: neg_14bit, 9: lambda v: b""}[encoding](residuals[i])
            i += 1
        return bytes(out)

    def intra(self, values: list[int]) -> bytes:
        frame = b"I" + self._encode(self.main, values, False, self.previous, self.previous2)
        self.previous = self.previous2 = list(values)
        self.last_main_time = values[1]
        return frame

    def inter(self, values: list[int]) -> bytes:
        frame = b"P" + self._encode(self.main, values, True, self.previous, self.previous2)
        self.previous2, self.previous = self.previous, list(values)
        self.last_main_time = values[1]
        return frame

    def slow(self, values: list[int]) -> bytes:
        return b"S" + self._encode(self.slow_fields, values, False)

    def gps_home(self, values: list[int]) -> bytes:
        self.home_values = list(values)
        return b"H" + self._encode(self.home_fields, values, False)

    def gps(self, values: list[int]) -> bytes:
        return b"G" + self._encode(self.gps_fields, values, False)

    @staticmethod
    def event_sync_beep(time_us: int) -> bytes:
        return b"E\x00" + unsigned_vb(time_us)

    @staticmethod
    def event_flight_mode(flags: int, previous: int) -> bytes:
        return b"E\x1e" + unsigned_vb(flags) + unsigned_vb(previous)

    @staticmethod
    def event_adjustment_float(function: int, value: float) -> bytes:
        return b"E\x0d" + bytes([function | 0x80]) + struct.pack("<f", value)

    @staticmethod
    def event_log_end() -> bytes:
        return b"E\xffEnd of log\x00"
