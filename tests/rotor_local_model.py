"""Independent numpy integration of the paper's rotor-local quadrotor model (no MuJoCo).

This is the reference the MuJoCo plant is tested against, and a MuJoCo-free plant for testing
controllers.  It is written from the paper's equations (Section III-B-1), not from the plant code:

    V-dot     = R [0, 0, g]^T - Omega x V + (1/m) [0, 0, -sum_i kappa_i omega_i^2]^T   (appE_rtrlcl_model_F)
    Omega-dot = -I_v^-1 (Omega x I_v Omega) + I_v^-1 M_c omega^2                         (appE_rtrlcl_model_M)
    omega-dot = (omega_cmd - omega) / tau_i                                              (actuator model)

with the paper's M_c written out here from the paper (rows roll, pitch, yaw; columns rotors 1..4):

    [[-b k1, -b k2, +b k3, +b k4],
     [-b k1, +b k2, -b k3, +b k4],
     [ +nu1,  -nu2,  -nu3,  +nu4]]

and the loss of effectiveness kappa_dmg,i = lambda_i kappa_i (eq. loe), which leaves nu_i alone.
The paper does not write the kinematics; the standard ones are used: position derivative
p-dot = R^T V (NED), and the attitude quaternion q (scalar first, rotating body FRD vectors into
NED, so R^T is its rotation matrix) obeys q-dot = 1/2 q (x) [0, Omega].

State vector (17 numbers), in this order:
    [0:3]   position p, inertial NED [m]
    [3:6]   velocity V, body FRD [m/s] (the paper's V, not the NED velocity)
    [6:10]  attitude quaternion q = (w, x, y, z), body FRD -> NED
    [10:13] body rates Omega = (p, q, r), FRD [rad/s]
    [13:17] rotor speeds omega_1..4 [rad/s]

Integration: classic 4th-order Runge-Kutta (the paper's scheme) with the command held constant
over each step (zero-order hold), the quaternion renormalised after every step.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

POSITION = slice(0, 3)
VELOCITY_BODY = slice(3, 6)
QUATERNION = slice(6, 10)
BODY_RATES = slice(10, 13)
ROTOR_SPEEDS = slice(13, 17)
STATE_SIZE = 17


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body FRD -> NED) of a unit quaternion (w, x, y, z); this is the paper's R^T."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of ZYX Euler angles [rad] (yaw, then pitch, then roll)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def quaternion_to_euler(q: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) [rad] of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def torque_effectiveness_from_paper(params, loss_of_effectiveness=None) -> np.ndarray:
    """The paper's M_c (3 x 4) [N m s^2], typed in from the paper (not from the parameters module)."""
    lam = np.ones(4) if loss_of_effectiveness is None else np.asarray(loss_of_effectiveness, float)
    b = params.arm
    k1, k2, k3, k4 = params.thrust_coefficient * lam
    nu = params.yaw_coefficient
    return np.array([
        [-b * k1, -b * k2, +b * k3, +b * k4],
        [-b * k1, +b * k2, -b * k3, +b * k4],
        [+nu, -nu, -nu, +nu],
    ])


def hover_state(params, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    """State at rest in hover trim: level, yawed by `yaw`, four rotors at the hover speed."""
    state = np.zeros(STATE_SIZE)
    state[POSITION] = position
    state[QUATERNION] = euler_to_quaternion(0.0, 0.0, yaw)
    state[ROTOR_SPEEDS] = np.sqrt(params.mass * params.gravity / (4.0 * params.thrust_coefficient))
    return state


def derivative(state: np.ndarray, omega_cmd: np.ndarray, params,
               loss_of_effectiveness=None) -> np.ndarray:
    """Time derivative of the 17-number state under rotor-speed command `omega_cmd` [rad/s]."""
    state = np.asarray(state, float)
    velocity = state[VELOCITY_BODY]
    q = state[QUATERNION]
    rates = state[BODY_RATES]
    omega = state[ROTOR_SPEEDS]
    lam = np.ones(4) if loss_of_effectiveness is None else np.asarray(loss_of_effectiveness, float)
    kappa = params.thrust_coefficient * lam
    inertia = np.asarray(params.inertia, float)  # diagonal I_v
    body_to_ned = quaternion_to_rotation(q)  # R^T
    omega_squared = omega * omega

    velocity_dot = (body_to_ned.T @ np.array([0.0, 0.0, params.gravity])
                    - np.cross(rates, velocity)
                    + np.array([0.0, 0.0, -np.dot(kappa, omega_squared)]) / params.mass)
    torque = torque_effectiveness_from_paper(params, lam) @ omega_squared
    rates_dot = (torque - np.cross(rates, inertia * rates)) / inertia
    omega_dot = (np.asarray(omega_cmd, float) - omega) / params.motor_tau
    position_dot = body_to_ned @ velocity
    w, x, y, z = q
    p, qq, r = rates
    quaternion_dot = 0.5 * np.array([
        -x * p - y * qq - z * r,
        w * p + y * r - z * qq,
        w * qq + z * p - x * r,
        w * r + x * qq - y * p,
    ])
    return np.concatenate([position_dot, velocity_dot, quaternion_dot, rates_dot, omega_dot])


def rk4_step(state: np.ndarray, omega_cmd: np.ndarray, dt: float, params,
             loss_of_effectiveness=None) -> np.ndarray:
    """One classic RK4 step of length `dt` [s] with the command held; quaternion renormalised."""
    f = lambda s: derivative(s, omega_cmd, params, loss_of_effectiveness)  # noqa: E731
    k1 = f(state)
    k2 = f(state + 0.5 * dt * k1)
    k3 = f(state + 0.5 * dt * k2)
    k4 = f(state + dt * k3)
    new = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    new[QUATERNION] /= np.linalg.norm(new[QUATERNION])
    return new


def simulate(params, state0: np.ndarray,
             rotor_command: np.ndarray | Callable[[float, np.ndarray], np.ndarray],
             dt: float, steps: int, loss_of_effectiveness=None, substeps: int = 1) -> np.ndarray:
    """Integrate `steps` control periods of `dt` [s]; returns states, shape (steps + 1, 17).

    `rotor_command` is a (4,) array (held throughout), a (steps, 4) array (one row per period) or
    a function `(t, state) -> (4,)` called once per period.  Each period is split into `substeps`
    RK4 steps with the command held (zero-order hold, as a digital controller does).
    `loss_of_effectiveness` holds lambda_i in (0, 1] per rotor (None: healthy).
    """
    if steps < 0 or substeps < 1 or not dt > 0:
        raise ValueError("need steps >= 0, substeps >= 1 and dt > 0")
    states = np.empty((steps + 1, STATE_SIZE))
    states[0] = np.asarray(state0, float)
    if not callable(rotor_command):
        commands = np.asarray(rotor_command, float)
        if commands.shape == (4,):
            commands = np.broadcast_to(commands, (steps, 4))
        if commands.shape != (steps, 4):
            raise ValueError(f"rotor_command must be (4,) or ({steps}, 4), got {commands.shape}")
    h = dt / substeps
    for k in range(steps):
        state = states[k]
        command = rotor_command(k * dt, state) if callable(rotor_command) else commands[k]
        for _ in range(substeps):
            state = rk4_step(state, command, h, params, loss_of_effectiveness)
        states[k + 1] = state
    return states
