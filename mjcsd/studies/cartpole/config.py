"""The cart-pole studies' conditions: the paper's constants and Table I, `Condition` (one row's
plant, initial state and noise), `Variant` (the choices the paper leaves open), the flags'
ranges, and the codec between them and the sweep's `RunSpec` (`study_specs`, read back by
`mjcsd.studies.cartpole.run.run_spec`).

MuJoCo-free, and free of pandas and matplotlib.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterable, Sequence

from mjcsd import indicators
from mjcsd.parameters.cartpole import (
    CONTROL_HOLD_STEPS,
    SIMULATION_RATE_HZ,
    CartPoleParameters,
)
from mjcsd.sweep import RunSpec, spec_params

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
                 "mean_escape_time_s", "mae_theta_rad", "mae_theta_episode_rad", "median_ac1")
EXTRA_COLUMNS = ("experiment", "noise", "diverged_pct", "chattering_pct", "ac1_estimator",
                 "continue_after_escape", "mae_theta_episode_wrapped_rad", "diverged_after_escape_pct")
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
    transcription: `NMPCConfig.transcription`, "single_shooting" | "multiple_shooting" (the paper
        does not say); added after the others, so it enters a run's parameters only when it is
        not the default (stores made before it still resume).
    """

    initial_guess: str = "shifted"
    measurement_delay: int = 0
    weight_order: str = "paper"
    estimator: str = "pearson"
    transcription: str = "single_shooting"

    def __post_init__(self) -> None:
        from mjcsd.control.nmpc import INITIAL_GUESSES, TRANSCRIPTIONS, WEIGHT_ORDERS

        if self.initial_guess not in INITIAL_GUESSES:
            raise ValueError(f"initial_guess must be one of {INITIAL_GUESSES}, got {self.initial_guess!r}")
        if self.weight_order not in WEIGHT_ORDERS:
            raise ValueError(f"weight_order must be one of {WEIGHT_ORDERS}, got {self.weight_order!r}")
        if self.transcription not in TRANSCRIPTIONS:
            raise ValueError(f"transcription must be one of {TRANSCRIPTIONS}, got {self.transcription!r}")
        if self.estimator not in indicators.ESTIMATORS:
            raise ValueError(f"estimator must be one of {indicators.ESTIMATORS}, got {self.estimator!r}")
        if isinstance(self.measurement_delay, bool) or int(self.measurement_delay) != self.measurement_delay \
                or self.measurement_delay < 0:
            raise ValueError(f"measurement_delay must be a non-negative integer, got {self.measurement_delay!r}")

    def simulation(self) -> dict[str, Any]:
        """The choices that change the simulation (the estimator only changes the statistics)."""
        choices = {"initial_guess": self.initial_guess, "measurement_delay": int(self.measurement_delay),
                   "weight_order": self.weight_order}
        if self.transcription != "single_shooting":  # absent at its default: old stores resume
            choices["transcription"] = self.transcription
        return choices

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


# The `Condition` fields a spec's params hold (its name is the spec's condition) and the
# `Variant` fields that change the simulation (the estimator only changes the statistics).
_CONDITION_FIELDS = ("experiment", "cart_mass", "destabilizing_amplifier", "actuator", "initial_state", "noise")
_VARIANT_FIELDS = ("initial_guess", "measurement_delay", "weight_order", "transcription")


def study_specs(conditions: Sequence[Condition], seeds: Sequence[int], *, duration_s: float,
                variant: Variant, traced_seeds: int = TRACED_SEEDS, continue_after_escape: bool = False) -> list:
    """The sweep's run specs: every noisy condition x seed; a noise-free condition runs once.

    `continue_after_escape` True keeps simulating an escaped pole to the end of the episode
    (`mjcsd.studies.cartpole.run.run_cartpole_episode`); the parameter is written only when
    True, so the specs (and the stores) of the default stop are those of before it existed.
    """
    _check_flag("continue_after_escape", continue_after_escape)
    specs = []
    for condition in conditions:
        for index, seed in enumerate(seeds if condition.noise else list(seeds)[:1]):
            params = spec_params(condition)
            del params["name"]
            params["initial_state"] = list(condition.initial_state)
            # The variant's simulation choices, not the whole `Variant`: its estimator changes no
            # run, and the specs (so the stores) stay as they were before the shared codec.
            params.update(variant.simulation(), duration_s=float(duration_s), trace=index < traced_seeds)
            if continue_after_escape:
                params["continue_after_escape"] = True
            specs.append(RunSpec(condition.name, params, int(seed)))
    return specs


def _check_flag(name: str, value: Any) -> bool:
    """`value` if it is True or False; else a one-line ValueError naming `name`."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return value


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



# The variants `experiments/cartpole_variants.py` compares.
VARIANTS = {variant.label: variant for variant in (
    Variant(),
    Variant(initial_guess="robust"),
    Variant(measurement_delay=1),
    Variant(weight_order="swapped"),
    Variant(estimator="acf"),
    # Tried one at a time, the robust start removed the escapes and a delay brought the d rows' back.
    Variant(initial_guess="robust", measurement_delay=1),
)}
