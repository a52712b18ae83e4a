"""The twin's blackbox: a real-craft flight written as the Indiflight blackbox log the firmware would.

`blackbox_fields` turns a record of the real chain (`mjcsd.flight.real_craft.fly_real_craft`)
into the blackbox's fields, in its units and frames; `write_blackbox` writes them as a
Betaflight blackbox log (the format TU Delft's craft records, "H Product:Blackbox flight data
recorder by Nicholas Sherlock", data version 2), so the one log reader (`mjcsd.logs.read_log`)
reads the twin's flights and the real ones alike.

Fields, as the real craft's logs hold them (sources: the header of the IROS 2024 log
LOG00262.BFL of ``tudelft/indiflightSupport``, and its frames, checked against the firmware's
own angular acceleration and attitude; `mjcsd.parameters.airframes`):
- ``loopIteration`` (the 2 kHz loop's counter) and ``time`` [us];
- ``gyroADC[0..2]`` (the gyro after the RPM notches and the low-pass, Betaflight's
  ``gyroADCf``) and ``gyroADCafterRpm[0..2]``: in Betaflight's sensor frame, forward-left-up,
  so (p, -q, -r) of the FRD body rates, in 0.1 deg/s counts (``gyro_scale`` 1.0 deg/s with
  ``blackbox_high_resolution:1``, which divides it by 10);
- ``accSmooth[0..2]``, ``accUnfiltered[0..2]``, ``accADCafterRpm[0..2]``: the accelerometer
  (`mjcsd.systems.accelerometer`) in the same forward-left-up frame, in counts of ``acc_1G`` per g
  (a level craft at rest reads +acc_1G on z), rounded as blackbox.c's ``lrintf``; the firmware
  of the IROS 2024 logs wrote ``accUnfiltered``, the newer one ``accADCafterRpm``, the twin writes
  both (equal while the accelerometer's RPM filter is off) and ``accelerometer_header`` gives the
  ``acc_1G`` line that scales them;
- ``gyroSp[0..2]``: INDI's body-rate reference, FRD (as the firmware logs it), same counts;
- ``motor[0..3]``: the DShot value, ``motorOutput`` low + u (high - low) with u the normalised
  command that holds the commanded rotor speed (`QuadrotorParameters.motor_command`);
- ``omega[0..3]`` (INDI's 15 Hz synchronous low-pass of the telemetry) and
  ``omegaUnfiltered[0..3]`` (the decoded telemetry), whole rad/s (blackbox.c ``lrintf``);
- ``extPos[0..2]`` (the true position, as a motion-capture system reports it) and
  ``posSp[0..2]`` (the reference), NED, mm.

Every frame is an intra (I) frame with predictor 0 and variable-byte encodings (signed fields
zig-zag coded), which the format allows (``I interval`` = ``P interval``): simple and exact,
at about twice the size of the firmware's delta-coded P frames.  The header says the log is
simulated (``Firmware revision:Indiflight 5.0.0 (mjcsd twin: simulated)``), so no one mistakes
it for a flight.
"""

from __future__ import annotations

import math
import os
from typing import Mapping

import numpy as np

from mjcsd.io import write_bytes_atomic

MOTOR_OUTPUT = (158, 2047)  # LOG00262's ``motorOutput`` (DShot values of idle and full output)
GYRO_COUNTS_PER_DEG_S = 10.0  # gyro_scale 1 deg/s per count over blackbox_high_resolution's 10
LOOP_ITERATIONS_PER_FRAME = 4  # CineRat: blackbox_sample_rate 1/4 of the 2 kHz loop
FIRMWARE_REVISION = "Indiflight 5.0.0 (mjcsd twin: simulated) STM32H743"
_FLU = np.array([1.0, -1.0, -1.0])
UNSIGNED_FIELDS = ("loopIteration", "time", "motor[", "omega[", "omegaUnfiltered[")  # never negative  # FRD body rates -> Betaflight's sensor frame


def _counts_of_rates(rates_rad_s) -> np.ndarray:
    return np.rint(np.asarray(rates_rad_s, dtype=float) * (180.0 / math.pi) * GYRO_COUNTS_PER_DEG_S)


