"""The cart-pole studies of the paper's Section III-A: the conditions of Table I, one run, the table.

This is the glue between the MuJoCo cart-pole (`mjcsd.systems.cartpole`), the NMPC
(`mjcsd.control.nmpc`) and the shared loop (`mjcsd.episode.run_episode`); the scripts in
`experiments/` only parse flags and call `run_study`.  Two experiments make Table I:
Section III-A-3 raises the destabilising amplifier d at M = 2 kg from z0 = [0.1, 0, 0, 0];
Section III-A-4 lightens the cart at d = 1 from the upright (z0 = 0), once without the actuator
lag, and adds the noise-free M = 0.1 kg stabilisation baseline of the paper's figure 3.
A run ends "stable", "escaped" (|theta| >= 90 deg, Table I footnote) or "diverged" (numerics).

Choices the paper leaves open, stated once here:

- Episodes last `DEFAULT_DURATION_S` = 10 s (the paper gives no length; a flag); the NMPC acts
  every second 100 Hz step.
- MAE in theta of a run is the mean of |theta| (true, not measured) over the run's samples, up to
  the end or up to the escape: our episodes stop at |theta| = 90 deg, so an escaped run's MAE is
  at most pi/2 and is not comparable with the paper's escaped rows (0.5-2.8 rad), which evidently
  kept averaging while the pole lay fallen.  The table's MAE is the mean over the runs that did
  not diverge.
- Median AC1 of a run is the median over the finite part of its AC1 trace (after the warm-up of
  D - 1 + W - 1 samples); the table's median AC1 is the median of those per-run medians over the
  runs that neither escaped nor diverged (an escaped pole's AC1 reads the fall, not the
  resilience), NaN when every run escaped.
- The noise-free baseline (the paper's "states initialized outside the upright equilibrium")
  starts from each of `NOISE_FREE_INITIAL_STATES`, our choice; one run each (no noise, no seed).
- The variants the paper leaves open (`Variant`): the NMPC's initial guess and Q/P state order
  (`mjcsd.control.nmpc.NMPCConfig`), a measurement delay in 100 Hz samples (the plant's sensing)
  and the AC1 estimator (recomputed from the same runs, so it needs no new simulations).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from mjcsd import indicators
from mjcsd.episode import DIVERGED, EpisodeRecord, run_episode
from mjcsd.systems.cartpole import (
    CAMERAS,
    CARTPOLE_INDICATOR,
    ESCAPED,
    STABLE,
    CartPolePlant,
    CartPoleTask,
    build_model,
)
from mjcsd.parameters.cartpole import (
    CONTROL_HOLD_STEPS,
    SIMULATION_RATE_HZ,
    CartPoleParameters,
    CartPoleSensing,
)

CARTPOLE_CONTROL_DT_S = 1.0 / SIMULATION_RATE_HZ  # one plant step [s]

DESTABILIZE = "III-A-3"  # Section III-A-3, "Closed-loop instability"
MASS = "III-A-4"  # Section III-A-4, "Closed-loop resilience to perturbations"

# Section III-A-3: d grid, cart mass and initial state.
DESTABILIZE_AMPLIFIERS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
DESTABILIZE_CART_MASS = 2.0  # [kg]
DESTABILIZE_INITIAL_STATE = (0.1, 0.0, 0.0, 0.0)  # z0 = [x, xdot, theta, thetadot]
# Section III-A-4 / Table I: cart masses (with the actuator; 0.1 kg also without), d, z0.
MASS_VALUES = (0.1, 0.2, 1.0, 2.0, 3.0)  # [kg]
MASS_VALUES_WITHOUT_ACTUATOR = (0.1,)  # [kg]
MASS_AMPLIFIER = 1.0
MASS_INITIAL_STATE = (0.0, 0.0, 0.0, 0.0)
NOISE_FREE_CART_MASS = 0.1  # [kg], the right-most column of the paper's figure 3
# Our choice: the paper says only "states initialized outside the upright equilibrium".
NOISE_FREE_INITIAL_STATES = {
    "x0": (0.1, 0.0, 0.0, 0.0),
    "theta0": (0.0, 0.0, 0.1, 0.0),
    "thetadot0": (0.0, 0.0, 0.0, 0.5),
}
SEEDS_PER_CONDITION = 100  # Sections III-A-3 and III-A-4
DEFAULT_DURATION_S = 10.0  # [s] the paper gives no length; 10 s is a stated choice, a flag
TRACED_SEEDS = 3  # runs per condition whose time series are kept for the figures

TABLE_COLUMNS = ("condition", "M", "d", "actuator_tau", "n_runs", "escaped_pct",
                 "mean_escape_time_s", "mae_theta_rad", "median_ac1")
EXTRA_COLUMNS = ("experiment", "noise", "diverged_pct", "chattering_pct", "ac1_estimator")
# A run "chatters" when, over its last CHATTER_WINDOW_S before the end or the escape, the NMPC's
# 50 Hz command sequence has a lag-1 autocorrelation below CHATTER_AC1: the command flips sign
# every sample, a limit cycle at the controller's Nyquist frequency (25 Hz).  Our criterion; the
# paper has none.  AC1 of u_act with D = 4 reads about 0 there, not 1 (the detrending window is
# one period of that cycle), so the table counts these runs apart.
CHATTER_WINDOW_S = 2.0
CHATTER_AC1 = -0.5


class StudyError(RuntimeError):
    """Some runs of a study raised (a bug or a broken install, not a physical outcome)."""


@dataclasses.dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table I; None where the paper prints "-"."""

    experiment: str
    cart_mass: float  # M [kg]
    destabilizing_amplifier: float  # d
    actuator_tau_ms: float | None  # tau [ms]; None: no actuator
    escaped_pct: float
    mean_escape_time_s: float | None
    mae_theta_rad: float
    median_ac1: float | None


