"""A synthetic flight log with known parameters: the MuJoCo quadrotor flown by a small attitude
controller with random motor steps, logged at 500 Hz with sensor noise, as `FlightSignals`.

Independent of the identification code: the craft is MuJoCo's rigid body under the thrust
actuators of `mjcsd.systems.quadrotor.load_model` (gravity, gyroscopic terms and all), the rotor
speeds follow the first-order motor model omega + tau omega-dot = w0 + a d + b sqrt(d) integrated
exactly at the physics rate (2 kHz), and the log is sampled from that state: gyro = body rates
(FRD) + noise, accelerometer = R^T (a - g) (FRD) + noise, rotor speeds + noise, the command d
and the attitude quaternion.  A PD law on roll, pitch and yaw rate plus a vertical-speed damper
holds the craft near hover; on top of it each rotor gets random steps (held 20-120 ms; +-0.06 of
the command for 3 s, the logs' learning phase, then +-0.008, their position hold), which is the
excitation the regressions need.  The first 0.3 s are a free fall (the logs' throw), so the
airborne mask finds its start as it does on the real logs.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjcsd.identification.signals import FlightSignals
from mjcsd.parameters.airframes import TUDELFT_3INCH
from mjcsd.systems.quadrotor import THRUST_ACTUATORS, load_model

PHYSICS_HZ = 2000.0
LOG_HZ = 500.0
# The motor model flown (its truth): idle w0, and a, b with k_ESC = a / (a + b) = 0.8 and a top
# speed w0 + a + b = 4800 rad/s (near what the real logs give).
MOTOR = {"w0": 500.0, "a": 0.8 * 4300.0, "b": 0.2 * 4300.0, "tau": 0.022}


def true_effectiveness(parameters=TUDELFT_3INCH) -> np.ndarray:
    """G1 (3 x 4) [rad/s^2 per rad^2/s^2] of `parameters`: M_c over the inertia."""
    return parameters.torque_effectiveness() / np.asarray(parameters.inertia)[:, None]


def _steady(d: np.ndarray) -> np.ndarray:
    return MOTOR["w0"] + MOTOR["a"] * d + MOTOR["b"] * np.sqrt(d)


def _command_for(omega: np.ndarray) -> np.ndarray:
    """d with w0 + a d + b sqrt(d) = omega (the positive root), clipped to [0, 1]."""
    a, b = MOTOR["a"], MOTOR["b"]
    x = (-b + np.sqrt(b * b + 4.0 * a * np.maximum(omega - MOTOR["w0"], 0.0))) / (2.0 * a)
    return np.clip(x * x, 0.0, 1.0)


def simulate(duration_s: float = 8.0, *, seed: int = 0, parameters=TUDELFT_3INCH, gyro_noise: float = 0.02,
             accelerometer_noise: float = 0.3, rotor_noise: float = 5.0, name: str = "synthetic") -> FlightSignals:
    rng = np.random.default_rng(seed)
    model = load_model(parameters, PHYSICS_HZ, damage_actuators=False, lag_actuators=False)
    data = mujoco.MjData(model)
    thrust = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in THRUST_ACTUATORS])
    data.qpos[:3] = (0.0, 0.0, 50.0)
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    mujoco.mj_forward(model, data)
    flip = np.array([1.0, -1.0, -1.0])
    substeps = int(PHYSICS_HZ / LOG_HZ)
    n = int(duration_s * LOG_HZ)
    decay = math.exp(-1.0 / (PHYSICS_HZ * MOTOR["tau"]))
    omega = np.full(4, MOTOR["w0"])
    # M_c pseudo-inverse: torque demand -> omega^2 changes (the controller's only model knowledge).
    mixer = np.linalg.pinv(np.vstack([parameters.torque_effectiveness(), np.full(4, parameters.thrust_coefficient)]))
    inertia = np.asarray(parameters.inertia)
    excitation = np.zeros(4)
    hold = np.zeros(4, int)
    log = {k: np.empty((n, m)) for k, m in (("gyro", 3), ("acc", 3), ("omega", 4), ("d", 4), ("quat", 4))}
    gravity = np.array(model.opt.gravity)
    for t in range(n):
        rates = data.qvel[3:6] * flip  # FRD
        quat_frd = data.qpos[3:7] * np.array([1.0, 1.0, -1.0, -1.0])
        w, x, y, z = quat_frd
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        velocity_down = -data.qvel[2]
        free_fall = t < int(0.3 * LOG_HZ)
        if free_fall:
            d = np.zeros(4)
        else:
            torque = inertia * np.array([-150.0 * roll - 20.0 * rates[0], -150.0 * pitch - 20.0 * rates[1], -10.0 * rates[2]])
            force = parameters.mass * (parameters.gravity + 4.0 * velocity_down)
            omega2 = mixer @ np.concatenate([torque, [force]])
            d = _command_for(np.sqrt(np.maximum(omega2, 0.0)))
            hold -= 1
            renew = hold <= 0
            # Strong steps for 3 s (the logs' learning phase), small ones after (position hold).
            amplitude = 0.06 if t < int(3.3 * LOG_HZ) else 0.008
            excitation[renew] = rng.uniform(-amplitude, amplitude, renew.sum())
            hold[renew] = rng.integers(10, 60, renew.sum())
            d = np.clip(d + excitation, 0.0, 1.0)
        # Log the state at the start of the period (the sensors sample before the command acts),
        # with the accelerations of that state and the rotor speeds it has.
        data.ctrl[thrust] = omega ** 2
        mujoco.mj_forward(model, data)
        rotation = data.xmat[1].reshape(3, 3)
        log["gyro"][t] = rates + gyro_noise * rng.standard_normal(3)
        log["acc"][t] = flip * (rotation.T @ (data.qacc[:3] - gravity)) + accelerometer_noise * rng.standard_normal(3)
        log["omega"][t] = omega + rotor_noise * rng.standard_normal(4)
        log["d"][t] = d
        log["quat"][t] = quat_frd
        steady = _steady(d)
        for _ in range(substeps):
            omega = steady + (omega - steady) * decay
            data.ctrl[thrust] = omega ** 2
            mujoco.mj_step(model, data)
    time = np.arange(n) / LOG_HZ
    return FlightSignals.from_arrays(name, time, resample=False, body_rates=log["gyro"], specific_force=log["acc"],
                                     motor_command=log["d"], rotor_speed=log["omega"], attitude=log["quat"])
