"""A reference IPOPT solve of the cart-pole NMPC problem, to verify the compiled solver.

Written independently of `_nmpc_build`: the paper's equations are kept as the 2x2 mass-matrix
system and solved by CasADi's linear solver (not the closed-form inverse), the horizon is built
as one symbolic expression, and the cost is summed term by term as the paper writes it (with
the first move's effort, see `NMPCConfig`).  IPOPT from Python takes milliseconds per solve,
so this is for tests and benchmarks only (it lives in tests/, outside the installed package).
"""

from __future__ import annotations

import dataclasses
import functools

import casadi
import numpy as np

from mjcsd.control.nmpc import NMPCConfig
from mjcsd.parameters.cartpole import CartPoleParameters


def _acceleration(state, force, parameters: CartPoleParameters):
    """(xddot, thetaddot) from the paper's eq. cartpole (with d) as a 2x2 linear system."""
    p = parameters
    xdot, theta, thetadot = state[1], state[2], state[3]
    mass_matrix = casadi.vertcat(
        casadi.horzcat(p.cart_mass + p.pole_mass, p.pole_mass * p.pole_length * casadi.cos(theta)),
        casadi.horzcat(
            p.pole_mass * p.pole_length * casadi.cos(theta),
            p.pole_inertia + p.pole_mass * p.pole_length**2,
        ),
    )
    forces = casadi.vertcat(
        force
        - p.cart_friction * xdot
        + p.pole_mass * p.pole_length * casadi.sin(theta) * thetadot**2,
        -p.pole_damping * thetadot
        + p.pole_mass * p.pole_length * p.gravity * casadi.sin(theta) * p.destabilizing_amplifier,
    )
    return casadi.solve(mass_matrix, forces)


def _derivative(state, force, parameters):
    acceleration = _acceleration(state, force, parameters)
    return casadi.vertcat(state[1], acceleration[0], state[3], acceleration[1])


def _sample(state, force, parameters, config: NMPCConfig):
    """One controller sample: `integration_substeps` classical RK4 steps, force held."""
    h = config.control_dt / config.integration_substeps
    for _ in range(config.integration_substeps):
        k1 = _derivative(state, force, parameters)
        k2 = _derivative(state + h / 2 * k1, force, parameters)
        k3 = _derivative(state + h / 2 * k2, force, parameters)
        k4 = _derivative(state + h * k3, force, parameters)
        state = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return state


@functools.lru_cache(maxsize=16)
def _ipopt_solver(parameters: CartPoleParameters, config: NMPCConfig, tolerance: float):
    """IPOPT for the problem with (z_0, u_{-1}, reference) as NLP parameters, built once."""
    q, p = config.weights_in_state_order()
    horizon, free = config.prediction_horizon, config.control_horizon
    moves = casadi.SX.sym("U", free)
    initial_state = casadi.SX.sym("z0", 4)
    previous_command = casadi.SX.sym("u_prev")
    reference = casadi.SX.sym("reference", 4, horizon)  # column k: the reference for z_{k+1}
    z = initial_state
    cost = 0
    previous = previous_command
    for k in range(horizon):
        u = moves[min(k, free - 1)]  # the last free move is held to the end of the horizon
        if config.first_move_penalised or k > 0:
            cost += config.effort_weight * u**2
            if k < free:
                cost += config.rate_weight * (u - previous) ** 2
        previous = u
        z = _sample(z, u, parameters, config)
        error = z - reference[:, k]
        weight = q if k + 1 < horizon else p
        cost += casadi.sum1(casadi.DM(weight) * error**2)
    nlp = {
        "x": moves,
        "f": cost,
        "p": casadi.vertcat(initial_state, previous_command, casadi.vec(reference)),
    }
    return casadi.nlpsol(
        "nmpc_reference",
        "ipopt",
        nlp,
        {"ipopt.tol": tolerance, "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"},
    )


def ipopt_solve(
    parameters: CartPoleParameters,
    config: NMPCConfig,
    state,
    previous_command=0.0,
    reference=None,
    initial_moves=None,
    tolerance: float = 1e-10,
) -> np.ndarray:
    """The N_c optimal moves found by IPOPT (exact Hessian) for the same NMPC problem.

    `tolerance` is IPOPT's; below about 1e-10 IPOPT can stop on "search direction becomes too
    small" at the optimum of these badly scaled problems.
    """
    horizon, free = config.prediction_horizon, config.control_horizon
    reference = (
        np.zeros((horizon, 4))
        if reference is None
        else np.broadcast_to(np.asarray(reference, dtype=float), (horizon, 4))
    )
    # Options that only steer the compiled solver do not change the problem: share one NLP.
    problem = dataclasses.replace(
        config,
        initial_guess="shifted",
        transcription="single_shooting",
        max_iterations=1,
        step_tolerance=0.0,
        decrease_tolerance=0.0,
    )
    solver = _ipopt_solver(parameters, problem, tolerance)
    start = np.zeros(free) if initial_moves is None else np.asarray(initial_moves, dtype=float)
    values = np.concatenate([np.asarray(state, dtype=float), [previous_command], reference.ravel()])
    result = solver(x0=start, p=values)
    if not solver.stats()["success"]:
        raise RuntimeError(f"IPOPT reference solve failed: {solver.stats()['return_status']}")
    return np.asarray(result["x"]).ravel()