# The paper's Table I, for comparison only (nothing here is tuned to it).
PAPER_TABLE_I = (
    PaperRow(DESTABILIZE, 2.0, 0.5, 33.3, 0, None, 2.90e-3, 0.73),
    PaperRow(DESTABILIZE, 2.0, 1.0, 33.3, 0, None, 2.36e-3, 0.74),
    PaperRow(DESTABILIZE, 2.0, 2.0, 33.3, 0, None, 2.81e-3, 0.79),
    PaperRow(DESTABILIZE, 2.0, 2.5, 33.3, 0, None, 1.03e-2, 0.83),
    PaperRow(DESTABILIZE, 2.0, 3.0, 33.3, 98, 4.42, 0.544, None),
    PaperRow(MASS, 0.1, 1.0, None, 100, 0.77, 2.723, None),
    PaperRow(MASS, 0.1, 1.0, 33.3, 100, 0.59, 2.821, None),
    PaperRow(MASS, 0.2, 1.0, 33.3, 1, 3.10, 1.84e-2, 0.79),
    PaperRow(MASS, 1.0, 1.0, 33.3, 0, None, 2.86e-3, 0.75),
    PaperRow(MASS, 2.0, 1.0, 33.3, 0, None, 2.75e-3, 0.71),
    PaperRow(MASS, 3.0, 1.0, 33.3, 0, None, 2.75e-3, 0.70),
)


@dataclasses.dataclass(frozen=True)
class Condition:
    """One row of Table I: the plant's M, d and actuator, the initial state and the noise."""

    name: str
    experiment: str
    cart_mass: float  # M [kg]
    destabilizing_amplifier: float  # d
    actuator: bool  # the first-order actuator lag (tau = 33.3 ms) is in the loop
    initial_state: tuple[float, float, float, float]
    noise: bool = True

    def __post_init__(self) -> None:
        for name in ("cart_mass", "destabilizing_amplifier"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        object.__setattr__(self, "initial_state", tuple(float(v) for v in self.initial_state))

    def parameters(self) -> CartPoleParameters:
        base = CartPoleParameters()
        return base.replace(cart_mass=self.cart_mass, destabilizing_amplifier=self.destabilizing_amplifier,
                            actuator_tau=base.actuator_tau if self.actuator else None)

    @property
    def actuator_tau_ms(self) -> float:
        """tau [ms] of the actuator in the loop, NaN without one."""
        tau = self.parameters().actuator_tau
        return math.nan if tau is None else round(1000 * tau, 6)

    def as_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "initial_state": list(self.initial_state)}

    def paper_row(self) -> PaperRow | None:
        """The paper's Table I row for this condition, None if the paper reports none."""
        if not self.noise:
            return None
        for row in PAPER_TABLE_I:
            if (row.experiment == self.experiment and math.isclose(row.cart_mass, self.cart_mass)
                    and math.isclose(row.destabilizing_amplifier, self.destabilizing_amplifier)
                    and (row.actuator_tau_ms is not None) == self.actuator):
                return row
        return None


@dataclasses.dataclass(frozen=True)
class Variant:
    """Choices the paper leaves open; the defaults are our reading of the paper.

    initial_guess, weight_order: `NMPCConfig`'s ("shifted" | "robust", "paper" | "swapped").
    measurement_delay: the controller sees the measurement taken this many 100 Hz samples ago.
    estimator: the AC1 convention, "pearson" | "acf" (`mjcsd.indicators`).
    """

    initial_guess: str = "shifted"
    measurement_delay: int = 0
    weight_order: str = "paper"
    estimator: str = "pearson"

    def __post_init__(self) -> None:
        from mjcsd.control.nmpc import INITIAL_GUESSES, WEIGHT_ORDERS

        if self.initial_guess not in INITIAL_GUESSES:
            raise ValueError(f"initial_guess must be one of {INITIAL_GUESSES}, got {self.initial_guess!r}")
        if self.weight_order not in WEIGHT_ORDERS:
            raise ValueError(f"weight_order must be one of {WEIGHT_ORDERS}, got {self.weight_order!r}")
        if self.estimator not in indicators.ESTIMATORS:
            raise ValueError(f"estimator must be one of {indicators.ESTIMATORS}, got {self.estimator!r}")
        if isinstance(self.measurement_delay, bool) or int(self.measurement_delay) != self.measurement_delay \
                or self.measurement_delay < 0:
            raise ValueError(f"measurement_delay must be a non-negative integer, got {self.measurement_delay!r}")

    def simulation(self) -> dict[str, Any]:
        """The choices that change the simulation (the estimator only changes the statistics)."""
        return {"initial_guess": self.initial_guess, "measurement_delay": int(self.measurement_delay),
                "weight_order": self.weight_order}

    @property
    def label(self) -> str:
        """"paper" for the defaults, else the changed choices, e.g. "initial_guess=robust+measurement_delay=1"."""
        changed = [f"{f.name}={getattr(self, f.name)}" for f in dataclasses.fields(self)
                   if getattr(self, f.name) != f.default]
        return "+".join(changed) or "paper"


