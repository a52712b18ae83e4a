"""The quadrotor's MuJoCo model: the MJCF names the code uses, the physics rates, `load_model`
(`assets/quadrotor/scene.xml` compiled with the airframe's numbers) and the rotors' gears and spin
signs.  Re-exported by `mjcsd.systems.quadrotor`, where they have always been.
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjcsd.assets import model_path
from mjcsd.parameters.quadrotor import QuadrotorParameters

SCENE_PATH = model_path("quadrotor")

# MJCF names used by code (ids are looked up once, in the constructor).
BODY = "quadrotor"
ROOT_JOINT = "root"
IMU_SITE = "imu"
ROTOR_SITES = ("rotor1", "rotor2", "rotor3", "rotor4")
ROTOR_PROPS = tuple(f"{site}_prop" for site in ROTOR_SITES)
ROTOR_HUBS = tuple(f"{site}_hub" for site in ROTOR_SITES)  # propeller plane, where the imbalance acts
ROTOR_ARMS = ("arm_rear_right", "arm_front_right", "arm_rear_left", "arm_front_left")  # drawing only
THRUST_ACTUATORS = tuple(f"{site}_thrust" for site in ROTOR_SITES)
THRUST_CROSS_ACTUATORS = tuple(f"{site}_thrust_cross" for site in ROTOR_SITES)
THRUST_SQUARE_ACTUATORS = tuple(f"{site}_thrust_square" for site in ROTOR_SITES)
IMBALANCE_ACTUATORS = tuple((f"{site}_imbalance_x", f"{site}_imbalance_y") for site in ROTOR_SITES)
MOMENT_ACTUATORS = tuple((f"{site}_moment_x", f"{site}_moment_y") for site in ROTOR_SITES)
HOVER_KEY = "hover"
CHASE_CAMERA = "chase"
WIDE_CAMERA = "wide"

# Physics rates [Hz].  Without vibration, one RK4 step per 4 ms control period is the paper's
# own scheme (Section III-B-2: 250 Hz, RK4) and, because omega(t)^2 is continuous inside the
# step (see above), it matches a finely integrated rotor-local model to ~0.2 mm over 3 s of
# random commands (500 Hz: ~0.01 mm; see tests and benchmarks).  A blade imbalance turns at
# ~176 Hz at hover, above the 125 Hz Nyquist rate of 250 Hz, so it needs ~23 substeps per
# revolution: 4 kHz.
PHYSICS_RATE_HZ = 250.0
PHYSICS_RATE_WITH_VIBRATION_HZ = 4000.0


def load_model(parameters: QuadrotorParameters = QuadrotorParameters(),
               physics_rate_hz: float = PHYSICS_RATE_HZ, *, damage_actuators=True,
               lag_actuators: bool = True, integrator: str = "RK4") -> mujoco.MjModel:
    """Compile `assets/quadrotor/scene.xml` with mass, inertia, rotor coefficients, tau and gravity from `parameters`.

    `damage_actuators`: True keeps every rotor's hub-load actuators (``rotorN_imbalance_x/_y``,
    ``rotorN_moment_x/_y``), False none, or a collection of rotor numbers (1..4) keeps only
    theirs: a flight without blade damage does not pay for them (about 20 % of `mj_step`,
    measured, though they only ever add zeros).  `lag_actuators` False leaves out the
    two filter actuators per rotor (``rotorN_thrust_cross/_square``), for a loop that sets the
    plain thrust actuator every substep instead (`mjcsd.flight`); `integrator` is MuJoCo's
    ("RK4", "Euler", "implicit", "implicitfast").
    """
    integrators = {"RK4": mujoco.mjtIntegrator.mjINT_RK4, "Euler": mujoco.mjtIntegrator.mjINT_EULER,
                   "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                   "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
    if integrator not in integrators:
        raise ValueError(f"integrator must be one of {sorted(integrators)}, got {integrator!r}")
    spec = mujoco.MjSpec.from_file(str(SCENE_PATH))
    spec.option.timestep = 1.0 / physics_rate_hz
    spec.option.gravity = [0.0, 0.0, -parameters.gravity]
    spec.option.integrator = integrators[integrator]
    if damage_actuators is True or damage_actuators is False:
        kept = (1, 2, 3, 4) if damage_actuators else ()
    else:
        kept = tuple(damage_actuators)
        if not set(kept) <= {1, 2, 3, 4}:
            raise ValueError(f"damage_actuators must be True, False or rotor numbers 1..4, got {damage_actuators!r}")
    removed = []
    for rotor in set((1, 2, 3, 4)) - set(kept):
        removed += list(IMBALANCE_ACTUATORS[rotor - 1] + MOMENT_ACTUATORS[rotor - 1])
    if not lag_actuators:
        removed += list(THRUST_CROSS_ACTUATORS + THRUST_SQUARE_ACTUATORS)
    for name in removed:
        spec.delete(spec.actuator(name))
    body = spec.body(BODY)
    body.mass = parameters.mass
    body.inertia = list(parameters.inertia)
    body.ipos = [0.0, 0.0, 0.0]
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    for i in range(4):
        gear = _rotor_gear(parameters, i, 1.0)
        spec.actuator(THRUST_ACTUATORS[i]).gear = gear
        if lag_actuators:
            for names in (THRUST_CROSS_ACTUATORS, THRUST_SQUARE_ACTUATORS):
                spec.actuator(names[i]).gear = gear
            spec.actuator(THRUST_CROSS_ACTUATORS[i]).dynprm[0] = parameters.motor_tau
            spec.actuator(THRUST_SQUARE_ACTUATORS[i]).dynprm[0] = parameters.motor_tau / 2.0
    _place_rotors(spec, parameters)
    key = spec.key(HOVER_KEY)
    ctrl = np.zeros(len(spec.actuators))
    ctrl[:4] = parameters.hover_rotor_speed() ** 2
    key.ctrl = ctrl
    return spec.compile()


def _place_rotors(spec, parameters: QuadrotorParameters) -> None:
    """Move each rotor's sites and drawn parts to the airframe's rotor positions.

    The MJCF body frame is forward-left-up, so an FRD position (x, y) sits at (x, -y).  The
    thrust site `rotorN` and the hub `rotorN_hub` (where a damaged blade's loads act) are
    physics; the arm, motor and propeller geoms are drawing only (massless).  For the paper's
    square layout this writes the positions the file already holds.
    """
    positions = parameters.rotor_positions_frd()
    for i, site_name in enumerate(ROTOR_SITES):
        x, y_left = float(positions[i, 0]), -float(positions[i, 1])
        for site in (spec.site(site_name), spec.site(ROTOR_HUBS[i])):
            site.pos = [x, y_left, site.pos[2]]
        for geom_name in (f"{site_name}_motor", ROTOR_PROPS[i]):
            geom = spec.geom(geom_name)
            geom.pos = [x, y_left, geom.pos[2]]
        arm = spec.geom(ROTOR_ARMS[i])
        arm.fromto = [0.0, 0.0, 0.0, x, y_left, 0.0]


def _rotor_gear(parameters: QuadrotorParameters, rotor_index: int, loss_of_effectiveness: float) -> list[float]:
    # Thrust lambda kappa along site z-up; yaw reaction s_i nu about z-down is -s_i nu about z-up.
    return [0.0, 0.0, loss_of_effectiveness * parameters.thrust_coefficient,
            0.0, 0.0, -parameters.rotor_yaw_signs[rotor_index] * parameters.yaw_torque_coefficient()]


def _spin_sign(parameters: QuadrotorParameters = QuadrotorParameters()) -> np.ndarray:
    """Spin direction of each rotor about body z-up (FLU), `QuadrotorParameters.spin_signs`.

    The air's drag torque on a rotor opposes its spin, so the reaction on the body (row 3 of M_c,
    sign s_i about z-down) points against the spin: the rotor turns at -s_i about z-down, which is
    +s_i about z-up.
    """
    return parameters.spin_signs()
