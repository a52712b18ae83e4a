"""Replay the flight controller's position estimate on a real log: which estimator did the craft fly?

The real craft's position loop flies an estimate (`mjcsd.systems.estimator`), and its blackbox
logs it (``pos``, ``vel``) beside the motion capture it was corrected with (``extPos``,
``extVel``).  `replay` runs the testbed's estimator kernels on a log's own inputs -- the
low-passed accelerometer ``accSmooth`` (specific force, body FRD), the attitude ``quat`` and
each new motion-capture message (``extPos`` where it changes) at the log's own sample instants
-- and compares what comes out with what the firmware logged.  A configuration of the estimator
that reproduces the logged ``pos`` far better than the motion capture itself does (the
`held_rms_m` baseline: the last message held) is evidence that the craft flew that estimator;
two configurations can be told apart by how close each comes.

What the replay cannot see: the firmware's estimate of the attitude (the log's ``quat`` is used
as given), messages whose position repeats to the log's 1 mm (they are not detected as new),
and the delay of a message (taken as 0, as the firmware's update does).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjcsd.identification.logs import _vector, sensor_frame
from mjcsd.identification.signals import IN_FLIGHT_ROTOR_SPEED
from mjcsd.logs._model import FlightLog
from mjcsd.maths.rotations import rotation_from_quaternion
from mjcsd.systems import estimator as kernels

_FLU = np.array([1.0, -1.0, -1.0])  # FRD <-> FLU: y and z negated


@dataclasses.dataclass(frozen=True)
class EstimatorReplay:
    """One log replayed through one estimator configuration (arrays over the in-flight samples)."""

    source: str
    time_s: np.ndarray  # (n,)
    estimate_position: np.ndarray  # (n, 3) NED [m], the replay's
    estimate_velocity: np.ndarray  # (n, 3) NED [m/s]
    logged_position: np.ndarray  # (n, 3) the firmware's ``pos``
    logged_velocity: np.ndarray  # (n, 3) ``vel``
    mocap_position: np.ndarray  # (n, 3) ``extPos`` as logged (held between messages)
    messages: int  # motion-capture messages detected in flight

    def rms_m(self) -> np.ndarray:
        """RMS of replay - logged position per axis [m]."""
        return np.sqrt(np.mean((self.estimate_position - self.logged_position) ** 2, axis=0))

    def velocity_rms_m_s(self) -> np.ndarray:
        return np.sqrt(np.mean((self.estimate_velocity - self.logged_velocity) ** 2, axis=0))

    def held_rms_m(self) -> np.ndarray:
        """The baseline: RMS of the held motion capture - logged position per axis [m]."""
        return np.sqrt(np.mean((self.mocap_position - self.logged_position) ** 2, axis=0))


def replay(log: FlightLog, config, *, counts_per_g: float = 2048.0) -> EstimatorReplay:
    """Run the estimator of `config` (an `EstimatorConfig` of kind "ekf") over `log`, from its first
    motion-capture message to its end; compared over the samples with the rotors in flight."""
    if config.kind == "mocap":
        raise ValueError("the replay needs an estimator (kind 'ekf'), not 'mocap'")
    time = np.asarray(log.time_s, float)
    acc = _vector(log, "accSmooth", 3)  # [m/s^2] as the reader scales it
    quat = _vector(log, "quat", 4)
    mocap = _vector(log, "extPos", 3)
    logged_p = _vector(log, "pos", 3)
    logged_v = _vector(log, "vel", 3)
    spinning = _vector(log, "omega", 4).mean(axis=1) > IN_FLIGHT_ROTOR_SPEED
    if not spinning.any():
        raise ValueError(f"{log.source}: the rotors never spin above {IN_FLIGHT_ROTOR_SPEED:g} rad/s")
    # The kernels read the accelerometer in counts, forward-left-up (the chain's accSmooth)
    flu = acc if sensor_frame(acc, spinning) == "FLU" else acc * _FLU
    counts_flu = flu / kernels.STANDARD_GRAVITY * counts_per_g
    new_message = np.concatenate([[False], np.any(np.diff(mocap, axis=0) != 0, axis=1)])
    first = int(np.flatnonzero(np.any(mocap != 0, axis=1))[0]) if np.any(mocap != 0) else None
    if first is None:
        raise ValueError(f"{log.source}: extPos is zero throughout: no motion capture to replay with")
    est = kernels.pack_estimator(dataclasses.replace(config, mocap_rate_hz=1.0, mocap_delay_s=0.0), 1.0, 1.0,
                                 counts_per_g)
    kernels.estimator_start(est, mocap[first], logged_v[first])
    out_p = np.empty((len(time), 3))
    out_v = np.empty((len(time), 3))
    out_p[:first + 1] = mocap[first]
    out_v[:first + 1] = logged_v[first]
    for n in range(first + 1, len(time)):
        dt = time[n] - time[n - 1]
        if dt > 0:
            est[kernels.E_DT] = dt
            w, x, y, z = quat[n] / np.linalg.norm(quat[n])
            kernels.estimator_predict(est, counts_flu[n], rotation_from_quaternion(w, x, y, z).ravel(), 0)
        if new_message[n]:
            est[kernels.E_Z:kernels.E_Z + 3] = mocap[n]
            est[kernels.E_NEW] = 1.0
            kernels.estimator_update(est)
        out_p[n] = est[kernels.E_X:kernels.E_X + 3]
        out_v[n] = est[kernels.E_X + 3:kernels.E_X + 6]
    keep = spinning.copy()
    keep[:first + 1] = False
    return EstimatorReplay(source=log.source, time_s=time[keep], estimate_position=out_p[keep],
                           estimate_velocity=out_v[keep], logged_position=logged_p[keep],
                           logged_velocity=logged_v[keep], mocap_position=mocap[keep],
                           messages=int(np.count_nonzero(new_message & keep)))