def _number(value: float) -> str:
    return f"{value:g}"


def destabilize_conditions(amplifiers: Iterable[float] = DESTABILIZE_AMPLIFIERS) -> list[Condition]:
    """Section III-A-3: one condition per d, at M = 2 kg, with the actuator, from z0 = [0.1, 0, 0, 0]."""
    return [Condition(f"d={_number(d)}", DESTABILIZE, DESTABILIZE_CART_MASS, float(d), True,
                      DESTABILIZE_INITIAL_STATE) for d in amplifiers]


def mass_conditions(masses: Iterable[float] = MASS_VALUES,
                    masses_without_actuator: Iterable[float] = MASS_VALUES_WITHOUT_ACTUATOR,
                    *, noise_free_baseline: bool = True) -> list[Condition]:
    """Section III-A-4: cart masses without, then with the actuator, at d = 1 from the upright;
    then the noise-free M = 0.1 kg baseline from each of `NOISE_FREE_INITIAL_STATES`."""
    conditions = [Condition(f"M={_number(m)}-no-actuator", MASS, float(m), MASS_AMPLIFIER, False,
                            MASS_INITIAL_STATE) for m in masses_without_actuator]
    conditions += [Condition(f"M={_number(m)}", MASS, float(m), MASS_AMPLIFIER, True, MASS_INITIAL_STATE)
                   for m in masses]
    if noise_free_baseline:
        conditions += [Condition(f"M={_number(NOISE_FREE_CART_MASS)}-noise-free-{label}", MASS,
                                 NOISE_FREE_CART_MASS, MASS_AMPLIFIER, True, z0, noise=False)
                       for label, z0 in NOISE_FREE_INITIAL_STATES.items()]
    return conditions


def table_i_conditions() -> list[Condition]:
    """Every condition of Table I (both experiments) plus the noise-free baseline."""
    return destabilize_conditions() + mass_conditions()


# ---------------------------------------------------------------------------------------------
# One run


class _SolveLog:
    """Wraps the NMPC to keep every solve's time, iterations and convergence for the record."""

    def __init__(self, controller) -> None:
        self.controller = controller
        self.solve_times_s: list[float] = []
        self.iterations: list[int] = []
        self.not_converged = 0

    def reset(self) -> None:
        self.controller.reset()
        self.solve_times_s.clear()
        self.iterations.clear()
        self.not_converged = 0

    def act(self, observation, reference, t):
        command = self.controller.act(observation, reference, t)
        solve = self.controller.last_solve
        self.solve_times_s.append(solve.solve_time_s)
        self.iterations.append(solve.iterations)
        self.not_converged += not solve.converged
        return command


def run_cartpole_episode(condition: Condition, seed: int, *, duration_s: float = DEFAULT_DURATION_S,
                         variant: Variant = Variant()) -> tuple[EpisodeRecord, _SolveLog]:
    """One closed-loop episode of `condition` under the NMPC; returns the record and its solve log."""
    from mjcsd.control.nmpc import CartPoleNMPC, NMPCConfig

    parameters = condition.parameters()
    plant = CartPolePlant(parameters, CartPoleSensing() if condition.noise else None,
                          measurement_delay=variant.measurement_delay, initial_state=condition.initial_state)
    controller = _SolveLog(CartPoleNMPC(parameters, NMPCConfig(initial_guess=variant.initial_guess,
                                                               weight_order=variant.weight_order)))
    metadata = {"condition": condition.name, **variant.simulation()}
    record = run_episode(plant, controller, CartPoleTask(), duration_s=duration_s, seed=seed,
                         indicator=CARTPOLE_INDICATOR, hold_steps=CONTROL_HOLD_STEPS, metadata=metadata)
    return record, controller


