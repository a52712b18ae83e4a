"""The paper's nonlinear model predictive controller for the cart-pole (Section III-A-1).

`CartPoleNMPC` stabilises the upright by minimising, every 20 ms, the paper's cost over a
prediction horizon of N_p = 40 samples with N_c = 10 free moves (the last one held to the end of
the horizon), on an internal model that is the paper's equations of motion integrated with RK4
(matching the plant's M and d, blind to the actuator lag and the noise).  The problem is solved
to convergence by a compiled Gauss-Newton method (`_nmpc_build`, `nmpc_model.c`, `nmpc_driver.c`); a
reference IPOPT formulation lives in the tests (`tests/nmpc_reference.py`) for verification.  The choices the paper
leaves open (initial guess, single or multiple shooting, the state order of the Q and P
diagonals, whether u_0 is penalised) are options of `NMPCConfig`, and `describe()` returns all
of them for recording with results.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time

import numpy as np

from mjcsd.control import _nmpc_build
from mjcsd.parameters.cartpole import (
    CONTROL_HOLD_STEPS,
    SIMULATION_RATE_HZ,
    CartPoleParameters,
)

WEIGHT_ORDERS = ("paper", "swapped")
INITIAL_GUESSES = ("shifted", "robust")
TRANSCRIPTIONS = ("single_shooting", "multiple_shooting")
HESSIANS = ("structured_secant", "gauss_newton")
# Position in z = [x, xdot, theta, thetadot] of the state that each diagonal entry weighs.
_WEIGHT_ORDER_INDEX = {"paper": (0, 1, 2, 3), "swapped": (0, 2, 1, 3)}


@dataclasses.dataclass(frozen=True)
class NMPCConfig:
    """Options of the cart-pole NMPC; defaults are the paper's values (Section III-A-1).

    Cost (the paper's J, with the effort terms starting at the first move u_0):
        J = sum_{k=1}^{N_p-1} (z_k - r_k)^T Q (z_k - r_k) + (z_Np - r_Np)^T P (z_Np - r_Np)
            + sum_{k=0}^{N_p-1} (R u_k^2 + S (u_k - u_{k-1})^2),
    where u_{-1} is the previously applied command and u_k = u_{N_c-1} for k >= N_c (so the held
    moves carry effort but no rate).  The paper's sum starts at k = 1, which read literally leaves
    u_0 unpenalised and makes the loop chatter; ``first_move_penalised=False`` gives that reading.

    prediction_horizon: N_p [samples] (0.8 s at 50 Hz).
    control_horizon: N_c [samples] (0.2 s at 50 Hz), free moves; the last is held.
    control_dt: controller sample [s]; each action is held for two 100 Hz simulation steps.
    integration_substeps: RK4 steps per controller sample in the internal model.  The paper
        integrates the model "the same way" as the 100 Hz simulation, so the default is two
        10 ms RK4 steps per 20 ms sample.
    state_weights: diagonal of Q, in the order named by ``weight_order``.
    terminal_weights: diagonal of P, in the same order.
    effort_weight: R [1/N^2].  rate_weight: S [1/N^2].
    weight_order: which state each diagonal entry weighs: "paper" = [x, xdot, theta, thetadot]
        (the paper's z), "swapped" = [x, theta, xdot, thetadot].
    initial_guess: "shifted" = the previous solution shifted one sample (the literal reading);
        "robust" = the cheaper, under the nonlinear cost, of the shifted guess and the
        linear-MPC solution about the upright.
    transcription: how the states enter the problem (the paper does not say).
        "single_shooting": the N_c moves are the only unknowns, the states a simulation of them.
        "multiple_shooting": the states at each sample are unknowns too, tied by continuity
        constraints (Gauss-Newton SQP, condensed, L1-merit line search), warm-started from the
        previous solution's states shifted.  Both have the same local optima; they differ in
        which one an iteration from a given start reaches.
    hessian: the single-shooting iteration's matrix.  "gauss_newton": J^T J, whose convergence
        is linear and slow (100-250 iterations) where the residuals are large, as at the distant
        optima the shifted start can reach; "structured_secant": Gauss-Newton for the first
        iterations (near the upright it converges in 2-5), then from iteration
        ``secant_from_iteration`` on J^T J plus a secant estimate of the dropped second-order
        term (NL2SOL's update, accumulated from the first step), falling back to Gauss-Newton
        where that is not positive definite.  Both stop at the same stationary points.
        Multiple shooting always uses Gauss-Newton.
    max_iterations: Gauss-Newton iterations per solve; 1 gives a one-iteration (real-time
        iteration) scheme, which is not the paper's "solved to convergence".
    step_tolerance: converged when the largest Gauss-Newton step component is at most
        step_tolerance * (1 + largest |move| [N]); 1e-8 is near round-off for these moves.
    decrease_tolerance: also converged when the cost decrease the Gauss-Newton model predicts
        is at most decrease_tolerance * (1 + cost).
    A solve whose line-search step lowers the cost by only round-off also counts as converged
    (status "stalled at round-off"): the Gauss-Newton matrix of the unstable pendulum is so
    badly conditioned that the cost can stop falling before the step test is met.  Multiple
    shooting also requires its continuity defects below step_tolerance * (1 + largest |state|).
    """

    prediction_horizon: int = 40  # N_p, Section III-A-1
    control_horizon: int = 10  # N_c, Section III-A-1
    control_dt: float = CONTROL_HOLD_STEPS / SIMULATION_RATE_HZ  # [s], 50 Hz controller
    integration_substeps: int = CONTROL_HOLD_STEPS  # RK4 at the 100 Hz simulation rate
    state_weights: tuple[float, float, float, float] = (1.0, 20.0, 0.3, 2.0)  # Q, Section III-A-1
    terminal_weights: tuple[float, float, float, float] = (50.0, 1000.0, 1.0, 100.0)  # P
    effort_weight: float = 0.01  # R, Section III-A-1
    rate_weight: float = 0.002  # S, Section III-A-1
    weight_order: str = "paper"
    initial_guess: str = "shifted"
    transcription: str = "single_shooting"
    hessian: str = "structured_secant"
    secant_from_iteration: int = 6
    first_move_penalised: bool = True
    max_iterations: int = 300
    step_tolerance: float = 1e-8  # relative
    decrease_tolerance: float = 1e-15  # relative, a few machine epsilons

    def __post_init__(self) -> None:
        for name in (
            "prediction_horizon",
            "control_horizon",
            "integration_substeps",
            "max_iterations",
            "secant_from_iteration",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.control_horizon > self.prediction_horizon:
            raise ValueError(
                f"control_horizon ({self.control_horizon}) must not exceed prediction_horizon "
                f"({self.prediction_horizon})"
            )
        if not (math.isfinite(self.control_dt) and self.control_dt > 0):
            raise ValueError(
                f"control_dt must be a positive finite number, got {self.control_dt!r}"
            )
        for name in ("state_weights", "terminal_weights"):
            value = tuple(getattr(self, name))
            if len(value) != 4 or not all(math.isfinite(w) and w >= 0 for w in value):
                raise ValueError(f"{name} must be four non-negative finite numbers, got {value!r}")
            object.__setattr__(self, name, tuple(float(w) for w in value))
        for name in ("effort_weight", "rate_weight", "step_tolerance", "decrease_tolerance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
        if self.weight_order not in WEIGHT_ORDERS:
            raise ValueError(
                f"weight_order must be one of {WEIGHT_ORDERS}, got {self.weight_order!r}"
            )
        if self.transcription not in TRANSCRIPTIONS:
            raise ValueError(
                f"transcription must be one of {TRANSCRIPTIONS}, got {self.transcription!r}"
            )
        if self.hessian not in HESSIANS:
            raise ValueError(f"hessian must be one of {HESSIANS}, got {self.hessian!r}")
        if self.initial_guess not in INITIAL_GUESSES:
            raise ValueError(
                f"initial_guess must be one of {INITIAL_GUESSES}, got {self.initial_guess!r}"
            )

    def weights_in_state_order(self) -> tuple[np.ndarray, np.ndarray]:
        """Diagonals of Q and P indexed like z = [x, xdot, theta, thetadot]."""
        index = _WEIGHT_ORDER_INDEX[self.weight_order]
        q = np.zeros(4)
        p = np.zeros(4)
        q[list(index)] = self.state_weights
        p[list(index)] = self.terminal_weights
        return q, p


@dataclasses.dataclass(frozen=True)
class NMPCSolve:
    """What one solve found.

    moves: the N_c optimal moves [N].  predicted_inputs: u_0 .. u_{N_p-1} with the last move
    held [N].  predicted_states: z_0 .. z_{N_p} on the internal model, shape (N_p + 1, 4).
    start: "shifted" or "linear", the initial guess the iteration started from.
    cost_shifted_start / cost_linear_start: the nonlinear cost of each candidate start (the
    latter NaN unless initial_guess = "robust").  nodes: the shooting nodes s_0 .. s_{N_p}
    (multiple shooting; equal to predicted_states for single shooting), and defect_max the
    largest continuity defect at the last linearisation.
    """

    moves: np.ndarray
    predicted_inputs: np.ndarray
    predicted_states: np.ndarray
    nodes: np.ndarray
    iterations: int
    converged: bool
    status: str
    cost: float
    start: str
    cost_shifted_start: float
    cost_linear_start: float
    gradient_norm: float
    defect_max: float
    solve_time_s: float


_NOMINAL_PARAMETERS = CartPoleParameters()
_INFO = {name: index for index, name in enumerate(_nmpc_build.INFO_FIELDS)}  # the solver's info vector
_DEFAULT_CONFIG = NMPCConfig()


class CartPoleNMPC:
    """The paper's NMPC for the cart-pole, with a warm start and the previous command as state.

    `act(observation)` takes the measured z = [x, xdot, theta, thetadot] and returns the command
    u_cmd [N] to hold for the next `config.control_dt`; it remembers the command as u_{-1} for
    the next Delta-u and the solution for the next (shifted) initial guess.
    """

    def __init__(
        self,
        parameters: CartPoleParameters = _NOMINAL_PARAMETERS,
        config: NMPCConfig = _DEFAULT_CONFIG,
    ) -> None:
        # The project's rule is that bad input raises ValueError, wrong types included.
        if not isinstance(parameters, CartPoleParameters):
            kind = type(parameters).__name__
            raise ValueError(f"parameters must be CartPoleParameters, got {kind}")  # noqa: TRY004
        if not isinstance(config, NMPCConfig):
            raise ValueError(f"config must be NMPCConfig, got {type(config).__name__}")  # noqa: TRY004
        self.config = config
        self._library = _nmpc_build.load_solver()
        horizon = config.prediction_horizon
        # The solver's arrays, kept for the controller's life and pointed at once by its call.
        self._parameter_vector = np.zeros(len(_nmpc_build.PARAMETER_NAMES))
        self._q, self._p = np.zeros(4), np.zeros(4)
        self._reference_is_zero = True  # the buffer "ref" holds the upright's zeros
        self._buffers = {
            "params": self._parameter_vector, "q": self._q, "p": self._p, "z0": np.zeros(4),
            "ref": np.zeros((horizon, 4)), "u_init": np.zeros(config.control_horizon),
            "nodes_init": np.zeros((horizon + 1, 4)), "u_out": np.zeros(config.control_horizon),
            "states_out": np.zeros((horizon + 1, 4)), "nodes_out": np.zeros((horizon + 1, 4)),
            "info": np.zeros(len(_nmpc_build.INFO_FIELDS)),
        }
        scalars = {name: 0 for name, kind in _nmpc_build.ARGUMENT_FIELDS if not kind.endswith("*")}
        self._call = _nmpc_build.PreparedSolve(self._library, **scalars, **self._buffers)
        self._held = np.minimum(np.arange(horizon), config.control_horizon - 1)
        self.use_model(parameters)
        self.use_config(config)
        self.reset()

    def reset(self) -> None:
        """Forgets the warm start and the previous command (u_{-1} = 0)."""
        self.previous_command = 0.0
        self._previous_moves: np.ndarray | None = None
        self._previous_nodes: np.ndarray | None = None
        self.last_solve: NMPCSolve | None = None

    def use_config(self, config: NMPCConfig) -> None:
        """Solve with `config` from the next call on, keeping the memory (u_{-1}, the warm start).

        A safe mode's switch to another set of weights mid-run.  The horizons and the sample
        time must be this controller's, so that the warm start still fits.
        """
        if not isinstance(config, NMPCConfig):
            raise ValueError(f"config must be NMPCConfig, got {type(config).__name__}")  # noqa: TRY004
        kept = ("prediction_horizon", "control_horizon", "control_dt", "integration_substeps")
        changed = [name for name in kept if getattr(config, name) != getattr(self.config, name)]
        if changed:
            raise ValueError(f"use_config keeps the horizons and the sample time; the new config changes {', '.join(changed)}")
        self.config = config
        self._q[:], self._p[:] = config.weights_in_state_order()
        arguments = self._call.arguments
        arguments.np, arguments.nc = config.prediction_horizon, config.control_horizon
        arguments.substeps, arguments.dt = config.integration_substeps, config.control_dt
        arguments.first_move_penalised = int(config.first_move_penalised)
        arguments.r, arguments.s = config.effort_weight, config.rate_weight
        arguments.robust = int(config.initial_guess == "robust")
        arguments.multiple_shooting = int(config.transcription == "multiple_shooting")
        arguments.secant_from = config.secant_from_iteration if config.hessian == "structured_secant" else 0
        arguments.max_iterations = config.max_iterations
        arguments.step_tol, arguments.decrease_tol = config.step_tolerance, config.decrease_tolerance

    def use_model(self, parameters: CartPoleParameters) -> None:
        """Predict with the internal model `parameters` from the next call on (memory kept)."""
        if not isinstance(parameters, CartPoleParameters):
            raise ValueError(f"parameters must be CartPoleParameters, got {type(parameters).__name__}")  # noqa: TRY004
        self.parameters = parameters
        self._parameter_vector[:] = [getattr(parameters, name) for name in _nmpc_build.PARAMETER_NAMES]

    def shifted_guess(self) -> np.ndarray:
        """The previous solution shifted one sample, its last move repeated (zeros at first)."""
        if self._previous_moves is None:
            return np.zeros(self.config.control_horizon)
        return np.append(self._previous_moves[1:], self._previous_moves[-1])

    def shifted_nodes(self) -> np.ndarray | None:
        """The previous solution's shooting nodes shifted one sample (None at first)."""
        if self._previous_nodes is None:
            return None
        return np.vstack([self._previous_nodes[1:], self._previous_nodes[-1:]])

    def solve(
        self,
        state: np.ndarray,
        previous_command: float = 0.0,
        reference: np.ndarray | None = None,
        initial_moves: np.ndarray | None = None,
        initial_nodes: np.ndarray | None = None,
    ) -> NMPCSolve:
        """Solves the NMPC problem at `state` without touching the controller's memory.

        reference: None (the upright at the origin), a 4-vector held over the horizon, or an
        (N_p, 4) array whose row k is the reference for z_{k+1}.  initial_moves: the N_c moves to
        start from (zeros when None); with initial_guess = "robust" the linear-MPC solution is
        used instead when it is cheaper.  initial_nodes: multiple shooting's (N_p + 1, 4) start
        for the states (row 0 is replaced by `state`); None: a simulation of the start moves.
        """
        start_time = time.perf_counter()
        config = self.config
        if initial_moves is None:
            initial_moves = np.zeros(config.control_horizon)
        initial_moves = np.asarray(initial_moves, dtype=float)
        if initial_moves.shape != (config.control_horizon,) or not np.isfinite(initial_moves).all():
            raise ValueError(
                f"initial_moves must be {config.control_horizon} finite numbers, got shape "
                f"{initial_moves.shape}"
            )
        self._buffers["u_init"][:] = initial_moves
        return self._solve_from_loaded_start(state, previous_command, reference, initial_nodes, start_time)

    def act(
        self, observation: np.ndarray, reference: np.ndarray | None = None, t: float = 0.0
    ) -> float:
        """The command u_cmd [N] for the measured state z = [x, xdot, theta, thetadot].

        `t` [s] is accepted for the controller protocol; the reference is passed explicitly.
        """
        del t
        # `solve` from `shifted_guess()` and `shifted_nodes()`, with the shifted moves written
        # straight into the solver's start (what Python adds to a solve is ~20 % of it).
        start_time = time.perf_counter()
        u_init, previous = self._buffers["u_init"], self._previous_moves
        if previous is None:
            u_init[:] = 0.0
        else:
            u_init[:-1] = previous[1:]
            u_init[-1] = previous[-1]
            if not all(map(math.isfinite, u_init.tolist())):
                raise ValueError(f"initial_moves must be {u_init.shape[0]} finite numbers (the last solve's "
                                 f"moves were not: {self.last_solve.status if self.last_solve else ''})")
        nodes = self.shifted_nodes() if self._call.arguments.multiple_shooting else None
        result = self._solve_from_loaded_start(observation, self.previous_command, reference, nodes, start_time)
        self.last_solve = result
        self._previous_moves = result.moves
        self._previous_nodes = result.nodes
        self.previous_command = float(result.moves[0])
        return self.previous_command

    def _solve_from_loaded_start(self, state, previous_command, reference, initial_nodes, start_time) -> NMPCSolve:
        """`solve` once its start moves are in the solver's buffer: the other inputs' checks, the
        compiled driver's call and the result (`start_time` from `time.perf_counter`)."""
        config = self.config
        state = np.asarray(state, dtype=float)
        if state.shape != (4,) or not all(map(math.isfinite, state.tolist())):
            raise ValueError(
                f"state must be 4 finite numbers [x, xdot, theta, thetadot], got {state!r}"
            )
        if not math.isfinite(previous_command):
            raise ValueError(f"previous_command must be finite, got {previous_command!r}")
        buffers = self._buffers
        if reference is None:
            if not self._reference_is_zero:
                buffers["ref"][:] = 0.0
                self._reference_is_zero = True
        else:
            buffers["ref"][:] = self._reference_array(reference)
            self._reference_is_zero = False
        have_nodes = initial_nodes is not None
        if have_nodes:
            initial_nodes = np.asarray(initial_nodes, dtype=float)
            if initial_nodes.shape != (config.prediction_horizon + 1, 4):
                raise ValueError(
                    f"initial_nodes must have shape ({config.prediction_horizon + 1}, 4), got "
                    f"{initial_nodes.shape}"
                )
            buffers["nodes_init"][:] = initial_nodes
        buffers["z0"][:] = state
        arguments = self._call.arguments
        arguments.u_prev = float(previous_command)
        arguments.have_nodes = int(have_nodes)
        self._call()
        info = buffers["info"].tolist()
        moves = buffers["u_out"].copy()
        return NMPCSolve(
            moves=moves,
            predicted_inputs=moves[self._held],
            predicted_states=buffers["states_out"].copy(),
            nodes=buffers["nodes_out"].copy(),
            iterations=int(info[_INFO["iterations"]]),
            converged=bool(info[_INFO["converged"]]),
            status=_nmpc_build.STATUS_MESSAGES[int(info[_INFO["status"]])],
            cost=info[_INFO["cost"]],
            start="linear" if info[_INFO["start_linear"]] else "shifted",
            cost_shifted_start=info[_INFO["cost_shifted_start"]],
            cost_linear_start=info[_INFO["cost_linear_start"]],
            gradient_norm=info[_INFO["gradient_norm"]],
            defect_max=info[_INFO["defect_max"]],
            solve_time_s=time.perf_counter() - start_time,
        )

    def describe(self) -> dict:
        """Every option that decides results, as plain values, for recording beside them."""
        description = {
            "controller": "cartpole_nmpc",
            "solver": "gauss_newton_compiled",
            "solver_build": pathlib.Path(self._library._name).stem,
        }
        for field in dataclasses.fields(self.config):
            value = getattr(self.config, field.name)
            description[field.name] = list(value) if isinstance(value, tuple) else value
        for name in _nmpc_build.PARAMETER_NAMES:
            description[f"model_{name}"] = getattr(self.parameters, name)
        return description

    def _reference_array(self, reference: np.ndarray) -> np.ndarray:
        horizon = self.config.prediction_horizon
        reference = np.asarray(reference, dtype=float)
        if reference.shape == (4,):
            reference = np.broadcast_to(reference, (horizon, 4))
        if reference.shape != (horizon, 4) or not np.isfinite(reference).all():
            raise ValueError(
                f"reference must be 4 finite numbers or a ({horizon}, 4) array, got shape "
                f"{reference.shape}"
            )
        return reference
