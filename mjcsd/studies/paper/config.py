"""The paper's reproduction: its parts, `PaperOptions` (typed options of the whole run) and the
codec that tags each study's run specs with their run function, so that one sweep runs them all.

MuJoCo-free, and free of pandas and matplotlib (the worker's dispatcher imports it).

Choices, stated once (each is also written to the report's settings section and settings.json):

- Seeds: every noisy condition of Table I, the variants and the LOE study runs `seeds` seeds
  (default 20; the paper's count is 100, ``--seeds 100``); the rotor-limit study its own
  `omega_max_seeds` (10, as `quad_loe_sweep.py --omega-max-study`), the vibration study
  `vibration_seeds` (3, its script's default: a 4 kHz flight costs ~15x a 250 Hz one) and the
  factorial `factorial_seeds` per combination (5; `cartpole_levels` / `quadrotor_levels` narrow
  its factors' levels, `mjcsd.studies.paper.factorial`).  Seeds are K .. K+n-1 (K = `first_seed`, 0); a part with fewer seeds
  uses the first ones, so its runs are runs of the bigger parts too.
- The cart-pole runs go on after an escape (``continue_after_escape``) to the end of the episode,
  so that one run gives both MAE readings: up to the escape, and over the whole episode as the
  paper's Table I evidently averaged it.  Outcome and escape time are those of the run that
  stops at the escape.
- Every other setting is the studies' default: the paper's reading where the paper states it
  (rotor speeds measured exactly in Section III-B), the README's reading where it is silent.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from typing import Any, Mapping, Sequence

from mjcsd.sweep import RunSpec

# The parts, in the paper's order; each names the studies it runs (`mjcsd.studies.paper.study`).
PARTS = ("table1", "variants", "loe", "omega_max", "vibration", "factorial")
PART_TITLES = {
    "table1": "Table I: the cart-pole under NMPC (Section III-A)",
    "variants": "Table I under each open choice, one at a time (cart-pole variants)",
    "loe": "Quadrotor under INDI with loss of effectiveness (Section III-B-4)",
    "omega_max": "Loss of control against the top rotor speed (the rotor-limit study)",
    "vibration": "Beyond the paper: blade-imbalance vibration (Section IV's explanation)",
    "factorial": "The conclusions matrix: every combination of the open choices",
}

# Which function runs a spec of each kind (module, name): imported by the worker on first use.
RUN_FUNCTIONS = {
    "cartpole": ("mjcsd.studies.cartpole.run", "run_spec"),
    "flight": ("mjcsd.studies.quadrotor.run", "run_flight_spec"),
    "vibration": ("mjcsd.studies.vibration.run", "run_vibration_spec"),
}
KIND_PARAM = "run_kind"

DEFAULT_SEEDS = 20
PAPER_SEEDS = 100
DEFAULT_FACTORIAL_SEEDS = 5
DEFAULT_OMEGA_MAX_SEEDS = 10
DEFAULT_VIBRATION_SEEDS = 3
DEFAULT_TIMESERIES_SEEDS = 5  # LOE flights per condition whose time series are kept (figure 5)
MAX_SEEDS = 100_000  # as the common --seeds flag (mjcsd.cli.common.MAX_SEEDS)


@dataclasses.dataclass(frozen=True)
class PaperOptions:
    """What the reproduction runs.  Durations in s; None: the study's own default (cart-pole 10 s,
    flights 20 s).  `parts`: a subset of `PARTS` (their order is always the paper's)."""

    seeds: int = DEFAULT_SEEDS
    first_seed: int = 0
    factorial_seeds: int = DEFAULT_FACTORIAL_SEEDS
    omega_max_seeds: int = DEFAULT_OMEGA_MAX_SEEDS
    vibration_seeds: int = DEFAULT_VIBRATION_SEEDS
    timeseries_seeds: int = DEFAULT_TIMESERIES_SEEDS
    cartpole_duration_s: float | None = None
    flight_duration_s: float | None = None
    parts: tuple[str, ...] = PARTS
    cartpole_levels: Mapping[str, Sequence[Any]] = dataclasses.field(default_factory=dict)
    quadrotor_levels: Mapping[str, Sequence[Any]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("seeds", "factorial_seeds", "omega_max_seeds", "vibration_seeds"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_SEEDS:
                raise ValueError(f"{name} must be an integer from 1 to {MAX_SEEDS}, got {value!r}")
        if isinstance(self.first_seed, bool) or not isinstance(self.first_seed, int) or self.first_seed < 0:
            raise ValueError(f"first_seed must be a non-negative integer, got {self.first_seed!r}")
        if isinstance(self.timeseries_seeds, bool) or not isinstance(self.timeseries_seeds, int) \
                or self.timeseries_seeds < 0:
            raise ValueError(f"timeseries_seeds must be a non-negative integer, got {self.timeseries_seeds!r}")
        for name in ("cartpole_duration_s", "flight_duration_s"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number of seconds or None, got {value!r}")
        parts = tuple(self.parts)
        unknown = [part for part in parts if part not in PARTS]
        if unknown or not parts:
            raise ValueError(f"unknown part(s) {', '.join(map(repr, unknown)) or 'none given'}; "
                             f"choose from {', '.join(PARTS)}")
        if len(set(parts)) != len(parts):
            raise ValueError(f"parts repeat: {', '.join(parts)}")
        object.__setattr__(self, "parts", tuple(part for part in PARTS if part in parts))
        if "factorial" in self.parts and self.first_seed != 0:
            raise ValueError(f"the factorial's studies use seeds 0 .. N-1, so a first seed of {self.first_seed} "
                             "needs the factorial left out")
        for name in ("cartpole_levels", "quadrotor_levels"):
            if not isinstance(getattr(self, name), Mapping):
                raise ValueError(f"{name} must map factor names to levels, got {type(getattr(self, name)).__name__}")

    def seed_list(self, count: int | None = None) -> list[int]:
        """Seeds first .. first+n-1 (n = `seeds` unless `count` is given)."""
        return list(range(self.first_seed, self.first_seed + (self.seeds if count is None else count)))


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def _number(value: Any) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


def run_name(kind: str, params: Mapping[str, Any]) -> str:
    """A readable name of a run from its parameters alone (the store's file names show it):
    cart-pole ``M=2,d=0.5`` (``,no-actuator``, ``,noise-free``), a flight
    ``hover,lambda=0.8``, a vibration flight ``hover,loe=0.146,imbalance=1,filter=off``."""
    if kind == "cartpole":
        name = f"M={_number(params.get('cart_mass'))},d={_number(params.get('destabilizing_amplifier'))}"
        name += "" if params.get("actuator", True) else ",no-actuator"
        return name + ("" if params.get("noise", True) else ",noise-free")
    if kind == "flight":
        flight = params.get("flight", {})
        return f"{flight.get('trajectory')},lambda={_number(flight.get('effectiveness'))}"
    flight = params.get("vibration_flight", {})
    return (f"{flight.get('trajectory')},loe={_number(flight.get('loss_of_effectiveness'))},"
            f"imbalance={_number(flight.get('imbalance_scale'))},filter={'on' if flight.get('gyro_filter') else 'off'}")


def wrap_spec(kind: str, spec: RunSpec) -> RunSpec:
    """A study's `spec` as a spec of the paper's sweep: its parameters with ``run_kind`` added,
    under the condition name ``<kind>/<run_name>/<digest>``, the digest (12 hex digits of
    SHA-256) covering the kind and the parameters (not the study's condition name, not the seed).

    A run's outcome depends on its parameters and seed only (no run function reads the condition
    name into its result), so two studies that ask for the same parameters, under whatever
    names (Table I's ``d=0.5``, the factorial's ``cartpole/guess=shifted,.../d=0.5``), get the
    same sweep spec and share one run; different parameters never share a condition name."""
    if kind not in RUN_FUNCTIONS:
        raise ValueError(f"unknown run kind {kind!r}; choose one of {', '.join(RUN_FUNCTIONS)}")
    if KIND_PARAM in spec.params:
        raise ValueError(f"spec {spec.condition!r} already has the parameter {KIND_PARAM!r}")
    digest = hashlib.sha256(_canonical({"kind": kind, "params": spec.params}).encode("ascii")).hexdigest()[:12]
    return RunSpec(f"{kind}/{run_name(kind, spec.params)}/{digest}", {KIND_PARAM: kind, **spec.params}, spec.seed)


def unwrap_spec(spec: RunSpec) -> tuple[str, RunSpec]:
    """The run kind and a spec its run function runs (the study's parameters and seed; the
    condition name is the sweep's, which no run function reads into its result)."""
    params = dict(spec.params)
    kind = params.pop(KIND_PARAM, None)
    if kind not in RUN_FUNCTIONS:
        raise ValueError(f"spec {spec.condition!r} is not a spec of the paper's sweep "
                         f"(its {KIND_PARAM!r} is not one of {', '.join(RUN_FUNCTIONS)})")
    return kind, RunSpec(spec.condition, params, spec.seed)