def run_metrics(record: EpisodeRecord, solves: _SolveLog | None = None, *, trace: bool = False) -> dict[str, Any]:
    """The per-run numbers Table I is made of (JSON-ready), optionally with the time series."""
    theta = record.log["z_true"][:, 2] if record.log else np.empty(0)
    u_act = record.log["u_act"] if record.log else np.empty(0)
    out: dict[str, Any] = {
        "outcome": record.outcome,
        "escape_time_s": record.failure_time_s if record.outcome == ESCAPED else None,
        "failure_reason": record.failure_reason,
        "simulated_s": float(record.time[-1]) if len(record.time) else 0.0,
        "mae_theta_rad": float(np.mean(np.abs(theta))) if len(theta) else None,
        "command_ac1_end": _command_ac1_end(record),
        "wall_time_s": record.wall_time_s,
    }
    ac1 = {"pearson": record.ac1[:, 0]}
    ac1["acf"] = _ac1(u_act, "acf")
    for estimator, values in ac1.items():
        finite = values[np.isfinite(values)]  # as indicators.median_ac1, but None for a run too short
        out[f"median_ac1_{estimator}"] = float(np.median(finite)) if len(finite) else None
    if solves is not None:
        out["n_solves"] = len(solves.solve_times_s)
        out["solves_not_converged"] = int(solves.not_converged)
        out["mean_iterations"] = float(np.mean(solves.iterations)) if solves.iterations else None
        out["solve_times_us"] = [int(round(1e6 * s)) for s in solves.solve_times_s]
    if trace:
        z = record.log["z_true"] if record.log else np.empty((0, 4))
        out["trace"] = {
            "time": _json_list(record.time),
            "x": _json_list(z[:, 0]),
            "theta": _json_list(z[:, 2]),
            "u_cmd": _json_list(record.log.get("u_cmd", np.empty(0))),
            "u_act": _json_list(u_act),
            "ac1_pearson": _json_list(ac1["pearson"]),
            "ac1_acf": _json_list(ac1["acf"]),
        }
    return out


def _command_ac1_end(record: EpisodeRecord) -> float | None:
    """Lag-1 autocorrelation of the 50 Hz command over the run's last `CHATTER_WINDOW_S`."""
    if not record.log:
        return None
    commands = record.log["u_cmd"][::CONTROL_HOLD_STEPS]
    count = int(round(CHATTER_WINDOW_S / (CONTROL_HOLD_STEPS * CARTPOLE_CONTROL_DT_S)))
    tail = commands[-count:]
    if len(tail) < count or np.std(tail[1:]) == 0 or np.std(tail[:-1]) == 0:
        return None
    return float(np.corrcoef(tail[:-1], tail[1:])[0, 1])


def _ac1(signal: np.ndarray, estimator: str) -> np.ndarray:
    settings = CARTPOLE_INDICATOR
    if len(signal) < settings.detrend_window - 1 + settings.window:
        return np.full(len(signal), np.nan)
    return indicators.resilience_indicator(signal, settings.detrend_window, settings.window, estimator=estimator)


def _json_list(values: np.ndarray) -> list[float | None]:
    return [round(float(v), 7) if math.isfinite(v) else None for v in np.asarray(values, dtype=float)]


def run_spec(spec) -> dict[str, Any]:
    """Run one `mjcsd.sweep.RunSpec` (module level, so process pools can pickle it).

    ``spec.condition`` is the condition's name; ``spec.params`` holds the rest of the
    `Condition`'s fields, the `Variant.simulation` choices, ``duration_s`` and ``trace`` (keep
    the time series), flat, so that they become columns of the sweep's table.
    """
    params = dict(spec.params)
    condition = Condition(name=spec.condition, **{f: params[f] for f in _CONDITION_FIELDS})
    variant = Variant(**{f: params[f] for f in _VARIANT_FIELDS})
    record, solves = run_cartpole_episode(condition, int(spec.seed), duration_s=float(params["duration_s"]),
                                          variant=variant)
    return run_metrics(record, solves, trace=bool(params.get("trace", False)))


_CONDITION_FIELDS = ("experiment", "cart_mass", "destabilizing_amplifier", "actuator", "initial_state", "noise")
_VARIANT_FIELDS = ("initial_guess", "measurement_delay", "weight_order")


# ---------------------------------------------------------------------------------------------
# The table


