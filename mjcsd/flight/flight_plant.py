"""A compiled flight's plant: its MuJoCo model (compiled once, one copy per thread), the rotors'
actuator ids and gears, the damage's hub-load coefficients, the reference table and the reset
(`QuadrotorPlant.reset`'s), for both chains of `mjcsd.flight.loop.fly_compiled`.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import threading

import mujoco
import numpy as np

from mjcsd.parameters.quadrotor import QuadrotorParameters
from mjcsd.systems.quadrotor import (HOVER_KEY, IMBALANCE_ACTUATORS, MOMENT_ACTUATORS, THRUST_ACTUATORS,
                                     THRUST_CROSS_ACTUATORS, THRUST_SQUARE_ACTUATORS, BladeImbalance, _rotor_gear,
                                     _spin_sign, load_model, ned_to_world)
from mjcsd.trajectories import sample_table


@functools.lru_cache(maxsize=16)
def _base_model(parameters: QuadrotorParameters, physics_rate_hz: float, damage_actuators,
                lag_actuators: bool = True, integrator: str = "RK4") -> mujoco.MjModel:
    """The flight's model as the plant compiles it (sensors and constraints off)."""
    model = load_model(parameters, physics_rate_hz, damage_actuators=damage_actuators,
                       lag_actuators=lag_actuators, integrator=integrator)
    # As `QuadrotorPlant`: the paper's sensing is noise on the state, not MuJoCo's IMU sensors,
    # and free flight has no constraints.
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    return model


def _flight_model(parameters: QuadrotorParameters, physics_rate_hz: float, damage_actuators: tuple,
                  lag_actuators: bool = True, integrator: str = "RK4") -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A model and data the flights of this thread reuse (compiling the spec costs ~20 ms, a copy
    and a new MjData ~2 ms, a 20 s flight ~60 ms).  A flight changes nothing in the model but the
    thrust actuators' gears, which every flight sets at its reset, and resets the data from the
    keyframe; one pair per thread, so flights in threads never share one."""
    return _thread_flight_model(threading.get_ident(), parameters, physics_rate_hz, damage_actuators,
                                lag_actuators, integrator)


@functools.lru_cache(maxsize=32)
def _thread_flight_model(thread: int, parameters, physics_rate_hz, damage_actuators, lag_actuators, integrator):
    model = copy.copy(_base_model(parameters, physics_rate_hz, damage_actuators, lag_actuators, integrator))
    return model, mujoco.MjData(model)


@functools.lru_cache(maxsize=32)
def _reference_table(trajectory, steps: int, control_dt: float) -> np.ndarray:
    """The reference at t = k control_dt, k = 0..steps (`sample_table`), kept for the next flight
    of the same trajectory (a sweep flies each one with many seeds)."""
    table = sample_table(trajectory, control_dt * np.arange(steps + 1))
    table.flags.writeable = False
    return table


def _references(trajectory, steps: int, control_dt: float) -> np.ndarray:
    """`_reference_table`, or a fresh (read-only, like it) table for a trajectory that cannot be
    hashed; the kernels only read it."""
    try:
        return _reference_table(trajectory, steps, control_dt)
    except TypeError:
        table = sample_table(trajectory, control_dt * np.arange(steps + 1))
        table.flags.writeable = False
        return table


def _damage_coefficients(damage, parameters: QuadrotorParameters) -> np.ndarray:
    """(4, 3, 6) per-rotor hub-load coefficients (`mjcsd.flight.kernel` docstring) of `damage`."""
    coefficients = np.zeros((4, 3, 6))
    if damage is None:
        return coefficients
    if isinstance(damage, BladeImbalance):
        # A rotating mass imbalance: harmonic 1, force coefficient m_u r_u [kg m = N s^2], phase 0.
        coefficients[damage.rotor - 1, 0, 0] = damage.imbalance
        return coefficients
    from mjcsd.systems.blade_damage import BladeDamage

    if not isinstance(damage, BladeDamage):
        raise ValueError(f"damage must be a BladeImbalance or a BladeDamage, got {type(damage).__name__}")
    rotor_coefficients = np.asarray(damage.load_coefficients(parameters), dtype=float)
    if rotor_coefficients.shape != (3, 6) or not np.all(np.isfinite(rotor_coefficients)):
        raise ValueError(f"damage load coefficients must be a finite (3, 6) array, got {rotor_coefficients.shape}")
    coefficients[int(damage.rotor) - 1] = rotor_coefficients
    return coefficients


def damage_metadata(damage, parameters: QuadrotorParameters) -> dict:
    """Flat ``damage_*`` entries describing a `BladeDamage` or `BladeImbalance` (none for None)."""
    if damage is None:
        return {}
    if isinstance(damage, BladeImbalance):
        return {"damage_rotor": damage.rotor, "damage_imbalance_kg_m": damage.imbalance}
    return {f"damage_{key}": value for key, value in damage.describe(parameters).items()}


def _damaged_rotors(coefficients: np.ndarray) -> tuple:
    """The rotors (1-based) whose hub-load coefficients are not all 0: those with hub actuators."""
    return tuple(i + 1 for i in range(4) if np.any(coefficients[i, :, 0:3] != 0.0))


def _rotor_ids(model: mujoco.MjModel, damaged: tuple):
    """The kernels' actuator ids: `rotor_actuators` (4, 3) each rotor's thrust, cross and square
    actuators (-1 where the model has none), `lag_adr` (4, 2) the activation addresses of the
    cross and square ones (-1 without them), `damage_ids` (4, 4) the hub force x, y and moment
    x, y actuators of each damaged rotor (-1: none)."""
    actuator = functools.partial(mujoco.mj_name2id, model, mujoco.mjtObj.mjOBJ_ACTUATOR)
    rotor_actuators = np.array([[actuator(THRUST_ACTUATORS[i]), actuator(THRUST_CROSS_ACTUATORS[i]),
                                 actuator(THRUST_SQUARE_ACTUATORS[i])] for i in range(4)], dtype=np.int64)
    if np.all(rotor_actuators[:, 1:] >= 0):
        lag_adr = model.actuator_actadr[rotor_actuators[:, 1:]].astype(np.int64)
    else:
        lag_adr = np.full((4, 2), -1, dtype=np.int64)
    damage_ids = np.full((4, 4), -1, dtype=np.int64)
    for rotor in damaged:
        names = IMBALANCE_ACTUATORS[rotor - 1] + MOMENT_ACTUATORS[rotor - 1]
        damage_ids[rotor - 1] = [actuator(name) for name in names]
    return rotor_actuators, lag_adr, damage_ids


def _rotor_gears(config, parameters: QuadrotorParameters):
    """The rotors' (4, 6) gears healthy and with the config's fault, and whether the fault is on
    from the start."""
    lambdas = config.effectiveness_per_rotor()
    gear_healthy = np.array([_rotor_gear(parameters, i, 1.0) for i in range(4)])
    gear_fault = np.array([_rotor_gear(parameters, i, lambdas[i]) for i in range(4)])
    return gear_healthy, gear_fault, config.fault_start_s <= 0.0


def _reset_gear(config, gear_healthy: np.ndarray, gear_fault: np.ndarray) -> np.ndarray:
    """The gears of a fault on at the start, at the reset: the whole fault's, or on a ramp
    (`FlightConfig.fault_ramp_s` > 0) those of lambda(0) = 1, the healthy ones (as the plant's
    reset sets them)."""
    return gear_fault if config.fault_ramp_s <= 0.0 else gear_healthy


def _reset(model, data, references, rotor_actuators, gear_healthy, gear_fault, fault_active, hover_ctrl=None):
    """Reset as `QuadrotorPlant.reset` does: the hover keyframe at the reference's first position
    and yaw, at rest, the thrust actuators' gears of the start, (`hover_ctrl`: each plain thrust
    actuator's ctrl), then `mj_forward`."""
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOVER_KEY))
    data.qpos[0:3] = ned_to_world(references[0, 0:3])
    yaw = float(references[0, 12])
    data.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, -math.sin(yaw / 2))
    data.qvel[:] = 0.0
    for i in range(4):
        for actuator_id in rotor_actuators[i]:
            if actuator_id >= 0:
                model.actuator_gear[actuator_id] = gear_fault[i] if fault_active else gear_healthy[i]
    if hover_ctrl is not None:
        data.ctrl[rotor_actuators[:, 0]] = hover_ctrl
    mujoco.mj_forward(model, data)


