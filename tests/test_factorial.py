"""The conclusions factorial (mjcsd.studies.paper.factorial) on the path the reproduction runs
(`build_parts` -> `plan_sweep` -> `run_paper_spec`): its combinations, their specs (unique names,
shared runs once, the existing studies' parameters), the runs mapped back to each combination's
table, and its refusals."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pandas as pd
import pytest

from mjcsd import sweep
from mjcsd.parameters.quadrotor import QuadrotorParameters, RotorLimits
from mjcsd.studies.cartpole.config import Variant, study_specs, table_i_conditions
from mjcsd.studies.paper import factorial as f
from mjcsd.studies.paper.config import PaperOptions
from mjcsd.studies.paper.study import build_parts, plan_sweep, run_paper
from mjcsd.studies.quadrotor.config import EFFECTIVENESS_GRID, _config_from_params, loe_specs
from mjcsd.trajectories import make_trajectory, peak_thrust_to_weight

SEEDS = 2


@pytest.fixture(scope="module")
def factorial_part(tmp_path_factory):
    """The factorial part the reproduction builds (every level), at `SEEDS`, and its sweep plan."""
    parts = build_parts(PaperOptions(parts=("factorial",), factorial_seeds=SEEDS), tmp_path_factory.mktemp("store"))
    return parts[0], plan_sweep(parts)


def _one_line_value_error(call, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as error:
        call(*args, **kwargs)
    message = str(error.value)
    assert message and "\n" not in message
    return message


# --- the combinations --------------------------------------------------------------------------


def test_the_factorial_walks_every_combination_of_the_levels(factorial_part):
    cart = f.CartPoleFactorial(seeds=SEEDS).combinations()
    quad = f.QuadrotorFactorial(seeds=SEEDS).combinations()
    part, _ = factorial_part
    assert list(part.studies) == [f"cartpole:{c.label}" for c in cart] + [f"quadrotor:{c.label}" for c in quad]
    assert len(cart) == math.prod(len(v) for v in f.CARTPOLE_FACTORS.values()) == 32
    assert len(quad) == math.prod(len(v) for v in f.QUADROTOR_FACTORS.values()) == 120
    assert len({c.label for c in cart}) == len(cart) and len({c.label for c in quad}) == len(quad)
    expected = set(itertools.product(*f.CARTPOLE_FACTORS.values()))
    assert {tuple(getattr(c, name) for name in f.CARTPOLE_FACTORS) for c in cart} == expected


def test_the_default_combinations_are_the_testbeds_readings():
    assert f.CartPoleCombination().variant() == Variant()
    assert f.CartPoleCombination().label == "guess=shifted,delay=0,weights=paper,shooting=single,ac1=pearson"
    flight = f.QuadrotorCombination().flight("hover")
    assert flight.rotor_limits() == RotorLimits() and flight.indi_config().allocation == "yaw-last"
    assert flight.esc_telemetry is False  # Section III-B-2 measures rotor speeds exactly


def test_the_rotor_speed_levels_fall_one_in_each_interval_between_the_capacity_bounds():
    """Each level saturates a different set of tasks: between consecutive top speeds at which a
    task's peak thrust demand meets the yaw-balanced capacity (found here by bisection on
    `RotorLimits.thrust_capacity`, not from the module's numbers) lies exactly one level, and one
    lies above them all."""
    def bound(demand, effectiveness):
        low, high = 1000.0, 4000.0
        for _ in range(60):
            middle = 0.5 * (low + high)
            if RotorLimits(omega_max=middle).thrust_capacity(effectiveness) >= demand:
                high = middle
            else:
                low = middle
        return high

    cases = [("hover", {}, 0.1), ("lemniscate", {"speed_reading": "peak"}, 0.2),
             ("lemniscate", {"speed_reading": "peak"}, 0.1), ("spiral", {}, 0.1),
             ("lemniscate", {"speed_reading": "mean"}, 0.2)]
    bounds = sorted(bound(peak_thrust_to_weight(make_trajectory(name, **options), 20.0), lam)
                    for name, options, lam in cases)
    merged = [bounds[0]] + [b for a, b in zip(bounds, bounds[1:]) if b - a > 10.0]  # spiral = lemniscate at 90 %
    edges = [0.0] + merged + [math.inf]
    counts = [sum(low < level < high for level in f.OMEGA_MAX_LEVELS) for low, high in zip(edges, edges[1:])]
    assert counts == [1] * len(counts), (bounds, counts)
    assert QuadrotorParameters().hover_rotor_speed() < min(f.OMEGA_MAX_LEVELS)


# --- specs ---------------------------------------------------------------------------------------


def test_condition_names_are_unique_across_combinations(factorial_part):
    part, plan = factorial_part
    assert len({spec.key for spec in plan.specs}) == len(plan.specs)
    named: dict[tuple[str, int], str] = {}
    for study in part.studies.values():
        for spec in study.specs():
            assert named.setdefault((spec.condition, spec.seed), spec.key) == spec.key
    wrapped = {w.key for (name, _), pairs in plan.by_study.items() for _, w in pairs}
    assert wrapped == {spec.key for spec in plan.specs}
    # One sweep run per distinct study run: the plan's dedup is by the study's own spec.
    assert len(plan.specs) == len(set(named.values()))


def test_shared_runs_are_run_once(factorial_part):
    _, plan = factorial_part
    simulated = math.prod(len(v) for k, v in f.CARTPOLE_FACTORS.items() if k != "estimator")
    conditions = table_i_conditions()
    per_combination = sum(SEEDS if c.noise else 1 for c in conditions)
    flights = len(f.OMEGA_MAX_LEVELS) * len(f.QUADROTOR_FACTORS["allocation"]) * len(f.ROTOR_SPEED_MEASUREMENTS)
    per_flight_levels = (2 + 2) * len(EFFECTIVENESS_GRID) * SEEDS  # hover, spiral once; lemniscate per reading
    kinds = [spec.params["run_kind"] for spec in plan.specs]
    assert kinds.count("cartpole") == simulated * per_combination
    assert kinds.count("flight") == flights * per_flight_levels
    assert len(plan.specs) == simulated * per_combination + flights * per_flight_levels < plan.requested


def test_combinations_that_differ_only_in_a_statistic_have_the_same_specs():
    seeds = tuple(range(SEEDS))
    pearson = f.CartPoleCombinationStudy(f.CartPoleCombination(estimator="pearson"), seeds)
    acf = f.CartPoleCombinationStudy(f.CartPoleCombination(estimator="acf"), seeds)
    assert pearson.specs() == acf.specs()
    studies = [f.QuadrotorCombinationStudy(f.QuadrotorCombination(ac1_signal=s), SEEDS) for s in f.AC1_SIGNALS]
    assert studies[0].specs() == studies[1].specs() == studies[2].specs()


def test_the_speed_reading_shares_the_hover_and_spiral_flights_only():
    peak = f.QuadrotorCombinationStudy(f.QuadrotorCombination(speed_reading="peak"), SEEDS).specs()
    mean = f.QuadrotorCombinationStudy(f.QuadrotorCombination(speed_reading="mean"), SEEDS).specs()
    for a, b in zip(peak, mean):
        same = a.params["flight"]["trajectory"] != "lemniscate"
        assert (a == b) is same
        assert (a.condition == b.condition) is same


def test_cartpole_specs_are_table_is_runs_renamed(tmp_path):
    """A cart-pole combination's runs are the runs Table I makes under the same choices (escaped
    poles simulated on, first seeds traced), under the factorial's names: the sweep shares them."""
    combination = f.CartPoleCombination(initial_guess="robust", measurement_delay=1, transcription="multiple_shooting")
    study = f.CartPoleCombinationStudy(combination, (0, 1, 2), duration_s=4.0)
    ours = study.specs()
    theirs = study_specs(table_i_conditions(), [0, 1, 2], duration_s=4.0, variant=combination.variant(),
                         continue_after_escape=True)
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        assert a.condition == study.prefix() + b.condition and a.seed == b.seed
        assert dict(a.params) == dict(b.params)
    assert all(spec.params["transcription"] == "multiple_shooting" for spec in ours)
    cartpole_study = study.cartpole_study()
    assert cartpole_study.variant == combination.variant() and list(cartpole_study.seeds) == [0, 1, 2]
    # Table I's own runs under the default choices are the default combination's.
    parts = build_parts(PaperOptions(seeds=SEEDS, factorial_seeds=SEEDS, parts=("table1", "factorial"),
                                     cartpole_levels={k: (v,) for k, v in dataclasses.asdict(
                                         f.CartPoleCombination()).items()},
                                     quadrotor_levels={"omega_max": (2200.0,), "allocation": ("yaw-last",),
                                                       "rotor_speeds": ("exact",), "speed_reading": ("peak",),
                                                       "ac1_signal": ("damaged",)}), tmp_path)
    plan = plan_sweep(parts)
    table1 = {w.key for _, w in plan.by_study[("table1", "paper")]}
    assert table1 == {w.key for _, w in plan.by_study[("factorial", f"cartpole:{f.CartPoleCombination().label}")]}