def summarize(results, conditions: Sequence[Condition], estimator: str = "pearson"):
    """Table I from per-run results (a DataFrame with a ``condition`` column and `run_metrics`' keys).

    One row per condition in the order given; columns `TABLE_COLUMNS` then `EXTRA_COLUMNS`.
    ``actuator_tau`` is in ms (as the paper's table), NaN without an actuator.
    """
    import pandas as pd

    if estimator not in indicators.ESTIMATORS:
        raise ValueError(f"estimator must be one of {indicators.ESTIMATORS}, got {estimator!r}")
    rows = []
    for condition in conditions:
        runs = results[results["condition"] == condition.name]
        outcome = runs["outcome"] if len(runs) else pd.Series([], dtype=object)
        escaped = runs[outcome == ESCAPED]
        not_diverged = runs[outcome != DIVERGED]
        stable = runs[outcome == STABLE]
        n = len(runs)
        ac1 = pd.to_numeric(stable[f"median_ac1_{estimator}"], errors="coerce").dropna() if n else []
        rows.append({
            "condition": condition.name,
            "M": condition.cart_mass,
            "d": condition.destabilizing_amplifier,
            "actuator_tau": condition.actuator_tau_ms,
            "n_runs": n,
            "escaped_pct": 100.0 * len(escaped) / n if n else math.nan,
            "mean_escape_time_s": float(escaped["escape_time_s"].astype(float).mean()) if len(escaped) else math.nan,
            "mae_theta_rad": float(not_diverged["mae_theta_rad"].astype(float).mean()) if len(not_diverged) else math.nan,
            "median_ac1": float(np.median(ac1)) if len(ac1) else math.nan,
            "experiment": condition.experiment,
            "noise": condition.noise,
            "diverged_pct": 100.0 * float((outcome == DIVERGED).sum()) / n if n else math.nan,
            "chattering_pct": _chattering_pct(stable),
            "ac1_estimator": estimator,
        })
    return pd.DataFrame(rows, columns=list(TABLE_COLUMNS + EXTRA_COLUMNS))


def _chattering_pct(stable) -> float:
    """Per cent of the runs that did not escape whose command chattered at the end (NaN: none)."""
    if not len(stable) or "command_ac1_end" not in stable.columns:
        return math.nan
    values = stable["command_ac1_end"].astype(float)
    return 100.0 * float((values < CHATTER_AC1).sum()) / len(stable)


def _fmt(value, style: str) -> str:
    """'pct': whole percent; 'f2': two decimals; 'e': scientific below 0.1, else three decimals."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if style == "pct":
        return f"{value:.0f}"
    if style == "e":
        return f"{value:.2e}" if abs(value) < 0.1 else f"{value:.3f}"
    return f"{value:.2f}"


def markdown_table(table, conditions: Sequence[Condition], *, title: str = "Table I",
                   notes: Sequence[str] = ()) -> str:
    """The table as Markdown, each of our numbers beside the paper's ("not reported" where it has none)."""
    by_name = {c.name: c for c in conditions}
    header = ("| condition | M (kg) | d | tau (ms) | runs | escaped % (ours / paper) | mean escape time s "
              "(ours / paper) | MAE theta rad (ours / paper) | median AC1 (ours / paper) |")
    lines = [f"## {title}", "", header, "|" + "---|" * 9]
    for _, row in table.iterrows():
        paper = by_name[row["condition"]].paper_row() if row["condition"] in by_name else None

        def pair(ours, theirs, style):
            if paper is None:
                return f"{_fmt(ours, style=style)} / not reported"
            return f"{_fmt(ours, style=style)} / {_fmt(theirs, style=style)}"

        tau = row["actuator_tau"]
        lines.append(
            f"| {row['condition']} | {row['M']:g} | {row['d']:g} | {'none' if not math.isfinite(tau) else f'{tau:g}'}"
            f" | {row['n_runs']} | {pair(row['escaped_pct'], paper and paper.escaped_pct, 'pct')}"
            f" | {pair(row['mean_escape_time_s'], paper and paper.mean_escape_time_s, 'f2')}"
            f" | {pair(row['mae_theta_rad'], paper and paper.mae_theta_rad, 'e')}"
            f" | {pair(row['median_ac1'], paper and paper.median_ac1, 'f2')} |")
    lines.append("")
    estimator = table["ac1_estimator"].iloc[0] if len(table) else "pearson"
    lines += [
        f"AC1 of u_act with D = {CARTPOLE_INDICATOR.detrend_window}, W = {CARTPOLE_INDICATOR.window} "
        f"({estimator} estimator); median over the runs that did not escape.  MAE in theta is the mean "
        "|theta| up to the end of the run or the escape (our runs stop at |theta| = 90 deg, so escaped "
        "rows are not comparable with the paper's, which averaged over the fallen pole too).",
    ]
    if (~table["noise"].astype(bool)).any():
        lines.append("Noise-free rows: once such a run has settled, u_act is at round-off level and its AC1 "
                     "says nothing about resilience; they show whether the pole is held at all.")
    chattering = table[table["chattering_pct"] > 0]
    if len(chattering):
        lines.append(f"Runs that stayed up but ended in a 25 Hz command chatter (lag-1 autocorrelation of the "
                     f"50 Hz command < {CHATTER_AC1:g} over the last {CHATTER_WINDOW_S:g} s; their AC1 of u_act is "
                     "near 0, and they count in the median): " + ", ".join(
                         f"{r['condition']} {r['chattering_pct']:.0f} %" for _, r in chattering.iterrows()) + ".")
    diverged = table[table["diverged_pct"] > 0]
    if len(diverged):
        lines.append("Diverged runs (numerics, counted apart): " + ", ".join(
            f"{r['condition']} {r['diverged_pct']:.0f} %" for _, r in diverged.iterrows()) + ".")
    lines += [f"{note}" for note in notes]
    return "\n".join(lines) + "\n"


