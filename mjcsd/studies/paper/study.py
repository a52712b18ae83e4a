"""The paper reproduced as one library call: `run_paper` builds every part's studies
(`build_parts`), runs all their specs in one `mjcsd.sweep.run_sweep` call into one store, takes
each part's table from the studies' own table code, and writes the report.

Files under ``out`` (default ``results/paper``):

    store/                   the one sweep store (runs/, timeseries/, sweep.json; resumable)
    report.md, report.html   the report (the HTML self-contained: figures embedded as PNG)
    settings.json            every setting and open choice the runs used
    tables/<part>.csv        each part's table(s); tables/claims_matrix.csv
    figures/<name>.png       the report's figures
    timing.json              wall times and the sweep engine's overhead (not in the report: it
                             is the one output that differs between two runs of the same inputs)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from mjcsd.studies.paper.config import PART_TITLES, PaperOptions, unwrap_spec, wrap_spec
from mjcsd.studies.paper.run import kind_of, run_paper_spec
from mjcsd.sweep import RunSpec

@dataclasses.dataclass(frozen=True)
class Part:
    """One part of the reproduction: its studies by label (one for most parts; one per variant or
    per combination of the factorial), each in the study protocol's shape
    (`mjcsd.studies.protocol.Study`), and how many first seeds keep their time series."""

    name: str
    studies: Mapping[str, Any]
    timeseries_seeds: int = 0

    @property
    def title(self) -> str:
        return PART_TITLES[self.name]


# ---------------------------------------------------------------------------------------------
# The parts


def _cartpole_study(options: PaperOptions, variant, seeds: Sequence[int], title: str):
    from mjcsd.studies.cartpole.config import DEFAULT_DURATION_S, table_i_conditions
    from mjcsd.studies.cartpole.study import CartPoleStudy

    return CartPoleStudy(table_i_conditions(), list(seeds), duration_s=options.cartpole_duration_s or DEFAULT_DURATION_S,
                         variant=variant, title=title, continue_after_escape=True)


def _flight_base(options: PaperOptions):
    from mjcsd.studies.quadrotor.config import DEFAULT_DURATION_S, FlightConfig

    return FlightConfig(duration_s=options.flight_duration_s or DEFAULT_DURATION_S)


def _loe_study(options: PaperOptions, store: Path):
    from mjcsd.studies.quadrotor.config import EFFECTIVENESS_GRID
    from mjcsd.studies.quadrotor.sweep import LoeSweep
    from mjcsd.trajectories import TRAJECTORY_NAMES

    return LoeSweep(out=store, seeds=options.seed_list(), trajectories=TRAJECTORY_NAMES, lambdas=EFFECTIVENESS_GRID,
                    base=_flight_base(options), timeseries_seeds=options.timeseries_seeds)


@dataclasses.dataclass(frozen=True)
class RotorLimitStudy:
    """The rotor-limit study (``quad_loe_sweep.py --omega-max-study``) in the study protocol's
    shape: the LOE sweep's trajectories x `lambdas` x top rotor speeds `omega_max_values`
    [rad/s] x `seeds`, tabled by `loe_table` per (trajectory, lambda, omega_max) and reported
    by `omega_max_comparison`, the quadrotor study's own code."""

    seeds: Sequence[int]
    trajectories: Sequence[str]
    lambdas: Sequence[float]
    omega_max_values: Sequence[float]
    base: Any

    def specs(self) -> list[RunSpec]:
        from mjcsd.studies.quadrotor.config import loe_specs

        return loe_specs(self.trajectories, self.lambdas, list(self.seeds), base=self.base,
                         omega_max_values=self.omega_max_values)

    def run_function(self):
        from mjcsd.studies.quadrotor.run import run_flight_spec

        return run_flight_spec

    def table(self, runs):
        from mjcsd.studies.quadrotor.analysis import loe_table

        return loe_table(runs, keys=("trajectory", "lambda", "omega_max"))

    def report(self, table, runs) -> str:
        from mjcsd.studies.quadrotor.analysis import omega_max_comparison

        return omega_max_comparison(table)


def _rotor_limit_study(options: PaperOptions) -> RotorLimitStudy:
    from mjcsd.studies.quadrotor.config import OMEGA_MAX_STUDY_DEFAULT, OMEGA_MAX_STUDY_LAMBDAS
    from mjcsd.trajectories import TRAJECTORY_NAMES

    return RotorLimitStudy(options.seed_list(options.omega_max_seeds), TRAJECTORY_NAMES, OMEGA_MAX_STUDY_LAMBDAS,
                           OMEGA_MAX_STUDY_DEFAULT, _flight_base(options))


def _vibration_study(options: PaperOptions, store: Path):
    from mjcsd.studies.vibration.config import (DEFAULT_TRAJECTORIES, FLIGHT_LOSS_OF_EFFECTIVENESS, IMBALANCE_SCALES,
                                                VibrationCondition)
    from mjcsd.studies.vibration.study import VibrationStudy

    base = VibrationCondition()
    if options.flight_duration_s is not None:
        base = dataclasses.replace(base, duration_s=options.flight_duration_s)
    return VibrationStudy(out=store, seeds=options.seed_list(options.vibration_seeds), trajectories=DEFAULT_TRAJECTORIES,
                          losses=FLIGHT_LOSS_OF_EFFECTIVENESS, scales=IMBALANCE_SCALES, gyro_filters=(False, True),
                          base=base)


