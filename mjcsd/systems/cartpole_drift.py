"""A drifting d or M written into the MuJoCo cart-pole (`mjcsd.systems.cartpole.CartPolePlant(drift=...)`).

The drift itself (`ParameterDrift`, the linear law) is plain data in
`mjcsd.parameters.cartpole_drift`, re-exported here.  The plant holds the parameter constant over
each 10 ms RK4 step at its value at the start of that step, p(k dt) for step k (a zero-order
hold, the same as the command's).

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

The drift is a fault of the plant, unmodelled by the controller: the NMPC's internal model keeps
the nominal d and M it was built with (`mjcsd.control.nmpc.CartPoleNMPC`).
"""

from __future__ import annotations

import math

import mujoco

from mjcsd.parameters.cartpole import CartPoleParameters
from mjcsd.parameters.cartpole_drift import (  # noqa: F401  (re-exported)
    CART_MASS,
    DESTABILIZING_AMPLIFIER,
    DRIFT_PARAMETERS,
    ParameterDrift,
    drift_values,
)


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
