"""Betaflight / Cleanflight / Indiflight blackbox logs (``.BFL``, ``.BBL``, ``.TXT``): the file's
logs, each one's header (every ``H`` line, typed) and frames (decoded by
`mjcsd.logs._blackbox_kernel`), and the SI scales the header defines.

A file holds one log per arming: each starts with the line ``H Product:Blackbox flight data
recorder by Nicholas Sherlock``; its frames run to its end marker or to the next log's start.
Header values are typed: integers (``0x..`` hexadecimal too), floats, comma-separated lists of
numbers, otherwise the text; ``gyro_scale`` is written as a float's bit pattern and is read as
that float.  Units (see `scales`): time [s]; gyro fields [rad/s] (the header's ``gyro_scale`` in
deg/s per count, over 10 when ``blackbox_high_resolution`` is on); accelerometer fields [m/s^2]
(``acc_1G`` counts are one standard gravity); ``motor[i]`` as the fraction of ``motorOutput``'s
range; and, for Indiflight logs, its rotor speeds (``omega``, ``omegaUnfiltered`` [rad/s],
``omega_dot`` [rad/s^2]) and the other fields whose fixed scales its firmware writes.
"""

from __future__ import annotations

import math
import os
import re
import struct
from typing import Any

import numpy as np

from mjcsd.logs import _blackbox_kernel as kernel
from mjcsd.logs._model import Damage, FlightLog, LogError

PRODUCT_LINE = b"H Product:Blackbox flight data recorder by Nicholas Sherlock\n"
STANDARD_GRAVITY = 9.80665  # m/s^2 (CGPM 1901); acc_1G counts are one g
FLOAT_BIT_HEADERS = ("gyro_scale",)  # headers Betaflight writes as a float's bits in hex
FRAME_KINDS = "IPSGH"
# Betaflight's defaults where a header omits them (blackbox-log-viewer, flightlog_parser.js).
DEFAULT_DATA_VERSION = 1
MAX_LOG_BYTES = 1 << 31


def find_logs(data: bytes) -> list[int]:
    """Byte offsets where each log of a file starts."""
    starts = []
    position = data.find(PRODUCT_LINE)
    while position >= 0:
        starts.append(position)
        position = data.find(PRODUCT_LINE, position + len(PRODUCT_LINE))
    return starts


def _typed(text: str) -> Any:
    text = text.strip()
    if re.fullmatch(r"[-+]?\d+", text):
        return int(text)
    if re.fullmatch(r"0[xX][0-9a-fA-F]+", text):
        return int(text, 16)
    try:
        value = float(text)
    except ValueError:
        return text
    return value if math.isfinite(value) else text


def _header_value(name: str, text: str) -> Any:
    if name.startswith("Field "):
        parts = text.split(",")
        return [_typed(part) for part in parts] if not name.endswith(" name") else [part.strip() for part in parts]
    if "," in text:
        parts = [_typed(part) for part in text.split(",")]
        if all(isinstance(part, (int, float)) for part in parts):
            return parts
        return text.strip()
    value = _typed(text)
    if name in FLOAT_BIT_HEADERS and isinstance(value, int) and 0 <= value <= 0xFFFFFFFF:
        return struct.unpack("<f", struct.pack("<I", value))[0]
    return value


def parse_header(data: bytes, start: int) -> tuple[dict[str, Any], int]:
    """The header lines from `start`: a dict of typed values, and where the frames begin."""
    header: dict[str, Any] = {}
    position = start
    while data.startswith(b"H ", position):
        end = data.find(b"\n", position)
        if end < 0:
            break
        line = data[position + 2:end]
        if b":" not in line or any(byte < 32 and byte != 9 for byte in line.rstrip(b"\r")):
            break  # not a header line: a frame that happens to start with "H " (a GPS home frame)
        text = line.rstrip(b"\r").decode("utf-8", errors="replace")  # a craft name may be UTF-8
        name, value = text.split(":", 1)
        header[name.strip()] = _header_value(name.strip(), value)
        position = end + 1
    return header, position


