"""The early-warning study as one library call: `EarlyWarningStudy` (typed options) -> the runs in
a resumable store -> thresholds, skill table, safe-mode table, report, figures (and videos).

The study has two stages, because the safe-mode runs need a threshold before they fly:

1. `EarlyWarningStudy.specs()`: the detection runs (healthy calibration and evaluation runs of
   every task, and the faulty runs), flown without a monitor in the loop; the analysis computes
   every score from their logs and sets each score's threshold from the calibration runs.
2. `EarlyWarningStudy.safe_mode_specs(thresholds)`: the ramping-fault runs flown with the
   in-loop monitor at the calibrated threshold, with and without the safe mode.

Both go through `mjcsd.sweep.run_sweep` into one store (``out/runs``), so rerunning the same
command resumes; the thresholds are a deterministic function of the stage-1 runs, so the
stage-2 specs are the same on a rerun.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import pandas as pd

from mjcsd.io import write_csv_atomic, write_figure_atomic, write_json_atomic, write_text_atomic
import numpy as np

from mjcsd.studies.early_warning import analysis
from mjcsd.studies.early_warning import report as report_module
from mjcsd.studies.early_warning import scores as score_module
from mjcsd.studies.early_warning.config import (CALIBRATION, CARTPOLE_DETREND, CARTPOLE_RATE_HZ, CARTPOLE_WINDOW,
                                                DEFAULT_CARTPOLE_ACTION, DEFAULT_CARTPOLE_FINAL,
                                                CartPoleWarningEpisode, cartpole_episodes, cartpole_safe_episodes,
                                                cartpole_specs, DEFAULT_CALIBRATION_SEEDS, DEFAULT_FLOORS,
                                                DEFAULT_SAFE_MONITOR, DEFAULT_SAFE_SPEED_FRACTION,
                                                DEFAULT_SAFE_TRANSITION_S, DEFAULT_SEEDS, QUAD_RATE_HZ, QUAD_TASKS,
                                                SAFE_MODE_TASKS, CARTPOLE_TASK, DEFAULT_HEALTHY_SEEDS,
                                                DEFAULT_K_VALUES, MonitorSpec, QuadWarningFlight, check_k_values,
                                                per_system_counts, quad_flight_from_spec,
                                                quad_flights, quad_specs, safe_mode_flights, seed_sets)
from mjcsd.studies.early_warning.run import run_spec
from mjcsd.sweep import RunSpec, load_timeseries, raise_for_errors, run_sweep

STORE = "runs"
SYSTEMS = ("quadrotor", "cartpole")
# Per system: monitored channels, the damaged channel (None: not known / one channel), rate [Hz].
CHANNELS = {"quadrotor": 4, "cartpole": 1}
RATES_HZ = {"quadrotor": QUAD_RATE_HZ, "cartpole": CARTPOLE_RATE_HZ}


def monitor_channel(score: str) -> str | int:
    """The in-loop rule's channel for an AC1 score: "ac1_max" -> "max", "ac1_ch<j>" -> j - 1."""
    if score == "ac1_max":
        return "max"
    if score.startswith("ac1_ch") and score[6:].isdigit() and int(score[6:]) >= 1:
        return int(score[6:]) - 1
    raise ValueError(f"the in-loop monitor watches AC1: 'ac1_max' or 'ac1_ch<j>', got {score!r}")


