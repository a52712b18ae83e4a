"""The paper reproduced in one sweep (`mjcsd.studies.paper`, `experiments/reproduce_paper.py`):
the spec codec and the dispatcher, runs shared between parts, a tiny reproduction end to end
(report.md / report.html / settings.json), resuming after lost runs to the same bytes, two runs
equal, and bad input refused in one line with nothing left behind."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mjcsd.studies.paper import config, run as paper_run
from mjcsd.studies.paper.config import PaperOptions, unwrap_spec, wrap_spec
from mjcsd.studies.paper.study import build_parts, plan_sweep, run_paper, study_runs
from mjcsd.sweep import RunSpec

ROOT = Path(__file__).resolve().parents[1]


def _script_main():
    spec = importlib.util.spec_from_file_location("_reproduce_paper", ROOT / "experiments" / "reproduce_paper.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


# ---------------------------------------------------------------------------------------------
# The codec and the dispatcher


def test_wrapped_spec_round_trips_and_names_the_run_by_its_parameters():
    spec = RunSpec("d=0.5", {"cart_mass": 2.0, "destabilizing_amplifier": 0.5, "actuator": True, "noise": True}, 3)
    wrapped = wrap_spec("cartpole", spec)
    assert wrapped.condition.startswith("cartpole/M=2,d=0.5/")
    kind, inner = unwrap_spec(wrapped)
    assert kind == "cartpole" and inner.params == spec.params and inner.seed == 3
    # Another study's name for the same parameters is the same run; other parameters are not.
    assert wrap_spec("cartpole", RunSpec("cartpole/guess=shifted/d=0.5", spec.params, 3)).key == wrapped.key
    other = RunSpec("d=0.5", {**spec.params, "destabilizing_amplifier": 0.6}, 3)
    assert wrap_spec("cartpole", other).condition != wrapped.condition
    assert wrap_spec("flight", spec).key != wrapped.key


@pytest.mark.parametrize("bad", [
    lambda: wrap_spec("nope", RunSpec("a", {}, 0)),
    lambda: wrap_spec("cartpole", RunSpec("a", {"run_kind": "flight"}, 0)),
    lambda: unwrap_spec(RunSpec("a", {"x": 1}, 0)),
    lambda: paper_run.run_function_of("nope"),
    lambda: paper_run.kind_of(len),
])
def test_codec_refuses_bad_input_in_one_line(bad):
    with pytest.raises(ValueError) as error:
        bad()
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(("kind", "module", "name"), [
    ("cartpole", "mjcsd.studies.cartpole.run", "run_spec"),
    ("flight", "mjcsd.studies.quadrotor.run", "run_flight_spec"),
    ("vibration", "mjcsd.studies.vibration.run", "run_vibration_spec"),
])
def test_dispatcher_sends_each_kind_to_its_run_function(monkeypatch, kind, module, name):
    target = importlib.import_module(module)
    calls = []
    monkeypatch.setattr(target, name, lambda spec: calls.append(spec) or {"outcome": kind})
    inner = RunSpec("c", {"flight": {"trajectory": "hover", "effectiveness": 1.0}, "x": 1}, 7)
    assert paper_run.run_paper_spec(wrap_spec(kind, inner)) == {"outcome": kind}
    assert len(calls) == 1 and calls[0].params == inner.params and calls[0].seed == 7


def test_every_part_study_runs_through_a_known_kind(tmp_path):
    options = PaperOptions(seeds=1, factorial_seeds=1, cartpole_levels={"transcription": ("single_shooting",)},
                           quadrotor_levels={"omega_max": (2200.0,)})
    expected = {"table1": {"cartpole"}, "variants": {"cartpole"}, "loe": {"flight"}, "omega_max": {"flight"},
                "vibration": {"vibration"}, "factorial": {"cartpole", "flight"}}
    for part in build_parts(options, tmp_path / "store"):
        kinds = {paper_run.kind_of(study.run_function()) for study in part.studies.values()}
        assert kinds == expected[part.name]
        for study in part.studies.values():
            assert paper_run.run_function_of(paper_run.kind_of(study.run_function())) is study.run_function()


def test_a_run_does_not_depend_on_its_condition_name():
    """What lets two parts share a run: the same parameters and seed under two names give one result."""
    from mjcsd.studies.cartpole.config import Variant, destabilize_conditions, study_specs

    spec = study_specs(destabilize_conditions([1.0]), [0], duration_s=0.3, variant=Variant(), traced_seeds=0)[0]
    direct = paper_run.run_function_of("cartpole")(spec)
    renamed = paper_run.run_paper_spec(wrap_spec("cartpole", RunSpec("some/other/name", spec.params, spec.seed)))
    timing = {"wall_time_s", "solve_times_us"}
    assert {k: v for k, v in direct.items() if k not in timing} == {k: v for k, v in renamed.items() if k not in timing}


def test_worker_dispatcher_imports_no_tables_figures_or_command_line():
    code = ("import json, sys; from mjcsd.studies.paper.run import run_paper_spec; "
            "print(json.dumps(sorted(m for m in ('pandas', 'matplotlib', 'argparse') if m in sys.modules)))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True,
                            cwd=ROOT)
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []


# ---------------------------------------------------------------------------------------------
# The plan: one list of distinct runs, shared where parts ask for the same


def test_parts_share_their_common_runs(tmp_path):
    options = PaperOptions(seeds=3, factorial_seeds=2, parts=("table1", "variants", "factorial"),
                           cartpole_levels={"transcription": ("single_shooting",), "weight_order": ("paper",),
                                            "measurement_delay": (0,)},
                           quadrotor_levels={"omega_max": (2200.0,), "allocation": ("yaw-last",),
                                             "rotor_speeds": ("exact",), "speed_reading": ("peak",),
                                             "ac1_signal": ("damaged",)})
    parts = build_parts(options, tmp_path / "store")
    plan = plan_sweep(parts)
    keys = {label: {wrapped.key for _, wrapped in pairs} for (part, label), pairs in plan.by_study.items()}
    table1 = {w.key for _, w in plan.by_study[("table1", "paper")]}
    assert table1 == {w.key for _, w in plan.by_study[("variants", "paper")]}  # Table I is the variants' paper row
    assert table1 == {w.key for _, w in plan.by_study[("variants", "estimator=acf")]}  # the estimator runs nothing new
    shifted = [label for label in keys if label.startswith("cartpole:guess=shifted")]
    assert shifted and all(keys[label] <= table1 for label in shifted)  # the factorial's first seeds of Table I
    assert len(plan.specs) == len({spec.key for spec in plan.specs}) < plan.requested
    assert len({spec.condition for spec in plan.specs}) == len({(s.condition, str(s.params)) for s in plan.specs})


def test_study_runs_restore_the_study_view():
    import pandas as pd

    a = RunSpec("d=1", {"cart_mass": 2.0}, 0)
    b = RunSpec("hover", {"flight": {"trajectory": "hover", "effectiveness": 1.0}}, 0)
    wa, wb = wrap_spec("cartpole", a), wrap_spec("flight", b)
    frame = pd.DataFrame([{"key": wa.key, "condition": wa.condition, "run_kind": "cartpole", "outcome": "stable",
                           "mae_theta_rad": 0.1, "loc_time_s": None},
                          {"key": wb.key, "condition": wb.condition, "run_kind": "flight", "outcome": "tracked",
                           "mae_theta_rad": None, "loc_time_s": 1.0}])
    rows = study_runs(frame, [(a, wa)])
    assert list(rows["condition"]) == ["d=1"] and list(rows["key"]) == [a.key] and list(rows["store_key"]) == [wa.key]
    assert "loc_time_s" not in rows and "mae_theta_rad" in rows


# ---------------------------------------------------------------------------------------------
# Options and the command line


@pytest.mark.parametrize(("options", "match"), [
    ({"seeds": 0}, "seeds"), ({"parts": ("table1", "nope")}, "unknown part"), ({"parts": ()}, "unknown part"),
    ({"flight_duration_s": -1.0}, "flight_duration_s"), ({"first_seed": 2}, "factorial"),
    ({"timeseries_seeds": -1}, "timeseries_seeds"), ({"parts": ("loe", "loe")}, "repeat"),
])
def test_options_refuse_bad_values(options, match):
    with pytest.raises(ValueError, match=match):
        PaperOptions(**options)


def test_parts_keep_the_papers_order():
    assert PaperOptions(parts=("factorial", "table1", "loe")).parts == ("table1", "loe", "factorial")


@pytest.mark.parametrize("argv", [
    ["--seeds", "0"], ["--seeds", "-3"], ["--seeds", "many"], ["--parts", "table1,bogus"], ["--parts", ""],
    ["--factorial-seeds", "0"], ["--flight-duration", "0"], ["--cartpole-duration", "nan"],
    ["--first-seed", "5"], ["--jobs", "0"],
])
def test_command_line_refuses_bad_input_in_one_line_leaving_nothing(tmp_path, capsys, argv):
    out = tmp_path / "paper"
    main = _script_main()
    with pytest.raises(SystemExit) as exit_info:
        main(argv + ["--out", str(out), "--quiet"])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert error and error[-1].startswith("reproduce_paper.py: error:")
    assert "Traceback" not in "\n".join(error)
    assert not out.exists()


def test_command_line_refuses_an_out_that_is_a_file(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    with pytest.raises(SystemExit) as exit_info:
        _script_main()(["--out", str(target), "--quiet"])
    assert exit_info.value.code == 2
    assert target.read_text() == "x"


def test_help_names_the_flags(capsys):
    with pytest.raises(SystemExit) as exit_info:
        _script_main()(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--seeds", "--parts", "--skip-factorial", "--factorial-seeds", "--jobs", "--backend", "--out"):
        assert flag in text


# ---------------------------------------------------------------------------------------------
# A tiny reproduction, end to end, resumed and repeated

TINY = dict(seeds=1, omega_max_seeds=1, vibration_seeds=1, timeseries_seeds=1, cartpole_duration_s=0.5,
            flight_duration_s=0.5, parts=("table1", "loe"))
OUTPUTS = ("report.md", "report.html", "settings.json")


def _outputs(folder: Path) -> dict[str, bytes]:
    files = {name: (folder / name).read_bytes() for name in OUTPUTS}
    for sub in ("tables", "figures"):
        files.update({f"{sub}/{p.name}": p.read_bytes() for p in sorted((folder / sub).iterdir())})
    return files


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "paper"
    run_paper(PaperOptions(**TINY), out, sweep_options={"backend": "serial", "progress": False})
    return out


def test_tiny_reproduction_writes_the_report(tiny_run):
    report = (tiny_run / "report.md").read_text()
    for heading in ("## What holds, what does not, why", "## Table I: the cart-pole under NMPC (Section III-A)",
                    "## Quadrotor under INDI with loss of effectiveness (Section III-B-4)", "## Settings"):
        assert heading in report
    assert report.index("## What holds") < report.index("## Table I") < report.index("## Quadrotor") \
        < report.index("## Settings")  # the paper's order
    assert "MAE theta rad, whole episode" in report and "[95 % CI]" in report and "[IQR]" in report
    page = (tiny_run / "report.html").read_text()
    assert page.count("<figure>") == report.count("![") and "data:image/png;base64," in page
    settings = json.loads((tiny_run / "settings.json").read_text())
    assert settings["seeds"] == 1 and settings["parts"] == ["table1", "loe"]
    assert settings["table1"]["paper"]["continue_after_escape"] is True
    assert settings["loe"]["paper"]["flight"]["esc_telemetry"] is False  # the paper's exact rotor speeds
    timing = json.loads((tiny_run / "timing.json").read_text())
    assert timing["runs_ran"] == timing["runs_distinct"] > 0


def test_resume_after_lost_runs_gives_the_same_bytes(tiny_run, tmp_path):
    before = _outputs(tiny_run)
    copy = tmp_path / "copy"
    shutil.copytree(tiny_run, copy)
    runs = sorted((copy / "store" / "runs").glob("*.json"))
    for path in runs[::3]:  # as if the sweep had been killed before these finished
        path.unlink()
    for name in OUTPUTS:
        (copy / name).unlink()
    run_paper(PaperOptions(**TINY), copy, sweep_options={"backend": "serial", "progress": False})
    timing = json.loads((copy / "timing.json").read_text())
    assert timing["runs_ran"] == len(runs[::3])
    assert _outputs(copy) == before


def test_two_runs_from_scratch_give_the_same_bytes(tiny_run, tmp_path):
    other = tmp_path / "other"
    run_paper(PaperOptions(**TINY), other, sweep_options={"backend": "serial", "progress": False})
    assert _outputs(other) == _outputs(tiny_run)


@pytest.mark.slow
def test_every_part_with_a_narrow_factorial_on_the_process_backend(tmp_path):
    """All six parts at one seed and short runs, through the command line's code on worker processes."""
    options = PaperOptions(seeds=1, factorial_seeds=1, omega_max_seeds=1, vibration_seeds=1, timeseries_seeds=1,
                           cartpole_duration_s=0.5, flight_duration_s=0.5,
                           cartpole_levels={"transcription": ("single_shooting",), "weight_order": ("paper",)},
                           quadrotor_levels={"omega_max": (1850.0, 2200.0), "allocation": ("yaw-last",)})
    run_paper(options, tmp_path / "paper", sweep_options={"jobs": 2, "progress": False})
    report = (tmp_path / "paper" / "report.md").read_text()
    assert "which of the paper's claims hold under which combination" in report
    assert "**Under which combination of the open choices does every claim hold?**" in report


