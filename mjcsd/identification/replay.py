"""Open-loop replay of a flight log through the MuJoCo quadrotor: what the model predicts at each logged state.

An open-loop simulation driven by a log's rotor speeds drifts within a second (attitude and
velocity integrate every modelling error and the closed loop that held the real craft is not
there), so comparing its trajectory with the log would measure the drift, not the model.  What
is honestly comparable is the model's *instantaneous* output: at every logged sample the
MuJoCo state is set from the log ("teacher forcing") and `mj_forward` gives the accelerations
the model's forces and torques produce there, which are compared with what the craft measured
at that instant:

- the attitude from the log's quaternion (body FRD -> NED, flipped to MuJoCo's FLU / z-up) and
  the body rates from its gyro; position and linear velocity are immaterial to the model (no
  drag, no ground) and are set to a fixed point at rest;
- the thrust actuators' controls ``rotorN_thrust`` = the measured omega^2, from the raw ESC
  telemetry (``omegaUnfiltered``): the measurement closest to the rotor's physical speed; the
  firmware's filtered ``omega`` adds the firmware's filter lag.  Every other actuator
  (the lag terms, blade-damage loads) is held at zero;
- predicted: body angular acceleration (qacc's rotational part, which includes the rigid body's
  gyroscopic term) and the specific force at the centre of mass, f = R^T (a - g), both in body FRD;
- measured: the derivative of the gyro and the accelerometer, through the same zero-phase
  low-pass as the predictions (`mjcsd.identification.signals.lowpass`), in flight only.

Per axis: R^2 and NRMSE (`mjcsd.identification.regression`).  Because the accelerometer of some
logs is not aligned with the body (a rotated or tilted IMU, see `ThrustEstimate.thrust_axis`),
the per-axis comparisons are made only where the measured thrust axis is within
`ALIGNED_SENSOR_TILT_DEG` of body -z; the specific force along the measured thrust axis against
the predicted thrust per mass is compared on every log (it needs no frame).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from mjcsd.identification.airframe import ALIGNED_SENSOR_TILT_DEG
from mjcsd.identification.regression import nrmse, r_squared
from mjcsd.identification.signals import DEFAULT_CUTOFF_HZ, FlightSignals, derivative, in_flight_mask, lowpass
from mjcsd.maths.rotations import FLIP
from mjcsd.systems.quadrotor import BODY, ROOT_JOINT, THRUST_ACTUATORS

__all__ = ["ALIGNED_SENSOR_TILT_DEG", "ReplayResult", "predict", "replay"]

REPLAY_HEIGHT_M = 10.0  # where the body is put (above the visual floor; contacts are off anyway)


@dataclasses.dataclass(frozen=True)
class ReplayResult:
    """One log replayed through one model (see the module docstring)."""

    flight: str
    model: str
    sensor_aligned: bool
    thrust_axis_tilt_deg: float
    samples: int
    angular_acceleration: dict  # axis -> {"r2", "nrmse"}, body FRD (NaN where not sensor_aligned)
    specific_force: dict  # axis -> {"r2", "nrmse"}
    thrust_axis: dict  # {"r2", "nrmse", "mean_measured", "mean_predicted"} along the measured thrust axis
    series: dict  # time and low-passed measured / predicted series (for figures), in flight

    def rows(self) -> list[dict]:
        """Flat rows (one per quantity and axis) for a table."""
        out = []
        for quantity, block in (("angular_acceleration", self.angular_acceleration),
                                ("specific_force", self.specific_force)):
            for axis, metrics in block.items():
                out.append({"flight": self.flight, "model": self.model, "quantity": quantity, "axis": axis, **metrics})
        out.append({"flight": self.flight, "model": self.model, "quantity": "specific_force", "axis": "thrust",
                    "r2": self.thrust_axis["r2"], "nrmse": self.thrust_axis["nrmse"]})
        return out


def predict(model: mujoco.MjModel, flight: FlightSignals) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the model's body angular acceleration and specific force (both (n, 3), FRD).

    Contacts, constraints and sensors are switched off for the call (free flight: nothing but
    gravity and the rotors act) and restored afterwards."""
    saved = model.opt.disableflags
    model.opt.disableflags |= (mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
                               | mujoco.mjtDisableBit.mjDSBL_SENSOR)
    try:
        return _predict(model, flight)
    finally:
        model.opt.disableflags = saved