@dataclasses.dataclass(frozen=True)
class EarlyWarningStudy:
    """What one early-warning study runs and where it writes.

    `out`: the output folder (the store is ``out/runs``).  `seeds` evaluation runs per faulty
    condition; `calibration_seeds` healthy calibration runs per task and `healthy_seeds` healthy
    evaluation runs per task, each one integer for every system or a {system: count} mapping
    (defaults: 3 h of healthy operation per system in each set, `config.DEFAULT_CALIBRATION_SEEDS`;
    `healthy_seeds` None: `seeds`).  Seeds per system from `first_seed`: calibration first, then
    evaluation (faulty runs take the first `seeds` of those, healthy runs the first
    `healthy_seeds`): calibration and evaluation seeds are disjoint.  Quadrotor: `quad_tasks`,
    `floors` (lambda after the fault), `faults`, `quad_base` (every other flight setting: airframe
    limit, ramp, step window, ...).
    `skill`: k, the false-alarm target, the useful lead, pooled or per-task thresholds;
    `k_values`: the offline sweep over k (each k with its own thresholds) of the scores
    `k_scores` (those a system has).  Safe
    mode: `safe_tasks` (empty: none), `safe_speed_fraction`, `safe_transition_s`, the score its
    in-loop monitor watches (`safe_monitor`) and its threshold (`safe_threshold`; None: the
    calibrated one).  `videos`: how many flights to render (the first
    safe-mode pair: without and with), with `video`'s settings; `sweep`: keyword arguments of
    `mjcsd.sweep.run_sweep`.
    """

    out: Path
    systems: Sequence[str] = SYSTEMS
    seeds: int = DEFAULT_SEEDS
    calibration_seeds: int | Mapping[str, int] = dataclasses.field(
        default_factory=lambda: dict(DEFAULT_CALIBRATION_SEEDS))
    healthy_seeds: int | Mapping[str, int] | None = dataclasses.field(
        default_factory=lambda: dict(DEFAULT_HEALTHY_SEEDS))
    first_seed: int = 0
    quad_tasks: Sequence[str] = QUAD_TASKS
    floors: Sequence[float] = DEFAULT_FLOORS
    faults: Sequence[str] = ("ramp", "step")
    quad_base: QuadWarningFlight = QuadWarningFlight()
    skill: analysis.SkillOptions = analysis.SkillOptions()
    k_values: Sequence[int] = DEFAULT_K_VALUES
    k_scores: Sequence[str] = analysis.K_SWEEP_SCORES
    safe_tasks: Sequence[str] = SAFE_MODE_TASKS
    safe_speed_fraction: float = DEFAULT_SAFE_SPEED_FRACTION
    safe_transition_s: float = DEFAULT_SAFE_TRANSITION_S
    safe_monitor: str = DEFAULT_SAFE_MONITOR
    safe_threshold: float | None = None
    cartpole_drifts: Mapping[str, float] = dataclasses.field(default_factory=lambda: dict(DEFAULT_CARTPOLE_FINAL))
    cartpole_base: CartPoleWarningEpisode = CartPoleWarningEpisode()
    cartpole_action: str | None = DEFAULT_CARTPOLE_ACTION
    videos: int = 0
    video: Any = None
    sweep: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown_systems = sorted(set(self.systems) - set(SYSTEMS))
        if unknown_systems or not self.systems:
            raise ValueError(f"systems must be some of {', '.join(SYSTEMS)}, got {', '.join(self.systems) or 'none'}")
        for system in self.systems:
            calibration, healthy = self.counts(system)
            seed_sets(max(self.seeds, healthy), calibration, self.first_seed)
        object.__setattr__(self, "k_values", check_k_values(self.k_values))
        unknown_scores = sorted(set(self.k_scores) - set(self.score_names()))
        if unknown_scores:
            raise ValueError(f"k_scores: unknown scores {', '.join(unknown_scores)}")
        monitor_channel(self.safe_monitor)
        if self.safe_threshold is not None and not math.isfinite(self.safe_threshold):
            raise ValueError(f"safe_threshold must be finite, got {self.safe_threshold!r}")
        unknown = sorted(set(self.safe_tasks) - set(self.quad_tasks))
        if unknown:
            raise ValueError(f"safe-mode tasks {', '.join(unknown)} are not among the study's tasks")

    @property
    def store(self) -> Path:
        return Path(self.out) / STORE

    def counts(self, system: str) -> tuple[int, int]:
        """(healthy calibration runs per task, healthy evaluation runs per task) of `system`."""
        calibration = per_system_counts(self.calibration_seeds, (system,), "calibration_seeds")[system]
        healthy = (self.seeds if self.healthy_seeds is None
                   else per_system_counts(self.healthy_seeds, (system,), "healthy_seeds")[system])
        return calibration, healthy

    def seed_sets(self, system: str | None = None) -> tuple[list[int], list[int]]:
        """(calibration seeds, faulty runs' evaluation seeds) of `system` (None: the study's only
        system, or its systems when they share the counts)."""
        if system is None:
            counts = {self.counts(name)[0] for name in self.systems}
            if len(counts) != 1:
                raise ValueError("the systems have different calibration counts: name the system")
            system = self.systems[0]
        calibration, _ = self.counts(system)
        return seed_sets(self.seeds, calibration, self.first_seed)

    def healthy_seed_list(self, system: str) -> list[int]:
        """The healthy evaluation runs' seeds of `system` (the first `healthy_seeds` evaluation seeds)."""
        calibration, healthy = self.counts(system)
        return seed_sets(healthy, calibration, self.first_seed)[1]

    # The study protocol (`mjcsd.studies.protocol.Study`); stage 1 (module docstring).
    def specs(self) -> list[RunSpec]:
        specs: list[RunSpec] = []
        if "quadrotor" in self.systems:
            calibration, evaluation = self.seed_sets("quadrotor")
            flights = quad_flights(self.quad_tasks, self.floors, self.faults, base=self.quad_base)
            specs += quad_specs(flights, calibration, evaluation, self.healthy_seed_list("quadrotor"))
        if "cartpole" in self.systems:
            calibration, evaluation = self.seed_sets("cartpole")
            specs += cartpole_specs(cartpole_episodes(self.cartpole_drifts, base=self.cartpole_base),
                                    calibration, evaluation, self.healthy_seed_list("cartpole"))
        return specs

    def run_function(self) -> Callable[[RunSpec], Any]:
        return run_spec

    def table(self, runs: pd.DataFrame) -> pd.DataFrame:
        return analysis.skill_table(self.traces(runs), self.score_names(), self.skill)

    def report(self, table: pd.DataFrame, runs: pd.DataFrame) -> str:
        return report_module.report(table, pd.DataFrame(), settings=self.settings())

    # Stage 2.
    def safe_mode_monitor(self, thresholds: Mapping[tuple[str, str, str], float]) -> MonitorSpec:
        threshold = (analysis.threshold_for(thresholds, "quadrotor", self.safe_tasks[0], self.safe_monitor)
                     if self.safe_threshold is None else self.safe_threshold)
        return MonitorSpec(threshold=float(threshold), consecutive=self.skill.consecutive,
                           channel=monitor_channel(self.safe_monitor))

    def safe_mode_specs(self, thresholds: Mapping[tuple[str, str, str], float]) -> list[RunSpec]:
        specs: list[RunSpec] = []
        if "quadrotor" in self.systems and self.safe_tasks:
            _, evaluation = self.seed_sets("quadrotor")
            monitor = self.safe_mode_monitor(thresholds)
            flights = safe_mode_flights(monitor, self.safe_tasks, self.floors, speed_fraction=self.safe_speed_fraction,
                                        transition_s=self.safe_transition_s, base=self.quad_base)
            specs += quad_specs(flights, [], evaluation)
        if "cartpole" in self.systems and self.cartpole_action is not None and self.cartpole_drifts:
            _, evaluation = self.seed_sets("cartpole")
            threshold = analysis.threshold_for(thresholds, "cartpole", CARTPOLE_TASK, "ac1_max")
            monitor = MonitorSpec(threshold=float(threshold), consecutive=self.skill.consecutive, channel="max",
                                  detrend_window=CARTPOLE_DETREND, window=CARTPOLE_WINDOW)
            specs += cartpole_specs(cartpole_safe_episodes(monitor, self.cartpole_drifts, action=self.cartpole_action,
                                                           base=self.cartpole_base), [], evaluation)
        return specs

    # The analysis' inputs.
    def score_names(self) -> list[str]:
        from mjcsd.studies.early_warning.scores import STATISTICS

        names = ["ac1_max", "ac1_ch1", "ac1_ch2", "ac1_ch3", "ac1_ch4"]
        for name in (*STATISTICS[:1], "std", *STATISTICS[1:]):
            names += [f"{name}_max", f"{name}_damaged"]
        return names + ["tau_max", "tau_damaged", "saturation", "error"]

    def traces(self, runs: pd.DataFrame) -> list[analysis.RunTrace]:
        """Every stage-1 run with a stored score series, reduced (`analysis.make_trace`)."""
        return self.load_traces(runs, k_sweep=False)[0]

    def load_traces(self, runs: pd.DataFrame, *, k_sweep: bool = True):
        """(the runs' `RunTrace`s at the main k, a function k -> the runs' traces of the k-sweep
        scores at that k), reading each run's stored scores once (the k sweep keeps the scores
        it needs in memory as float32, the precision they are stored at)."""
        traces, inputs = [], []
        for row in runs[runs["outcome"] != "error"].to_dict("records"):
            frame = load_timeseries(self.store, row["key"])
            system = str(row["system"])
            damaged = int(row["rotor"]) - 1 if system == "quadrotor" else None
            derived = score_module.derived_scores(frame, CHANNELS[system], damaged)
            times = frame["time"].to_numpy(float)
            options = {"channels": CHANNELS[system], "damaged": damaged, "rate_hz": RATES_HZ[system]}
            traces.append(analysis.make_trace(row, None, consecutive=self.skill.consecutive, derived=derived,
                                              times=times, **options))
            if k_sweep:
                kept = {name: np.asarray(derived[name], dtype=np.float32) for name in self.k_scores if name in derived}
                inputs.append((row, kept, times, options))

        def traces_for_k(k: int) -> list[analysis.RunTrace]:
            return [analysis.make_trace(row, None, consecutive=k, derived=kept, times=times, **options)
                    for row, kept, times, options in inputs]

        return traces, traces_for_k

    def settings(self) -> dict[str, Any]:
        base = self.quad_base
        return {"evaluation seeds per condition": self.seeds,
                "healthy calibration runs per task": ", ".join(f"{system} {self.counts(system)[0]}"
                                                               for system in self.systems),
                "healthy evaluation runs per task": ", ".join(f"{system} {self.counts(system)[1]}"
                                                              for system in self.systems),
                "first seed": self.first_seed,
                "quadrotor airframe limit omega_max [rad/s]": f"{base.omega_max:g}",
                "lemniscate speed reading": base.speed_reading,
                "rotor speeds": "exact" if base.exact_rotor_speeds else "ESC telemetry",
                "flight [s]": f"{base.duration_s:g}",
                "ramp": f"lambda 1 -> floor from {base.ramp_start_s:g} s over {base.ramp_s:g} s",
                "step time window [s]": f"{base.step_window_s[0]:g}-{base.step_window_s[1]:g}",
                "floors (lambda)": ", ".join(f"{v:g}" for v in self.floors),
                "AC1": "D 3 / W 24 at 250 Hz (quadrotor)",
                "k (samples in a row)": self.skill.consecutive,
                "k sweep (offline)": ", ".join(map(str, self.k_values)) + " of " + ", ".join(self.k_scores),
                "false-alarm target [1/h]": f"{self.skill.false_alarms_per_hour:g}",
                "thresholds": self.skill.calibration,
                "useful lead [s]": f"{self.skill.min_lead_s:g}",
                "cart-pole drifts": (", ".join(f"{'d' if p == 'destabilizing_amplifier' else 'M'} -> {v:g}"
                                               for p, v in self.cartpole_drifts.items())
                                     + f" from {self.cartpole_base.drift_start_s:g} s"
                                     f" over {self.cartpole_base.drift_s:g} s"
                                     f" in {self.cartpole_base.duration_s:g} s episodes, AC1 D 4 / W 32 at 100 Hz"
                                     if "cartpole" in self.systems else "not run"),
                "cart-pole safe action": self.cartpole_action or "none",
                "safe mode": (f"reference at {self.safe_speed_fraction:g} of its speed after the alarm "
                              f"({self.safe_transition_s:g} s transition), monitor {self.safe_monitor}"
                              if self.safe_tasks else "not flown")}