def test_tiny_report_opens_in_a_browser_with_every_figure(tiny_run, tmp_path):
    """The reproduction's own report.html in headless Chromium (tests/test_report_html.py's check)."""
    from test_report_html import DevTools, _browser, page_problems

    browser = _browser()
    if browser is None:
        pytest.skip("no Chromium installed (Debian: apt-get install chromium); the browser check needs it")
    pytest.importorskip("websocket", reason="websocket-client (the test extra) drives Chromium's DevTools")
    devtools = DevTools(browser, tmp_path / "profile")
    try:
        result = page_problems(devtools, tiny_run / "report.html")
        tables = devtools.evaluate("document.querySelectorAll('table').length")
    finally:
        devtools.close()
    figures = (tiny_run / "report.md").read_text().count("![")
    assert len(result["images"]) == figures > 0
    assert all(width > 0 for width, _ in result["images"]), result["images"]
    assert result["errors"] == []
    assert tables > 3


def test_the_summary_reads_the_studies_findings_not_their_markdown():
    """The rotor-limit and vibration sentences of the summary come from the findings the studies'
    analysis returns; a reworded (here: empty) report changes nothing."""
    import pandas as pd

    from mjcsd.studies.paper import analysis
    from mjcsd.studies.quadrotor.analysis import omega_max_findings
    from mjcsd.studies.vibration.analysis import vibration_findings

    rows = []
    for omega_max, lemniscate_loc in ((1850.0, 100.0), (2600.0, 0.0)):
        for trajectory, lam, loc in (("hover", 0.1, 0.0), ("lemniscate", 0.2, lemniscate_loc),
                                     ("lemniscate", 0.1, lemniscate_loc), ("spiral", 0.1, lemniscate_loc)):
            rows.append({"trajectory": trajectory, "lambda": lam, "loe_pct": 100 * (1 - lam), "omega_max": omega_max,
                         "loc_pct": loc, "n_runs": 4, "n_diverged": 0, "n_loc": int(loc / 25)})
    omega = pd.DataFrame(rows)
    vibration = pd.DataFrame([{"trajectory": "hover", "gyro_filter": False, "loe_pct": 50.0, "imbalance_scale": scale,
                               "median_ac1_damaged": ac1, "min_ac1_damaged": ac1 - 0.01,
                               "max_ac1_damaged": ac1 + 0.01, "loc_pct": 0.0}
                              for scale, ac1 in ((0.0, 0.6), (1.0, 0.5), (2.0, 0.4))])
    results = {
        "omega_max": analysis.PartResult("omega_max", "", {}, {}, {"paper": ""}, {"findings": omega_max_findings(omega)}),
        "vibration": analysis.PartResult("vibration", "", {}, {}, {"paper": ""},
                                         {"findings": vibration_findings(vibration)}),
    }
    text = analysis._other_parts(results)
    assert text[0].startswith("Rotor limit: the four loss-of-control statements of Section III-B-4 all hold at "
                              "1850 rad/s;")
    assert text[1] == ("Vibration: hover, filter off: vibration lowers the damaged rotor's median AC1 (2 of 2 "
                       "conditions lower; change -0.2 .. -0.1 over the LOE x imbalance grid).")
    assert text[2] == "Vibration: Loss of control at the same LOE: unchanged by vibration in every condition flown."