class _Definitions:
    """The field definitions of one log, as the decoder takes them."""

    def __init__(self, header: dict[str, Any], where: str):
        self.names: dict[str, list[str]] = {}
        width = 1
        for kind in FRAME_KINDS:
            names = header.get(f"Field {'I' if kind == 'P' else kind} name")
            if names is None or (kind == "P" and "Field P encoding" not in header):
                self.names[kind] = []
                continue
            self.names[kind] = list(names)
            width = max(width, len(names))
        if not self.names["I"]:
            raise LogError(f"{where}: the header defines no I frame fields (not a blackbox flight log?)")
        self.counts = np.zeros(5, np.int64)
        self.encodings = np.full((5, width), kernel.ENC_NULL, np.int64)
        self.predictors = np.zeros((5, width), np.int64)
        self.signed = np.ones((5, width), np.int64)  # a field without a 'signed' line is read as signed
        for row, kind in enumerate(FRAME_KINDS):
            names = self.names[kind]
            if not names:
                continue
            for prop, table, known in (("encoding", self.encodings, kernel.ENCODINGS),
                                       ("predictor", self.predictors, kernel.PREDICTORS)):
                values = header.get(f"Field {kind} {prop}")
                if values is None:
                    raise LogError(f"{where}: the header has no 'Field {kind} {prop}' line")
                if not isinstance(values, list) or len(values) != len(names) or not all(
                        isinstance(value, int) for value in values):
                    raise LogError(f"{where}: 'Field {kind} {prop}' does not give one integer per field "
                                   f"({len(names)} fields)")
                for i, value in enumerate(values):
                    if value not in known:
                        raise LogError(f"{where}: field {names[i]!r} of {kind} frames uses {prop} {value}, "
                                       f"which this reader does not know ({', '.join(map(str, sorted(known)))})")
                table[row, :len(values)] = values
            self.counts[row] = len(names)
            signed = header.get(f"Field {'I' if kind == 'P' else kind} signed")
            if isinstance(signed, list) and len(signed) == len(names) and all(v in (0, 1) for v in signed):
                self.signed[row, :len(names)] = signed
            i = 0
            while i < len(names):  # walk the fields as the decoder does: a fixed group must be whole
                encoding = int(self.encodings[row, i])
                size = 1 if int(self.predictors[row, i]) == kernel.PRED_INC else kernel.GROUP_SIZE.get(encoding, 1)
                if i + size > len(names):
                    raise LogError(f"{where}: {kind} field {names[i]!r} starts a group of {size} "
                                   f"({kernel.ENCODINGS[encoding]}) past the frame's last field")
                i += size
        if self.names["P"] and len(self.names["P"]) != len(self.names["I"]):
            raise LogError(f"{where}: P frames define {len(self.names['P'])} fields, I frames {len(self.names['I'])}")
        for required in ("loopIteration", "time"):
            if required not in self.names["I"]:
                raise LogError(f"{where}: the I frames have no {required!r} field")
        self.width = width

    def max_bytes(self, row: int) -> int:
        """The most bytes a frame of this kind can take (every integer at its longest)."""
        count = int(self.counts[row])
        i, total = 0, 1 if count else 0
        while i < count:
            encoding = int(self.encodings[row, i])
            if int(self.predictors[row, i]) == kernel.PRED_INC or encoding == kernel.ENC_NULL:
                i += 1
            elif encoding == kernel.ENC_TAG8_8SVB:
                j = i + 1
                while j < i + 8 and j < count and int(self.encodings[row, j]) == kernel.ENC_TAG8_8SVB:
                    j += 1
                total += 5 if j - i == 1 else 1 + 5 * (j - i)
                i = j
            elif encoding in kernel.GROUP_SIZE:
                total += 1 + 4 * kernel.GROUP_SIZE[encoding]
                i += kernel.GROUP_SIZE[encoding]
            else:
                total += 5
                i += 1
        return total

    def min_bytes(self, row: int) -> int:
        """The fewest bytes a frame of this kind can take (its marker and one per group)."""
        count = int(self.counts[row])
        i, total = 0, 1
        while i < count:
            encoding = int(self.encodings[row, i])
            if int(self.predictors[row, i]) == kernel.PRED_INC or encoding == kernel.ENC_NULL:
                i += 1
                continue
            if encoding == kernel.ENC_TAG8_8SVB:
                j = i + 1
                while j < i + 8 and j < count and int(self.encodings[row, j]) == kernel.ENC_TAG8_8SVB:
                    j += 1
                i = j
            else:
                i += kernel.GROUP_SIZE.get(encoding, 1)
            total += 1
        return total


def _p_interval(header: dict[str, Any]) -> tuple[int, int]:
    value = header.get("P interval", 1)
    if isinstance(value, int):
        return 1, max(value, 1)
    match = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(value))
    if match and int(match.group(1)) > 0 and int(match.group(2)) > 0:
        return int(match.group(1)), int(match.group(2))
    return 1, 1


