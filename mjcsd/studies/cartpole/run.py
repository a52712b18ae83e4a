"""One cart-pole run: the closed-loop episode under the NMPC, its per-run numbers, and
`run_spec`, what a sweep worker runs (module level, so process pools can pickle it).

No pandas, no matplotlib (`tests/test_worker_imports.py`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjcsd import indicators
from mjcsd.episode import DIVERGED, EpisodeRecord, _indicator, run_episode
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleSensing
from mjcsd.studies.cartpole.config import (
    _CONDITION_FIELDS,
    _VARIANT_FIELDS,
    CARTPOLE_CONTROL_DT_S,
    CHATTER_WINDOW_S,
    DEFAULT_DURATION_S,
    Condition,
    Variant,
    _check_flag,
)
from mjcsd.sweep import from_spec_params
from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, ESCAPED, CartPolePlant, CartPoleTask


class _SolveLog:
    """Wraps the NMPC to keep every solve's time, iterations and convergence for the record."""

    def __init__(self, controller) -> None:
        self.controller = controller
        self.solve_times_s: list[float] = []
        self.iterations: list[int] = []
        self.failed: list[bool] = []  # per solve: did not converge
        self.not_converged = 0

    def reset(self) -> None:
        self.controller.reset()
        self.solve_times_s.clear()
        self.iterations.clear()
        self.failed.clear()
        self.not_converged = 0

    def act(self, observation, reference, t):
        command = self.controller.act(observation, reference, t)
        solve = self.controller.last_solve
        self.solve_times_s.append(solve.solve_time_s)
        self.iterations.append(solve.iterations)
        self.not_converged += not solve.converged
        self.failed.append(not solve.converged)
        return command


def run_cartpole_episode(condition: Condition, seed: int, *, duration_s: float = DEFAULT_DURATION_S,
                         variant: Variant = Variant(),
                         continue_after_escape: bool = False, compiled: bool = True) -> tuple[EpisodeRecord, _SolveLog]:
    """One closed-loop episode of `condition` under the NMPC; returns the record and its solve log.

    By default the episode ends when the pole escapes (|theta| >= 90 deg, Table I's footnote).
    `continue_after_escape` True simulates on to the end of `duration_s`, as the paper's MAE of
    the escaped rows evidently did (`run_episode(stop_on_failure=False)`): the outcome and the
    escape time are those of the first escape and everything before it is the same run.  What
    the pole does then: the hinge is unlimited and the scene has contacts disabled (every geom
    is visual, `assets/cartpole/cartpole.xml`), so the pole swings freely through the rail and
    the floor, and may go round (theta is the hinge angle, not wrapped: one turn adds 2 pi).
    The NMPC keeps acting on the measured state; a solve that does not converge is counted
    (``solves_not_converged``), and a numerical divergence ends the run without changing its
    outcome (``diverged_after_escape_s``).

    `compiled` True (the default) runs the episode through the compiled loop
    (`mjcsd.cartpole_loop.run_compiled_episode`, the record of `run_episode` to the bit, its
    solve log's times those of the C calls), False (or numba missing) through `run_episode`.
    """
    from mjcsd.cartpole_loop import run_compiled_episode
    from mjcsd.control.nmpc import CartPoleNMPC, NMPCConfig
    from mjcsd.flight import compiled_loop_unavailable

    _check_flag("continue_after_escape", continue_after_escape)
    _check_flag("compiled", compiled)

    parameters = condition.parameters()
    plant = CartPolePlant(parameters, CartPoleSensing() if condition.noise else None,
                          measurement_delay=variant.measurement_delay, initial_state=condition.initial_state)
    controller = _SolveLog(CartPoleNMPC(parameters, NMPCConfig(initial_guess=variant.initial_guess,
                                                               weight_order=variant.weight_order,
                                                               transcription=variant.transcription)))
    metadata = {"condition": condition.name, **variant.simulation()}
    if compiled and compiled_loop_unavailable() == "":
        # The same record, to the bit (tests/test_cartpole_loop.py), without Python in the loop;
        # the solve times are then the C calls' own.
        return run_compiled_episode(plant, controller.controller, CartPoleTask(), duration_s=duration_s, seed=seed,
                                    hold_steps=CONTROL_HOLD_STEPS, metadata=metadata,
                                    stop_on_failure=not continue_after_escape)
    record = run_episode(plant, controller, CartPoleTask(), duration_s=duration_s, seed=seed,
                         indicator=CARTPOLE_INDICATOR, hold_steps=CONTROL_HOLD_STEPS, metadata=metadata,
                         stop_on_failure=not continue_after_escape)
    return record, controller


def rows_to_escape(record: EpisodeRecord) -> int:
    """How many of the record's rows come before the end of the run as the default stop ends it:
    up to and including the escape's row (|theta| >= 90 deg first), else all of them."""
    if record.outcome != ESCAPED:
        return len(record.time)
    return int(round(record.failure_time_s / CARTPOLE_CONTROL_DT_S))  # time[k] = (k + 1) dt


