"""The identification command on the real craft's logs (skipped where they are absent), and its refusals.

Two of the IROS 2024 logs (the shortest, so the test stays short) are linked into a temporary
folder: one is identified on, the other held out.  Checked: the identified k, tau and G1 are
finite with confidence intervals, the held-out R^2 is computed, the logs' FLU sensor frame is
detected, the files are written, and the rotor layout read off G1 is the Betaflight order.
Bad input (no folder, an empty one, a file that is not a log, an unknown log name, a negative
mass, an --out that is a file) ends with one line on stderr, exit 2, and nothing written.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import _log_oracle
from mjcsd.cli import identify as command

IDENTIFY_ON, HELD_OUT = "LOG00259", "LOG00262"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = _log_oracle.real_logs_dir()
    if folder is None or not all((folder / f"{n}.BFL").is_file() for n in (IDENTIFY_ON, HELD_OUT)):
        pytest.skip("no real blackbox logs (../shared/real-logs absent and $MJCSD_REAL_LOGS unset)")
    logs = tmp_path_factory.mktemp("logs")
    for name in (IDENTIFY_ON, HELD_OUT):
        (logs / f"{name}.BFL").symlink_to(folder / f"{name}.BFL")
    out = tmp_path_factory.mktemp("out") / "identification"
    result = command.main(["--logs", str(logs), "--identify", IDENTIFY_ON, "--out", str(out)])
    return result, out


def test_identified_numbers_are_finite_with_intervals(run):
    result, _ = run
    ident = result.identification
    k = ident.thrust.thrust_coefficient
    lo, hi = k.interval()
    assert math.isfinite(k.value) and 0 < lo < k.value < hi
    # A 3-inch craft of 0.43 kg hovering near 2000 rad/s: k within a factor 1.5 of m g / (4 omega^2).
    assert 1.5e-7 < k.value < 4.5e-7
    for motor in ident.motors:
        lo, hi = motor.tau_s.interval()
        assert 0.005 < lo < motor.tau_s.value < hi < 0.1
    eff = ident.effectiveness
    assert np.all(np.isfinite(eff.g1)) and np.all(eff.g1_se > 0)
    from mjcsd.identification.airframe import frame_check

    assert frame_check(eff)["matches_betaflight_order"]


def test_held_out_r2_is_computed(run):
    result, out = run
    assert result.held_out == (HELD_OUT,)
    (validation,) = result.validation
    assert validation["flight"] == HELD_OUT
    assert math.isfinite(validation["thrust"]["r2"])
    assert all(math.isfinite(m["r2"]) for m in validation["motors"].values())
    assert all(math.isfinite(validation["effectiveness"][a]["r2"]) for a in "pqr")
    data = json.loads((out / "identification.json").read_text())
    assert data["held_out"] == [HELD_OUT] and data["identified_on"] == [IDENTIFY_ON]
    for name in ("report.md", "per_flight.csv", "validation.csv", "replay.csv", "replay.png", "effectiveness.png"):
        assert (out / name).is_file(), name
    assert "commit" in (out / "report.md").read_text()


def test_the_real_airframe_is_closer_than_the_paper_s(run):
    result, _ = run
    by = {(r.flight, r.model): r for r in result.replays}
    for flight in (IDENTIFY_ON, HELD_OUT):
        paper, real = by[(flight, "paper")], by[(flight, "tudelft-3inch")]
        assert real.sensor_aligned
        assert real.thrust_axis["nrmse"] < paper.thrust_axis["nrmse"]
        assert real.angular_acceleration["p"]["nrmse"] < paper.angular_acceleration["p"]["nrmse"]


def test_the_iros_logs_are_detected_as_flu(run):
    result, _ = run
    assert {row["sensor_frame"] for row in result.per_flight} == {"FLU"}


def _refused(capsys, argv):
    with pytest.raises(SystemExit) as exit_info:
        command.main(argv)
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert error and "error:" in error[-1]
    return error[-1]


def test_bad_input_is_refused_and_nothing_is_written(tmp_path, capsys):
    out = tmp_path / "out"
    assert "not a folder" in _refused(capsys, ["--logs", str(tmp_path / "missing"), "--out", str(out)])
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no blackbox logs" in _refused(capsys, ["--logs", str(empty), "--out", str(out)])
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "LOG1.BFL").write_bytes(b"this is not a blackbox log\n" * 10)
    _refused(capsys, ["--logs", str(garbage), "--out", str(out)])
    assert "--mass" in _refused(capsys, ["--logs", str(empty), "--mass", "-1", "--out", str(out)])
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    _refused(capsys, ["--logs", str(empty), "--out", str(a_file)])
    assert not out.exists()


def test_an_unknown_log_name_is_refused(tmp_path, capsys):
    folder = _log_oracle.real_logs_dir()
    if folder is None or not (folder / f"{IDENTIFY_ON}.BFL").is_file():
        pytest.skip("no real blackbox logs (../shared/real-logs absent and $MJCSD_REAL_LOGS unset)")
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / f"{IDENTIFY_ON}.BFL").symlink_to(folder / f"{IDENTIFY_ON}.BFL")
    out = tmp_path / "out"
    assert "no log named" in _refused(capsys, ["--logs", str(logs), "--identify", "LOG99999", "--out", str(out)])
    assert not out.exists()
