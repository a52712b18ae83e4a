"""Simulating on after the first failure: `run_episode(stop_on_failure=False)` and the cart-pole's
``continue_after_escape`` (the whole-episode MAE of the paper's Table I).

Properties, each checked against the default stop of the same seed (the reference run), or
against an independent quantity: a continued run is the stopped run up to the escape's row, bit
for bit; its outcome and escape time are the stopped run's; it reaches the episode's full length;
the whole-episode MAE is the mean |theta| of MuJoCo's hinge position over every sample; and the
scene lets the pole swing freely (no contacts, an unlimited hinge).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjcsd.episode import DIVERGED, IndicatorSettings, run_episode
from mjcsd.studies.cartpole.analysis import markdown_table, summarize
from mjcsd.studies.cartpole.config import (
    CARTPOLE_CONTROL_DT_S,
    TABLE_COLUMNS,
    Variant,
    destabilize_conditions,
    mass_conditions,
    study_specs,
)
from mjcsd.studies.cartpole.run import rows_to_escape, run_cartpole_episode, run_metrics, run_spec
from mjcsd.systems.cartpole import ESCAPE_ANGLE_RAD, ESCAPED, HINGE_JOINT, STABLE, build_model

DURATION_S = 3.0


# --- run_episode on a plant whose whole run is known -------------------------------------------

class _Ramp:
    """x grows by `rate` per step; its numerics fail at step `fail_at` (None: never)."""

    control_dt = 0.1

    def __init__(self, rate: float = 1.0, fail_at: int | None = None) -> None:
        self.rate, self.fail_at = rate, fail_at

    def reset(self, rng, **options) -> None:
        self.x, self.k = 0.0, 0

    def observe(self):
        return self.x

    def step(self, command) -> None:
        self.x += self.rate * float(command)
        self.k += 1

    def log_row(self):
        return {"x": self.x}

    def monitored(self):
        return np.array([self.x])

    def numerics_ok(self) -> bool:
        return self.fail_at is None or self.k < self.fail_at


class _One:
    def reset(self) -> None:
        pass

    def act(self, observation, reference, t):
        return 1.0


class _Band:
    """Fails ("high") whenever x > 2.5; a task that would fail on every later step too."""

    nominal_outcome = "ok"

    def __init__(self) -> None:
        self.checked = 0

    def reference(self, t):
        return None

    def failure(self, plant, t):
        self.checked += 1
        return "high" if plant.x > 2.5 else None


_SETTINGS = IndicatorSettings(detrend_window=2, window=3, channels=("x",))


def _ramp_run(stop: bool, fail_at: int | None = None, task: _Band | None = None):
    return run_episode(_Ramp(fail_at=fail_at), _One(), task or _Band(), duration_s=1.0, seed=0,
                       indicator=_SETTINGS, stop_on_failure=stop)


def test_run_episode_records_the_first_failure_and_runs_to_the_end():
    stopped, task = _ramp_run(True), _Band()
    continued = _ramp_run(False, task=task)
    # x = 1, 2, 3, ...: the first step past 2.5 is the third, at t = 0.3 s.
    assert (stopped.outcome, stopped.failure_reason) == ("high", "high") and len(stopped.time) == 3
    assert (continued.outcome, continued.failure_time_s, continued.failure_reason) == \
        (stopped.outcome, stopped.failure_time_s, stopped.failure_reason)
    assert stopped.failure_time_s == pytest.approx(0.3)
    assert len(continued.time) == 10 and task.checked == 10  # every step still checked, later verdicts ignored
    np.testing.assert_array_equal(continued.log["x"], np.arange(1.0, 11.0))
    np.testing.assert_array_equal(continued.log["x"][:3], stopped.log["x"])
    assert continued.metadata == {"continued_after_failure": True} and stopped.metadata == {}


def test_a_divergence_after_the_failure_ends_the_run_but_keeps_the_outcome():
    continued = _ramp_run(False, fail_at=6)
    assert continued.outcome == "high" and continued.failure_time_s == pytest.approx(0.3)
    assert len(continued.time) == 5  # the sixth step's state is not logged
    assert continued.metadata["diverged_after_failure_s"] == pytest.approx(0.6)
    assert "numerics" in continued.metadata["divergence_after_failure"]
    # Before any failure a divergence is the outcome, as with the default stop.
    early = _ramp_run(False, fail_at=2)
    assert early.outcome == DIVERGED and early.failure_time_s == pytest.approx(0.2) and len(early.time) == 1


@pytest.mark.parametrize("value", ["no", 0, None, 1.0])
def test_run_episode_refuses_a_stop_on_failure_that_is_not_a_bool(value):
    with pytest.raises(ValueError, match="stop_on_failure must be True or False"):
        _ramp_run(value)


# --- the cart-pole -------------------------------------------------------------------------------

def _condition(name: str):
    return {c.name: c for c in destabilize_conditions() + mass_conditions()}[name]


@pytest.fixture(scope="module")
def escaped_pair():
    """M = 0.1 kg without the actuator escapes within the first second for every seed (Table I)."""
    condition = _condition("M=0.1-no-actuator")
    stopped = run_cartpole_episode(condition, 4, duration_s=DURATION_S)
    continued = run_cartpole_episode(condition, 4, duration_s=DURATION_S, continue_after_escape=True)
    return stopped, continued


def test_continuing_changes_nothing_up_to_the_escape(escaped_pair):
    (stopped, _), (continued, _) = escaped_pair
    assert stopped.outcome == ESCAPED
    assert (continued.outcome, continued.failure_time_s, continued.failure_reason) == \
        (stopped.outcome, stopped.failure_time_s, stopped.failure_reason)
    n = len(stopped.time)
    assert rows_to_escape(continued) == rows_to_escape(stopped) == n
    assert abs(continued.log["z_true"][n - 1, 2]) >= ESCAPE_ANGLE_RAD > np.max(np.abs(continued.log["z_true"][:n - 1, 2]))
    for name in stopped.log:
        np.testing.assert_array_equal(continued.log[name][:n], stopped.log[name], err_msg=name)
    np.testing.assert_array_equal(continued.time[:n], stopped.time)
    np.testing.assert_array_equal(continued.monitored[:n], stopped.monitored)
    # Causal: the fall after changes nothing before, up to the round-off of the batch estimator's
    # blocked sums over a longer signal (run_metrics recomputes it on the prefix: equal bit for bit).
    np.testing.assert_allclose(continued.ac1[:n], stopped.ac1, rtol=1e-12, atol=1e-14)


def test_a_continued_episode_reaches_its_full_length_with_the_nmpc_acting(escaped_pair):
    _, (continued, solves) = escaped_pair
    steps = int(round(DURATION_S / CARTPOLE_CONTROL_DT_S))
    assert len(continued.time) == steps and continued.time[-1] == pytest.approx(DURATION_S)
    assert len(solves.solve_times_s) == (steps + 1) // 2  # one solve every second 100 Hz step, to the end
    assert np.all(np.isfinite(continued.log["u_cmd"]))


def test_run_metrics_to_the_escape_are_those_of_the_stopped_run(escaped_pair):
    stopped, continued = (run_metrics(record, solves, trace=True) for record, solves in escaped_pair)
    whole_run = {"simulated_s", "mae_theta_episode_rad", "mae_theta_episode_wrapped_rad", "max_abs_theta_rad",
                 "n_solves", "solves_not_converged", "solves_not_converged_after_escape", "mean_iterations",
                 "solve_times_us", "wall_time_s"}
    assert set(stopped) == set(continued)
    for key in set(stopped) - whole_run:
        assert continued[key] == stopped[key], key
    assert stopped["mae_theta_episode_rad"] is None and stopped["mae_theta_episode_wrapped_rad"] is None
    assert stopped["solves_not_converged_after_escape"] == 0
    assert continued["simulated_s"] == pytest.approx(DURATION_S)


def test_the_whole_episode_mae_is_the_mean_hinge_angle_over_every_sample(escaped_pair):
    _, (record, solves) = escaped_pair
    metrics = run_metrics(record, solves)
    hinge = build_model().joint(HINGE_JOINT).qposadr[0]
    theta = record.log["qpos"][:, hinge]  # MuJoCo's own hinge position, not the logged state vector
    assert metrics["mae_theta_episode_rad"] == pytest.approx(np.mean(np.abs(theta)), rel=1e-12)
    wrapped = np.abs(np.angle(np.exp(1j * theta)))  # angle from upright, via the complex exponential
    assert metrics["mae_theta_episode_wrapped_rad"] == pytest.approx(np.mean(wrapped), rel=1e-9)
    n = rows_to_escape(record)
    # Sums of |theta| over a superset of non-negative terms; wrapping never lengthens an angle.
    assert metrics["mae_theta_episode_rad"] * len(theta) >= metrics["mae_theta_rad"] * n
    assert metrics["mae_theta_episode_rad"] >= metrics["mae_theta_episode_wrapped_rad"]
    assert 0.0 <= metrics["mae_theta_episode_wrapped_rad"] <= math.pi
    assert metrics["max_abs_theta_rad"] >= ESCAPE_ANGLE_RAD
    # The fallen pole spends the rest of the episode far from upright: the MAE over it is larger.
    assert metrics["mae_theta_episode_wrapped_rad"] > metrics["mae_theta_rad"]


def test_a_stable_run_is_the_same_with_and_without_continuing():
    condition = _condition("d=1")
    stopped = run_metrics(*run_cartpole_episode(condition, 0, duration_s=1.0))
    continued = run_metrics(*run_cartpole_episode(condition, 0, duration_s=1.0, continue_after_escape=True))
    assert stopped["outcome"] == STABLE
    assert {k: v for k, v in stopped.items() if k not in ("wall_time_s", "solve_times_us")} == \
        {k: v for k, v in continued.items() if k not in ("wall_time_s", "solve_times_us")}
    assert stopped["mae_theta_episode_rad"] == stopped["mae_theta_rad"]


def test_the_pole_swings_freely_nothing_collides_and_the_hinge_has_no_limit():
    model = build_model()
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not np.any(model.geom_contype) and not np.any(model.geom_conaffinity)
    assert not model.jnt_limited[model.joint(HINGE_JOINT).id]


def test_the_spec_parameter_is_written_only_when_continuing():
    conditions = destabilize_conditions([1.0])
    plain = study_specs(conditions, [0], duration_s=1.0, variant=Variant())
    continued = study_specs(conditions, [0], duration_s=1.0, variant=Variant(), continue_after_escape=True)
    # The default's parameters are the ones the specs had before the option existed (so stores resume).
    assert set(plain[0].params) == {"experiment", "cart_mass", "destabilizing_amplifier", "actuator",
                                    "initial_state", "noise", "initial_guess", "measurement_delay",
                                    "weight_order", "duration_s", "trace"}
    assert continued[0].params == {**plain[0].params, "continue_after_escape": True}
    assert continued[0].key != plain[0].key
    metrics = run_spec(continued[0])
    assert metrics["outcome"] == STABLE and metrics["mae_theta_episode_rad"] == metrics["mae_theta_rad"]


@pytest.mark.parametrize("value", [1, "yes", None])
def test_continue_after_escape_must_be_a_bool(value):
    with pytest.raises(ValueError, match="continue_after_escape must be True or False"):
        study_specs(destabilize_conditions([1.0]), [0], duration_s=1.0, variant=Variant(),
                    continue_after_escape=value)
    with pytest.raises(ValueError, match="continue_after_escape must be True or False"):
        run_cartpole_episode(_condition("d=1"), 0, duration_s=0.1, continue_after_escape=value)


def _runs(conditions, seeds, duration_s, continue_after_escape):
    import pandas as pd

    rows = []
    for spec in study_specs(conditions, seeds, duration_s=duration_s, variant=Variant(),
                            continue_after_escape=continue_after_escape, traced_seeds=0):
        rows.append({"condition": spec.condition, "seed": spec.seed, **spec.params, **run_spec(spec)})
    return pd.DataFrame(rows)


def test_the_table_is_the_same_but_for_the_whole_episode_mae():
    conditions = [_condition("M=0.1-no-actuator"), _condition("d=1")]
    stopped = summarize(_runs(conditions, [0, 1], 1.5, False), conditions)
    continued = summarize(_runs(conditions, [0, 1], 1.5, True), conditions)
    same = [c for c in TABLE_COLUMNS if c != "mae_theta_episode_rad"] + ["diverged_pct", "chattering_pct"]
    assert stopped[same].equals(continued[same])  # the median AC1 stays over the runs that did not escape
    escaped, stable = (stopped["condition"] == "M=0.1-no-actuator"), (stopped["condition"] == "d=1")
    assert stopped.loc[escaped, "escaped_pct"].item() == 100.0
    assert math.isnan(stopped.loc[escaped, "mae_theta_episode_rad"].item())  # not simulated to the end
    assert continued.loc[escaped, "mae_theta_episode_rad"].item() > continued.loc[escaped, "mae_theta_rad"].item()
    for table in (stopped, continued):
        assert table.loc[stable, "mae_theta_episode_rad"].item() == table.loc[stable, "mae_theta_rad"].item()
    assert list(stopped["continue_after_escape"]) == [False, False]
    assert list(continued["continue_after_escape"]) == [True, True]
    text = markdown_table(continued, conditions)
    assert "MAE theta rad to the escape (ours / paper)" in text and "MAE theta rad over the episode" in text
    row = next(line for line in text.splitlines() if line.startswith("| M=0.1-no-actuator"))
    assert row.count(" / 2.723") == 2  # both MAE columns beside the paper's one
    assert "went on after an escape" in text
    assert "Runs stopped at the escape" in markdown_table(stopped, conditions)


def test_a_table_from_runs_stored_before_the_column_fills_it_for_stable_runs():
    conditions = [_condition("d=1")]
    runs = _runs(conditions, [0], 1.0, False).drop(columns=["mae_theta_episode_rad", "mae_theta_episode_wrapped_rad",
                                                            "diverged_after_escape_s"])
    table = summarize(runs, conditions)
    assert table["mae_theta_episode_rad"].item() == table["mae_theta_rad"].item()
    assert table["diverged_after_escape_pct"].item() == 0.0


def _script(name):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_script_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name, selection", [("cartpole_destabilize", "d=3"), ("cartpole_mass", "M=0.1-no-actuator")])
def test_the_scripts_continue_on_request_and_refuse_to_mix_it_into_a_store(tmp_path, capsys, name, selection):
    import pandas as pd

    script = _script(name)
    common = ["--seeds", "1", "--duration", "1.5", "--jobs", "1", "--backend", "serial", "--quiet",
              "--conditions", selection]
    script.main([*common, "--continue-after-escape", "--out", str(tmp_path / "continued")])
    table = pd.read_csv(tmp_path / "continued" / "table.csv")
    assert table["continue_after_escape"].item() and table["escaped_pct"].item() == 100.0
    assert table["mae_theta_episode_rad"].item() > table["mae_theta_rad"].item()
    runs = pd.read_csv(tmp_path / "continued" / "runs.csv")
    assert runs["simulated_s"].item() == pytest.approx(1.5)
    assert "over the episode" in (tmp_path / "continued" / "table.md").read_text()
    capsys.readouterr()
    with pytest.raises(SystemExit) as stopped:  # the same out without the flag: other specs, refused
        script.main([*common, "--out", str(tmp_path / "continued")])
    assert stopped.value.code != 0
    assert "a different experiment" in capsys.readouterr().err


def test_the_variants_script_takes_the_flag(tmp_path):
    import pandas as pd

    _script("cartpole_variants").main(["--variants", "paper", "--seeds", "1", "--duration", "0.3", "--jobs", "1",
                                       "--backend", "serial", "--quiet", "--continue-after-escape",
                                       "--out", str(tmp_path)])
    tables = pd.read_csv(tmp_path / "tables.csv")
    assert tables["continue_after_escape"].all() and "mae_theta_episode_rad" in tables


def test_the_flag_takes_no_value(capsys):
    with pytest.raises(SystemExit) as stopped:
        _script("cartpole_destabilize").main(["--continue-after-escape=yes"])
    assert stopped.value.code == 2 and "ignored explicit argument" in capsys.readouterr().err