def run_study(study: EarlyWarningStudy, *, sweep_runner: Callable[..., Any] = run_sweep
              ) -> tuple[dict[str, Path], pd.DataFrame]:
    """Run both stages into the store, then write ``table.csv``, ``thresholds.csv``,
    ``safe_mode.csv``, ``lead_times.csv``, ``runs.csv``, ``report.md``, ``settings.json`` and the
    figures (ROC, lead-time histogram, AC1 traces) under `study.out`; videos if asked."""
    from mjcsd.plots import early_warning as plots

    out = Path(study.out)
    specs = study.specs()
    options = {**study.sweep}
    runs = sweep_runner(study.run_function(), specs, study.store, keep_timeseries=True,
                        **{**options, "name": "early_warning"})
    raise_for_errors(runs)
    traces, traces_for_k = study.load_traces(runs)
    names = study.score_names()
    threshold_frame = analysis.calibration_frame(traces, names, study.skill)
    threshold_table = analysis.thresholds(traces, names, study.skill, threshold_frame)
    table = analysis.skill_table(traces, names, study.skill, threshold_table)
    k_table, k_thresholds = analysis.k_sweep(traces_for_k, study.k_values, list(study.k_scores), study.skill)
    safe_specs = study.safe_mode_specs(threshold_table)
    safe_runs = pd.DataFrame()
    if safe_specs:
        safe_runs = sweep_runner(study.run_function(), safe_specs, study.store, keep_timeseries=False,
                                 **{**options, "name": "early_warning_safe_mode"})
        raise_for_errors(safe_runs)
    safe = analysis.safe_mode_table(safe_runs)
    primary = study.safe_monitor
    leads = analysis.lead_times(traces, "quadrotor", primary,
                                analysis.threshold_for(threshold_table, "quadrotor", "all", primary))
    settings = study.settings()
    paths = {"table": write_csv_atomic(out / "table.csv", table),
             "thresholds": write_csv_atomic(out / "thresholds.csv", threshold_frame),
             "k_sweep": write_csv_atomic(out / "k_sweep.csv", k_table),
             "k_thresholds": write_csv_atomic(out / "k_thresholds.csv", k_thresholds),
             "safe_mode": write_csv_atomic(out / "safe_mode.csv", safe),
             "lead_times": write_csv_atomic(out / "lead_times.csv", leads),
             "runs": write_csv_atomic(out / "runs.csv", pd.concat([runs, safe_runs], ignore_index=True)),
             "settings": write_json_atomic(out / "settings.json", settings),
             "report": write_text_atomic(out / "report.md", report_module.report(
                 table, safe, settings=settings, calibration=threshold_frame, k_table=k_table,
                 target=study.skill.false_alarms_per_hour))}
    curves = {system: analysis.roc_curves(traces, system, names) for system in sorted({t.system for t in traces})}
    if any(curves.values()):
        paths["roc_figure"] = write_figure_atomic(out / "roc.png", plots.roc_figure(curves, report_module.score_label), dpi=120)
    if not leads.empty:
        paths["lead_figure"] = write_figure_atomic(out / "lead_times.png", plots.lead_time_figure(
            leads, score=report_module.score_label(primary, "quadrotor"), min_lead_s=study.skill.min_lead_s), dpi=120)
    examples = _trace_examples(traces, runs, study, primary, threshold_table)
    if examples:
        paths["traces_figure"] = write_figure_atomic(out / "ac1_traces.png", plots.traces_figure(examples), dpi=120)
    if study.videos and safe_specs:
        paths.update(_videos(study, safe_specs, safe_runs))
    return paths, table


