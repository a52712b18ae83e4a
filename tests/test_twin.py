"""The closed-loop twin (`mjcsd.flight.blackbox`, `mjcsd.studies.twin`).

- The twin's blackbox log is a valid Betaflight blackbox log: orangebox (the independent
  decoder, imported from its wheel in ``.cache/oracle/``, skipped where absent) reads it frame for
  frame as the fields written.
- The fields are the record's signals in the real logs' units and frames (gyro forward-left-up
  in 0.1 deg/s, rate setpoint forward-right-down, rotor speeds whole rad/s, motor DShot values).
- The statistics find what a synthetic log holds: the hold segment, an AR(1) signal's AC1, a line
  above the floor, zero rate error when the setpoint equals the gyro in the other frame.
- Through the log reader (`mjcsd.logs`, skipped until it is present): the twin hovers where the
  real craft does.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from mjcsd.flight import fly_compiled
from mjcsd.flight.blackbox import MOTOR_OUTPUT, blackbox_bytes, blackbox_fields, encode_frames, write_blackbox
from mjcsd.parameters.airframes import TUDELFT_3INCH
from mjcsd.studies.real_craft.config import RealCraftCondition
from mjcsd.studies.twin import analysis
from mjcsd.studies.twin.study import TWIN_PROFILE

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def twin_record():
    condition = RealCraftCondition(task="hover", duration_s=3.0, chain="indiflight-3inch")
    return fly_compiled(condition.flight_config(), 2, chain=TWIN_PROFILE, parameters=TUDELFT_3INCH,
                        trajectory=condition.trajectory())


def _orangebox():
    wheels = sorted((ROOT / ".cache" / "oracle").glob("orangebox-*.whl"))
    if not wheels:
        pytest.skip("orangebox's wheel is not in .cache/oracle/ (pip download orangebox==0.5.0 --no-deps)")
    sys.path.insert(0, str(wheels[-1]))
    from orangebox import Parser

    return Parser


def test_orangebox_reads_the_twin_log_frame_for_frame(twin_record, tmp_path):
    parser = _orangebox()
    fields = blackbox_fields(twin_record, TUDELFT_3INCH, TWIN_PROFILE)
    path = write_blackbox(tmp_path / "twin.BFL", fields)
    log = parser.load(str(path))
    assert list(log.field_names) == list(fields)
    decoded = np.array([frame.data for frame in log.frames()], dtype=np.int64)
    np.testing.assert_array_equal(decoded, np.column_stack(list(fields.values())))
    assert log.headers["Firmware revision"].startswith("Indiflight") and "simulated" in log.headers["Firmware revision"]


def test_the_fields_are_the_records_signals_in_the_logs_units_and_frames(twin_record):
    fields = blackbox_fields(twin_record, TUDELFT_3INCH, TWIN_PROFILE)
    log = twin_record.log
    counts = 180.0 / math.pi * 10.0
    np.testing.assert_array_equal(fields["gyroADC[0]"], np.rint(log["gyro_filtered"][:, 0] * counts))
    np.testing.assert_array_equal(fields["gyroADC[1]"], np.rint(-log["gyro_filtered"][:, 1] * counts))
    np.testing.assert_array_equal(fields["gyroADCafterRpm[2]"], np.rint(-log["gyro_after_rpm"][:, 2] * counts))
    np.testing.assert_array_equal(fields["gyroSp[1]"], np.rint(log["rate_command"][:, 1] * counts))
    np.testing.assert_array_equal(fields["omega[3]"], np.rint(log["rotor_speeds_indi_filtered"][:, 3]))
    np.testing.assert_array_equal(fields["omegaUnfiltered[0]"], np.rint(log["rotor_speeds_telemetry"][:, 0]))
    motor = np.column_stack([fields[f"motor[{i}]"] for i in range(4)])
    assert motor.min() > MOTOR_OUTPUT[0] and motor.max() < MOTOR_OUTPUT[1]
    np.testing.assert_array_equal(np.diff(fields["time"]), 2000)  # 500 Hz, the public logs' rate
    np.testing.assert_array_equal(fields["extPos[2]"], np.rint(log["position_ned"][:, 2] * 1000.0))


def test_signed_fields_zigzag_and_bad_values_are_refused():
    frames, signed = encode_frames({"loopIteration": np.array([0]), "time": np.array([300]),
                                    "gyroADC[0]": np.array([-1])})
    assert signed == [False, False, True]
    assert frames == bytes([ord("I"), 0, 0xAC, 0x02, 1])  # 300 = 0b10_0101100; zigzag(-1) = 1
    with pytest.raises(ValueError, match="negative"):
        encode_frames({"loopIteration": np.array([0]), "time": np.array([-5])})
    with pytest.raises(ValueError, match="loopIteration and time"):
        blackbox_bytes({"time": np.array([0]), "loopIteration": np.array([0])})


class _SyntheticLog:
    """The column model's interface (`fields`, `time_s`, `column`) over given SI columns."""

    def __init__(self, time_s, columns):
        self.time_s = np.asarray(time_s)
        self._columns = columns
        self.fields = tuple(columns)

    def column(self, name):
        return np.asarray(self._columns[name], float)


