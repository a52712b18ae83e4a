"""A cart-pole parameter that drifts linearly during an episode (plain data, no MuJoCo).

The paper (Sections III-A-3 and III-A-4) holds the destabilising amplifier d and the cart mass M
fixed over each run and compares runs; the question of whether AC1 *warns* needs a run that
approaches instability and may cross it, so here one of them changes linearly in time:

    p(t) = p0                                                     t <= start_s
    p(t) = p0 + (final_value - p0) * (t - start_s) / duration_s    start_s < t < start_s + duration_s
    p(t) = final_value                                            t >= start_s + duration_s

with p0 the plant's nominal value (its `CartPoleParameters`).  ``duration_s = 0`` is a step to
``final_value`` at ``start_s``.  `mjcsd.systems.cartpole_drift` writes p(t) into the MuJoCo
plant; `mjcsd.control.cartpole_safe_mode.DriftTrackingNMPC` (an informed reference, not the
default) into the NMPC's model.  `ParameterDrift` is a frozen dataclass of plain numbers, so a
study's condition codec (`mjcsd.sweep.spec_params`) encodes it as it stands.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from mjcsd.parameters.cartpole import CartPoleParameters

DESTABILIZING_AMPLIFIER = "destabilizing_amplifier"
CART_MASS = "cart_mass"
DRIFT_PARAMETERS = (DESTABILIZING_AMPLIFIER, CART_MASS)


@dataclasses.dataclass(frozen=True)
class ParameterDrift:
    """A linear drift of d (``"destabilizing_amplifier"``) or M (``"cart_mass"``, in kg).

    The parameter goes from the plant's nominal value at ``start_s`` [s] to ``final_value`` at
    ``start_s + duration_s`` [s] and stays there (see the module docstring for the law).
    """

    parameter: str
    final_value: float
    start_s: float = 0.0
    duration_s: float = 10.0

    def __post_init__(self) -> None:
        if self.parameter not in DRIFT_PARAMETERS:
            raise ValueError(f"drift parameter must be one of {DRIFT_PARAMETERS}, got {self.parameter!r}")
        for name in ("final_value", "start_s", "duration_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"drift {name} must be a number, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not (math.isfinite(self.final_value) and self.final_value > 0):
            raise ValueError(f"drift final_value must be a positive finite number, got {self.final_value!r}")
        for name in ("start_s", "duration_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"drift {name} must be a non-negative finite number of seconds, got {value!r}")

    @property
    def end_s(self) -> float:
        """When the parameter reaches ``final_value`` [s]."""
        return self.start_s + self.duration_s

    def initial_value(self, parameters: CartPoleParameters) -> float:
        """p0: the drifting parameter's value in `parameters` (the plant's nominal one)."""
        return float(getattr(parameters, self.parameter))

    def value(self, initial: float, t: float) -> float:
        """p(t) for p(0) = `initial` at time `t` [s] (the linear law of the module docstring)."""
        if t >= self.end_s:  # first: a step (duration_s = 0) takes effect at start_s itself
            return self.final_value
        if t <= self.start_s:
            return initial
        return initial + (self.final_value - initial) * ((t - self.start_s) / self.duration_s)

    def parameters_at(self, parameters: CartPoleParameters, t: float) -> CartPoleParameters:
        """`parameters` with the drifting one at p(t) (p0 taken from `parameters`)."""
        return parameters.replace(**{self.parameter: self.value(self.initial_value(parameters), t)})

    def describe(self) -> dict[str, float | str]:
        """The drift as flat, JSON-ready fields for recording beside results."""
        return {"drift_parameter": self.parameter, "drift_final_value": self.final_value,
                "drift_start_s": self.start_s, "drift_duration_s": self.duration_s}


def drift_values(drift: ParameterDrift, initial: float, times) -> np.ndarray:
    """p(t) at each of `times` [s] (for plots and tables)."""
    return np.array([drift.value(initial, float(t)) for t in np.asarray(times, dtype=float).ravel()])
