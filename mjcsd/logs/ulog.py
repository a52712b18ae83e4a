"""PX4 ULog files (``.ulg``), read with pyulog, into the same column model as a blackbox log.

The rows are the samples of one time-base topic (`TIME_BASES`: the rotor speeds of
``esc_status`` when logged, else the body rates, else the IMU); every other topic's fields hold
their latest sample at or before each row (zero-order hold; `FlightLog.defined` is False before a
topic's first sample).  Fields are named ``<topic>.<field>`` as pyulog flattens them
(``esc_status.esc[0].esc_rpm``), with ``_<instance>`` after the topic for a second instance
(``actuator_outputs_1.output[0]``); ``omega[i]`` is rotor i's speed in rad/s, from
``esc_status.esc[i].esc_rpm``, for the ``esc_count`` ESCs logged (the name Indiflight's blackbox logs use for the same quantity).
Units (`column`): PX4 logs SI already (rad/s, m/s^2) except the ESC's rpm, converted to rad/s;
actuator outputs are raw (PWM microseconds, or the -1..1 / 0..1 normalised ``actuator_motors``).

Damage: pyulog's corruption flag counts as one corrupt stretch; logged dropouts are counted.
"""

from __future__ import annotations

import math
import os

import numpy as np

from mjcsd.logs._model import Damage, FlightLog, LogError

# Topics read, and the fields of each (a prefix: every element of an array field).
TOPICS = {
    "esc_status": ("esc_count", "esc["),
    "vehicle_angular_velocity": ("xyz[",),
    "vehicle_acceleration": ("xyz[",),
    "sensor_combined": ("gyro_rad[", "accelerometer_m_s2["),
    "actuator_outputs": ("noutputs", "output["),
    "actuator_motors": ("control[",),
    "vehicle_rates_setpoint": ("roll", "pitch", "yaw", "thrust_body["),
}
TIME_BASES = ("esc_status", "vehicle_angular_velocity", "sensor_combined")
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
MAX_ROTORS = 8

_UNITS = {
    "vehicle_angular_velocity.xyz": "rad/s",
    "vehicle_acceleration.xyz": "m/s^2",
    "sensor_combined.gyro_rad": "rad/s",
    "sensor_combined.accelerometer_m_s2": "m/s^2",
    "vehicle_rates_setpoint.roll": "rad/s",
    "vehicle_rates_setpoint.pitch": "rad/s",
    "vehicle_rates_setpoint.yaw": "rad/s",
}


def _unit(name: str):
    base = name.split("[")[0]
    if name.endswith(".esc_rpm"):
        return (lambda raw: raw.astype(np.float64) * RPM_TO_RAD_S, "rad/s")
    for key, unit in _UNITS.items():
        topic, field = key.split(".")
        if base == key or (name.startswith(topic + ".") and name[len(topic) + 1:].split("[")[0] == field):
            return (lambda raw: raw.astype(np.float64), unit)
    return None


def read_ulog(path: str | os.PathLike[str], *, time_base: str | None = None) -> FlightLog:
    """The ULog at `path` as one `FlightLog` (rows: `time_base`'s samples; default: `TIME_BASES`)."""
    path = os.fspath(path)
    try:
        from pyulog import ULog
    except ImportError as error:  # pragma: no cover - pyulog is a dependency
        raise LogError(f"{path}: reading a ULog needs pyulog ({error})") from None
    try:
        ulog = ULog(path, list(TOPICS))
    except Exception as error:  # noqa: BLE001 - pyulog raises anything on a broken file
        raise LogError(f"{path}: not a readable ULog ({type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''})") from None
    datasets = {}
    for data in ulog.data_list:
        topic = data.name if data.multi_id == 0 else f"{data.name}_{data.multi_id}"
        datasets[topic] = data
    base_name = time_base
    if base_name is None:
        base_name = next((name for name in TIME_BASES if name in datasets), None)
        if base_name is None:
            base_name = next(iter(sorted(datasets)), None)
    if base_name is None:
        raise LogError(f"{path}: the ULog logs none of the topics read ({', '.join(TOPICS)})")
    if base_name not in datasets:
        raise LogError(f"{path}: the ULog has no topic {base_name!r} (it has {', '.join(sorted(datasets))})")
    base = datasets[base_name]
    stamps = np.asarray(base.data["timestamp"], np.int64)
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    values: dict[str, np.ndarray] = {}
    defined: dict[str, np.ndarray] = {}
    scales = {}
    fields: list[str] = []
    for topic in sorted(datasets, key=lambda name: (name != base_name, name)):
        data = datasets[topic]
        family = topic.rsplit("_", 1)[0] if topic not in TOPICS and topic.rsplit("_", 1)[0] in TOPICS else topic
        prefixes = TOPICS.get(family, ())
        times = np.asarray(data.data["timestamp"], np.int64)
        topic_order = np.argsort(times, kind="stable")
        times = times[topic_order]
        if topic == base_name:
            rows, mask = np.arange(len(stamps)), None
        else:
            rows = np.searchsorted(times, stamps, side="right") - 1
            mask = rows >= 0
            rows = np.where(mask, rows, 0)
        for key, column in data.data.items():
            if key == "timestamp" or not any(key == p or key.startswith(p) for p in prefixes):
                continue
            source = np.asarray(column)[topic_order] if topic != base_name else np.asarray(column)[order]
            if len(source) == 0:
                continue
            kind = np.float64 if source.dtype.kind == "f" else np.int64
            picked = source[rows].astype(kind)
            if mask is not None:
                picked = np.where(mask, picked, 0).astype(kind)
                defined[f"{topic}.{key}"] = mask
            name = f"{topic}.{key}"
            values[name] = picked
            fields.append(name)
            unit = _unit(f"{family}.{key}")
            if unit is not None:
                scales[name] = unit
    # omega[i]: the rotor speeds [rad/s] under the name the blackbox logs give them
    counts = values.get("esc_status.esc_count")
    rotors = int(counts.max()) if counts is not None and len(counts) else MAX_ROTORS
    for i in range(min(rotors, MAX_ROTORS)):  # the ESCs the log says are there
        source = f"esc_status.esc[{i}].esc_rpm"
        if source in values:
            values[f"omega[{i}]"] = values[source]
            if source in defined:
                defined[f"omega[{i}]"] = defined[source]
            scales[f"omega[{i}]"] = scales[source]
            fields.append(f"omega[{i}]")
    header = {key: value for key, value in ulog.msg_info_dict.items()}
    header["parameters"] = dict(ulog.initial_parameters)
    header["time_base"] = base_name
    damage = Damage(corrupt=int(bool(ulog.file_corruption)), dropouts=len(ulog.dropouts),
                    dropout_ms=int(sum(d.duration for d in ulog.dropouts)))
    return FlightLog(source=path, index=0, kind="ulog", header=header, fields=tuple(fields),
                     time_s=stamps * 1e-6, values=values, defined=defined, scales=scales, damage=damage)