def build_parts(options: PaperOptions, store: Path) -> list[Part]:
    """The parts `options` asks for, in the paper's order, each with its studies."""
    from mjcsd.studies.cartpole.config import VARIANTS, Variant

    builders: dict[str, Callable[[], Part]] = {
        "table1": lambda: Part("table1", {"paper": _cartpole_study(options, Variant(), options.seed_list(), "Table I")}),
        "variants": lambda: Part("variants", {
            label: _cartpole_study(options, variant, options.seed_list(), f"Table I, variant {label}")
            for label, variant in VARIANTS.items()}),
        "loe": lambda: Part("loe", {"paper": _loe_study(options, store)}, timeseries_seeds=options.timeseries_seeds),
        "omega_max": lambda: Part("omega_max", {"paper": _rotor_limit_study(options)}),
        "vibration": lambda: Part("vibration", {"paper": _vibration_study(options, store)}),
        "factorial": lambda: _factorial_part(options),
    }
    return [builders[name]() for name in options.parts]


def _factorial_part(options: PaperOptions) -> Part:
    """Both systems' full factorials (`mjcsd.studies.paper.factorial`) at `factorial_seeds`: the
    cart-pole combinations' runs are those Table I and the variants make under the same choices
    (`CartPoleCombinationStudy`), so the one sweep runs each once."""
    from mjcsd.studies.cartpole.config import DEFAULT_DURATION_S as CARTPOLE_DURATION_S
    from mjcsd.studies.paper.factorial import CartPoleFactorial, QuadrotorFactorial
    from mjcsd.studies.quadrotor.config import DEFAULT_DURATION_S as FLIGHT_DURATION_S

    studies: dict[str, Any] = {}
    for study in CartPoleFactorial(options.factorial_seeds, options.cartpole_duration_s or CARTPOLE_DURATION_S,
                                   options.cartpole_levels).studies():
        studies[f"cartpole:{study.combination.label}"] = study
    for study in QuadrotorFactorial(options.factorial_seeds, options.flight_duration_s or FLIGHT_DURATION_S,
                                   options.quadrotor_levels).studies():
        studies[f"quadrotor:{study.combination.label}"] = study
    return Part("factorial", studies)


# ---------------------------------------------------------------------------------------------
# The one sweep


@dataclasses.dataclass
class SweepPlan:
    """Every part's studies' specs, wrapped for the one sweep (`wrap_spec`), and the sweep's list:
    each distinct run once, in a fixed shuffled order (so that the progress bar's rate, and its
    ETA, mixes every kind of run from the start)."""

    specs: list[RunSpec]
    by_study: dict[tuple[str, str], list[tuple[RunSpec, RunSpec]]]  # (the study's spec, the sweep's)
    timeseries_keys: frozenset[str]

    @property
    def requested(self) -> int:
        return sum(len(pairs) for pairs in self.by_study.values())


def plan_sweep(parts: Sequence[Part]) -> SweepPlan:
    """Wrap each study's specs; runs two studies share (equal specs) appear once."""
    unique: dict[str, RunSpec] = {}
    by_study: dict[tuple[str, str], list[tuple[RunSpec, RunSpec]]] = {}
    keep: set[str] = set()
    for part in parts:
        for label, study in part.studies.items():
            kind = kind_of(study.run_function())
            pairs = [(spec, wrap_spec(kind, spec)) for spec in study.specs()]
            by_study[(part.name, label)] = pairs
            seeds = sorted({spec.seed for spec, _ in pairs})[: part.timeseries_seeds]
            keep.update(wrapped.key for spec, wrapped in pairs if spec.seed in seeds)
            for _, wrapped in pairs:
                unique.setdefault(wrapped.key, wrapped)
    order = sorted(unique, key=lambda key: hashlib.sha256(key.encode("ascii")).hexdigest())
    return SweepPlan([unique[key] for key in order], by_study, frozenset(keep))


def foreign_columns(frame) -> dict[str, list[str]]:
    """Per run kind, the columns of the sweep's `frame` that only runs of other kinds fill."""
    out = {}
    filled = {kind: frame[frame["run_kind"] == kind].notna().any() for kind in frame["run_kind"].unique()}
    for kind, own in filled.items():
        other = frame[frame["run_kind"] != kind].notna().any()
        out[kind] = [column for column in frame.columns if other[column] and not own[column]]
    return out


