"""The MuJoCo inverted pendulum on a cart of the paper's Section III-A: plant, sensing and task.

`CartPolePlant` compiles `assets/cartpole/scene.xml` with the numbers of a `CartPoleParameters`
(cart mass M, the destabilising amplifier d, the actuator's tau or no actuator at all), steps it at
100 Hz with RK4 and feeds the controller a noisy, optionally delayed measurement of the state
z = [x, xdot, theta, thetadot]; the true state is logged beside it.  `CartPoleTask` says what is
asked (hold the pole upright at the origin) and when the run has failed (the pole "escaped",
|theta| >= 90 deg).  Both follow the protocols of `mjcsd.episode`, whose `run_episode` runs them.

How the paper's model maps onto MuJoCo (a test checks every line against the paper's equations):
gravity enters the equations only as m l g sin(theta) on the hinge, so d is a gravity scale of d;
the pole's inertia I is about its centre of mass, which sits l above the hinge, so the hinge sees
I + m l^2; cart friction b and pole damping c are joint damping on "slider" and "hinge"; the
first-order actuator is MuJoCo "filter" dynamics on the actuator "force", whose activation is the
actual force u_act, integrated by RK4 together with the state.
"""

from __future__ import annotations

import collections
import copy
import functools
import math
from typing import Any

import mujoco
import numpy as np

from mjcsd.assets import model_path
from mjcsd.indicators import IndicatorSettings
from mjcsd.parameters.cartpole import (
    SIMULATION_RATE_HZ,
    CartPoleParameters,
    CartPoleSensing,
)
from mjcsd.systems.cartpole_drift import DriftApplier, ParameterDrift

MODEL_XML = model_path("cartpole", "cartpole.xml")
SCENE_XML = model_path("cartpole")

# MJCF names code touches (assets/cartpole/cartpole.xml, assets/cartpole/scene.xml).
SLIDER_JOINT = "slider"
HINGE_JOINT = "hinge"
FORCE_ACTUATOR = "force"
CART_BODY = "cart"
POLE_BODY = "pole"
CAMERAS = ("fixed", "track")

STATE_NAMES = ("x", "xdot", "theta", "thetadot")  # z, the paper's state order (Section III-A-1)
ESCAPE_ANGLE_RAD = math.pi / 2  # Table I footnote: escaped when |theta| >= 90 deg
ESCAPED = "escaped"
STABLE = "stable"

# Section III-A-2: the indicator is computed on the actual cart force u_act at 100 Hz, detrended
# with a trailing mean of D = 4 samples (F_m = 6.25 Hz) and an AC1 window of W = 8 D = 32.
CARTPOLE_INDICATOR = IndicatorSettings(detrend_window=4, window=32, channels=("u_act",))

_NUMERIC_WARNINGS = [int(w) for w in (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)]


def build_model(parameters: CartPoleParameters = CartPoleParameters()) -> mujoco.MjModel:
    """Compile the cart-pole scene with `parameters` written into it.

    d (``destabilizing_amplifier``) scales gravity; with ``actuator_tau=None`` the actuator has no
    dynamics and the commanded force acts on the cart at once (the "no actuator" row of Table I).
    """
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    p = parameters
    spec.option.timestep = 1.0 / SIMULATION_RATE_HZ
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    spec.option.gravity = [0.0, 0.0, -p.gravity * p.destabilizing_amplifier]
    cart = spec.body(CART_BODY)
    cart.mass = p.cart_mass
    pole = spec.body(POLE_BODY)
    pole.mass = p.pole_mass
    pole.ipos = [0.0, 0.0, p.pole_length]
    pole.inertia = [p.pole_inertia] * 3
    # MuJoCo 4's joint damping is [linear, polynomial terms]: viscous only, as in the paper.
    spec.joint(SLIDER_JOINT).damping = [p.cart_friction, 0.0, 0.0]
    spec.joint(HINGE_JOINT).damping = [p.pole_damping, 0.0, 0.0]
    actuator = spec.actuator(FORCE_ACTUATOR)
    if p.actuator_tau is None:
        actuator.dyntype = mujoco.mjtDyn.mjDYN_NONE
        spec.delete(spec.key("upright"))  # its act="0" names an activation that no longer exists
    else:
        actuator.dyntype = mujoco.mjtDyn.mjDYN_FILTER
        dynprm = np.zeros(len(actuator.dynprm))
        dynprm[0] = p.actuator_tau
        actuator.dynprm = dynprm
    return spec.compile()


