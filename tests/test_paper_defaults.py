"""The simulation studies' defaults are the paper's stated settings, and every result says which
rotor-speed measurement it used.

Section III-B-2 adds noise to attitude, velocity and body rates only: the rotor speeds are
measured exactly, so `FlightConfig.esc_telemetry` (and the vibration study's) default to False;
the ESC telemetry model stays a flag.  Sweep stores keep the encoding they had before the default
changed, so the key of a run means the same flight as before: checked here against spec
parameters written out by hand in the old format.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from mjcsd.cli.quadrotor import single_flight_parser, sweep_parser
from mjcsd.cli.vibration import parser as vibration_parser
from mjcsd.studies.quadrotor import analysis, config
from mjcsd.studies.quadrotor.config import FlightConfig, _config_from_params, _flight_params, loe_specs
from mjcsd.studies.quadrotor.run import flight_summary, fly, json_summary
from mjcsd.studies.real_craft.config import PAPER_CHAIN, RealCraftCondition
from mjcsd.studies.vibration.config import VibrationCondition, vibration_specs
from mjcsd.sweep import RunSpec, spec_params

# What `_flight_params(FlightConfig())` wrote while the default was the ESC telemetry model.
OLD_TELEMETRY_PARAMS = {"trajectory": "hover", "damaged_rotor": 3, "duration_s": 20.0, "fault_start_s": 0.0,
                        "omega_max": None, "allocation": None, "speed_reading": "peak", "climb_rate_m_s": None,
                        "effectiveness": 1.0}


def test_the_paper_chain_measures_rotor_speeds_exactly_by_default():
    assert FlightConfig().esc_telemetry is False
    assert VibrationCondition().esc_telemetry is False
    assert VibrationCondition().flight_config().esc_telemetry is False
    # The real-craft study's paper chain reads them as the paper's simulation does, its real chain does not.
    assert RealCraftCondition(chain=PAPER_CHAIN).flight_config().esc_telemetry is FlightConfig().esc_telemetry


def test_a_default_flight_monitors_the_true_rotor_speeds():
    record = fly(FlightConfig(duration_s=0.1), seed=0)
    np.testing.assert_array_equal(record.monitored, record.log["rotor_speeds"])
    assert json_summary(record)["esc_telemetry"] is False


def test_store_keys_keep_the_encoding_of_before_the_default_changed():
    telemetry = loe_specs(["hover"], [1.0], [0], base=FlightConfig(esc_telemetry=True))[0]
    assert telemetry.key == RunSpec("hover_lambda1", {"flight": OLD_TELEMETRY_PARAMS}, 0).key
    exact = loe_specs(["hover"], [1.0], [0])[0]  # the new default
    old_exact = RunSpec("hover_lambda1_exact", {"flight": {**OLD_TELEMETRY_PARAMS, "esc_telemetry": False}}, 0)
    assert exact.key == old_exact.key
    assert exact.key != telemetry.key and exact.condition != telemetry.condition


@pytest.mark.parametrize("telemetry", [True, False])
def test_flight_params_read_back_to_the_same_config(telemetry):
    flight = FlightConfig(trajectory="spiral", loss_of_effectiveness=0.5, esc_telemetry=telemetry)
    params = _flight_params(flight)
    assert ("esc_telemetry" in params) is (not telemetry)
    assert _config_from_params(params) == flight
    # A stored run without the field is a telemetry run, whatever the dataclass default is now.
    assert _config_from_params(OLD_TELEMETRY_PARAMS).esc_telemetry is True


def test_the_vibration_default_is_the_exact_condition_of_before():
    old_exact = spec_params(VibrationCondition(esc_telemetry=False))
    assert spec_params(VibrationCondition()) == old_exact
    telemetry = vibration_specs(["hover"], [0.0], [1.0], [False], [0], base=VibrationCondition(esc_telemetry=True))
    exact = vibration_specs(["hover"], [0.0], [1.0], [False], [0])
    # Same condition name, other parameters: a store of one is refused for the other (StoreConflict).
    assert telemetry[0].condition == exact[0].condition and telemetry[0].params != exact[0].params


@pytest.mark.parametrize("make", [sweep_parser, lambda: single_flight_parser("hover"), vibration_parser])
def test_the_flags_choose_the_measurement_and_refuse_both(make, capsys):
    assert make().parse_args([]).esc_telemetry is False
    assert make().parse_args(["--esc-telemetry"]).esc_telemetry is True
    assert make().parse_args(["--exact-rotor-speeds"]).esc_telemetry is False  # the default, spelled out
    with pytest.raises(SystemExit) as exit_info:
        make().parse_args(["--esc-telemetry", "--exact-rotor-speeds"])
    assert exit_info.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_esc_telemetry_must_be_a_bool():
    with pytest.raises(ValueError, match="esc_telemetry must be True or False"):
        FlightConfig(esc_telemetry="no")


def test_tables_and_reports_record_the_measurement():
    runs = []
    for telemetry in (False, True):
        for lam in (1.0, 0.5):
            flight = FlightConfig.from_effectiveness(lam, duration_s=0.2, esc_telemetry=telemetry)
            summary = flight_summary(fly(flight, seed=0))
            runs.append({**summary, "lambda": lam, "setting": telemetry})
    runs = pd.DataFrame(runs)
    for telemetry, group in runs.groupby("setting"):
        table = analysis.loe_table(group)
        assert list(table["esc_telemetry"]) == [telemetry, telemetry]
        text = analysis.paper_comparison(table, group)
        assert ("DShot ESC telemetry" in text) is telemetry and ("measured exactly" in text) is (not telemetry)
    mixed = analysis.loe_table(runs)
    assert mixed["esc_telemetry"].isna().all()  # two settings in one condition: not one reading
    assert config.rotor_speed_reading(None) == "rotor-speed measurement not recorded"
    assert json.loads(json.dumps(json_summary(fly(FlightConfig(duration_s=0.1, esc_telemetry=True), 0))))[
        "esc_telemetry"] is True