def run_metrics(record: EpisodeRecord, solves: _SolveLog | None = None, *, trace: bool = False) -> dict[str, Any]:
    """The per-run numbers Table I is made of (JSON-ready), optionally with the time series.

    Everything but the whole-episode numbers is taken over the run up to the escape (or its
    end), so that a run continued after its escape (`run_cartpole_episode`) gives the same
    numbers as the same run stopped there: ``mae_theta_rad`` (mean |theta| to the escape),
    the median AC1s, ``command_ac1_end`` and the kept time series.  The whole episode's:
    ``mae_theta_episode_rad``, the mean |theta| over every sample of the full `duration_s`
    (None where the run did not reach it: stopped at its escape, or diverged), and
    ``mae_theta_episode_wrapped_rad``, the same with theta wrapped to [-pi, pi) (the angle
    from upright; a pole that goes round counts at most pi), ``max_abs_theta_rad`` over every
    sample.  ``simulated_s``, the solve counts and times are over everything simulated.
    """
    n = rows_to_escape(record)
    theta_all = record.log["z_true"][:, 2] if record.log else np.empty(0)
    theta = theta_all[:n]
    u_act = record.log["u_act"][:n] if record.log else np.empty(0)
    whole = (record.outcome != DIVERGED and "diverged_after_failure_s" not in record.metadata
             and len(record.time) == int(round(record.duration_s / CARTPOLE_CONTROL_DT_S)))
    wrapped = np.abs((theta_all + math.pi) % (2.0 * math.pi) - math.pi)
    out: dict[str, Any] = {
        "outcome": record.outcome,
        "escape_time_s": record.failure_time_s if record.outcome == ESCAPED else None,
        "failure_reason": record.failure_reason,
        "simulated_s": float(record.time[-1]) if len(record.time) else 0.0,
        "mae_theta_rad": float(np.mean(np.abs(theta))) if len(theta) else None,
        "mae_theta_episode_rad": float(np.mean(np.abs(theta_all))) if whole and len(theta_all) else None,
        "mae_theta_episode_wrapped_rad": float(np.mean(wrapped)) if whole and len(theta_all) else None,
        "max_abs_theta_rad": float(np.max(np.abs(theta_all))) if len(theta_all) else None,
        "diverged_after_escape_s": record.metadata.get("diverged_after_failure_s"),
        "command_ac1_end": _command_ac1_end(record, n),
        "wall_time_s": record.wall_time_s,
    }
    # Recomputed on the run to its escape where it went on (the same numbers as the stopped run's, bit for bit).
    ac1 = {"pearson": record.ac1[:, 0] if n == len(record.time) else _indicator(record.monitored[:n], CARTPOLE_INDICATOR)[:, 0]}
    ac1["acf"] = _ac1(u_act, "acf")
    for estimator, values in ac1.items():
        finite = values[np.isfinite(values)]  # as indicators.median_ac1, but None for a run too short
        out[f"median_ac1_{estimator}"] = float(np.median(finite)) if len(finite) else None
    if solves is not None:
        out["n_solves"] = len(solves.solve_times_s)
        out["solves_not_converged"] = int(solves.not_converged)
        # Solves of the steps before the escape's row (the NMPC acts at steps 0, 2, 4, ...).
        before = (n + CONTROL_HOLD_STEPS - 1) // CONTROL_HOLD_STEPS
        out["solves_not_converged_after_escape"] = int(solves.not_converged) - int(sum(solves.failed[:before]))
        out["mean_iterations"] = float(np.mean(solves.iterations)) if solves.iterations else None
        out["solve_times_us"] = [int(round(1e6 * s)) for s in solves.solve_times_s]
    if trace:
        z = record.log["z_true"][:n] if record.log else np.empty((0, 4))
        out["trace"] = {
            "time": _json_list(record.time[:n]),
            "x": _json_list(z[:, 0]),
            "theta": _json_list(z[:, 2]),
            "u_cmd": _json_list(record.log.get("u_cmd", np.empty(0))[:n]),
            "u_act": _json_list(u_act),
            "ac1_pearson": _json_list(ac1["pearson"]),
            "ac1_acf": _json_list(ac1["acf"]),
        }
    return out


def _command_ac1_end(record: EpisodeRecord, rows: int | None = None) -> float | None:
    """Lag-1 autocorrelation of the 50 Hz command over the last `CHATTER_WINDOW_S` of the
    record's first `rows` rows (the run up to its escape or end; None: all)."""
    if not record.log:
        return None
    commands = record.log["u_cmd"][:rows][::CONTROL_HOLD_STEPS]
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
    the time series), flat, so that they become columns of the sweep's table; and
    ``continue_after_escape`` where True (`study_specs`).
    """
    params = dict(spec.params)
    condition = from_spec_params(Condition, {"name": spec.condition, **{f: params[f] for f in _CONDITION_FIELDS}})
    variant = from_spec_params(Variant, {f: params[f] for f in _VARIANT_FIELDS if f in params})
    record, solves = run_cartpole_episode(condition, int(spec.seed), duration_s=float(params["duration_s"]),
                                          variant=variant,
                                          continue_after_escape=params.get("continue_after_escape", False))
    return run_metrics(record, solves, trace=bool(params.get("trace", False)))