@dataclasses.dataclass(frozen=True)
class FlightPlant:
    """A flight's MuJoCo model and data, reset (`build_plant`), with the kernels' actuator ids
    (`_rotor_ids`), the fault's gears and the reference table."""

    model: mujoco.MjModel
    data: mujoco.MjData
    rotor_actuators: np.ndarray
    lag_adr: np.ndarray
    damage_ids: np.ndarray
    gear_fault: np.ndarray
    references: np.ndarray
    fault_active: bool
    damaged: tuple

    def arguments(self, coefficients: np.ndarray, parameters: QuadrotorParameters) -> tuple:
        """The loop's leading arguments, model to spin signs (`mjcsd.flight.kernel.build_flight_loop`)."""
        model, data = self.model, self.data
        return (model._address, data._address, data.qpos, data.qvel, data.act, data.ctrl, data.warning.number,
                model.actuator_gear, self.rotor_actuators, self.lag_adr, self.damage_ids, self.gear_fault,
                coefficients, _spin_sign(parameters))


def build_plant(config, parameters: QuadrotorParameters, coefficients: np.ndarray, trajectory, steps: int,
                control_dt: float, physics_rate_hz: float, lag_actuators: bool = True, integrator: str = "RK4",
                hover_ctrl=None) -> FlightPlant:
    """The model with only the actuators this flight uses, reset as `QuadrotorPlant.reset` does
    (`_reset`; `hover_ctrl`: each plain thrust actuator's ctrl), for both chains."""
    damaged = _damaged_rotors(coefficients)
    model, data = _flight_model(parameters, physics_rate_hz, damaged, lag_actuators, integrator)
    rotor_actuators, lag_adr, damage_ids = _rotor_ids(model, damaged)
    gear_healthy, gear_fault, fault_active = _rotor_gears(config, parameters)
    references = _references(trajectory, steps, control_dt)
    _reset(model, data, references, rotor_actuators, gear_healthy, _reset_gear(config, gear_healthy, gear_fault),
           fault_active, hover_ctrl=hover_ctrl)
    return FlightPlant(model, data, rotor_actuators, lag_adr, damage_ids, gear_fault, references, fault_active,
                       damaged)
