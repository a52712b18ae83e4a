"""What the cart-pole's NMPC can do when the resilience monitor alarms, and an informed reference.

The early-warning question for the cart-pole (issue 13): a parameter drifts during the run
(`mjcsd.parameters.cartpole_drift.ParameterDrift`, unmodelled by the NMPC), AC1 of u_act is
monitored inside the loop (`mjcsd.monitoring.EpisodeAlarm`), and at the first alarm an action runs
once, ``action(controller, task, plant, t)``.  The task is regulation: hold the pole upright with
the cart at the origin.  A quadrotor's safe mode slows its reference down; here there is no
reference motion to slow (the reference is the equilibrium itself, constant), and moving the
cart's set-point does not lessen what destabilises the pole (gravity's torque m l g d sin(theta),
or the lighter cart's stronger coupling): the pole must be held upright wherever the cart is.  So
the actions available to the controller are changes of how it weighs its goals:

* `SwitchNMPCConfig(config)`: the NMPC solves with another `NMPCConfig` from the next sample on
  (its warm start and u_{-1} kept; `CartPoleNMPC.use_config`).  `GENTLE_WEIGHTS` is the
  conservative set a designer reaches for first (R and S ten times the paper's: smaller, smoother
  moves); `FIRM_WEIGHTS` the opposite (R and S a tenth: larger, quicker moves).
* `SwitchNMPCModel(parameters)`: the NMPC predicts with other model parameters from the alarm on
  (`CartPoleNMPC.use_model`), e.g. a lighter cart.  This needs the designer to have guessed
  which way the plant degrades.

Which action helps depends on the fault, in opposite directions (measured with the paper's
noise, 20 s runs, 20 seeds, the drift over 2-17 s).  Under a growing d, which the nominal model
under-predicts, the firmer set on alarm kept all 20 runs of d 1 -> 6 upright (no action: 20/20
escaped), the gentler set made them escape sooner.  Under a lighter cart, which each newton moves
further than the model predicts, the gentler set only delayed the escape (M 2 -> 0.3: 20/20
escaped, 2.6 s later), a model switch to M = 0.5 kg kept 15/20 upright (13/20 on 20 other
seeds), and nothing kept M 2 -> 0.1 upright (the paper's Table I: M = 0.1 escapes even with a
matched model).  The alarm's shape told the two apart in these runs (a short spike of AC1 for d,
a sustained moderate rise for M), so `mjcsd.monitoring.FirstOfAlarms` can pick the action by
which rule fires first; whether that holds for other faults is untested.

The drift itself is the plant's fault: no action may stop it.

`DriftTrackingNMPC` is not a safe mode but the informed reference a study can put beside them: an
NMPC whose internal model follows the drift exactly (it is told p(t) each sample), so that a
study can tell an escape the controller could have avoided with a right model from one it could
not.  It is not always the better controller: with d drifting 1 -> 3 the nominal NMPC held all 20
runs and the tracking one lost all 20 near d = 2.2 (as the Table I rows of this testbed, whose
NMPC knows d, lose 99-100 % from d = 2 on, to the shifted warm start's predicted swing-over);
with M 2 -> 0.3 the tracking one held all 20 and the nominal one lost them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from mjcsd.control.nmpc import CartPoleNMPC, NMPCConfig
from mjcsd.parameters.cartpole import CartPoleParameters
from mjcsd.parameters.cartpole_drift import ParameterDrift

_PAPER = NMPCConfig()
# R and S ten times the paper's (Section III-A-1: R = 0.01, S = 0.002).
GENTLE_WEIGHTS = dataclasses.replace(_PAPER, effort_weight=10 * _PAPER.effort_weight,
                                     rate_weight=10 * _PAPER.rate_weight)
# R and S a tenth of the paper's: larger, quicker moves.
FIRM_WEIGHTS = dataclasses.replace(_PAPER, effort_weight=_PAPER.effort_weight / 10,
                                   rate_weight=_PAPER.rate_weight / 10)


def find_nmpc(controller: Any) -> CartPoleNMPC:
    """The `CartPoleNMPC` in `controller`, itself or inside wrappers that hold it as ``.controller``."""
    inner = controller
    for _ in range(8):
        if isinstance(inner, CartPoleNMPC):
            return inner
        inner = getattr(inner, "controller", None)
        if inner is None:
            break
    raise ValueError(f"the cart-pole safe mode needs a CartPoleNMPC controller, got {type(controller).__name__}")


@dataclasses.dataclass(frozen=True)
class SwitchNMPCConfig:
    """On alarm: the NMPC solves with `config` from its next sample on (memory kept)."""

    config: NMPCConfig
    name: str = "switch_nmpc_config"

    def __post_init__(self) -> None:
        if not isinstance(self.config, NMPCConfig):
            raise ValueError(f"config must be NMPCConfig, got {type(self.config).__name__}")

    def __call__(self, controller: Any, task: Any, plant: Any, t: float) -> None:
        find_nmpc(controller).use_config(self.config)

    def describe(self) -> dict[str, Any]:
        c = self.config
        return {"safe_mode": self.name, "safe_mode_state_weights": list(c.state_weights),
                "safe_mode_terminal_weights": list(c.terminal_weights),
                "safe_mode_effort_weight": c.effort_weight, "safe_mode_rate_weight": c.rate_weight}


@dataclasses.dataclass(frozen=True)
class SwitchNMPCModel:
    """On alarm: the NMPC predicts with `parameters` from its next sample on (memory kept)."""

    parameters: CartPoleParameters
    name: str = "switch_nmpc_model"

    def __post_init__(self) -> None:
        if not isinstance(self.parameters, CartPoleParameters):
            raise ValueError(f"parameters must be CartPoleParameters, got {type(self.parameters).__name__}")

    def __call__(self, controller: Any, task: Any, plant: Any, t: float) -> None:
        find_nmpc(controller).use_model(self.parameters)

    def describe(self) -> dict[str, Any]:
        p = self.parameters
        return {"safe_mode": self.name, "safe_mode_model_cart_mass": p.cart_mass,
                "safe_mode_model_destabilizing_amplifier": p.destabilizing_amplifier}


class DriftTrackingNMPC:
    """An NMPC told the drifting parameter: before each solve at t its model is set to p(t).

    p(t) is the value the plant runs during the next step (`mjcsd.systems.cartpole_drift` holds
    p(k dt) over step k), held over the prediction horizon.  Wraps `controller` (a `CartPoleNMPC`)
    and follows the controller protocol; the informed reference of the module docstring.
    """

    def __init__(self, controller: CartPoleNMPC, drift: ParameterDrift) -> None:
        if not isinstance(controller, CartPoleNMPC):
            raise ValueError(f"controller must be CartPoleNMPC, got {type(controller).__name__}")
        if not isinstance(drift, ParameterDrift):
            raise ValueError(f"drift must be ParameterDrift, got {type(drift).__name__}")
        self.controller = controller
        self.drift = drift
        self.nominal = controller.parameters

    @property
    def last_solve(self):
        return self.controller.last_solve

    def reset(self) -> None:
        self.controller.reset()
        self.controller.use_model(self.nominal)

    def act(self, observation, reference, t: float) -> float:
        self.controller.use_model(self.drift.parameters_at(self.nominal, t))
        return self.controller.act(observation, reference, t)

    def describe(self) -> dict[str, Any]:
        return {**self.controller.describe(), "model_tracks_drift": True}
