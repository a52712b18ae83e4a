"""A cart-pole parameter that drifts during an episode: the growing fault of the early-warning study.

The paper (Sections III-A-3 and III-A-4) holds the destabilising amplifier d and the cart mass M
fixed over each run and compares runs; the question of whether AC1 *warns* needs a run that
approaches instability and may cross it, so here one of them changes linearly in time:

    p(t) = p0                                                     t <= start_s
    p(t) = p0 + (final_value - p0) * (t - start_s) / duration_s    start_s < t < start_s + duration_s
    p(t) = final_value                                            t >= start_s + duration_s

with p0 the plant's nominal value (its `CartPoleParameters`).  ``duration_s = 0`` is a step to
``final_value`` at ``start_s``.  The plant holds p constant over each 10 ms RK4 step at its value at the start of that
step, p(k dt) for step k (a zero-order hold, the same as the command's).

How each maps onto the compiled MuJoCo model (`mjcsd.systems.cartpole.build_model`):

* ``"destabilizing_amplifier"`` (d): d enters the paper's equations only as m l g sin(theta) d on
  the hinge, which `build_model` writes as the gravity ``opt.gravity = (0, 0, -g d)``; MuJoCo
  derives nothing from gravity at compile time, so writing ``model.opt.gravity`` is the whole
  change.
* ``"cart_mass"`` (M): ``model.body_mass`` of the cart.  MuJoCo also derives constants from the
  masses when it compiles (``mj_setConst``: ``body_subtreemass``, used as the reference point of
  the composite-rigid-body quantities, ``dof_M0``, ``body_invweight0`` / ``dof_invweight0``, used by
  constraints, ``actuator_acc0``, the statistics).  The cart-pole has no constraints, so only the
  subtree mass touches its dynamics, and only at round-off; the plant still calls ``mj_setConst``
  (on a scratch ``MjData``: it overwrites the data it is given) after each change, about a
  microsecond, so that the drifted model is the one MuJoCo would have compiled at that mass
  (a test checks this to the bit, and the accelerations against the paper's equations).

The drift is a fault of the plant: the NMPC's internal model keeps the nominal d and M it was
built with (`mjcsd.control.nmpc.CartPoleNMPC`), so the controller does not know about it.
`ParameterDrift` is a frozen dataclass of plain numbers, so a study's condition codec
(`mjcsd.sweep.spec_params`) encodes it as it stands.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import mujoco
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

    def describe(self) -> dict[str, float | str]:
        """The drift as flat, JSON-ready fields for recording beside results."""
        return {"drift_parameter": self.parameter, "drift_final_value": self.final_value,
                "drift_start_s": self.start_s, "drift_duration_s": self.duration_s}


class DriftApplier:
    """Writes a `ParameterDrift`'s value at time t into one plant's own compiled model."""

    def __init__(self, drift: ParameterDrift, parameters: CartPoleParameters, model: mujoco.MjModel,
                 cart_body: int) -> None:
        if not isinstance(drift, ParameterDrift):
            raise ValueError(f"drift must be a ParameterDrift or None, got {type(drift).__name__}")
        self.drift = drift
        self.initial = drift.initial_value(parameters)
        self._model = model
        self._gravity = float(parameters.gravity)
        self._cart_body = int(cart_body)
        self._scratch = mujoco.MjData(model) if drift.parameter == CART_MASS else None
        self.current = math.nan

    def apply(self, t: float) -> float:
        """Set the model's parameter to p(t) (only when it changed) and return p(t)."""
        value = self.drift.value(self.initial, t)
        if value != self.current:
            if self.drift.parameter == DESTABILIZING_AMPLIFIER:
                # the expression build_model compiles: gravity = (0, 0, -g d)
                self._model.opt.gravity[2] = -self._gravity * value
            else:
                self._model.body_mass[self._cart_body] = value
                mujoco.mj_setConst(self._model, self._scratch)
            self.current = value
        return value


def drift_values(drift: ParameterDrift, initial: float, times) -> np.ndarray:
    """p(t) at each of `times` [s] (for plots and tables)."""
    return np.array([drift.value(initial, float(t)) for t in np.asarray(times, dtype=float).ravel()])