def _predict(model: mujoco.MjModel, flight: FlightSignals) -> tuple[np.ndarray, np.ndarray]:
    data = mujoco.MjData(model)
    actuator = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)  # noqa: E731
    thrust = np.array([actuator(name) for name in THRUST_ACTUATORS])
    if np.any(thrust < 0):
        raise ValueError(f"the model lacks the thrust actuators {THRUST_ACTUATORS}")
    joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ROOT_JOINT)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY)
    if joint < 0 or body < 0:
        raise ValueError(f"the model lacks the free joint {ROOT_JOINT!r} or body {BODY!r}")
    qpos_at, dof_at = int(model.jnt_qposadr[joint]), int(model.jnt_dofadr[joint])
    gravity = np.array(model.opt.gravity)
    # MuJoCo's body -> world quaternion is S q S of the log's FRD -> NED one: y and z negated.
    quaternions = flight.attitude * np.array([1.0, 1.0, -1.0, -1.0])
    rates = flight.body_rates * FLIP
    squares = flight.rotor_speed ** 2
    angular = np.empty((flight.n, 3))
    force = np.empty((flight.n, 3))
    data.ctrl[:] = 0.0
    if model.na:
        data.act[:] = 0.0
    for t in range(flight.n):
        data.qpos[qpos_at:qpos_at + 3] = (0.0, 0.0, REPLAY_HEIGHT_M)
        data.qpos[qpos_at + 3:qpos_at + 7] = quaternions[t]
        data.qvel[dof_at:dof_at + 6] = 0.0
        data.qvel[dof_at + 3:dof_at + 6] = rates[t]
        data.ctrl[thrust] = squares[t]
        mujoco.mj_forward(model, data)
        angular[t] = data.qacc[dof_at + 3:dof_at + 6]
        rotation = data.xmat[body].reshape(3, 3)
        force[t] = rotation.T @ (data.qacc[dof_at:dof_at + 3] - gravity)
    return angular * FLIP, force * FLIP


def _metrics(measured: np.ndarray, predicted: np.ndarray) -> dict:
    return {"r2": r_squared(measured, predicted), "nrmse": nrmse(measured, predicted)}


def replay(model: mujoco.MjModel, flight: FlightSignals, *, model_name: str,
           cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> ReplayResult:
    """Replay `flight` through `model` and compare (see the module docstring)."""
    fs = flight.sample_rate_hz
    flying = in_flight_mask(flight)
    if flying.sum() < 50:
        raise ValueError(f"{flight.name}: fewer than 50 in-flight samples to replay")
    angular, force = predict(model, flight)
    predicted_angular = lowpass(angular, fs, cutoff_hz)[flying]
    predicted_force = lowpass(force, fs, cutoff_hz)[flying]
    measured_angular = derivative(lowpass(flight.body_rates, fs, cutoff_hz), fs)[flying]
    measured_force = lowpass(flight.specific_force, fs, cutoff_hz)[flying]
    # The thrust axis as the accelerometer sees it: the mean measured specific-force direction in flight.
    axis = measured_force.mean(axis=0)
    axis /= np.linalg.norm(axis)
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, -axis[2]))))
    aligned = tilt <= ALIGNED_SENSOR_TILT_DEG
    nan = {"r2": float("nan"), "nrmse": float("nan")}
    angular_metrics = {name: (_metrics(measured_angular[:, j], predicted_angular[:, j]) if aligned else dict(nan))
                       for j, name in enumerate("pqr")}
    force_metrics = {name: (_metrics(measured_force[:, j], predicted_force[:, j]) if aligned else dict(nan))
                     for j, name in enumerate("xyz")}
    along_measured = measured_force @ axis
    along_predicted = -predicted_force[:, 2]  # the model's thrust acts along body -z
    thrust_metrics = {**_metrics(along_measured, along_predicted), "mean_measured": float(along_measured.mean()),
                      "mean_predicted": float(along_predicted.mean())}
    series = {"time_s": flight.time_s[flying], "angular_measured": measured_angular,
              "angular_predicted": predicted_angular, "force_measured": measured_force,
              "force_predicted": predicted_force}
    return ReplayResult(flight=flight.name, model=model_name, sensor_aligned=bool(aligned),
                        thrust_axis_tilt_deg=float(tilt), samples=int(flying.sum()),
                        angular_acceleration=angular_metrics, specific_force=force_metrics,
                        thrust_axis=thrust_metrics, series=series)