@functools.lru_cache(maxsize=32)
def _compiled(parameters: CartPoleParameters) -> mujoco.MjModel:
    # Compiling the MJCF takes tens of ms, far more than a copy; sweeps build one plant per run.
    return build_model(parameters)


class CartPolePlant:
    """The cart-pole as an `mjcsd.episode.Plant`, stepped at 100 Hz (one RK4 step per call).

    `sensing` gives the standard deviations of the white noise added to every 100 Hz sample of
    z = [x, xdot, theta, thetadot] (None: noise-free).  `measurement_delay` (in 100 Hz samples,
    default 0) makes `observe` return the measurement taken that many samples ago; before the run
    has that many samples, the first measurement stands in for the older ones.  The noise is
    drawn in sample order from the generator handed to `reset`, so a seed fixes it, whatever the
    delay.  Commands are forces on the cart in N (u_cmd); there are no input bounds.
    `drift` (a `ParameterDrift`, default None) makes d or M change linearly during the episode
    (`mjcsd.systems.cartpole_drift`): step k runs at the value at t = k dt, the log gains a
    ``drift_value`` column and `describe` the drift's fields; the controller is not told.
    """

    control_dt = 1.0 / SIMULATION_RATE_HZ  # [s]; the NMPC's command is held for two steps

    def __init__(
        self,
        parameters: CartPoleParameters = CartPoleParameters(),
        sensing: CartPoleSensing | None = CartPoleSensing(),
        *,
        measurement_delay: int = 0,
        initial_state=(0.0, 0.0, 0.0, 0.0),
        drift: ParameterDrift | None = None,
    ) -> None:
        if not isinstance(parameters, CartPoleParameters):
            raise ValueError(f"parameters must be CartPoleParameters, got {type(parameters).__name__}")
        if int(measurement_delay) != measurement_delay or measurement_delay < 0:
            raise ValueError(f"measurement_delay must be a non-negative whole number of samples, got {measurement_delay!r}")
        sigmas = np.zeros(4) if sensing is None else np.asarray(sensing.as_vector(), dtype=float)
        if not np.all(np.isfinite(sigmas) & (sigmas >= 0)):
            raise ValueError(f"measurement noise standard deviations must be non-negative, got {tuple(sigmas)}")
        self.parameters = parameters
        self.sensing = sensing
        self.measurement_delay = int(measurement_delay)
        self.initial_state = _state_vector(initial_state)
        self.model = copy.copy(_compiled(parameters))  # the plant's own: nothing else sees changes to it
        self.data = mujoco.MjData(self.model)
        self._slider_q = self.model.jnt_qposadr[self.model.joint(SLIDER_JOINT).id]
        self._hinge_q = self.model.jnt_qposadr[self.model.joint(HINGE_JOINT).id]
        self._slider_v = self.model.jnt_dofadr[self.model.joint(SLIDER_JOINT).id]
        self._hinge_v = self.model.jnt_dofadr[self.model.joint(HINGE_JOINT).id]
        self._actuator = self.model.actuator(FORCE_ACTUATOR).id
        self._act_adr = int(self.model.actuator_actadr[self._actuator])  # -1: no actuator dynamics
        self._sigmas = sigmas
        self._rng: np.random.Generator | None = None
        self._measurements: collections.deque[np.ndarray] = collections.deque()
        self._u_cmd = 0.0
        self.drift = drift
        self._drift = None if drift is None else DriftApplier(drift, parameters, self.model,
                                                              self.model.body(CART_BODY).id)
        self._steps = 0  # steps taken since reset: the time of the next one is _steps * control_dt

    @property
    def has_actuator_dynamics(self) -> bool:
        return self._act_adr >= 0

    def reset(self, rng: np.random.Generator, initial_state=None, **options: Any) -> None:
        """Start at `initial_state` (default: the constructor's) at rest, with u_act = 0."""
        if options:
            raise ValueError(f"unknown reset options: {', '.join(sorted(options))}")
        z0 = self.initial_state if initial_state is None else _state_vector(initial_state)
        self._rng = rng
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._slider_q], self.data.qvel[self._slider_v] = z0[0], z0[1]
        self.data.qpos[self._hinge_q], self.data.qvel[self._hinge_v] = z0[2], z0[3]
        self._u_cmd = 0.0
        self._steps = 0
        if self._drift is not None:
            self._drift.apply(0.0)
        mujoco.mj_forward(self.model, self.data)
        first = self._measure()
        self._measurements = collections.deque([first] * (self.measurement_delay + 1),
                                               maxlen=self.measurement_delay + 1)

    def true_state(self) -> np.ndarray:
        """z = [x, xdot, theta, thetadot] of the simulation, noise-free (a fresh array)."""
        d = self.data
        return np.array([d.qpos[self._slider_q], d.qvel[self._slider_v],
                         d.qpos[self._hinge_q], d.qvel[self._hinge_v]])

    @property
    def theta(self) -> float:
        """The true pole angle [rad], 0 upright."""
        return float(self.data.qpos[self._hinge_q])

    @property
    def u_act(self) -> float:
        """The force the actuator applies to the cart now [N]."""
        if self.has_actuator_dynamics:
            return float(self.data.act[self._act_adr])
        return float(self.data.ctrl[self._actuator])

    def observe(self) -> np.ndarray:
        """The measured state the controller sees: noisy and `measurement_delay` samples old."""
        return self._measurements[0].copy()

    def step(self, command) -> None:
        """Apply u_cmd = `command` [N] for one 100 Hz RK4 step, then take the next measurement."""
        self._u_cmd = float(np.asarray(command, dtype=float).reshape(-1)[0])
        self.data.ctrl[self._actuator] = self._u_cmd
        if self._drift is not None:
            self._drift.apply(self._steps * self.control_dt)
        mujoco.mj_step(self.model, self.data)
        self._steps += 1
        self._measurements.append(self._measure())

    def _measure(self) -> np.ndarray:
        if self._rng is None:
            raise RuntimeError("call reset(rng) before stepping the plant")
        return self.true_state() + self._sigmas * self._rng.standard_normal(4)

    def log_row(self) -> dict[str, Any]:
        """After a step: true and measured state, commanded and actual force, MuJoCo qpos (and with a
        drift, ``drift_value``: the drifting parameter during that step)."""
        row = {
            "z_true": self.true_state(),
            "z_measured": self._measurements[-1].copy(),  # taken now
            "z_observed": self._measurements[0].copy(),  # what the controller sees (delayed)
            "u_cmd": self._u_cmd,
            "u_act": self.u_act,
            "qpos": self.data.qpos.copy(),
        }
        if self._drift is not None:
            row["drift_value"] = self._drift.current
        return row

    def monitored(self) -> np.ndarray:
        """The indicator's signal (`CARTPOLE_INDICATOR`): the actual cart force u_act [N]."""
        return np.array([self.u_act])

    def numerics_ok(self) -> bool:
        """False after a NaN/inf in the state or any MuJoCo numerical warning (MuJoCo resets on those)."""
        d = self.data
        if d.warning.number[_NUMERIC_WARNINGS].any():
            return False
        # one NaN or inf anywhere makes the sum non-finite (inf - inf is NaN)
        return math.isfinite(d.qpos.sum() + d.qvel.sum() + d.act.sum())

    def describe(self) -> dict[str, Any]:
        p = self.parameters
        return {
            "cart_mass": p.cart_mass,
            "destabilizing_amplifier": p.destabilizing_amplifier,
            "actuator_tau_s": p.actuator_tau,
            "measurement_noise": self.sensing is not None and bool(np.any(self._sigmas > 0)),
            "measurement_delay": self.measurement_delay,
            **({} if self.drift is None else self.drift.describe()),
        }


class CartPoleTask:
    """Hold the pole upright with the cart at the origin; fail when |theta| >= `escape_angle_rad`."""

    nominal_outcome = STABLE

    def __init__(self, escape_angle_rad: float = ESCAPE_ANGLE_RAD) -> None:
        if not (math.isfinite(escape_angle_rad) and 0 < escape_angle_rad):
            raise ValueError(f"escape_angle_rad must be positive, got {escape_angle_rad!r}")
        self.escape_angle_rad = float(escape_angle_rad)

    def reference(self, t: float) -> None:
        """None: the controller's own zero reference (upright, cart at the origin, at rest)."""
        return None

    def failure(self, plant: CartPolePlant, t: float) -> str | None:
        return ESCAPED if abs(plant.theta) >= self.escape_angle_rad else None


def _state_vector(z) -> np.ndarray:
    z = np.asarray(z, dtype=float).reshape(-1)
    if z.shape != (4,) or not np.all(np.isfinite(z)):
        raise ValueError(f"a cart-pole state is 4 finite numbers [x, xdot, theta, thetadot], got {z.tolist()}")
    return z
