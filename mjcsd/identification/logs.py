"""`FlightSignals` from a blackbox log read by `mjcsd.logs`: the fields identification needs, in FRD.

Fields (Indiflight's names): the gyro (``gyroADC``, or ``gyroADCafterRpm``), the accelerometer
(``accUnfiltered``; IMAV-2024-era logs write ``accADCafterRpm`` instead; ``accSmooth`` last),
``motor[0..3]`` (the reader gives the fraction of the header's ``motorOutput`` range: 0 at its
bottom, which the ESC runs as idle, 1 at its top), the rotor speeds ``omegaUnfiltered`` (raw
ESC telemetry, rad/s; ``omega`` is the firmware's filtered copy, kept beside it), the attitude
``quat`` (w, x, y, z, body FRD -> NED) and the in-flight RLS states ``motor_i_rls_x[0..3]``.

The RLS states are logged raw; Indiflight's learner (``src/main/flight/learner.c``) fits
1e-3 omega = X0 d + X1 sqrt(d) + X2 - 1e-4 X3 omega-dot and logs 1000 X, so the logged a, b, w0
are rad/s as they stand and tau = 0.1 X3 = raw / 1e4 seconds.  Its effectiveness learner fits the
increment of the rate derivative on 1e-5 2 omega delta-omega (G1) and 1e-3 delta-omega-dot (G2)
and logs 1000 X, in FRD: G1 = raw * 1e-8, G2 = raw * 1e-6 (``fx_{p,q,r}_rls_x[0..7]``, rotors 1..4
then 1..4).  ``extPos`` is the motion-capture position (NED, m), where logged.

Sensor frame, decided from the data, not the firmware's name: Betaflight logs its gyro and
accelerometer in the sensor frame forward-left-up (a level craft at rest reads +1 g on z), while
later Indiflight builds log forward-right-down (-1 g).  Thrust points along body up, so the mean
accelerometer z over the samples with the rotors above hover-ish speed is positive in FLU and
negative in FRD; an FLU log's y and z (gyro and accelerometer alike) are negated.  Checked on the
IROS 2024 logs (FLU): the gyro against the body rates derived from the firmware's FRD quaternion
gives gains +1.00, -1.00, -1.00 (LOG00260); the IMAV 2024 log LOG00472 reads -9.6 m/s^2 on z at
rest (FRD), but its IMU is mounted rotated (that flight learnt an unknown sensor orientation),
which `airframe.ThrustEstimate.axis_tilt_deg` and `replay` detect from the thrust axis.
"""

from __future__ import annotations

import numpy as np

from mjcsd.identification.signals import IN_FLIGHT_ROTOR_SPEED, FlightSignals
from mjcsd.logs import FlightLog

__all__ = ["ACCELEROMETER_FIELDS", "GYRO_FIELDS", "ROTOR_SPEED_FIELDS", "signals_from_log"]

GYRO_FIELDS = ("gyroADC", "gyroADCafterRpm")
ACCELEROMETER_FIELDS = ("accUnfiltered", "accADCafterRpm", "accSmooth")
ROTOR_SPEED_FIELDS = ("omegaUnfiltered", "omega")
RLS_TAU_SCALE = 1e-4  # [s] per logged unit of motor_i_rls_x[3] (see the module docstring)
RLS_G1_SCALE = 1e-8  # [rad/s^2 per rad^2/s^2] per logged unit of fx_{p,q,r}_rls_x[0..3]
RLS_G2_SCALE = 1e-6  # [-] per logged unit of fx_{p,q,r}_rls_x[4..7]


def _vector(log: FlightLog, base: str, count: int) -> np.ndarray:
    names = [f"{base}[{i}]" for i in range(count)]
    missing = [name for name in names if name not in log.fields]
    if missing:
        raise ValueError(f"{log.source}: the log has no field {missing[0]!r}")
    return np.column_stack([log.column(name) for name in names])


def sensor_frame(accelerometer: np.ndarray, spinning: np.ndarray) -> str:
    """"FLU" or "FRD": the log's sensor frame, read off the accelerometer's z over the samples with
    the rotors spinning (positive in FLU, negative in FRD; module docstring)."""
    return "FLU" if np.mean(accelerometer[spinning, 2]) > 0 else "FRD"