def _trace_examples(traces, runs: pd.DataFrame, study: EarlyWarningStudy, score: str, threshold_table):
    """Per quadrotor task (and the cart-pole's d drift), the lowest-seed loss run (ramps and the
    lowest floor first): its AC1 (max over rotors and the damaged rotor's), the threshold, the
    alarm and the loss."""
    from mjcsd.studies.early_warning.scores import derived_scores

    examples = []
    groups = [("quadrotor", task) for task in study.quad_tasks] if "quadrotor" in study.systems else []
    if "cartpole" in study.systems:
        groups.append(("cartpole", CARTPOLE_TASK))
    for system, task in groups:
        candidates = [t for t in traces if t.system == system and t.task == task and t.role != CALIBRATION
                      and t.loc and not t.healthy]
        candidates.sort(key=lambda t: (t.fault not in ("ramp", "drift_d"), t.level, t.seed))
        if not candidates:
            continue
        trace = candidates[0]
        frame = load_timeseries(study.store, trace.key)
        watched = score if system == "quadrotor" else "ac1_max"
        threshold = analysis.threshold_for(threshold_table, system, task, watched)
        index = trace.alarm_after_fault(watched, threshold)
        if system == "quadrotor":
            derived = derived_scores(frame, 4, 2)
            series = {report_module.score_label(watched, system): derived[watched],
                      "AC1, rotor 3 (damaged)": derived["ac1_ch3"]}
            title = f"quadrotor {task}, {trace.fault} to lambda {trace.level:g}, seed {trace.seed}"
            level, level_label = frame["effectiveness"].to_numpy(float), "lambda"
        else:
            derived = derived_scores(frame, 1, None)
            series = {"AC1 of u": derived["ac1_max"]}
            title = f"cart-pole, {trace.fault} to {trace.level:g}, seed {trace.seed}"
            level, level_label = frame["effectiveness"].to_numpy(float), "drifting parameter"
        examples.append({"title": title, "time": trace.times, "series": series, "effectiveness": level,
                         "level_label": level_label, "threshold": threshold,
                         "alarm_time_s": None if index is None else float(trace.times[index]),
                         "fault_start_s": trace.fault_start_s, "loss_time_s": trace.loss_time_s})
    return examples