def study_specs(conditions: Sequence[Condition], seeds: Sequence[int], *, duration_s: float,
                variant: Variant, traced_seeds: int = TRACED_SEEDS) -> list:
    """The sweep's run specs: every noisy condition x seed; a noise-free condition runs once."""
    from mjcsd.sweep import RunSpec

    specs = []
    for condition in conditions:
        for index, seed in enumerate(seeds if condition.noise else list(seeds)[:1]):
            fields = condition.as_dict()
            params = {name: fields[name] for name in _CONDITION_FIELDS}
            params.update(variant.simulation(), duration_s=float(duration_s), trace=index < traced_seeds)
            specs.append(RunSpec(condition.name, params, int(seed)))
    return specs


@dataclasses.dataclass(frozen=True)
class CartPoleStudy:
    """A cart-pole study in the study protocol's shape (`mjcsd.studies.protocol.Study`): the
    `conditions` x `seeds` of `duration_s` s episodes under `variant`, reported under `title`."""

    conditions: Sequence[Condition]
    seeds: Sequence[int]
    duration_s: float = DEFAULT_DURATION_S
    variant: Variant = Variant()
    title: str = "Table I"

    def specs(self) -> list:
        return study_specs(self.conditions, self.seeds, duration_s=self.duration_s, variant=self.variant)

    def run_function(self):
        return run_spec

    def table(self, runs):
        return summarize(runs, self.conditions, self.variant.estimator)

    def report(self, table, runs) -> str:
        return markdown_table(table, self.conditions, title=self.title,
                              notes=[f"Variant: {self.variant.label}; {len(self.seeds)} seeds; "
                                     f"{self.duration_s:g} s episodes."])


def run_study(conditions: Sequence[Condition], seeds: Sequence[int], *, out: Path,
              duration_s: float = DEFAULT_DURATION_S, variant: Variant = Variant(),
              sweep_options: Mapping[str, Any] | None = None, title: str = "Table I",
              figures: bool = True, store: Path | None = None):
    """Run the conditions (resumable store, by default ``out/runs``), write the table and figures.

    Writes ``out/table.csv``, ``out/table.md``, ``out/runs.csv`` (one row per run, no time
    series) and, with `figures`, ``out/state_evolution.png`` and ``out/ac1.png``.
    Returns (table, results).
    """
    from mjcsd import sweep
    from mjcsd.io import write_csv_atomic, write_figure_atomic, write_text_atomic

    out = Path(out)
    study = CartPoleStudy(conditions, seeds, duration_s=duration_s, variant=variant, title=title)
    results = sweep.run_sweep(run_spec, study.specs(), out / "runs" if store is None else Path(store),
                              **dict(sweep_options or {}))
    if "error" in results.columns and results["error"].notna().any():
        failed = results[results["error"].notna()]
        raise StudyError(f"{len(failed)} of {len(results)} runs raised (kept as errors in the store and run "
                         f"again next time); the first, {failed['key'].iloc[0]}: {failed['error'].iloc[0]}")
    table = study.table(results)
    write_csv_atomic(out / "table.csv", table)
    write_text_atomic(out / "table.md", study.report(table, results))
    flat = results.drop(columns=[c for c in results.columns if c.startswith("trace.") or c == "solve_times_us"])
    write_csv_atomic(out / "runs.csv", flat)
    if figures:
        from mjcsd.plots import cartpole as plots

        traces = traces_by_condition(results, conditions)
        medians = {c.name: results.loc[(results["condition"] == c.name) & (results["outcome"] == STABLE),
                                       f"median_ac1_{variant.estimator}"].astype(float).to_numpy()
                   for c in conditions}
        write_figure_atomic(out / "state_evolution.png",
                            plots.state_evolution_figure(traces, title=f"{title}: state and input"), dpi=110)
        write_figure_atomic(out / "ac1.png",
                            plots.ac1_figure(traces, medians, estimator=variant.estimator,
                                             title=f"{title}: AC1 of u_act"), dpi=110)
    return table, results


def traces_by_condition(results, conditions: Sequence[Condition]) -> dict[str, list[dict[str, np.ndarray]]]:
    """The kept time series per condition name, in seed order (arrays; NaN where JSON held null)."""
    columns = [c for c in results.columns if c.startswith("trace.")]
    traces: dict[str, list[dict[str, np.ndarray]]] = {}
    for condition in conditions:
        rows = results[results["condition"] == condition.name].sort_values("seed")
        kept = []
        for _, row in rows.iterrows():
            if not columns or not isinstance(row[columns[0]], list):
                continue
            kept.append({c[len("trace."):]: np.array([np.nan if v is None else v for v in row[c]], dtype=float)
                         for c in columns})
        traces[condition.name] = kept
    return traces


# ---------------------------------------------------------------------------------------------
# Command-line pieces shared by the experiment scripts