def test_the_statistics_find_what_a_synthetic_log_holds():
    rng = np.random.default_rng(4)
    n = 5000
    time = np.arange(n) / 500.0
    columns = {}
    phi = 0.8
    for i in range(4):
        noise = rng.standard_normal(n)
        ar = np.zeros(n)
        for k in range(1, n):
            ar[k] = phi * ar[k - 1] + noise[k]
        columns[f"omega[{i}]"] = 2000.0 + ar
        columns[f"omegaUnfiltered[{i}]"] = 2000.0 + noise
        columns[f"motor[{i}]"] = np.full(n, 0.3)
    line = 50.0 * np.sin(2 * math.pi * 100.0 * time)  # a line at 100 Hz, far above the unit floor
    gyro = np.column_stack([rng.standard_normal(n) + line, rng.standard_normal(n), rng.standard_normal(n)])
    for i in range(3):
        columns[f"gyroADCafterRpm[{i}]"] = gyro[:, i]
        columns[f"gyroADC[{i}]"] = gyro[:, i]
        columns[f"gyroSp[{i}]"] = gyro[:, i] * (1.0 if i == 0 else -1.0)  # FRD setpoint = FLU gyro flipped
    position = np.zeros((n, 3))
    position[:1000, 0] = 5.0  # far from the setpoint for the first 2 s
    for i in range(3):
        columns[f"extPos[{i}]"] = position[:, i]
        columns[f"posSp[{i}]"] = np.zeros(n)
    log = _SyntheticLog(time, columns)
    found = analysis.segments(log)
    assert found["flight"].all() and not found["hold"][:1000].any() and found["hold"][1000:].all()
    stats = analysis.segment_statistics(log, found["hold"])
    # AR(1) with phi 0.8 after a D = 6 moving-average detrend: below phi, well above white noise.
    from mjcsd import indicators

    expected = np.median(indicators.median_ac1(indicators.resilience_indicator(
        np.column_stack([columns[f"omega[{i}]"][1000:] for i in range(4)]), 6, 48)))
    assert stats["ac1_omega"] == pytest.approx(expected, abs=1e-4)  # (the 500 Hz grid is rebuilt from t0)
    assert 0.3 < stats["ac1_omega"] < 0.8 and abs(stats["ac1_omega_unfiltered"]) < 0.15
    frequencies, density = stats["_spectra"]["gyro"]
    line_psd, floor = analysis.line_and_floor(frequencies, density, 100.0)
    assert 10 * math.log10(line_psd / floor) > 20
    assert stats["rate_error_rms_roll"] == 0.0 and stats["rate_error_rms_pitch"] == 0.0
    assert stats["median_omega"] == pytest.approx(2000.0, abs=0.2)


