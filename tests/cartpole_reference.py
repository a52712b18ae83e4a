"""The paper's cart-pole equations of motion (Section III-A-3, with the destabilising amplifier
d), written once in numpy for the tests: independent of both MuJoCo (the plant) and CasADi (the
NMPC's internal model), which the tests hold against it."""

import math

import numpy as np

from mjcsd.parameters.cartpole import CartPoleParameters


def paper_accelerations(p: CartPoleParameters, z, u_act):
    """[xddot, thetaddot] solved from the paper's equations for z = [x, xdot, theta, thetadot]."""
    x, xdot, theta, thetadot = z
    M, m, l, I, c, b, g, d = (p.cart_mass, p.pole_mass, p.pole_length, p.pole_inertia,
                              p.pole_damping, p.cart_friction, p.gravity, p.destabilizing_amplifier)
    mass = np.array([[M + m, m * l * math.cos(theta)],
                     [m * l * math.cos(theta), I + m * l**2]])
    rhs = np.array([u_act - b * xdot + m * l * math.sin(theta) * thetadot**2,
                    -c * thetadot + m * l * g * math.sin(theta) * d])
    return np.linalg.solve(mass, rhs)


def paper_derivative(z, u_act, p: CartPoleParameters):
    """dz/dt for z = [x, xdot, theta, thetadot] under the cart force `u_act`."""
    xddot, thetaddot = paper_accelerations(p, z, u_act)
    return np.array([z[1], xddot, z[3], thetaddot])