# Ranges of the cart-pole flags.  A delay buffer holds one state per delayed sample, and a delay
# of a whole run or more means the controller never sees a measurement: at most 10 s (1000
# samples at 100 Hz), and fewer samples than the run has.  Cart masses and amplifiers: a run
# was flown at both ends (M 1e-3 and 1e4 kg at d = 1; d up to 1e4 at M = 2 kg) without an
# error of MuJoCo or of the NMPC; outside, MuJoCo refuses the model (M 1e-300 kg) or gravity
# overflows (d 1e308).
MAX_MEASUREMENT_DELAY = 1000
CART_MASS_RANGE_KG = (1e-3, 1e4)
MAX_AMPLIFIER = 1e4
SHORTEST_DURATION_S = CONTROL_HOLD_STEPS * CARTPOLE_CONTROL_DT_S  # one NMPC step [s]


def render_video(condition: Condition, seed: int, *, duration_s: float, variant: Variant, experiment: str,
                 camera: str = CAMERAS[0], **options) -> Path:
    """Re-run one episode (a seed fixes it) and write its MP4 under ``renders/`` with the AC1 panel."""
    from mjcsd import render

    record, _ = run_cartpole_episode(condition, seed, duration_s=duration_s, variant=variant)
    parameters = {} if variant.label == "paper" else {"variant": variant.label}
    target = render.video_path(f"{experiment}_{condition.name}", parameters, seed)
    model = build_model(condition.parameters())
    return render.render_episode(record, model, target, camera=camera, fault=condition.name,
                                 title=f"cart-pole {condition.name}, seed {seed}", **options)


# ---------------------------------------------------------------------------------------------
# Which of the paper's conclusions hold under which choice


VARIANTS = {variant.label: variant for variant in (
    Variant(),
    Variant(initial_guess="robust"),
    Variant(measurement_delay=1),
    Variant(weight_order="swapped"),
    Variant(estimator="acf"),
    # Tried one at a time, the robust start removed the escapes and a delay brought the d rows' back.
    Variant(initial_guess="robust", measurement_delay=1),
)}


def _row(table, experiment: str, cart_mass: float, d: float, actuator: bool = True, noise: bool = True):
    tau = table["actuator_tau"].astype(float)
    match = table[(table["experiment"] == experiment) & np.isclose(table["M"].astype(float), cart_mass)
                  & np.isclose(table["d"].astype(float), d) & (tau.notna() == actuator)
                  & (table["noise"].astype(bool) == noise)]
    return None if match.empty else match.iloc[0]


def _rises(values: Sequence[tuple[str, float]]) -> tuple[bool | None, str]:
    finite = [(label, v) for label, v in values if v is not None and math.isfinite(v)]
    evidence = ", ".join(f"{label}: {v:.3f}" for label, v in finite) or "no stable rows"
    if len(finite) < 3:
        return None, evidence + " (fewer than 3 rows without escapes)"
    return all(b > a for (_, a), (_, b) in zip(finite, finite[1:])), evidence


def _escape_check(rows, predicate, what: str) -> tuple[bool | None, str]:
    rows = [(label, row) for label, row in rows if row is not None]
    if not rows:
        return None, f"no {what} rows run"
    evidence = ", ".join(f"{label}: {row['escaped_pct']:.0f} %" for label, row in rows)
    return all(predicate(row["escaped_pct"]) for _, row in rows), evidence


