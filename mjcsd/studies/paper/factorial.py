"""The full factorial over the choices the paper leaves open, as typed frozen objects.

Every combination of the open choices' levels is one column of the conclusions matrix
(`mjcsd.studies.paper.claims`).  A combination is a record of levels (`CartPoleCombination`,
`QuadrotorCombination`); bound to seeds and a run length it is a study in the study protocol's
shape (`CartPoleCombinationStudy`, `QuadrotorCombinationStudy`: ``specs``, ``run_function``,
``table``, ``report``, ``result``, `mjcsd.studies.protocol`), built on the existing studies:
`mjcsd.studies.cartpole.study.CartPoleStudy` over Table I's conditions (the same runs Table I and the
variants make under the same choices), and the LOE sweep's specs
(`mjcsd.studies.quadrotor.config.loe_specs`) with its table (`quadrotor.analysis.loe_table`).
A factorial (`CartPoleFactorial`, `QuadrotorFactorial`) walks the combinations of its levels and
gives their studies, with condition names unique across combinations; the reproduction
(`mjcsd.studies.paper.study`: `build_parts`, `plan_sweep`, `run_paper_spec`) runs them in its one
sweep, each distinct run once, and maps the runs back to each combination's `result`.

Cart-pole factors (Section III-A; `mjcsd.studies.cartpole.config.Variant`): the NMPC's initial guess
{shifted, robust}, a measurement delay of {0, 1} 100 Hz samples, the order of Q/P's diagonal
{paper, swapped}, the NMPC's transcription {single, multiple shooting} (`NMPCConfig`; as cheap as
single shooting, 0.12 s per 10 s episode, and it decides whether d = 2 escapes: 5 of 5 runs with
the shifted guess and single shooting, 0 of 5 with multiple shooting), and the AC1 estimator
{pearson, acf}.  The estimator changes no run: the two
combinations that differ only in it have the same specs (the factorial runs them once) and the
same escape columns.

Quadrotor factors (Section III-B-4; `FlightConfig`): the top rotor speed, the lemniscate's
"5 m/s" read as its {peak, mean} path speed, the control allocation {yaw-last, least-squares}
(`mjcsd.control.indi.ALLOCATIONS`), the rotor speeds measured {exact, through the ESC telemetry
model} (`FlightConfig.esc_telemetry`), and the signal whose AC1 the hover claim reads {damaged
rotor, maximum over the rotors, median over the rotors} (the paper's figure 6 does not say;
it changes no run, like the cart-pole estimator).  The speed reading shapes only the
lemniscate, so the hover and spiral flights of two combinations that differ only in it are
the same runs.

Top rotor speeds: loss of control needs saturation, and with one rotor at lambda the most thrust
the craft can make with no net torque is T/W (1 + 3 lambda) / 4 of its weight
(`RotorLimits.thrust_capacity`), T/W = (omega_max / omega_hover)^2, omega_hover = 1104 rad/s.
Against each task's peak thrust demand (`mjcsd.trajectories.peak_thrust_to_weight`: hover 1.00,
lemniscate 1.14 with the peak reading and 1.52 with the mean one, spiral 1.14) the capacity runs
out below these top speeds [rad/s]: lemniscate (peak) at 80 % LOE 1861, hover at 90 % LOE 1936,
lemniscate (peak) and spiral at 90 % LOE 2064 and 2066, lemniscate (mean) at 80 % LOE 2154.
`OMEGA_MAX_LEVELS` puts one level in each interval between those bounds, 1850, 1900, 2000,
2100, and the testbed's default 2200 (T/W 3.97, the middle of 3-inch motors' published static
thrust; `RotorLimits`), above them all; each level so has its own set of tasks that must
saturate.  (The bounds are a steady-state argument: the README's rotor-limit study found hover
holding at 90 % LOE for 20 s from 1850 rad/s, below its bound, because the yaw deficit takes time
to spin the craft up.)  The set is argued from the capacity, not chosen to make any claim hold.

Seeds: `DEFAULT_CARTPOLE_SEEDS` = `DEFAULT_QUADROTOR_SEEDS` = 5 (the paper ran 100 per condition).
At 5 the factorial is 1008 cart-pole episodes and 2000 flights (shared runs once: `plan_sweep`).  Measured on the 2-core development machine (process time of a random sample
of 80 runs each, run one after another): 0.12 CPU s per 10 s episode and 0.05 CPU s per 20 s
flight, so about 225 CPU s, under two minutes on two free cores; the whole sweep under load
from other jobs (load average ~10) took 13 min of wall time there.  Each further seed adds a
fifth.

Condition names: ``cartpole/<levels that change a run>/<Table I condition>`` and
``quadrotor/<levels that change the flight>/<trajectory> lambda=<lambda>``.

No pandas or matplotlib at import; pandas only inside the table functions.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any, Callable, Iterable, Mapping, Sequence

from mjcsd import indicators
from mjcsd.control.indi import ALLOCATIONS
from mjcsd.control.nmpc import INITIAL_GUESSES, TRANSCRIPTIONS, WEIGHT_ORDERS
from mjcsd.studies.cartpole.config import DEFAULT_DURATION_S as CARTPOLE_DURATION_S
from mjcsd.studies.cartpole.config import Condition, Variant, table_i_conditions
from mjcsd.studies.quadrotor.config import DEFAULT_DURATION_S as QUADROTOR_DURATION_S
from mjcsd.studies.quadrotor.config import AC1_SIGNALS, EFFECTIVENESS_GRID, FlightConfig, loe_specs
from mjcsd.sweep import RunSpec

__all__ = [
    "AC1_SIGNALS", "CARTPOLE_FACTORS", "DEFAULT_CARTPOLE_SEEDS", "DEFAULT_QUADROTOR_SEEDS",
    "OMEGA_MAX_LEVELS", "QUADROTOR_FACTORS", "QUADROTOR_TRAJECTORIES", "ROTOR_SPEED_MEASUREMENTS",
    "CartPoleCombination", "CartPoleCombinationStudy", "CartPoleFactorial", "CombinationResult",
    "QuadrotorCombination", "QuadrotorCombinationStudy", "QuadrotorFactorial",
]

DEFAULT_CARTPOLE_SEEDS = 5
DEFAULT_QUADROTOR_SEEDS = 5

OMEGA_MAX_LEVELS = (1850.0, 1900.0, 2000.0, 2100.0, 2200.0)  # [rad/s], module docstring
ROTOR_SPEED_MEASUREMENTS = ("exact", "esc")  # FlightConfig.esc_telemetry False / True
QUADROTOR_TRAJECTORIES = ("hover", "lemniscate", "spiral")  # Section III-B-4

# Factor -> its levels, in the order the factorial walks them (the first varies slowest).
CARTPOLE_FACTORS: dict[str, tuple[Any, ...]] = {
    "initial_guess": tuple(INITIAL_GUESSES),
    "measurement_delay": (0, 1),
    "weight_order": tuple(WEIGHT_ORDERS),
    "transcription": tuple(TRANSCRIPTIONS),
    "estimator": tuple(indicators.ESTIMATORS),
}
QUADROTOR_FACTORS: dict[str, tuple[Any, ...]] = {
    "omega_max": OMEGA_MAX_LEVELS,
    "speed_reading": ("peak", "mean"),
    "allocation": tuple(ALLOCATIONS),
    "rotor_speeds": ROTOR_SPEED_MEASUREMENTS,
    "ac1_signal": AC1_SIGNALS,
}
# The factors that change no run (statistics only).
_CARTPOLE_STATISTICS = ("estimator",)
_QUADROTOR_STATISTICS = ("ac1_signal",)

# Short names in the labels.
_SHORT = {"initial_guess": "guess", "measurement_delay": "delay", "weight_order": "weights",
          "transcription": "shooting", "estimator": "ac1", "omega_max": "omega_max",
          "speed_reading": "speed", "allocation": "alloc", "rotor_speeds": "rotor_speeds",
          "ac1_signal": "ac1"}


def _level_text(factor: str, value: Any) -> str:
    if factor == "transcription":
        return str(value).replace("_shooting", "")
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _check_level(factor: str, value: Any, levels: Sequence[Any]) -> None:
    """`value` must be one of `levels`: a number equal to one (never a bool), or one of the strings."""
    numeric = all(isinstance(level, (int, float)) for level in levels)
    if numeric:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and value in levels
    else:
        ok = isinstance(value, str) and value in levels
    if not ok:
        raise ValueError(f"unknown {factor} level {value!r}; choose one of {tuple(levels)}")


def _check_seeds(seeds: Any) -> int:
    if isinstance(seeds, bool) or not isinstance(seeds, int):
        raise ValueError(f"seeds must be a whole number of seeds per condition, got {seeds!r}")
    if seeds < 1:
        raise ValueError(f"seeds must be at least 1, got {seeds}")
    return seeds


def _check_duration(duration_s: Any) -> float:
    if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float)) \
            or not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be a positive number of seconds, got {duration_s!r}")
    return float(duration_s)


def _check_levels(levels: Mapping[str, Sequence[Any]],
                  factors: Mapping[str, Sequence[Any]]) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    """`levels` (a subset of each factor's levels; factors left out keep all of theirs), checked, as
    ``((factor, levels), ...)`` in the factors' order (hashable, so the factorial is)."""
    if not isinstance(levels, Mapping):
        raise ValueError(f"levels must map factor names to their levels, got {type(levels).__name__}")
    unknown = sorted(set(levels) - set(factors))
    if unknown:
        raise ValueError(f"unknown factor {', '.join(map(repr, unknown))}; the factors are {tuple(factors)}")
    chosen = {}
    for factor, allowed in factors.items():
        values = tuple(levels.get(factor, allowed))
        if not values:
            raise ValueError(f"factor {factor!r} needs at least one level")
        for value in values:
            _check_level(factor, value, allowed)
        if len(set(values)) != len(values):
            raise ValueError(f"factor {factor!r} repeats a level: {values}")
        chosen[factor] = values
    return tuple(chosen.items())


def _label(combination: Any, factors: Iterable[str]) -> str:
    return ",".join(f"{_SHORT[f]}={_level_text(f, getattr(combination, f))}" for f in factors)


@dataclasses.dataclass(frozen=True)
class CombinationResult:
    """One combination's runs and table: what the claims are checked on.

    `table` is the combination's study table (`CartPoleStudy.table` / `loe_table`), `runs` its
    runs (the sweep's rows; cart-pole condition names restored to Table I's), `combination` the
    levels.
    """

    combination: Any
    table: Any
    runs: Any

    @property
    def system(self) -> str:
        return self.combination.system

    @property
    def label(self) -> str:
        return self.combination.label


# ---------------------------------------------------------------------------------------------
# Cart-pole


@dataclasses.dataclass(frozen=True)
class CartPoleCombination:
    """One level of each cart-pole factor (`CARTPOLE_FACTORS`); the defaults are the README's reading."""

    initial_guess: str = "shifted"
    measurement_delay: int = 0
    weight_order: str = "paper"
    transcription: str = "single_shooting"
    estimator: str = "pearson"

    system = "cartpole"

    def __post_init__(self) -> None:
        for factor, levels in CARTPOLE_FACTORS.items():
            _check_level(factor, getattr(self, factor), levels)
        object.__setattr__(self, "measurement_delay", int(self.measurement_delay))

    @property
    def label(self) -> str:
        """Every level, e.g. ``guess=robust,delay=1,weights=paper,shooting=single,ac1=pearson``."""
        return _label(self, CARTPOLE_FACTORS)

    @property
    def run_label(self) -> str:
        """The levels that change a run (every factor but the estimator)."""
        return _label(self, [f for f in CARTPOLE_FACTORS if f not in _CARTPOLE_STATISTICS])

    @property
    def prefix(self) -> str:
        """``cartpole/<run_label>/``: what the factorial's condition names start with."""
        return f"cartpole/{self.run_label}/"

    def variant(self) -> Variant:
        return Variant(initial_guess=self.initial_guess, measurement_delay=int(self.measurement_delay),
                       weight_order=self.weight_order, estimator=self.estimator,
                       transcription=self.transcription)


def _check_seed_list(seeds: Any) -> tuple[int, ...]:
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
        raise ValueError(f"seeds must be a sequence of seeds, got {seeds!r}")
    seeds = tuple(seeds)
    if not seeds:
        raise ValueError("seeds must name at least one seed")
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seeds must be whole numbers >= 0, got {seed!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds repeat a seed: {seeds}")
    return seeds


@dataclasses.dataclass(frozen=True)
class CartPoleCombinationStudy:
    """Table I (`table_i_conditions`) under one combination: the `CartPoleStudy` of Table I's
    conditions under the combination's variant, `seeds` (each noisy condition; a noise-free one
    runs once), `duration_s` s episodes, escaped runs simulated to the end of the episode and the
    first seeds traced, i.e. the very runs Table I and the variants make under the same choices
    (the sweep runs them once), under the factorial's condition names (`CartPoleCombination.prefix`).
    A study (`mjcsd.studies.protocol`)."""

    combination: CartPoleCombination
    seeds: Sequence[int] = tuple(range(DEFAULT_CARTPOLE_SEEDS))
    duration_s: float = CARTPOLE_DURATION_S

    def __post_init__(self) -> None:
        if not isinstance(self.combination, CartPoleCombination):
            raise ValueError(f"combination must be a CartPoleCombination, got {type(self.combination).__name__}")
        object.__setattr__(self, "seeds", _check_seed_list(self.seeds))
        object.__setattr__(self, "duration_s", _check_duration(self.duration_s))

    @property
    def conditions(self) -> list[Condition]:
        return table_i_conditions()

    def cartpole_study(self):
        """The `CartPoleStudy` this combination is (its specs, table and report)."""
        from mjcsd.studies.cartpole.study import CartPoleStudy

        return CartPoleStudy(self.conditions, list(self.seeds), duration_s=self.duration_s,
                             variant=self.combination.variant(), title=f"Table I, {self.combination.label}",
                             continue_after_escape=True)

    def prefix(self) -> str:
        return self.combination.prefix

    def specs(self) -> list[RunSpec]:
        """The `CartPoleStudy`'s specs, each condition name prefixed by `prefix`."""
        return [RunSpec(self.prefix() + spec.condition, spec.params, spec.seed)
                for spec in self.cartpole_study().specs()]

    def run_function(self) -> Callable[[RunSpec], Any]:
        return self.cartpole_study().run_function()

    def runs_of(self, runs):
        """This combination's rows of a sweep's runs, condition names back to Table I's.

        Raises ValueError when some of its specs are missing, `mjcsd.sweep.RunsRaised` when some raised.
        """
        return _runs_of(runs, self.specs(), strip=len(self.prefix()), what=self.combination.label)

    def table(self, runs):
        return self.cartpole_study().table(self.runs_of(runs))

    def report(self, table, runs) -> str:
        return self.cartpole_study().report(table, self.runs_of(runs))

    def result(self, runs) -> CombinationResult:
        own = self.runs_of(runs)
        return CombinationResult(self.combination, self.cartpole_study().table(own), own)


# ---------------------------------------------------------------------------------------------
# Quadrotor


@dataclasses.dataclass(frozen=True)
class QuadrotorCombination:
    """One level of each quadrotor factor (`QUADROTOR_FACTORS`); the defaults are the testbed's."""

    omega_max: float = 2200.0
    speed_reading: str = "peak"
    allocation: str = "yaw-last"
    rotor_speeds: str = "exact"
    ac1_signal: str = "damaged"

    system = "quadrotor"

    def __post_init__(self) -> None:
        for factor, levels in QUADROTOR_FACTORS.items():
            _check_level(factor, getattr(self, factor), levels)
        object.__setattr__(self, "omega_max", float(self.omega_max))

    @property
    def label(self) -> str:
        """Every level, e.g. ``omega_max=1900,speed=peak,alloc=yaw-last,rotor_speeds=exact,ac1=damaged``."""
        return _label(self, QUADROTOR_FACTORS)

    def run_label(self, trajectory: str) -> str:
        """The levels that change a flight of `trajectory` (the speed reading only the lemniscate's)."""
        factors = [f for f in QUADROTOR_FACTORS if f not in _QUADROTOR_STATISTICS
                   and (f != "speed_reading" or trajectory == "lemniscate")]
        return _label(self, factors)

    def flight(self, trajectory: str, duration_s: float = QUADROTOR_DURATION_S) -> FlightConfig:
        """The `FlightConfig` base of `trajectory`'s flights (lambda set by `loe_specs`)."""
        if trajectory not in QUADROTOR_TRAJECTORIES:
            raise ValueError(f"unknown trajectory {trajectory!r}; choose one of {QUADROTOR_TRAJECTORIES}")
        return FlightConfig(trajectory=trajectory, duration_s=_check_duration(duration_s), omega_max=self.omega_max,
                            allocation=self.allocation, esc_telemetry=self.rotor_speeds == "esc",
                            speed_reading=self.speed_reading if trajectory == "lemniscate" else "peak")


@dataclasses.dataclass(frozen=True)
class QuadrotorCombinationStudy:
    """The LOE sweep (hover, lemniscate, spiral x lambda `EFFECTIVENESS_GRID`) under one combination,
    `seeds` seeds (0 .. seeds - 1) per condition, `duration_s` s flights; a study (`mjcsd.studies.protocol`)."""

    combination: QuadrotorCombination
    seeds: int = DEFAULT_QUADROTOR_SEEDS
    duration_s: float = QUADROTOR_DURATION_S

    def __post_init__(self) -> None:
        if not isinstance(self.combination, QuadrotorCombination):
            raise ValueError(f"combination must be a QuadrotorCombination, got {type(self.combination).__name__}")
        _check_seeds(self.seeds)
        object.__setattr__(self, "duration_s", _check_duration(self.duration_s))

    def specs(self) -> list[RunSpec]:
        """`loe_specs` per trajectory (its own `FlightConfig` base), renamed
        ``quadrotor/<run_label>/<trajectory> lambda=<lambda>``."""
        specs = []
        for trajectory in QUADROTOR_TRAJECTORIES:
            base = self.combination.flight(trajectory, self.duration_s)
            prefix = f"quadrotor/{self.combination.run_label(trajectory)}/"
            for spec in loe_specs([trajectory], EFFECTIVENESS_GRID, list(range(self.seeds)), base=base):
                name = f"{prefix}{trajectory} lambda={spec.params['flight']['effectiveness']:g}"
                specs.append(RunSpec(name, spec.params, spec.seed))
        return specs

    def run_function(self) -> Callable[[RunSpec], Any]:
        from mjcsd.studies.quadrotor.run import run_flight_spec

        return run_flight_spec

    def runs_of(self, runs):
        """This combination's rows of a sweep's runs (ValueError if some are missing, RunsRaised if some raised)."""
        return _runs_of(runs, self.specs(), strip=0, what=self.combination.label)

    def table(self, runs):
        from mjcsd.studies.quadrotor.analysis import loe_table

        return loe_table(self.runs_of(runs))

    def report(self, table, runs) -> str:
        from mjcsd.studies.quadrotor.analysis import paper_comparison

        return paper_comparison(table, self.runs_of(runs))

    def result(self, runs) -> CombinationResult:
        from mjcsd.studies.quadrotor.analysis import loe_table

        own = self.runs_of(runs)
        return CombinationResult(self.combination, loe_table(own), own)


def _runs_of(runs, specs: Sequence[RunSpec], *, strip: int, what: str):
    """The rows of `runs` whose key is one of `specs`', in `specs` order, condition names cut by `strip` chars."""
    from mjcsd.sweep import raise_for_errors

    if "key" not in getattr(runs, "columns", ()):
        raise ValueError("runs must be a sweep's frame of runs (a DataFrame with a 'key' column)")
    order = {spec.key: index for index, spec in enumerate(specs)}
    own = runs[runs["key"].isin(order)].drop_duplicates("key")
    if len(own) < len(order):
        raise ValueError(f"{len(order) - len(own)} of the {len(order)} runs of {what} are missing from the runs given")
    raise_for_errors(own)
    own = own.sort_values("key", key=lambda keys: keys.map(order)).reset_index(drop=True)
    if strip:
        own = own.assign(condition=own["condition"].str.slice(strip))
    return own


# ---------------------------------------------------------------------------------------------
# The factorials


@dataclasses.dataclass(frozen=True)
class CartPoleFactorial:
    """Every combination of the cart-pole `levels` (default `CARTPOLE_FACTORS`; a mapping may narrow
    any factor, e.g. ``{"transcription": ("single_shooting",)}``; kept as ``((factor, levels), ...)``
    over every factor), `seeds` per condition (0 .. seeds - 1)."""

    seeds: int = DEFAULT_CARTPOLE_SEEDS
    duration_s: float = CARTPOLE_DURATION_S
    levels: Mapping[str, Sequence[Any]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_seeds(self.seeds)
        object.__setattr__(self, "duration_s", _check_duration(self.duration_s))
        object.__setattr__(self, "levels", _check_levels(self.levels, CARTPOLE_FACTORS))

    def combinations(self) -> list[CartPoleCombination]:
        factors = [factor for factor, _ in self.levels]
        return [CartPoleCombination(**dict(zip(factors, values)))
                for values in itertools.product(*(levels for _, levels in self.levels))]

    def studies(self) -> list[CartPoleCombinationStudy]:
        return [CartPoleCombinationStudy(c, tuple(range(self.seeds)), self.duration_s) for c in self.combinations()]


@dataclasses.dataclass(frozen=True)
class QuadrotorFactorial:
    """Every combination of the quadrotor `levels` (default `QUADROTOR_FACTORS`; a mapping may narrow
    any factor; kept as ``((factor, levels), ...)`` over every factor), `seeds` per condition."""

    seeds: int = DEFAULT_QUADROTOR_SEEDS
    duration_s: float = QUADROTOR_DURATION_S
    levels: Mapping[str, Sequence[Any]] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_seeds(self.seeds)
        object.__setattr__(self, "duration_s", _check_duration(self.duration_s))
        object.__setattr__(self, "levels", _check_levels(self.levels, QUADROTOR_FACTORS))

    def combinations(self) -> list[QuadrotorCombination]:
        factors = [factor for factor, _ in self.levels]
        return [QuadrotorCombination(**dict(zip(factors, values)))
                for values in itertools.product(*(levels for _, levels in self.levels))]

    def studies(self) -> list[QuadrotorCombinationStudy]:
        return [QuadrotorCombinationStudy(c, self.seeds, self.duration_s) for c in self.combinations()]