def test_quadrotor_specs_are_loe_specs_of_each_trajectorys_flight():
    combination = f.QuadrotorCombination(omega_max=1900, speed_reading="mean", allocation="least-squares",
                                         rotor_speeds="esc")
    study = f.QuadrotorCombinationStudy(combination, SEEDS, duration_s=12.0)
    ours = study.specs()
    theirs = [spec for trajectory in f.QUADROTOR_TRAJECTORIES
              for spec in loe_specs([trajectory], EFFECTIVENESS_GRID, range(SEEDS),
                                    base=combination.flight(trajectory, 12.0))]
    assert [(a.params, a.seed) for a in ours] == [(b.params, b.seed) for b in theirs]
    for spec in ours:
        config = _config_from_params(spec.params["flight"])
        assert config.omega_max == 1900.0 and config.allocation == "least-squares" and config.esc_telemetry
        assert config.duration_s == 12.0
        assert config.speed_reading == ("mean" if config.trajectory == "lemniscate" else "peak")
        assert spec.condition.startswith("quadrotor/omega_max=1900,")


def test_levels_narrow_a_factorial():
    narrow = f.CartPoleFactorial(seeds=1, levels={"transcription": ("single_shooting",), "estimator": ("acf",)})
    assert len(narrow.combinations()) == 8
    assert hash(narrow) == hash(f.CartPoleFactorial(seeds=1, levels={"estimator": ["acf"],
                                                                      "transcription": ["single_shooting"]}))
    assert dict(narrow.levels)["initial_guess"] == f.CARTPOLE_FACTORS["initial_guess"]
    assert all(c.transcription == "single_shooting" and c.estimator == "acf" for c in narrow.combinations())


