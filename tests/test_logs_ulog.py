"""PX4 ULog files through pyulog into the column model, on logs written here from the format's
specification (tests/_ulog_writer.py): rotor speeds from esc_status as omega[i] in rad/s, rates,
accelerations and actuator outputs held onto the time-base topic's rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _ulog_writer import ULogWriter
from mjcsd import logs


def write_ulog(path, *, with_esc=True, samples=200):
    writer = ULogWriter(start_us=1000)
    writer.format("esc_report", [("uint64_t", "timestamp"), ("int32_t", "esc_rpm"), ("float", "esc_voltage")])
    writer.format("esc_status", [("uint64_t", "timestamp"), ("uint8_t", "esc_count"), ("esc_report[8]", "esc")])
    writer.format("vehicle_angular_velocity", [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"),
                                               ("float[3]", "xyz")])
    writer.format("sensor_combined", [("uint64_t", "timestamp"), ("float[3]", "gyro_rad"),
                                      ("uint32_t", "gyro_integral_dt"), ("float[3]", "accelerometer_m_s2")])
    writer.format("actuator_outputs", [("uint64_t", "timestamp"), ("uint32_t", "noutputs"), ("float[16]", "output")])
    writer.format("vehicle_status", [("uint64_t", "timestamp"), ("uint8_t", "arming_state")])
    writer.add_info("sys_name", "PX4")
    writer.add_info("ver_hw", "SITL")
    writer.add_parameter("MC_ROLLRATE_P", 0.15)
    writer.add_parameter("MPC_XY_CRUISE", 5.0)
    esc = writer.subscribe("esc_status") if with_esc else None
    rates = writer.subscribe("vehicle_angular_velocity")
    imu = writer.subscribe("sensor_combined")
    outputs = [writer.subscribe("actuator_outputs", 0), writer.subscribe("actuator_outputs", 1)]
    writer.subscribe("vehicle_status")
    truth = {"esc_t": [], "rpm": [], "rate_t": [], "rate": [], "acc_t": [], "acc": [], "out_t": [], "out": []}
    for k in range(samples):
        t = 20_000 + 2_500 * k  # esc_status at 400 Hz
        if with_esc:
            rpm = [9000 + 10 * k + 100 * i for i in range(4)]
            writer.sample(esc, {"timestamp": t, "esc_count": 4,
                                "esc": [{"timestamp": t, "esc_rpm": r, "esc_voltage": 15.5} for r in rpm]})
            truth["esc_t"].append(t)
            truth["rpm"].append(rpm)
        for j in range(2):  # rates at 800 Hz, offset
            tr = t + 300 + 1250 * j
            rate = [0.01 * k, -0.02 * j, 0.5]
            writer.sample(rates, {"timestamp": tr, "timestamp_sample": tr, "xyz": rate})
            truth["rate_t"].append(tr)
            truth["rate"].append(rate)
        ta = t + 700
        acc = [0.1, -0.2, -9.81 + 0.001 * k]
        writer.sample(imu, {"timestamp": ta, "gyro_rad": [0, 0, 0], "gyro_integral_dt": 4000, "accelerometer_m_s2": acc})
        truth["acc_t"].append(ta)
        truth["acc"].append(acc)
        if k % 4 == 0:
            out = [1000.0 + k + i for i in range(16)]
            writer.sample(outputs[0], {"timestamp": t + 100, "noutputs": 4, "output": out})
            writer.sample(outputs[1], {"timestamp": t + 100, "noutputs": 2, "output": [0.0] * 16})
            truth["out_t"].append(t + 100)
            truth["out"].append(out)
    writer.dropout(20_000 + 2_500 * 50 + 1, 7)
    path.write_bytes(writer.bytes())
    return {key: np.array(value) for key, value in truth.items()}


def _held(times, values, at):
    index = np.searchsorted(times, at, side="right") - 1
    out = values[np.maximum(index, 0)].astype(float)
    out[index < 0] = np.nan
    return out


def test_ulog_rotor_speeds_rates_accelerations_outputs(tmp_path):
    path = tmp_path / "flight.ulg"
    truth = write_ulog(path)
    (log,) = logs.read_log(path)
    assert log.kind == "ulog" and log.header["time_base"] == "esc_status" and log.header["sys_name"] == "PX4"
    assert log.header["parameters"]["MC_ROLLRATE_P"] == pytest.approx(0.15)
    np.testing.assert_array_equal(log.time_s, truth["esc_t"] * 1e-6)
    for i in range(4):
        np.testing.assert_array_equal(log.raw(f"esc_status.esc[{i}].esc_rpm"), truth["rpm"][:, i])
        np.testing.assert_allclose(log.column(f"omega[{i}]"), truth["rpm"][:, i] * 2 * math.pi / 60)
        assert log.unit(f"omega[{i}]") == "rad/s"
    rate = log.column("vehicle_angular_velocity.xyz[0]")
    np.testing.assert_allclose(rate, _held(truth["rate_t"], truth["rate"][:, 0].astype(np.float32), truth["esc_t"]))
    assert log.unit("vehicle_angular_velocity.xyz[0]") == "rad/s"
    acc = log.column("sensor_combined.accelerometer_m_s2[2]")
    np.testing.assert_allclose(acc, _held(truth["acc_t"], truth["acc"][:, 2].astype(np.float32), truth["esc_t"]))
    assert log.unit("sensor_combined.accelerometer_m_s2[2]") == "m/s^2"
    assert not log.defined("sensor_combined.accelerometer_m_s2[2]")[0] and np.isnan(acc[0])
    out = log.column("actuator_outputs.output[1]")
    np.testing.assert_allclose(out, _held(truth["out_t"], truth["out"][:, 1], truth["esc_t"]))
    assert "actuator_outputs_1.output[0]" in log.fields and log.unit("actuator_outputs.output[1]") == "raw"
    assert not any(name.startswith("vehicle_status") for name in log.fields)  # a topic not read
    assert "omega[3]" in log.fields and "omega[4]" not in log.fields  # esc_count is 4 of 8 reports
    assert log.damage.dropouts == 1 and log.damage.dropout_ms == 7 and not log.damage.clean
    frame = log.to_frame(["omega[0]", "vehicle_angular_velocity.xyz[2]"])
    assert list(frame.columns) == ["time_s", "omega[0]", "vehicle_angular_velocity.xyz[2]"]


def test_ulog_without_esc_status_uses_the_rates(tmp_path):
    path = tmp_path / "no_esc.ulg"
    truth = write_ulog(path, with_esc=False, samples=50)
    (log,) = logs.read_log(path)
    assert log.header["time_base"] == "vehicle_angular_velocity"
    np.testing.assert_array_equal(log.time_s, truth["rate_t"] * 1e-6)
    assert not [name for name in log.fields if name.startswith("omega")]


def test_broken_ulog_is_refused_in_one_line(tmp_path):
    path = tmp_path / "broken.ulg"
    write_ulog(path, samples=5)
    path.write_bytes(path.read_bytes()[:20])
    with pytest.raises(logs.LogError) as error:
        logs.read_log(path)
    assert "\n" not in str(error.value)
