"""The 3-inch quadrotor as a MuJoCo plant: rotor dynamics, loss of effectiveness, blade imbalance, sensing.

`QuadrotorPlant` flies `assets/quadrotor/scene.xml` (which includes `quadrotor.xml`) at the
controller's rate (250 Hz, paper Section III-B-2) and reproduces the paper's rotor-local model
(eqs. appE_rtrlcl_model_F and appE_rtrlcl_model_M with first-order rotor speeds) in MuJoCo; a
test checks it against an independent RK4 integration of those equations.  On top of the paper
it offers rotor-speed limits, a per-rotor loss of thrust effectiveness that starts at a chosen
time, the rotating imbalance force of a damaged blade (off by default), the paper's measurement
noise and ESC-style rotor-speed telemetry.  Everything the controller sees is in the paper's
frames: inertial north-east-down (NED) and body forward-right-down (FRD).

How omega-dot = (omega_cmd - omega) / tau and thrust kappa omega^2 are realised in MuJoCo: over
a control period the command c is constant, so omega(t) = c + d exp(-t / tau) with
d = omega(0) - c, and omega^2 = c^2 + 2 c d exp(-t / tau) + d^2 exp(-2 t / tau).  Each rotor has
three site actuators, one per term (see the comment in `assets/quadrotor/quadrotor.xml`): a plain one with
ctrl = c^2 and two first-order `filter` actuators (time constants tau and tau / 2, ctrl 0) whose
activations are set to 2 c d and d^2 at the start of the period and then decay exactly as the
exponentials, integrated by MuJoCo's RK4 together with the body.  So the force inside a period
is the continuous omega(t)^2, not a held sample, and a whole period is one
`mj_step(nstep=k)` call with no Python work per substep.  The rotor speed itself is kept in
closed form (exact for a held command).  Loss of effectiveness lambda scales the thrust gear
kappa -> lambda kappa of all three actuators of the rotor (thrust and, through the site's
lever, roll and pitch moments); the yaw gear nu is unchanged (eq. loe scales kappa_i alone and
leaves nu_i, the yaw torque coefficient, as it is).

Frames: MuJoCo world x north, y west, z up, with its origin at the NED origin; body x forward,
y left, z up.  Both conversions to NED / FRD are the rotation S = diag(1, -1, -1) (a half turn
about x), so a NED/FRD vector is S times the MuJoCo one and R_ned_frd = S R_world_body S;
`ned_to_world` and `world_to_ned` convert arrays of points (for drawing paths in the scene).

Sensing (drawn once per control step from the generator handed to `reset`): white Gaussian
noise as in the paper (Section III-B-2) on each ZYX Euler angle (sigma 0.01 rad; the reported
rotation matrix is rebuilt from the noisy angles, so the two agree), on each NED velocity
component (0.01 m/s) and on each FRD body rate (0.009 rad/s); no position noise (the paper gives
none; `QuadrotorSensing.sigma_position` adds it).  Rotor speeds are reported as a bidirectional
DShot ESC does (`EscTelemetry`): the electrical period in microseconds with 0.5 us Gaussian
jitter, quantised to the protocol's 9-bit mantissa / 3-bit exponent (about 2.7 rad/s steps at
hover).  The true state is never noisy; `log_row` records both.  Optionally (`GyroFilter`, not
in the paper) the body rates are sampled at the physics rate and low-pass filtered before the
control-rate sample, as a flight controller's gyro path does, so that blade vibration above
125 Hz is attenuated instead of aliasing into the controller.  Sensing is not physics: these
are stages of a measurement chain (`mjcsd.systems.quadrotor_sensing`) the plant is given (or
builds from its `sensing`, `rotor_speed_noise` and `gyro_filter` options) and runs in order,
without knowing any of them by name.

The MJCF names, the physics rates and `load_model` are in `quadrotor_model`, the faults in
`quadrotor_faults`, the measurement stages in `quadrotor_sensing` (all re-exported here).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

# Rotations and the frame flip S live in mjcsd.maths.rotations (the controller uses them too);
# euler_from_rotation and rotation_from_euler are re-exported here, where they have always been.
from mjcsd.maths.rotations import FLIP as _FLIP  # S = diag(1, -1, -1): MuJoCo (z-up) <-> NED / FRD
from mjcsd.maths.rotations import (euler_from_quaternion, euler_from_rotation, flip_frame,  # noqa: F401
                                   flipped_quaternion, rotation_entries, rotation_from_euler,
                                   rotation_from_quaternion)
from mjcsd.parameters.quadrotor import (
    CONTROL_RATE_HZ,
    EscTelemetry,
    QuadrotorMeasurement,
    QuadrotorParameters,
    QuadrotorSensing,
    RotorLimits,
)
# The model's names and builders and the faults, re-exported here, where they have always been.
from mjcsd.systems.quadrotor_faults import (BladeImbalance, loss_of_effectiveness_vector,  # noqa: F401
                                            ramped_effectiveness)
from mjcsd.systems.quadrotor_model import (BODY, CHASE_CAMERA, HOVER_KEY, IMBALANCE_ACTUATORS,  # noqa: F401
                                           IMU_SITE, MOMENT_ACTUATORS, PHYSICS_RATE_HZ,
                                           PHYSICS_RATE_WITH_VIBRATION_HZ, ROOT_JOINT, ROTOR_ARMS, ROTOR_HUBS,
                                           ROTOR_PROPS, ROTOR_SITES, SCENE_PATH, THRUST_ACTUATORS,
                                           THRUST_CROSS_ACTUATORS, THRUST_SQUARE_ACTUATORS, WIDE_CAMERA,
                                           _place_rotors, _rotor_gear, _spin_sign, load_model)
# The measurement chain's stages; GyroFilter is re-exported here, where it has always been.
from mjcsd.systems.quadrotor_sensing import (EscTelemetryStage, GyroFilter, MeasurementStage,  # noqa: F401
                                             paper_chain)

def ned_to_world(points) -> np.ndarray:
    """NED points or vectors [m] (shape (..., 3)) -> MuJoCo world coordinates (x north, y west, z up).

    The map is S = diag(1, -1, -1) (a half turn about north); both frames share the origin, so
    it holds for positions, velocities and forces alike.  Returns a new float array.
    """
    return flip_frame(points, "points")


def world_to_ned(points) -> np.ndarray:
    """MuJoCo world coordinates (x north, y west, z up) (shape (..., 3)) -> NED; the inverse of `ned_to_world`."""
    return flip_frame(points, "points")


class QuadrotorPlant:
    """The quadrotor stepped at the control rate; measurements in NED / FRD.

    Parameters
    ----------
    parameters : the paper's physical parameters.
    sensing : white measurement noise (the paper's sigma_att, sigma_vel, sigma_rate).
    rotor_limits : commands are clipped to [omega_min, omega_max] (not in the paper).
    loss_of_effectiveness : lambda_i in (0, 1] per rotor (eq. loe), active from `fault_start_s`.
    fault_start_s : time [s] the blade damage happens (loss of effectiveness and imbalance
        together); it takes effect at the first control period that starts at or after it
        (0: from the start).
    fault_ramp_s : the loss of effectiveness grows linearly over this time [s] from
        `fault_start_s` on (`ramped_effectiveness`, evaluated at the start of each control
        period and held over it); 0 (default): a step at `fault_start_s`.
    vibration : a `BladeImbalance`, or None (default: no imbalance, as in the paper).
    physics_rate_hz : MuJoCo RK4 rate, an integer multiple of the control rate; default
        `PHYSICS_RATE_HZ` (250 Hz, one RK4 step per period) without vibration, `PHYSICS_RATE_WITH_VIBRATION_HZ` (4 kHz) with.
    rotor_speed_noise : an `EscTelemetry` (default: DShot period quantisation and 0.5 us jitter)
        or None for exact rotor-speed measurements.
    gyro_filter : a `GyroFilter`, or None (default, the paper's point samples).  With one the
        body rates (and, if asked, the velocity) are sampled after every physics substep and
        filtered there, which steps MuJoCo one substep per call (slower); the physics rate then
        defaults to `PHYSICS_RATE_WITH_VIBRATION_HZ` (4 kHz, a flight controller's gyro rate)
        with or without vibration.  The true state (and `log_row`'s) is never filtered;
        `log_row` adds the filter's outputs as ``body_rates_filtered`` (and
        ``velocity_filtered_ned``).  It does not change the physics.
    measurement : the measurement chain as stages (`mjcsd.systems.quadrotor_sensing`), in
        place of `sensing`, `rotor_speed_noise` and `gyro_filter` (which then must be left at
        their defaults or None); None (default): `paper_chain` of those three.  A stage that
        samples at the physics rate sets the default physics rate as `gyro_filter` does, and
        must have been built for the plant's physics rate.

    The plant knows no stage by name: it builds the true state's reading, draws the step's
    noise once and hands both to its stages in order (`mjcsd.systems.quadrotor_sensing`).
    """

    control_dt: float = 1.0 / CONTROL_RATE_HZ

    def __init__(self, parameters: QuadrotorParameters = QuadrotorParameters(), *,
                 sensing: QuadrotorSensing = QuadrotorSensing(),
                 rotor_limits: RotorLimits | None = RotorLimits(),
                 loss_of_effectiveness=(1.0, 1.0, 1.0, 1.0),
                 fault_start_s: float = 0.0,
                 fault_ramp_s: float = 0.0,
                 vibration: BladeImbalance | None = None,
                 physics_rate_hz: float | None = None,
                 rotor_speed_noise: EscTelemetry | None = EscTelemetry(),
                 gyro_filter: GyroFilter | None = None,
                 measurement=None) -> None:
        lambdas = _checked_fault(loss_of_effectiveness, fault_start_s, fault_ramp_s)
        measurement = _checked_measurement(measurement, sensing, rotor_speed_noise, gyro_filter)
        physics_rate_hz, substeps = _physics_rate(physics_rate_hz, vibration, gyro_filter, measurement)
        self.parameters = parameters
        self.rotor_limits = rotor_limits
        self.loss_of_effectiveness = lambdas
        self.fault_start_s = float(fault_start_s)
        self.fault_ramp_s = float(fault_ramp_s)
        self.vibration = vibration
        self.physics_rate_hz = float(physics_rate_hz)
        self.substeps = substeps
        if measurement is None:
            # Raises if a gyro filter's cut-off is past the physics rate's Nyquist rate.
            measurement = paper_chain(sensing, rotor_speed_noise, gyro_filter, self.physics_rate_hz)
        for stage in measurement:
            rate = getattr(stage, "physics_rate_hz", None)
            if stage.substep_sampling and rate is not None and rate != self.physics_rate_hz:
                raise ValueError(f"a measurement stage built for {rate!r} Hz cannot sample a "
                                 f"{self.physics_rate_hz!r} Hz physics")
        self.measurement = measurement

        self.model = load_model(parameters, self.physics_rate_hz,
                                damage_actuators=() if vibration is None else (vibration.rotor,))
        # The paper's sensing is noise on the state, not an IMU: skip the IMU sensors (a quarter
        # of the step's cost).  Clear the flag to read body_gyro / body_linacc / body_quat.
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
        # Free flight has no constraints (contacts are off in the scene): skip the solver's setup.
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
        self.data = mujoco.MjData(self.model)
        self._bind_model(parameters, vibration)
        # Substep midpoints t and the rotor response's e^(-t / tau), 1 - e^(-t / tau) there.
        t_mid = (np.arange(self.substeps) + 0.5) * (self.control_dt / self.substeps)
        decay_mid = np.exp(-t_mid / parameters.motor_tau)
        self._substep_times = (t_mid, decay_mid, 1.0 - decay_mid)
        self._decay = math.exp(-self.control_dt / parameters.motor_tau)
        self._one_minus_decay = 1.0 - self._decay
        self._rng = np.random.default_rng(0)
        self.reset(self._rng)

    def _bind_model(self, parameters: QuadrotorParameters, vibration: BladeImbalance | None) -> None:
        """Every MuJoCo id and MjData view a step uses, looked up once here, so a step does none."""
        actuator = lambda name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)  # noqa: E731
        self._thrust_ids = np.array([actuator(n) for n in THRUST_ACTUATORS])
        self._thrust_ctrl = _as_slice(self._thrust_ids)
        self._cross_ids = np.array([actuator(n) for n in THRUST_CROSS_ACTUATORS])
        self._square_ids = np.array([actuator(n) for n in THRUST_SQUARE_ACTUATORS])
        self._cross_act = _as_slice(self.model.actuator_actadr[self._cross_ids])
        self._square_act = _as_slice(self.model.actuator_actadr[self._square_ids])
        self._hover_key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, HOVER_KEY)
        # Views into MjData (its arrays keep their memory for the plant's life), so a step
        # writes and reads them with no lookups or copies.
        data = self.data
        if not all(isinstance(i, slice) for i in (self._thrust_ctrl, self._cross_act, self._square_act)):
            raise RuntimeError("assets/quadrotor/quadrotor.xml must list each kind of thrust actuator in rotor order")
        self._ctrl_thrust = data.ctrl[self._thrust_ctrl]
        self._act_cross = data.act[self._cross_act]
        self._act_square = data.act[self._square_act]
        self._qpos, self._qvel, self._act = data.qpos, data.qvel, data.act
        self._qpos_position, self._qvel_linear, self._qvel_angular = data.qpos[0:3], data.qvel[0:3], data.qvel[3:6]
        self._warnings = data.warning.number
        self._spin = _spin_sign(parameters)
        if vibration is not None:
            self._imbalance_ids = np.array([actuator(n) for n in IMBALANCE_ACTUATORS[vibration.rotor - 1]])
            imbalance_ctrl = _as_slice(self._imbalance_ids)
            if not isinstance(imbalance_ctrl, slice):
                raise RuntimeError("assets/quadrotor/quadrotor.xml must list each rotor's imbalance_x before its imbalance_y")
            self._imbalance_ctrl = data.ctrl[imbalance_ctrl]  # (x, y) view

    @property
    def measurement(self) -> tuple[MeasurementStage, ...]:
        """The measurement chain's stages, in order (`mjcsd.systems.quadrotor_sensing`)."""
        return self._stages

    @measurement.setter
    def measurement(self, stages) -> None:
        self._stages = tuple(stages)
        self._substep_stages = tuple(stage for stage in self._stages if stage.substep_sampling)
        # One standard-normal draw per step for the whole chain (each stage's share in order).
        self._noise_size = sum(stage.noise_size for stage in self._stages)

    def _stage_attribute(self, name: str):
        """`name` of the first stage that has it (e.g. a WhiteNoiseStage's `sensing`), else None."""
        return next((getattr(stage, name) for stage in self._stages if hasattr(stage, name)), None)

    @property
    def sensing(self) -> QuadrotorSensing | None:
        """The white-noise stage's `QuadrotorSensing` (None: no such stage)."""
        return self._stage_attribute("sensing")

    @property
    def gyro_filter(self) -> GyroFilter | None:
        """The gyro low-pass stage's filter, fixed at construction (it sets the physics rate); None: off."""
        return self._stage_attribute("gyro_filter")

    @property
    def rotor_limits(self) -> RotorLimits | None:
        """Commands are clipped to [omega_min, omega_max]; None: no limits."""
        return self._rotor_limits

    @rotor_limits.setter
    def rotor_limits(self, limits: RotorLimits | None) -> None:
        self._rotor_limits = limits

    @property
    def rotor_speed_noise(self) -> EscTelemetry | None:
        """The ESC telemetry stage's model of the rotor-speed measurement; None: exact speeds."""
        return self._stage_attribute("telemetry")

    @rotor_speed_noise.setter
    def rotor_speed_noise(self, telemetry: EscTelemetry | None) -> None:
        """Replace (or, with None, remove) the ESC telemetry stage; a new one goes last."""
        stages = [stage for stage in self._stages if not isinstance(stage, EscTelemetryStage)]
        if telemetry is not None:
            stages.append(EscTelemetryStage(telemetry))
        self.measurement = stages

    # ----------------------------------------------------------------- episode interface

    def reset(self, rng: np.random.Generator, *, position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> None:
        """Start level at `position` (NED) [m] with heading `yaw` [rad], at rest, rotors at hover speed."""
        self._rng = rng
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._hover_key)
        self.data.qpos[0:3] = ned_to_world(position)
        # A heading yaw about z-down is a turn of -yaw about the world's z-up.
        self.data.qpos[3:7] = (math.cos(yaw / 2), 0.0, 0.0, -math.sin(yaw / 2))
        self.data.qvel[:] = 0.0
        self.time = 0.0
        hover = self.parameters.hover_rotor_speed()
        self._rotor_speeds = np.full(4, hover)
        self._rotor_angles = np.zeros(4)
        self._command = np.full(4, hover)
        self._fault_active = None
        self._apply_fault(self.fault_start_s <= 0.0)
        mujoco.mj_forward(self.model, self.data)
        qvel = self._qvel.tolist()
        for stage in self._stages:
            stage.reset(qvel)
        self._measure()

    def observe(self) -> QuadrotorMeasurement:
        """The noisy measurement of the current state (NED / FRD).

        The noise is drawn once per control step (at the end of `step` and in `reset`), so
        repeated calls return the same measurement; each step makes fresh arrays (views of one
        new buffer, so writing into one field of a measurement never touches the plant).
        """
        return self._measurement

    def step(self, rotor_speed_command: np.ndarray) -> None:
        """Advance one control period with the commanded rotor speeds [rad/s] held (clipped to the limits)."""
        # (The compiled flight loop, `mjcsd.flight`, does the same operations in the same order,
        # so the two agree to the bit; this is the readable reference.)
        command = np.array(rotor_speed_command, dtype=float).reshape(4)
        limits = self._rotor_limits
        if limits is not None:  # (a NaN command stays NaN)
            command = np.minimum(np.maximum(command, limits.omega_min), limits.omega_max)
        self._command = command
        if not self._fault_active and self.time >= self.fault_start_s - 1e-9:
            self._apply_fault(True)
        elif self._fault_active and self.fault_ramp_s > 0.0:
            self._set_gears(self._effectiveness_now())
        offset = self._rotor_speeds - command  # d = omega(0) - c
        self._ctrl_thrust[:] = command * command
        self._act_cross[:] = 2.0 * command * offset
        self._act_square[:] = offset * offset
        vibrating = self.vibration is not None and self._fault_active
        if self._substep_stages:
            self._step_sampled(self._imbalance_forces(command, offset) if vibrating else None)
        elif vibrating:
            self._step_with_imbalance(command, offset)
        else:
            mujoco.mj_step(self.model, self.data, self.substeps)
        self._rotor_speeds = command + offset * self._decay
        # phi-dot = spin * omega integrates in closed form over the period:
        # phi += spin (c dt + d tau (1 - e^(-dt / tau))).
        tau = self.parameters.motor_tau
        self._rotor_angles = (self._rotor_angles + self._spin * (command * self.control_dt
                                                                 + offset * tau * self._one_minus_decay)
                              ) % (2.0 * math.pi)
        self.time += self.control_dt
        self._measure()

    def log_row(self) -> dict:
        """True state, measurement and command after the last step (vectors as arrays)."""
        state = np.array(self._true_state)
        row = {
            "position_ned": state[0:3],
            "velocity_ned": state[3:6],
            "euler": state[6:9],
            "body_rates": state[9:12],
            "rotor_speeds": self._rotor_speeds.copy(),
            "rotor_speeds_measured": self._measurement.rotor_speeds.copy(),
            "rotor_commands": self._command.copy(),
            "rotor_angles": self._rotor_angles.copy(),
            "qpos": self._qpos.copy(),
        }
        for stage in self._stages:
            row.update(stage.log_row())
        return row

    def monitored(self) -> np.ndarray:
        """The four measured rotor speeds [rad/s] (the paper's AC1 signal, Section III-B-3)."""
        return self._measurement.rotor_speeds.copy()

    def numerics_ok(self) -> bool:
        """False once the state is NaN/inf or MuJoCo has raised any warning (e.g. bad QACC)."""
        finite = all(np.isfinite(values).all() for values in (self._qpos, self._qvel, self._act, self._rotor_speeds))
        return bool(finite) and not self._warnings.any()

    # ----------------------------------------------------------------- true state (NED / FRD)

    @property
    def position_ned(self) -> np.ndarray:
        """Position [m], NED."""
        return _FLIP * self._qpos_position

    @property
    def velocity_ned(self) -> np.ndarray:
        """Velocity [m/s], NED (MuJoCo's free-joint linear velocity is in the world frame)."""
        return _FLIP * self._qvel_linear

    @property
    def rotation(self) -> np.ndarray:
        """Rotation matrix body FRD -> NED (the paper's R is its transpose)."""
        return rotation_from_quaternion(*flipped_quaternion(*self._qpos.tolist()[3:7]))

    @property
    def quaternion(self) -> np.ndarray:
        """Attitude quaternion (w, x, y, z), body FRD -> NED."""
        qpos = self._qpos.tolist()
        return np.array([qpos[3], qpos[4], -qpos[5], -qpos[6]])

    @property
    def euler(self) -> np.ndarray:
        """Roll, pitch, yaw (ZYX) [rad] of the FRD body in NED."""
        return np.array(euler_from_quaternion(*flipped_quaternion(*self._qpos.tolist()[3:7])))

    @property
    def body_rates(self) -> np.ndarray:
        """Omega = (p, q, r) [rad/s], FRD (MuJoCo's free-joint angular velocity is in the body frame)."""
        return _FLIP * self._qvel_angular

    @property
    def rotor_speeds(self) -> np.ndarray:
        """True rotor speeds omega_i [rad/s]."""
        return self._rotor_speeds.copy()

    @property
    def rotor_angles(self) -> np.ndarray:
        """Rotor angles phi_i [rad] in [0, 2 pi), about body z-up, in each rotor's spin direction."""
        return self._rotor_angles.copy()

    @property
    def rotor_commands(self) -> np.ndarray:
        """The last (clipped) rotor-speed command [rad/s]."""
        return self._command.copy()

    @property
    def active_loss_of_effectiveness(self) -> np.ndarray:
        """lambda_i in force over the current control period (ones before `fault_start_s`; on a
        ramp, the value set at the period's start)."""
        return np.array(self._lambdas_now)

    # ----------------------------------------------------------------- internals

    def _effectiveness_now(self) -> list[float]:
        """lambda_i of the fault at the plant's clock (`ramped_effectiveness`)."""
        return [ramped_effectiveness(float(value), self.fault_start_s, self.fault_ramp_s, self.time)
                for value in self.loss_of_effectiveness]

    def _apply_fault(self, active: bool) -> None:
        if active == self._fault_active:
            return
        self._set_gears(self._effectiveness_now() if active else [1.0] * 4)
        self._fault_active = active

    def _set_gears(self, lambdas) -> None:
        """The thrust actuators' gears of the effectiveness `lambdas` (all three per rotor)."""
        self._lambdas_now = tuple(lambdas)
        for i in range(4):
            gear = _rotor_gear(self.parameters, i, lambdas[i])
            for ids in (self._thrust_ids, self._cross_ids, self._square_ids):
                self.model.actuator_gear[ids[i]] = gear

    def _step_with_imbalance(self, command: np.ndarray, offset: np.ndarray) -> None:
        """Substep loop with the imbalance force set per substep (its mean over the substep)."""
        model, data, ctrl = self.model, self.data, self._imbalance_ctrl
        for force_x, force_y in self._imbalance_forces(command, offset):
            ctrl[0] = force_x
            ctrl[1] = force_y
            mujoco.mj_step(model, data)

    def _imbalance_forces(self, command: np.ndarray, offset: np.ndarray) -> list[tuple[float, float]]:
        """In-plane imbalance force (x, y) [N] for each substep of the coming period."""
        rotor = self.vibration.rotor - 1
        tau = self.parameters.motor_tau
        h = self.control_dt / self.substeps
        c, d, spin = command[rotor], offset[rotor], self._spin[rotor]
        t_mid, decay_mid, rise_mid = self._substep_times
        omega_mid = c + d * decay_mid
        phi_mid = self._rotor_angles[rotor] + spin * (c * t_mid + d * tau * rise_mid)
        # Mean of (cos phi, sin phi) over a substep in which phi advances by omega h: sinc factor.
        half_turn = 0.5 * omega_mid * h
        amplitude = self.vibration.imbalance * omega_mid ** 2 * np.sinc(half_turn / np.pi)
        return list(zip((amplitude * np.cos(phi_mid)).tolist(), (amplitude * np.sin(phi_mid)).tolist()))

    def _step_sampled(self, forces: np.ndarray | None) -> None:
        """One period substep by substep, feeding the physics-rate stages after each substep."""
        model, data, stages = self.model, self.data, self._substep_stages
        for k in range(self.substeps):
            if forces is not None:
                self._imbalance_ctrl[0], self._imbalance_ctrl[1] = forces[k]
            mujoco.mj_step(model, data)
            qvel = self._qvel.tolist()
            for stage in stages:
                stage.sample(qvel)

    def _measure(self) -> None:
        """Run the measurement chain on this step's true state; cache the true state for `log_row`.

        Written on Python floats: the ~30 tiny numpy operations it replaces cost more than the
        physics step itself.
        """
        qpos = self._qpos.tolist()
        qvel = self._qvel.tolist()
        north, west, up = qpos[0:3]
        vn, vw, vu = qvel[0:3]
        roll, pitch, yaw = euler_from_quaternion(*flipped_quaternion(*qpos[3:7]))
        # The reading (`quadrotor_sensing.READING_FIELDS`): true state, then the true rotor speeds.
        reading = [north, -west, -up, vn, -vw, -vu, roll, pitch, yaw, qvel[3], -qvel[4], -qvel[5],
                   *self._rotor_speeds.tolist()]
        self._true_state = tuple(reading[0:12])
        # The whole step's noise in one draw (see `measurement`); a Generator's normals do not
        # depend on how they are batched, so this is the stream of separate draws.
        noise = self._rng.standard_normal(self._noise_size).tolist()
        start = 0
        for stage in self._stages:
            stage.apply(reading, noise[start:start + stage.noise_size])
            start += stage.noise_size
        # One fresh array per step, handed out as views: cheaper than six small arrays.  The
        # rotation matrix is rebuilt from the measured angles, so the two agree.
        values = np.array([*reading, *rotation_entries(reading[6], reading[7], reading[8])])
        self._measurement = QuadrotorMeasurement(
            time=self.time, position=values[0:3], velocity=values[3:6], euler=values[6:9],
            body_rates=values[9:12], rotor_speeds=values[12:16], rotation=values[16:25].reshape(3, 3))


def _checked_fault(loss_of_effectiveness, fault_start_s, fault_ramp_s) -> np.ndarray:
    """`QuadrotorPlant`'s fault options checked: lambda per rotor as a (4,) float array."""
    lambdas = np.asarray(loss_of_effectiveness, dtype=float)
    if lambdas.shape != (4,) or not np.all((lambdas > 0) & (lambdas <= 1)):
        raise ValueError(f"loss_of_effectiveness must be four numbers in (0, 1], got {loss_of_effectiveness!r}")
    if not (math.isfinite(fault_start_s) and fault_start_s >= 0):
        raise ValueError(f"fault_start_s must be >= 0, got {fault_start_s!r}")
    if not (math.isfinite(fault_ramp_s) and fault_ramp_s >= 0):
        raise ValueError(f"fault_ramp_s must be >= 0, got {fault_ramp_s!r}")
    return lambdas


def _checked_measurement(measurement, sensing, rotor_speed_noise, gyro_filter):
    """`QuadrotorPlant`'s `measurement` as a tuple of stages, or None (the plant builds the
    paper chain from `sensing`, `rotor_speed_noise` and `gyro_filter`, which a given chain excludes)."""
    if measurement is None:
        return None
    measurement = tuple(measurement)
    if not all(isinstance(stage, MeasurementStage) for stage in measurement):
        raise ValueError("measurement must be a sequence of measurement stages")
    if gyro_filter is not None or sensing != QuadrotorSensing() or rotor_speed_noise not in (None, EscTelemetry()):
        raise ValueError("give either measurement stages or sensing/rotor_speed_noise/gyro_filter, not both")
    return measurement


def _physics_rate(physics_rate_hz, vibration, gyro_filter, measurement) -> tuple[float, int]:
    """The plant's physics rate [Hz] as given, or its default (250 Hz; 4 kHz with vibration or a
    stage that samples every substep), and the substeps per control period (a whole number)."""
    samples_substeps = (gyro_filter is not None if measurement is None
                        else any(stage.substep_sampling for stage in measurement))
    if physics_rate_hz is None:
        physics_rate_hz = (PHYSICS_RATE_HZ if vibration is None and not samples_substeps
                           else PHYSICS_RATE_WITH_VIBRATION_HZ)
    substeps = physics_rate_hz / CONTROL_RATE_HZ
    if not (math.isfinite(substeps) and substeps >= 1 and abs(substeps - round(substeps)) < 1e-9):
        raise ValueError(
            f"physics_rate_hz must be a multiple of the {CONTROL_RATE_HZ:g} Hz control rate, got {physics_rate_hz!r}")
    return physics_rate_hz, int(round(substeps))


def _as_slice(indices: np.ndarray) -> slice | np.ndarray:
    """A slice for consecutive indices (cheaper to assign through), else the indices."""
    indices = np.asarray(indices)
    if len(indices) and np.all(np.diff(indices) == 1):
        return slice(int(indices[0]), int(indices[-1]) + 1)
    return indices