# --- runs back to tables --------------------------------------------------------------------------


def _fake_cartpole_runs(specs, rng) -> pd.DataFrame:
    rows = []
    for spec in specs:
        escaped = bool(rng.random() < 0.3)
        rows.append({"key": spec.key, "condition": spec.condition, "seed": spec.seed,
                     "outcome": "escaped" if escaped else "stable",
                     "escape_time_s": float(rng.uniform(0.5, 5)) if escaped else None,
                     "mae_theta_rad": float(rng.uniform(1e-3, 1e-2)),
                     "median_ac1_pearson": None if escaped else float(rng.uniform(0.6, 0.9)),
                     "median_ac1_acf": None if escaped else float(rng.uniform(0.6, 0.9)),
                     "command_ac1_end": float(rng.uniform(-1, 1))})
    return pd.DataFrame(rows)


def _fake_flights(specs, rng) -> pd.DataFrame:
    rows = []
    for spec in specs:
        flight = spec.params["flight"]
        lost = bool(rng.random() < 0.3)
        rows.append({"key": spec.key, "condition": spec.condition, "seed": spec.seed,
                     "trajectory": flight["trajectory"], "lambda": flight["effectiveness"], "rotor": 3,
                     "outcome": "loss_of_control" if lost else "tracked", "loc_time_s": 5.0 if lost else None,
                     **{f"median_ac1_rotor{j}": float(rng.uniform(0.5, 0.7)) for j in (1, 2, 3, 4)},
                     "rms_position_error_m": 0.01, "max_yaw_rate_rad_s": 1.0, "omega_max": flight["omega_max"],
                     "allocation": flight["allocation"], "duration_s": flight["duration_s"]})
    return pd.DataFrame(rows)


