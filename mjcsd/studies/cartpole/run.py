"""One cart-pole run: the closed-loop episode under the NMPC, its per-run numbers, and
`run_spec`, what a sweep worker runs (module level, so process pools can pickle it).

No pandas, no matplotlib (`tests/test_worker_imports.py`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjcsd import indicators
from mjcsd.episode import EpisodeRecord, run_episode
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleSensing
from mjcsd.studies.cartpole.config import (
    _CONDITION_FIELDS,
    _VARIANT_FIELDS,
    CARTPOLE_CONTROL_DT_S,
    CHATTER_WINDOW_S,
    DEFAULT_DURATION_S,
    Condition,
    Variant,
)
from mjcsd.sweep import from_spec_params
from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, ESCAPED, CartPolePlant, CartPoleTask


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
                                                               weight_order=variant.weight_order,
                                                               transcription=variant.transcription)))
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
    condition = from_spec_params(Condition, {"name": spec.condition, **{f: params[f] for f in _CONDITION_FIELDS}})
    variant = from_spec_params(Variant, {f: params[f] for f in _VARIANT_FIELDS if f in params})
    record, solves = run_cartpole_episode(condition, int(spec.seed), duration_s=float(params["duration_s"]),
                                          variant=variant)
    return run_metrics(record, solves, trace=bool(params.get("trace", False)))