def _constants(header: dict[str, Any], defs: _Definitions) -> np.ndarray:
    constants = np.zeros(kernel.N_CONSTANTS, np.int64)
    motor_output = header.get("motorOutput", [0, 0])
    minmotor = motor_output[0] if isinstance(motor_output, list) else motor_output
    constants[kernel.C_MINTHROTTLE] = int(header.get("minthrottle", 0)) if isinstance(header.get("minthrottle", 0), int) else 0
    constants[kernel.C_VBATREF] = int(header.get("vbatref", 0)) if isinstance(header.get("vbatref", 0), int) else 0
    constants[kernel.C_MINMOTOR] = int(minmotor) if isinstance(minmotor, (int, float)) else 0
    names = defs.names["I"]
    uses_motor0 = any(int(p) == kernel.PRED_MOTOR_0 for row in (0, 1) for p in defs.predictors[row, :len(names)])
    if uses_motor0 and "motor[0]" not in names:
        raise LogError("a field is predicted from motor[0], which the I frames do not define")
    constants[kernel.C_MOTOR0_INDEX] = names.index("motor[0]") if "motor[0]" in names else 0
    i_interval = header.get("I interval", 1)
    constants[kernel.C_I_INTERVAL] = max(int(i_interval), 1) if isinstance(i_interval, int) else 1
    constants[kernel.C_P_NUM], constants[kernel.C_P_DENOM] = _p_interval(header)
    version = header.get("Data version", DEFAULT_DATA_VERSION)
    constants[kernel.C_DATA_VERSION] = int(version) if isinstance(version, int) else DEFAULT_DATA_VERSION
    # Betaflight's readers reject frames over 256 bytes; a definition that can encode longer ones
    # (Indiflight's ~200 fields: its I frames take 210-300 bytes) is bounded by its longest frame.
    constants[kernel.C_MAX_FRAME] = max([kernel.MAX_FRAME_BYTES] + [defs.max_bytes(row) for row in range(5)])
    constants[kernel.C_ITER_INDEX] = names.index("loopIteration")
    constants[kernel.C_TIME_INDEX] = names.index("time")
    g = int(defs.counts[kernel.KIND_G])
    constants[kernel.C_GPS_NEEDS_HOME] = int(any(int(p) == kernel.PRED_HOME_COORD for p in defs.predictors[3, :g]))
    constants[kernel.C_GPS_NEEDS_TIME] = int(any(int(p) == kernel.PRED_LAST_MAIN_FRAME_TIME for p in defs.predictors[3, :g]))
    return constants