def test_each_combination_gets_its_own_runs_with_table_i_names_back():
    factorial = f.CartPoleFactorial(seeds=SEEDS, levels={"weight_order": ("swapped",),
                                                         "transcription": ("single_shooting",)})
    rng = np.random.default_rng(7)
    studies = factorial.studies()
    specs = list({spec.key: spec for study in studies for spec in study.specs()}.values())
    runs = _fake_cartpole_runs(specs, rng)
    other = _fake_cartpole_runs(f.CartPoleCombinationStudy(f.CartPoleCombination(), tuple(range(SEEDS))).specs(), rng)
    mixed = pd.concat([runs, other]).sample(frac=1.0, random_state=3)  # any order, other combinations' runs
    assert len(studies) == 8
    for study in studies:
        result = study.result(mixed)
        keys = [spec.key for spec in study.specs()]
        assert list(result.runs["key"]) == keys
        assert set(result.runs["condition"]) == {c.name for c in table_i_conditions()}
        assert list(result.table["condition"]) == [c.name for c in table_i_conditions()]
        assert result.system == "cartpole" and result.label == study.combination.label


def test_combinations_sharing_runs_give_identical_tables():
    rng = np.random.default_rng(11)
    cartpole = f.CartPoleFactorial(seeds=SEEDS, levels={"initial_guess": ("robust",), "measurement_delay": (1,),
                                                        "transcription": ("multiple_shooting",)})
    quadrotor = f.QuadrotorFactorial(seeds=SEEDS, levels={"omega_max": (2000.0,), "allocation": ("yaw-last",),
                                                          "rotor_speeds": ("exact",)})

    def results(factorial, fake):
        studies = factorial.studies()
        runs = fake(list({spec.key: spec for study in studies for spec in study.specs()}.values()), rng)
        return {study.combination.label: study.result(runs) for study in studies}

    cart = results(cartpole, _fake_cartpole_runs)
    a = cart["guess=robust,delay=1,weights=paper,shooting=multiple,ac1=pearson"].table
    b = cart["guess=robust,delay=1,weights=paper,shooting=multiple,ac1=acf"].table
    shared = [c for c in a.columns if c not in ("median_ac1", "ac1_estimator")]
    pd.testing.assert_frame_equal(a[shared], b[shared])
    assert not np.allclose(a["median_ac1"].fillna(0), b["median_ac1"].fillna(0))  # the estimator's own column
    quad = results(quadrotor, _fake_flights)
    assert len(quad) == 6
    tables = [quad[f"omega_max=2000,speed=peak,alloc=yaw-last,rotor_speeds=exact,ac1={s}"].table for s in f.AC1_SIGNALS]
    pd.testing.assert_frame_equal(tables[0], tables[1])
    pd.testing.assert_frame_equal(tables[0], tables[2])
    peak = quad["omega_max=2000,speed=peak,alloc=yaw-last,rotor_speeds=exact,ac1=max"].table
    mean = quad["omega_max=2000,speed=mean,alloc=yaw-last,rotor_speeds=exact,ac1=max"].table
    others = peak["trajectory"] != "lemniscate"
    pd.testing.assert_frame_equal(peak[others], mean[others])


def test_missing_or_raised_runs_are_refused():
    study = f.CartPoleCombinationStudy(f.CartPoleCombination(), (0,))
    runs = _fake_cartpole_runs(study.specs(), np.random.default_rng(0))
    message = _one_line_value_error(study.result, runs.iloc[1:])
    assert "1 of the 15 runs" in message
    errored = runs.assign(error=None)
    errored.loc[0, "error"] = "boom"
    errored.loc[0, "outcome"] = "error"
    with pytest.raises(sweep.RunsRaised):
        study.result(errored)
    _one_line_value_error(study.result, runs.drop(columns="key"))