def study_runs(frame, pairs: Sequence[tuple[RunSpec, RunSpec]], foreign: Mapping[str, list[str]] | None = None):
    """The rows of the sweep's `frame` for one study, in its specs' order, as the study's own sweep
    would give them: ``key`` and ``condition`` are the study's spec's (``store_key`` is the
    sweep's key, under which the store holds the run and its time series), and the summary
    columns only other run kinds fill are dropped (a cart-pole table never sees a flight's)."""
    kind = unwrap_spec(pairs[0][1])[0] if pairs else None
    foreign = foreign_columns(frame) if foreign is None else foreign
    rows = frame.set_index("key", drop=False).loc[[wrapped.key for _, wrapped in pairs]].reset_index(drop=True)
    rows = rows.drop(columns=foreign.get(kind, [])).rename(columns={"key": "store_key"})
    rows.insert(0, "key", [spec.key for spec, _ in pairs])
    rows["condition"] = [spec.condition for spec, _ in pairs]
    return rows


# ---------------------------------------------------------------------------------------------
# The whole


def run_paper(options: PaperOptions, out: Path, *, sweep_options: Mapping[str, Any] | None = None,
              sweep_runner: Callable[..., Any] | None = None) -> dict[str, Path]:
    """Run the reproduction `options` asks for into ``out/store`` and write the report; returns
    the paths written.  `sweep_options`: `mjcsd.sweep.run_sweep`'s keyword arguments (jobs,
    backend, dask_address, progress).  Raises `mjcsd.sweep.RunsRaised` when runs raised (every
    finished run stays stored)."""
    from mjcsd import sweep
    from mjcsd.io import write_bytes_atomic, write_csv_atomic, write_json_atomic, write_text_atomic
    from mjcsd.report import html
    from mjcsd.studies.paper import analysis

    started = time.perf_counter()
    out = Path(out)
    store = out / "store"
    parts = build_parts(options, store)
    plan = plan_sweep(parts)
    runner = sweep.run_sweep if sweep_runner is None else sweep_runner
    sweep_options = dict(sweep_options or {})
    stored_before = {path.stem for path in (store / "runs").glob("*.json")} if (store / "runs").is_dir() else set()
    sweep_started = time.perf_counter()
    frame = runner(run_paper_spec, plan.specs, store, keep_timeseries=lambda spec: spec.key in plan.timeseries_keys,
                   name="paper", **sweep_options)
    sweep_wall = time.perf_counter() - sweep_started
    sweep.raise_for_errors(frame)

    foreign = foreign_columns(frame)
    results = analysis.analyse_parts(
        parts, {key: study_runs(frame, pairs, foreign) for key, pairs in plan.by_study.items()}, store)
    settings = analysis.settings(options, parts, plan)
    markdown, figures = analysis.report_markdown(results, settings)
    paths: dict[str, Path] = {}
    for figure in figures:
        paths[f"figure {figure.name}"] = write_bytes_atomic(out / "figures" / f"{figure.name}.png", figure.png)
    for name, table in analysis.tables(results).items():
        paths[f"table {name}"] = write_csv_atomic(out / "tables" / f"{name}.csv", table)
    paths["settings"] = write_json_atomic(out / "settings.json", settings)
    paths["report.md"] = write_text_atomic(out / "report.md", markdown)
    page = html.render_page(markdown, title="Reproducing the paper: indicators of resilience",
                            figures={f"figures/{figure.name}.png": figure.png for figure in figures})
    paths["report.html"] = write_text_atomic(out / "report.html", page)
    paths["timing"] = write_json_atomic(out / "timing.json", _timing(
        store, [spec.key for spec in plan.specs if spec.key not in stored_before], plan, frame, sweep_options,
        sweep_wall, time.perf_counter() - started))
    return paths


def _timing(store: Path, ran_keys: Sequence[str], plan: SweepPlan, frame, sweep_options: Mapping[str, Any],
            sweep_wall: float, total_wall: float) -> dict[str, Any]:
    """The run's wall times and the sweep engine's overhead: 1 - (sum of the wall times of the
    runs this session ran) / (jobs x the sweep's wall time).  A record's ``wall_time_s`` is the
    run function's own time in its worker (`mjcsd.sweep`), so the rest is the engine's: worker
    start-up and imports, pickling, the store's writes, and workers idle at the end."""
    from mjcsd import sweep as sweep_module

    counts = frame.attrs.get("sweep", {})
    jobs = int(sweep_options.get("jobs") or sweep_module.default_jobs())
    if sweep_options.get("backend") == "serial":
        jobs = 1
    busy = 0.0
    for key in ran_keys:
        try:
            busy += float(json.loads((store / "runs" / f"{key}.json").read_text(encoding="utf-8"))["wall_time_s"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
    overhead = 1.0 - busy / (jobs * sweep_wall) if sweep_wall > 0 and ran_keys else None
    return {"total_wall_s": round(total_wall, 3), "sweep_wall_s": round(sweep_wall, 3),
            "analysis_and_report_s": round(total_wall - sweep_wall, 3), "jobs": jobs,
            "runs_requested": plan.requested, "runs_distinct": len(plan.specs),
            "runs_ran": int(counts.get("ran", len(ran_keys))), "runs_skipped": int(counts.get("skipped", 0)),
            "sum_run_wall_s": round(busy, 3),
            "sweep_overhead_fraction": None if overhead is None else round(overhead, 4)}