def signals_from_log(log: FlightLog, *, name: str | None = None, gyro_field: str = "gyroADC",
                     rotor_speed_field: str = "omegaUnfiltered", accelerometer_field: str | None = None) -> FlightSignals:
    """The identification signals of one blackbox log (see the module docstring)."""
    if gyro_field not in GYRO_FIELDS:
        raise ValueError(f"gyro_field must be one of {', '.join(GYRO_FIELDS)}, got {gyro_field!r}")
    if rotor_speed_field not in ROTOR_SPEED_FIELDS:
        raise ValueError(f"rotor_speed_field must be one of {', '.join(ROTOR_SPEED_FIELDS)}, got {rotor_speed_field!r}")
    if accelerometer_field is None:
        accelerometer_field = next((f for f in ACCELEROMETER_FIELDS if f"{f}[0]" in log.fields), ACCELEROMETER_FIELDS[0])
    elif accelerometer_field not in ACCELEROMETER_FIELDS:
        raise ValueError(f"accelerometer_field must be one of {', '.join(ACCELEROMETER_FIELDS)}, "
                         f"got {accelerometer_field!r}")
    gyro = _vector(log, gyro_field, 3)
    accelerometer = _vector(log, accelerometer_field, 3)
    rotor_speed = _vector(log, rotor_speed_field, 4)
    filtered_speed = _vector(log, "omega", 4)
    motor = _vector(log, "motor", 4)
    attitude = _vector(log, "quat", 4)
    spinning = rotor_speed.mean(axis=1) > IN_FLIGHT_ROTOR_SPEED
    if not spinning.any():
        raise ValueError(f"{log.source}: the rotors never spin above {IN_FLIGHT_ROTOR_SPEED:g} rad/s: no flight to identify")
    frame = sensor_frame(accelerometer, spinning)
    if frame == "FLU":
        flip = np.array([1.0, -1.0, -1.0])
        gyro, accelerometer = gyro * flip, accelerometer * flip
    estimates = None
    if all(f"motor_{m}_rls_x[{i}]" in log.fields for m in range(4) for i in range(4)):
        estimates = np.stack([np.column_stack([log.raw(f"motor_{m}_rls_x[{i}]").astype(float) for i in range(4)])
                              for m in range(4)], axis=1)
        estimates[:, :, 3] *= RLS_TAU_SCALE
    effectiveness = None
    if all(f"fx_{axis}_rls_x[{i}]" in log.fields for axis in "pqr" for i in range(8)):
        effectiveness = np.stack([np.column_stack([log.raw(f"fx_{axis}_rls_x[{i}]").astype(float) for i in range(8)])
                                  for axis in "pqr"], axis=1)
        effectiveness[:, :, :4] *= RLS_G1_SCALE
        effectiveness[:, :, 4:] *= RLS_G2_SCALE
    position = _vector(log, "extPos", 3) if "extPos[0]" in log.fields else None
    # Quaternion sign: q and -q are the same rotation; a continuous sign keeps interpolation sane.
    attitude = attitude * np.where(attitude[:, :1] < 0, -1.0, 1.0)
    time = np.asarray(log.time_s, float)
    keep = np.concatenate([[True], np.diff(time) > 0])  # a repeated stamp (a damaged frame) is dropped
    signals = {"body_rates": gyro, "specific_force": accelerometer, "motor_command": motor,
               "rotor_speed": rotor_speed, "attitude": attitude, "rotor_speed_filtered": filtered_speed,
               "motor_estimates": estimates, "effectiveness_estimates": effectiveness, "position": position}
    signals = {k: (v[keep] if isinstance(v, np.ndarray) else v) for k, v in signals.items()}
    if not np.all(np.isfinite(attitude[keep])) or np.any(np.linalg.norm(attitude[keep], axis=1) == 0):
        raise ValueError(f"{log.source}: the quaternion field is not finite or zero")
    label = name if name is not None else f"{log.source.rsplit('/', 1)[-1].split('.')[0]}"
    return FlightSignals.from_arrays(label, time[keep] - time[0], rotor_speed_field=rotor_speed_field,
                                     gyro_field=gyro_field, sensor_frame=frame, **signals)