def blackbox_fields(record, parameters, profile) -> dict[str, np.ndarray]:
    """The blackbox fields of a real-chain `record` on airframe `parameters` (module docstring):
    name -> int64 column, in the log's field order, one row per logged step of the record."""
    from mjcsd.systems import sensing

    log = record.log
    rows = len(record.time)
    fields: dict[str, np.ndarray] = {}
    fields["loopIteration"] = np.arange(rows, dtype=np.int64) * LOOP_ITERATIONS_PER_FRAME
    fields["time"] = np.rint(np.asarray(record.time, dtype=float) * 1e6).astype(np.int64)
    for name, key in (("gyroADC", "gyro_filtered"), ("gyroADCafterRpm", "gyro_after_rpm")):
        counts = _counts_of_rates(np.asarray(log[key], dtype=float) * _FLU)
        for i in range(3):
            fields[f"{name}[{i}]"] = counts[:, i].astype(np.int64)
    # the accelerometer, forward-left-up counts (acc_1G per g) as the firmware holds them; the
    # blackbox writes lrintf of its floats (half to even, as np.rint)
    for name, key in (("accSmooth", "acc_filtered"), ("accUnfiltered", "acc_unfiltered"),
                      ("accADCafterRpm", "acc_after_rpm")):
        if key in log:
            counts = np.rint(np.asarray(log[key], dtype=float)).astype(np.int64)
            for i in range(3):
                fields[f"{name}[{i}]"] = counts[:, i]
    rate_command = _counts_of_rates(log["rate_command"])
    for i in range(3):
        fields[f"gyroSp[{i}]"] = rate_command[:, i].astype(np.int64)
    low, high = MOTOR_OUTPUT
    motor = np.rint(low + parameters.motor_command(log["rotor_commands"]) * (high - low)).astype(np.int64)
    for i in range(4):
        fields[f"motor[{i}]"] = motor[:, i]
    telemetry = np.hstack([log["rotor_speeds_telemetry"], log["rotor_speeds_indi_filtered"]])
    import dataclasses

    for name, which in (("omega", "omega"), ("omegaUnfiltered", "omega_unfiltered")):
        speeds = sensing.log_rotor_speeds(telemetry, dataclasses.replace(profile, logged_rotor_speed=which,
                                                                         log_round_rad_s=True))
        for i in range(4):
            fields[f"{name}[{i}]"] = speeds[:, i].astype(np.int64)
    for name, key in (("extPos", "position_ned"), ("posSp", "reference_position_ned")):
        millimetres = np.rint(np.asarray(log[key], dtype=float) * 1000.0).astype(np.int64)
        for i in range(3):
            fields[f"{name}[{i}]"] = millimetres[:, i]
    return fields


def accelerometer_header(profile) -> dict[str, object]:
    """The header lines the log reader needs for the accelerometer fields: ``acc_1G`` (counts per
    g) and ``acc_lpf_hz`` (blackbox.c prints the setting x 100, as the real logs' ``2500``)."""
    acc = profile.accelerometer
    return {"acc_1G": int(round(acc.counts_per_g)), "acc_lpf_hz": int(round(acc.lpf_hz * 100.0))}


def _unsigned_vb(value: int, out: bytearray) -> None:
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)


def encode_frames(fields: Mapping[str, np.ndarray]) -> tuple[bytes, list[bool]]:
    """The I frames of `fields` (name -> int column; ``loopIteration`` and ``time`` first, then
    any order) and which columns are signed: unsigned variable-byte for loopIteration, time,
    motor and omega (never negative), zig-zag signed variable-byte for the rest."""
    names = list(fields)
    columns = [np.asarray(fields[name], dtype=np.int64) for name in names]
    rows = len(columns[0]) if columns else 0
    if any(len(column) != rows for column in columns):
        raise ValueError("every blackbox field needs the same number of rows")
    signed = [not name.startswith(UNSIGNED_FIELDS) for name in names]
    out = bytearray()
    lists = [column.tolist() for column in columns]
    for row in range(rows):
        out.append(ord("I"))
        for values, is_signed in zip(lists, signed):
            value = values[row]
            if is_signed:
                value = (value << 1) ^ (value >> 63) if value < 0 else value << 1
                value &= 0xFFFFFFFF
            elif value < 0:
                raise ValueError("an unsigned blackbox field holds a negative value")
            if value > 0xFFFFFFFF:
                raise ValueError("a blackbox field value does not fit in 32 bits")
            _unsigned_vb(value, out)
    return bytes(out), signed


def blackbox_bytes(fields: Mapping[str, np.ndarray], *, header: Mapping[str, object] = ()) -> bytes:
    """A whole one-log blackbox file: the header (`header`'s extra lines after the format's own),
    the I frames and the end-of-log event."""
    names = list(fields)
    if names[:2] != ["loopIteration", "time"]:
        raise ValueError("the first two blackbox fields must be loopIteration and time")
    frames, signed = encode_frames(fields)
    count = len(names)
    lines = [("Product", "Blackbox flight data recorder by Nicholas Sherlock"), ("Data version", "2"),
             ("I interval", str(LOOP_ITERATIONS_PER_FRAME)), ("P interval", str(LOOP_ITERATIONS_PER_FRAME)),
             ("P ratio", "1"),
             ("Field I name", ",".join(names)), ("Field I signed", ",".join("1" if s else "0" for s in signed)),
             ("Field I predictor", ",".join(["0"] * count)),
             ("Field I encoding", ",".join("0" if s else "1" for s in signed)),
             ("Field P predictor", ",".join(["0"] * count)),
             ("Field P encoding", ",".join("0" if s else "1" for s in signed)),
             ("Firmware type", "Cleanflight"), ("Firmware revision", FIRMWARE_REVISION),
             ("gyro_scale", "0x3f800000"), ("blackbox_high_resolution", "1"),
             ("motorOutput", f"{MOTOR_OUTPUT[0]},{MOTOR_OUTPUT[1]}"), ("looptime", "125"),
             ("pid_process_denom", "4")]
    lines += [(str(key), str(value)) for key, value in dict(header).items()]
    text = "".join(f"H {key}:{value}\n" for key, value in lines).encode("ascii")
    end = bytes([ord("E"), 0xFF]) + b"End of log\x00"
    return text + frames + end


def write_blackbox(path: str | os.PathLike[str], fields: Mapping[str, np.ndarray], *,
                   header: Mapping[str, object] = ()) -> os.PathLike:
    """Write `blackbox_bytes(fields, header=header)` to `path` atomically; returns the path."""
    return write_bytes_atomic(path, blackbox_bytes(fields, header=header))