def _videos(study: EarlyWarningStudy, safe_specs: Sequence[RunSpec], safe_runs: pd.DataFrame) -> dict[str, Path]:
    """The first lemniscate/spiral seed that loses control without the safe mode, flown again
    without and with it, rendered with the alarm on the AC1 panel."""
    from mjcsd import render
    from mjcsd.flight import flight_model
    from mjcsd.studies.early_warning.run import fly_quad
    from mjcsd.studies.quadrotor.outputs import render_flight

    quad = safe_runs[safe_runs["system"] == "quadrotor"]
    lost = quad[(~quad["safe_mode"].astype(bool)) & quad["loc"].astype(bool)]
    if lost.empty:
        lost = quad[~quad["safe_mode"].astype(bool)]
    if lost.empty:
        return {}
    chosen = lost.sort_values(["fault_level", "seed"]).iloc[0]
    pair = [spec for spec in safe_specs if "early_warning_flight" in spec.params and spec.seed == int(chosen["seed"])
            and quad_flight_from_spec(spec).task == chosen["task"]
            and quad_flight_from_spec(spec).floor == float(chosen["fault_level"])]
    paths: dict[str, Path] = {}
    video = study.video
    for spec in pair[: max(1, study.videos)]:
        flight = quad_flight_from_spec(spec)
        record = fly_quad(flight, spec.seed)
        model = flight_model(flight.flight_config(spec.seed))
        safe = "off" if flight.safe_speed_fraction is None else flight.safe_speed_fraction
        parameters = {"loe": round(1 - flight.floor, 6), "safe": safe}
        target = render.video_path(f"early_warning_{flight.task}", parameters, spec.seed)
        try:
            paths[f"video {spec.condition} seed {spec.seed}"] = render_flight(
                record, model, target, fps=video.fps, size=video.size, progress=video.progress,
                workers=video.workers, spectrum=video.spectrum)
        except render.RenderUnavailable as error:
            print(f"no videos: {error}")
            break
    return paths