def conclusions(table) -> list[dict[str, Any]]:
    """The paper's Section III-A conclusions, each checked on `table` (a `summarize` table of Table I).

    Each entry: ``id``, ``statement`` (with the paper's figures and our exact criterion),
    ``holds`` (True, False, or None where the rows needed were not run) and ``evidence``.
    """
    d_rows = [(f"d={d:g}", _row(table, DESTABILIZE, DESTABILIZE_CART_MASS, d)) for d in DESTABILIZE_AMPLIFIERS]
    out = []

    def add(ident, statement, result):
        out.append({"id": ident, "statement": statement, "holds": result[0], "evidence": result[1]})

    add("no_escape_below_d3", "III-A-3: no run escapes for d <= 2.5 (paper: 0 %)",
        _escape_check([r for r in d_rows if r[0] != "d=3"], lambda p: p == 0, "d <= 2.5"))
    add("d3_escapes", "III-A-3: at d = 3 most runs escape, >= 50 % (paper: 98 %, after 4.42 s on average)",
        _escape_check([r for r in d_rows if r[0] == "d=3"], lambda p: p >= 50, "d = 3"))
    stable_d = [(label, None if row is None or row["escaped_pct"] > 50 else row["median_ac1"])
                for label, row in d_rows if row is not None]
    add("ac1_rises_with_d", "III-A-3: median AC1 rises at every step of d over the rows where most runs "
        "stayed up (paper: 0.73, 0.74, 0.79, 0.83 for d = 0.5, 1, 2, 2.5)", _rises(stable_d))
    low, high = _row(table, DESTABILIZE, DESTABILIZE_CART_MASS, 0.5), _row(table, DESTABILIZE, DESTABILIZE_CART_MASS, 2.0)
    if low is None or high is None or not (math.isfinite(low["mae_theta_rad"]) and math.isfinite(high["mae_theta_rad"])):
        add("mae_flat", "III-A-3: MAE in theta hides the approach: it changes by < 50 % from d = 0.5 to 2 "
            "(paper: 2.90e-3 -> 2.81e-3)", (None, "d = 0.5 or d = 2 not run"))
    else:
        ratio = high["mae_theta_rad"] / low["mae_theta_rad"]
        add("mae_flat", "III-A-3: MAE in theta hides the approach: it changes by < 50 % from d = 0.5 to 2 "
            "(paper: 2.90e-3 -> 2.81e-3)", (bool(0.5 < ratio < 1.5),
                                              f"{low['mae_theta_rad']:.2e} -> {high['mae_theta_rad']:.2e} (x{ratio:.2f})"))
    add("light_cart_escapes", "III-A-4: at M = 0.1 kg >= 90 % of the runs escape, with and without the "
        "actuator (paper: 100 %, after 0.59 s and 0.77 s)",
        _escape_check([("no actuator", _row(table, MASS, 0.1, MASS_AMPLIFIER, actuator=False)),
                       ("actuator", _row(table, MASS, 0.1, MASS_AMPLIFIER))], lambda p: p >= 90, "M = 0.1"))
    add("heavy_cart_holds", "III-A-4: no run escapes for M >= 1 kg (paper: 0 %)",
        _escape_check([(f"M={m:g}", _row(table, MASS, m, MASS_AMPLIFIER)) for m in (1.0, 2.0, 3.0)],
                      lambda p: p == 0, "M >= 1"))
    mass_rows = [(f"M={m:g}", _row(table, MASS, m, MASS_AMPLIFIER)) for m in (3.0, 2.0, 1.0, 0.2)]
    add("ac1_rises_as_cart_lightens", "III-A-4: median AC1 rises at every step as M falls 3 -> 2 -> 1 -> 0.2 kg "
        "over the rows where most runs stayed up (paper: 0.70, 0.71, 0.75, 0.79)",
        _rises([(label, None if row is None or row["escaped_pct"] > 50 else row["median_ac1"])
                for label, row in mass_rows if row is not None]))
    add("noise_free_light_cart_holds", "III-A-4: without noise, M = 0.1 kg is stabilised from every initial "
        "state tried (paper's figure 3, right)",
        _escape_check([(r["condition"], r) for _, r in table[~table["noise"].astype(bool)].iterrows()],
                      lambda p: p == 0, "noise-free"))
    return out


def conclusions_markdown(results_by_variant: Mapping[str, list[dict[str, Any]]]) -> str:
    """One table: the paper's conclusions (rows) under each variant (columns)."""
    labels = list(results_by_variant)
    lines = ["## Which of the paper's Section III-A conclusions hold under which choice", "",
             "| conclusion | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    first = results_by_variant[labels[0]]
    for index, entry in enumerate(first):
        cells = []
        for label in labels:
            item = results_by_variant[label][index]
            verdict = {True: "**yes**", False: "no", None: "n/a"}[item["holds"]]
            cells.append(f"{verdict} ({item['evidence']})")
        lines.append(f"| {entry['statement']} | " + " | ".join(cells) + " |")
    lines += ["", "Variants: `paper` = shifted initial guess, no measurement delay, Q/P in the paper's state "
              "order, Pearson AC1; each other column changes the choices it names.  `estimator=acf` "
              "recomputes AC1 from the `paper` runs (no new simulations)."]
    return "\n".join(lines) + "\n"


def run_variants(variant_labels: Sequence[str], seeds: Sequence[int], *, out: Path,
                 duration_s: float = DEFAULT_DURATION_S, sweep_options: Mapping[str, Any] | None = None):
    """Table I under each variant (``out/<label>/``), then ``out/variants.md``/``.csv`` and ``out/tables.csv``.

    Estimator-only variants reuse the runs of the variant with the same simulation choices
    (its store), so they cost no simulation.  Returns (tables, conclusions by label).
    """
    import pandas as pd

    from mjcsd.io import write_csv_atomic, write_text_atomic

    out = Path(out)
    conditions = table_i_conditions()
    tables, verdicts = [], {}
    store_of: dict[str, Path] = {}
    for label in variant_labels:
        variant = VARIANTS[label]
        simulation_key = repr(sorted(variant.simulation().items()))
        store = store_of.setdefault(simulation_key, out / label / "runs")
        table, _ = run_study(conditions, seeds, out=out / label, duration_s=duration_s, variant=variant,
                             sweep_options=sweep_options, title=f"Table I, variant {label}",
                             store=store)
        tables.append(table.assign(variant=label))
        verdicts[label] = conclusions(table)
    combined = pd.concat(tables, ignore_index=True)
    write_csv_atomic(out / "tables.csv", combined)
    long = pd.DataFrame([{"variant": label, **entry} for label, entries in verdicts.items() for entry in entries])
    write_csv_atomic(out / "variants.csv", long)
    write_text_atomic(out / "variants.md", conclusions_markdown(verdicts))
    return combined, verdicts