def decode(frames: bytes, header: dict[str, Any], *, where: str = "log", compiled: bool = True) -> dict[str, Any]:
    """Decode one log's frame bytes: the tables `decode_frames` fills, trimmed, and the damage."""
    defs = _Definitions(header, where)
    constants = _constants(header, defs)
    data = np.frombuffer(frames, np.uint8)
    n = len(data)
    main_rows = n // min(defs.min_bytes(0), defs.min_bytes(1) if defs.counts[1] else 10**9) + 1

    def rows(kind: int) -> int:
        return n // defs.min_bytes(kind) + 1 if defs.counts[kind] else 1

    tables = dict(
        main_out=np.zeros((main_rows, max(int(defs.counts[0]), 1)), np.int64),
        main_offset=np.zeros(main_rows, np.int64), main_kind=np.zeros(main_rows, np.int8),
        main_slow=np.zeros(main_rows, np.int64), main_gps=np.zeros(main_rows, np.int64),
        slow_out=np.zeros((rows(2), max(int(defs.counts[2]), 1)), np.int64), slow_offset=np.zeros(rows(2), np.int64),
        gps_out=np.zeros((rows(3), max(int(defs.counts[3]), 1)), np.int64), gps_offset=np.zeros(rows(3), np.int64),
        home_out=np.zeros((rows(4), max(int(defs.counts[4]), 1)), np.int64), home_offset=np.zeros(rows(4), np.int64),
        event_out=np.zeros((n // 2 + 1, 3), np.int64), event_offset=np.zeros(n // 2 + 1, np.int64),
        event_row=np.zeros(n // 2 + 1, np.int64),
    )
    damage = np.zeros(kernel.N_DAMAGE, np.int64)
    function = kernel.decode_frames if compiled or not kernel.NUMBA_AVAILABLE else kernel.decode_frames.py_func
    n_main, n_slow, n_gps, n_home, n_event = function(
        data, defs.counts, defs.encodings, defs.predictors, defs.signed, constants, tables["main_out"], tables["main_offset"],
        tables["main_kind"], tables["main_slow"], tables["main_gps"], tables["slow_out"], tables["slow_offset"],
        tables["gps_out"], tables["gps_offset"], tables["home_out"], tables["home_offset"], tables["event_out"],
        tables["event_offset"], tables["event_row"], damage)
    counts = {"main": n_main, "slow": n_slow, "gps": n_gps, "home": n_home, "event": n_event}
    out: dict[str, Any] = {"definitions": defs, "damage": damage}
    for name, array in tables.items():
        out[name] = array[:counts[name.split("_")[0]]].copy()
    return out


# --- units ---

def _gyro_scale(header: dict[str, Any]) -> float | None:
    """rad/s per count of a gyro field, from the header (None when it does not say)."""
    scale = header.get("gyro_scale")
    if not isinstance(scale, float) or not math.isfinite(scale) or scale <= 0:
        return None
    high_resolution = 10.0 if header.get("blackbox_high_resolution", 0) not in (0, None) else 1.0
    if scale >= 1e-3:  # Betaflight (3.x on): deg/s per count
        return scale * math.pi / 180.0 / high_resolution
    return scale * 1e6  # Cleanflight's rad/us per count


def _linear(factor: float, offset: float = 0.0):
    return lambda raw: (raw.astype(np.float64) - offset) * factor


# Indiflight's fixed field scales (its firmware's blackbox.c; the same table as its own log
# importer, tudelft/indiflight support/LogAnalysis): field-name pattern -> (SI per count, unit).
_UNIT_FLOAT_TO_SIGNED16VB = (127 << 6) - 1
_INDIFLIGHT = (
    (r"omega_dot\[\d+\]", 100.0, "rad/s^2"),
    (r"omega(Unfiltered)?\[\d+\]", 1.0, "rad/s"),
    (r"(pos|extPos|posSp)\[\d\]", 1e-3, "m"),
    (r"(vel|extVel|velSp)\[\d\]", 1e-2, "m/s"),
    (r"accSp\[\d\]", 1e-2, "m/s^2"),
    (r"spfSp\[\d\]", 1e-2, "m/s^2"),
    (r"(alpha|alphaSp)\[\d\]", 1.0 / (0.1 * 57.2957796), "rad/s^2"),
    (r"(quat|quatSp|extQuat|hoverAttitude)\[\d\]", 1.0 / _UNIT_FLOAT_TO_SIGNED16VB, "1"),
    (r"(u|u_state)\[\d+\]", 1.0 / _UNIT_FLOAT_TO_SIGNED16VB, "1"),
    (r"extAtt\[\d\]", 1e-3, "rad"),
)
_GYRO = re.compile(r"(gyroADC|gyroUnfilt|gyroADCafterRpm|gyroSp|gyroData)\[\d\]")
_ACC = re.compile(r"(accSmooth|accUnfiltered|accADC|accADCafterRpm)\[\d\]")
_MOTOR = re.compile(r"motor\[\d+\]")


def scales(header: dict[str, Any], names) -> dict[str, tuple[Any, str]]:
    """The SI scale of each field the header gives one for: name -> (raw -> SI function, unit)."""
    result: dict[str, tuple[Any, str]] = {"time": (_linear(1e-6), "s")}
    gyro = _gyro_scale(header)
    acc_1g = header.get("acc_1G")
    motor = header.get("motorOutput")
    indiflight = str(header.get("Firmware revision", "")).lower().startswith("indiflight")
    for name in names:
        if name == "time":
            continue
        if gyro is not None and _GYRO.fullmatch(name):
            if name.startswith("gyroSp") and not indiflight:
                continue
            result[name] = (_linear(gyro), "rad/s")
        elif isinstance(acc_1g, (int, float)) and acc_1g > 0 and _ACC.fullmatch(name):
            result[name] = (_linear(STANDARD_GRAVITY / acc_1g), "m/s^2")
        elif (_MOTOR.fullmatch(name) and isinstance(motor, list) and len(motor) == 2
              and all(isinstance(v, (int, float)) for v in motor) and motor[1] > motor[0]):
            result[name] = (_linear(1.0 / (motor[1] - motor[0]), motor[0]), "1")
        elif indiflight:
            for pattern, factor, unit in _INDIFLIGHT:
                if re.fullmatch(pattern, name):
                    result[name] = (_linear(factor), unit)
                    break
    return result


_EVENT_NAMES = {kernel.EVENT_SYNC_BEEP: "sync beep", kernel.EVENT_INFLIGHT_ADJUSTMENT: "inflight adjustment",
                kernel.EVENT_LOGGING_RESUME: "logging resume", kernel.EVENT_DISARM: "disarm",
                kernel.EVENT_FLIGHT_MODE: "flight mode", kernel.EVENT_LOG_END: "log end"}


def _flight_log(path: str, index: int, header: dict[str, Any], decoded: dict[str, Any]) -> FlightLog:
    defs: _Definitions = decoded["definitions"]
    main_names = defs.names["I"]
    values: dict[str, np.ndarray] = {}
    defined: dict[str, np.ndarray] = {}
    main = decoded["main_out"]
    for k, name in enumerate(main_names):
        values[name] = main[:, k].copy()
    fields = list(main_names)
    for kind, table, link in (("S", "slow_out", "main_slow"), ("G", "gps_out", "main_gps")):
        rows = decoded[link]
        mask = rows >= 0
        for k, name in enumerate(defs.names[kind]):
            if kind == "G" and name == "time" or name in values:
                continue  # the G frame's own time is not a column (the rows' time is)
            column = np.zeros(len(rows), np.int64)
            if len(decoded[table]):
                column[mask] = decoded[table][rows[mask], k]
            values[name] = column
            defined[name] = mask
            fields.append(name)
    time_us = values["time"]
    damage_array = decoded["damage"]
    damage = Damage(corrupt=int(damage_array[kernel.D_CORRUPT]), unknown_bytes=int(damage_array[kernel.D_UNKNOWN_BYTES]),
                    intra_jumps=int(damage_array[kernel.D_INTRA_JUMP]), inter_jumps=int(damage_array[kernel.D_INTER_JUMP]),
                    unanchored=int(damage_array[kernel.D_INTER_UNANCHORED]),
                    gps_unanchored=int(damage_array[kernel.D_GPS_UNANCHORED]), ended=bool(damage_array[kernel.D_ENDED]))
    events = []
    rows_time = time_us * 1e-6
    for (kind, a, b), offset, row in zip(decoded["event_out"], decoded["event_offset"], decoded["event_row"]):
        event = {"type": int(kind), "name": _EVENT_NAMES.get(int(kind), str(int(kind))), "offset": int(offset),
                 "row": int(row), "time_s": float(rows_time[row - 1]) if row > 0 else float("nan")}
        if kind == kernel.EVENT_SYNC_BEEP:
            event["beep_time_s"] = a * 1e-6
        elif kind == kernel.EVENT_FLIGHT_MODE:
            event["flags"], event["previous_flags"] = int(a), int(b)
        elif kind == kernel.EVENT_DISARM:
            event["reason"] = int(a)
        elif kind == kernel.EVENT_LOGGING_RESUME:
            event["iteration"], event["resume_time_s"] = int(a), b * 1e-6
        elif kind == kernel.EVENT_INFLIGHT_ADJUSTMENT:
            event["function"] = int(a) & 0x7F
            event["value"] = (struct.unpack("<f", struct.pack("<I", int(b) & 0xFFFFFFFF))[0] if int(a) & 0x80
                              else int(b))
        events.append(event)
    extra = {"offset": decoded["main_offset"], "frame_kind": decoded["main_kind"]}
    return FlightLog(source=path, index=index, kind="blackbox", header=header, fields=tuple(fields),
                     time_s=rows_time, values=values, defined=defined, scales=scales(header, fields),
                     damage=damage, events=tuple(events), extra=extra)


def looks_like_blackbox(data: bytes) -> bool:
    return PRODUCT_LINE in data


def read_blackbox(path: str | os.PathLike[str], *, data: bytes | None = None, compiled: bool = True) -> list[FlightLog]:
    """Every log in a blackbox file, in order."""
    path = os.fspath(path)
    if data is None:
        with open(path, "rb") as handle:
            data = handle.read()
    starts = find_logs(data)
    if not starts:
        raise LogError(f"{path}: not a blackbox log (no 'H Product:Blackbox flight data recorder' header line)")
    logs = []
    for index, start in enumerate(starts):
        stop = starts[index + 1] if index + 1 < len(starts) else len(data)
        header, frames_start = parse_header(data, start)
        where = f"{path} (log {index + 1} of {len(starts)})" if len(starts) > 1 else path
        decoded = decode(data[frames_start:stop], header, where=where, compiled=compiled)
        logs.append(_flight_log(path, index, header, decoded))
    return logs