def test_the_factorial_runs_and_maps_back_end_to_end(tmp_path):
    """A one-level factorial of short runs through the reproduction itself (`run_paper`: the plan,
    `run_paper_spec`, each combination's result and the claims matrices)."""
    one = {"initial_guess": ("shifted",), "measurement_delay": (0,), "weight_order": ("paper",),
           "transcription": ("multiple_shooting",)}
    options = PaperOptions(parts=("factorial",), factorial_seeds=1, cartpole_duration_s=0.5, flight_duration_s=1.0,
                           cartpole_levels=one, quadrotor_levels={"omega_max": (2000.0,), "speed_reading": ("peak",),
                                                                  "allocation": ("yaw-last",),
                                                                  "rotor_speeds": ("exact",)})
    paths = run_paper(options, tmp_path / "paper", sweep_options={"backend": "serial", "progress": False})
    settings = json.loads(paths["settings"].read_text())
    assert settings["runs"] == {"requested": 2 * 15 + 3 * 15, "distinct": 15 + 15}  # shared runs once
    cart = pd.read_csv(paths["table claims_cartpole"])
    assert set(cart["combination"]) == {f"guess=shifted,delay=0,weights=paper,shooting=multiple,ac1={e}"
                                        for e in ("pearson", "acf")}
    quad = pd.read_csv(paths["table claims_quadrotor"])
    assert len(set(quad["combination"])) == 3 and set(quad["status"]) <= {"holds", "fails", "n/a"}
    tables = pd.read_csv(paths["table factorial"])
    cartpole_rows = tables[tables["study"].str.startswith("cartpole:")]
    assert len(cartpole_rows) == 2 * 15 and (cartpole_rows["n_runs"] == 1).all()
    flight_rows = tables[tables["study"].str.startswith("quadrotor:")]
    assert len(flight_rows) == 3 * 15 and (flight_rows["n_runs"] == 1).all()
    assert (flight_rows["omega_max"] == 2000.0).all()


# --- refusals ------------------------------------------------------------------------------------


@pytest.mark.parametrize("call, args, kwargs", [
    (f.CartPoleCombination, (), {"initial_guess": "clever"}),
    (f.CartPoleCombination, (), {"measurement_delay": 2}),
    (f.CartPoleCombination, (), {"measurement_delay": True}),
    (f.CartPoleCombination, (), {"weight_order": "reversed"}),
    (f.CartPoleCombination, (), {"transcription": "collocation"}),
    (f.CartPoleCombination, (), {"estimator": "kendall"}),
    (f.QuadrotorCombination, (), {"omega_max": 1234.0}),
    (f.QuadrotorCombination, (), {"omega_max": "2200"}),
    (f.QuadrotorCombination, (), {"speed_reading": "max"}),
    (f.QuadrotorCombination, (), {"allocation": "pseudo-inverse"}),
    (f.QuadrotorCombination, (), {"rotor_speeds": "telemetry"}),
    (f.QuadrotorCombination, (), {"ac1_signal": "mean"}),
    (f.CartPoleFactorial, (), {"seeds": 0}),
    (f.CartPoleFactorial, (), {"seeds": -3}),
    (f.CartPoleFactorial, (), {"seeds": 2.5}),
    (f.CartPoleFactorial, (), {"seeds": True}),
    (f.QuadrotorFactorial, (), {"seeds": 0}),
    (f.CartPoleFactorial, (), {"duration_s": 0.0}),
    (f.QuadrotorFactorial, (), {"duration_s": math.nan}),
    (f.CartPoleFactorial, (), {"levels": {"colour": ("red",)}}),
    (f.CartPoleFactorial, (), {"levels": {"estimator": ()}}),
    (f.CartPoleFactorial, (), {"levels": {"estimator": ("acf", "acf")}}),
    (f.QuadrotorFactorial, (), {"levels": {"omega_max": (1950.0,)}}),
    (f.QuadrotorFactorial, (), {"levels": ["omega_max"]}),
    (f.CartPoleCombinationStudy, (f.QuadrotorCombination(),), {}),
    (f.CartPoleCombinationStudy, (f.CartPoleCombination(),), {"seeds": ()}),
    (f.CartPoleCombinationStudy, (f.CartPoleCombination(),), {"seeds": (0, 0)}),
    (f.CartPoleCombinationStudy, (f.CartPoleCombination(),), {"seeds": (-1,)}),
    (f.CartPoleCombinationStudy, (f.CartPoleCombination(),), {"seeds": 3}),
    (f.CartPoleCombinationStudy, (f.CartPoleCombination(),), {"duration_s": -1.0}),
    (f.QuadrotorCombinationStudy, (f.QuadrotorCombination(),), {"seeds": 0}),
])
def test_bad_input_is_refused_in_one_line(call, args, kwargs):
    _one_line_value_error(call, *args, **kwargs)


def test_an_unknown_trajectory_is_refused():
    _one_line_value_error(f.QuadrotorCombination().flight, "loop")


def test_combinations_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.CartPoleCombination().estimator = "acf"