def test_the_twin_hovers_where_the_real_craft_does_through_the_log_reader(tmp_path):
    pytest.importorskip("mjcsd.logs", reason="the blackbox reader (mjcsd.logs) is not in this checkout")
    from mjcsd.logs import read_log
    from mjcsd.studies.twin.study import fly_twin

    path = fly_twin("hover", "tudelft-3inch", 1, 4.0, tmp_path)
    [log] = read_log(path)
    assert log.unit("omega[0]") == "rad/s" and log.unit("gyroADC[0]") == "rad/s"
    stats = analysis.segment_statistics(log, analysis.segments(log)["hold"])
    assert 1940.0 < stats["median_omega"] < 2009.0  # the 27 public flights' medians
    assert 0.0 < stats["ac1_omega_unfiltered"] < stats["ac1_omega"] < 1.0


@pytest.mark.parametrize("argv, message", [
    (["--real-logs", "/nonexistent/logs"], "no real .BFL logs"),
    (["--docs", "twin.txt"], "--docs must name a .md file"),
    (["--section-iv-damage", "dent"], "--section-iv-damage"),
    (["--seeds", "0"], "--seeds"),
])
def test_the_twin_command_refuses_nonsense_with_one_line_and_writes_nothing(argv, message, tmp_path, capsys,
                                                                             monkeypatch):
    from mjcsd.cli.twin import main

    monkeypatch.chdir(tmp_path)
    real = tmp_path / "real"
    real.mkdir()
    (real / "x.BFL").write_bytes(b"")
    base = ["--real-logs", str(real)] if "--real-logs" not in argv else []
    with pytest.raises(SystemExit) as stop:
        main(base + argv + ["--out", str(tmp_path / "out"), "--quiet"])
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_real_craft_command_refuses_an_unknown_airframe(capsys):
    from mjcsd.cli.real_craft import main

    with pytest.raises(SystemExit) as stop:
        main(["--airframes", "cinewhoop", "--out", "/nonexistent/never"])
    assert stop.value.code == 2 and "--airframes" in capsys.readouterr().err


def test_the_rpm_notches_follow_the_twins_rotors_at_316_hz(twin_record):
    """On TU Delft's airframe the RPM filter's motor frequencies sit at its rotors' ~316 Hz at hover."""
    motor_hz = np.median(twin_record.log["rpm_filter_motor_hz"][len(twin_record.time) // 2:], axis=0)
    np.testing.assert_allclose(motor_hz, TUDELFT_3INCH.hover_rotor_speed() / (2 * math.pi), rtol=0.01)


def _real_logs_dir():
    import os

    for candidate in (os.environ.get("MJCSD_REAL_LOGS"), ROOT.parent / "shared" / "real-logs"):
        if candidate and Path(candidate).is_dir() and sorted(Path(candidate).glob("*.BFL")):
            return Path(candidate)
    return None


def test_the_twin_command_writes_the_page_from_the_real_and_the_twin_logs(tmp_path):
    """End to end, short: twin logs written and read back, the real logs read by the same reader,
    the comparison and the page (stamped with a commit) written; Section IV skipped here."""
    pytest.importorskip("mjcsd.logs", reason="the blackbox reader (mjcsd.logs) is not in this checkout")
    real = _real_logs_dir()
    if real is None:
        pytest.skip("no real blackbox logs: ../shared/real-logs is absent and $MJCSD_REAL_LOGS is unset")
    import pandas as pd

    from mjcsd.cli.twin import main

    page = tmp_path / "docs" / "twin.md"
    frame = main(["--real-logs", str(real), "--seeds", "1", "--duration", "4", "--no-section-iv", "--quiet",
                  "--out", str(tmp_path / "out"), "--docs", str(page)])
    assert len(list((tmp_path / "out" / "logs").glob("*.BFL"))) == 4  # 2 airframes x 2 tasks
    rows = pd.read_csv(tmp_path / "out" / "rows.csv")
    assert set(rows["source"]) == {"real", "twin"} and len(rows[rows["source"] == "real"]) >= 9
    twin = frame[(frame["airframe"] == "tudelft-3inch") & (frame["task"] == "hover")].set_index("statistic")
    assert bool(twin.loc["median_omega", "inside"])  # the airframe hovers where the real craft does
    text = page.read_text()
    assert "Generated by `experiments/twin.py` at commit" in text and "figures/twin_spectra.png" in text
    assert (tmp_path / "docs" / "figures" / "twin_spectra.png").stat().st_size > 0
