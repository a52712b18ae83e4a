"""The flight controller's position and velocity estimate: a Kalman filter on the accelerometer, corrected by motion capture.

Why it is in the chain.  The real craft's position controller does not see motion capture
directly.  Indiflight (``src/main/flight/ekf.c``, ``imu.c``, ``io/external_pos.c``; read with the
search tools, no code taken) propagates an estimate on the accelerometer and the gyro at its
position rate (``TASK_EKF``, 500 Hz) and corrects it when a motion-capture message arrives;
with ``ekf_use_position_estimate = 1`` (TU Delft's 3-inch "CineRat" CLI diff,
``BTFL_cli_backup_20240914_153520_MATEKH743.txt``) the estimate is what the position loop flies
(``setPositionState``), and without it the firmware's dead-reckoning filter (``imu.c``
``imuUpdateDeadReckoning``) does the same job with a fixed gain.  The public logs show it:
``extPos`` (the motion capture) changes about every 40 ms while ``pos`` (the estimate) moves at
the 500 Hz log rate and differs from it by 2-18 cm RMS (``docs/real-craft-chain.md``, measured on
the nine shared logs).  So an accelerometer that reads wrong -- clipped, biased, rectified -- moves
the estimate, and the controller then moves the craft the other way: the classic path from
vibration to a flyaway.

The model (`EstimatorConfig` holds the numbers, each with its source):

- states: NED position p, NED velocity v, the accelerometer's bias b in body FRD (9 states, the
  firmware's EKF has 15: it also estimates the attitude and the gyro's bias from the motion
  capture's attitude; here the attitude is the chain's attitude sample, the rotation INDI uses);
- prediction at the estimator's rate (every ``every`` INDI steps, period dt), Euler steps as the
  firmware's generated code takes them: p += dt v, v += dt (R (f - b) + g e_z), b constant, with
  f the specific force from the accelerometer's low-passed reading (``accADCf``, the blackbox's
  ``accSmooth``, what ``runEkf`` feeds in) in m/s^2; P = F P F^T + Q, F = I + dt A, and the
  process noise of the accelerometer input (variance q_acc per axis) entering the velocity as
  dt^2 R q_acc R^T = dt^2 q_acc I, the bias's as dt^2 q_bias;
- update when a motion-capture message has arrived since the last estimator step: the position
  z (the true position ``delay`` INDI steps before the message, plus white noise of sigma_mocap
  per axis), H = [I 0 0], measurement variance r per axis, the standard Kalman gain
  K = P H^T (H P H^T + R)^-1, x += K (z - p), P = (I - K H) P;
- the estimate is held between estimator steps; INDI reads its position and velocity.

Everything lives in one float array (`pack_estimator`: the settings, then the state, the
covariance, scratch and the delay line), so the kernels allocate nothing and run inside the
flight loop's stages.  `tests/estimator_reference.py` is the same filter written with numpy
matrices, which the kernels are checked against.
"""

from __future__ import annotations

import numpy as np

from mjcsd.maths._jit import njit

STANDARD_GRAVITY = 9.80665  # [m/s^2]: the firmware's GRAVITYf, the g it adds back

N = 9  # states: position (3), velocity (3), accelerometer bias (3)

# ---- the layout of the estimator's array
E_ON = 0  # 1: the estimate replaces the noisy point samples of position and velocity
E_EVERY = 1  # INDI steps per estimator step
E_DT = 2  # the estimator's period [s]
E_MOCAP_EVERY = 3  # INDI steps per motion-capture message
E_DELAY = 4  # the message's age, whole INDI steps
E_SIGMA_MOCAP = 5  # [m]
E_Q_ACC = 6  # [(m/s^2)^2]
E_Q_BIAS = 7  # [(m/s^2)^2]
E_R = 8  # 3: measurement variances [m^2]
E_GRAVITY = 11  # [m/s^2]
E_COUNTS_PER_G = 12  # the accelerometer's acc_1G
E_P0 = 13  # the initial variance of every state
E_NEW = 14  # 1: a message arrived since the last estimator step
E_LINE = 15  # the delay line's length (delay + 1)
E_HEAD = 16  # the delay line's write position
E_Z = 17  # 3: the newest message's position [m] (NED)
E_X = 20  # 9: the state
E_P = E_X + N  # 81: the covariance, row-major
E_S = E_P + N * N  # 81: scratch
E_DELAY_LINE = E_S + N * N  # 3 x E_LINE: the true positions of the last E_LINE INDI steps
ESTIMATOR_FIXED_SIZE = E_DELAY_LINE


def pack_estimator(config, indi_rate_hz: float, position_rate_hz: float, counts_per_g: float,
                   gravity: float = STANDARD_GRAVITY) -> np.ndarray:
    """The estimator's array for `config` (an `EstimatorConfig`, or None: off), the INDI at
    `indi_rate_hz` and the estimator at `position_rate_hz` (a whole divisor of it)."""
    if config is None or config.kind == "mocap":
        array = np.zeros(ESTIMATOR_FIXED_SIZE + 3)
        array[E_LINE] = 1.0
        return array
    every = indi_rate_hz / position_rate_hz
    mocap_every = indi_rate_hz / config.mocap_rate_hz
    for name, value in (("position rate", every), ("motion-capture rate", mocap_every)):
        if abs(value - round(value)) > 1e-9 or round(value) < 1:
            raise ValueError(f"the {name} must divide the INDI rate {indi_rate_hz!r} Hz into whole steps, "
                             f"got a ratio of {value!r}")
    delay = config.mocap_delay_s * indi_rate_hz
    if abs(delay - round(delay)) > 1e-9:
        raise ValueError(f"estimator.mocap_delay_s {config.mocap_delay_s!r} must be whole INDI steps "
                         f"({1.0 / indi_rate_hz!r} s)")
    line = int(round(delay)) + 1
    array = np.zeros(ESTIMATOR_FIXED_SIZE + 3 * line)
    array[E_ON] = 1.0
    array[E_EVERY] = round(every)
    array[E_DT] = 1.0 / position_rate_hz
    array[E_MOCAP_EVERY] = round(mocap_every)
    array[E_DELAY] = line - 1
    array[E_SIGMA_MOCAP] = config.mocap_sigma_m
    array[E_Q_ACC] = config.process_noise_acc
    array[E_Q_BIAS] = config.process_noise_bias
    array[E_R:E_R + 3] = config.position_noise
    array[E_GRAVITY] = gravity
    array[E_COUNTS_PER_G] = counts_per_g
    array[E_P0] = config.initial_variance
    array[E_LINE] = line
    return array


@njit
def estimator_start(est, position, velocity):
    """The estimate at the start: the true position and velocity (the firmware starts from the
    motion capture), no bias, every variance `E_P0`; the delay line filled with the position."""
    for i in range(3):
        est[E_X + i] = position[i]
        est[E_X + 3 + i] = velocity[i]
        est[E_X + 6 + i] = 0.0
        est[E_Z + i] = position[i]
    for i in range(N * N):
        est[E_P + i] = 0.0
    for i in range(N):
        est[E_P + i * N + i] = est[E_P0]
    line = int(est[E_LINE])
    for j in range(line):
        for i in range(3):
            est[E_DELAY_LINE + 3 * j + i] = position[i]
    est[E_HEAD] = 0.0
    est[E_NEW] = 0.0


@njit
def estimator_record(est, k, position, noise):
    """INDI step k: the true position into the delay line; on a message step, the message (the
    position `E_DELAY` steps old plus sigma_mocap `noise[0:3]`) becomes the newest."""
    line = int(est[E_LINE])
    head = (int(est[E_HEAD]) + 1) % line
    est[E_HEAD] = head
    for i in range(3):
        est[E_DELAY_LINE + 3 * head + i] = position[i]
    if k % int(est[E_MOCAP_EVERY]) == 0:
        oldest = (head + 1) % line  # the entry written `line - 1` steps ago (itself when line is 1)
        for i in range(3):
            est[E_Z + i] = est[E_DELAY_LINE + 3 * oldest + i] + est[E_SIGMA_MOCAP] * noise[i]
        est[E_NEW] = 1.0


@njit
def estimator_predict(est, acc_counts_flu, rotation, offset):
    """One prediction step: `acc_counts_flu` the low-passed accelerometer reading [counts,
    forward-left-up], `rotation[offset:offset + 9]` body FRD -> NED, row-major."""
    dt = est[E_DT]
    scale = est[E_GRAVITY] / est[E_COUNTS_PER_G]
    f0 = acc_counts_flu[0] * scale - est[E_X + 6]
    f1 = -acc_counts_flu[1] * scale - est[E_X + 7]
    f2 = -acc_counts_flu[2] * scale - est[E_X + 8]
    for i in range(3):
        r0 = rotation[offset + 3 * i]
        r1 = rotation[offset + 3 * i + 1]
        r2 = rotation[offset + 3 * i + 2]
        acceleration = r0 * f0 + r1 * f1 + r2 * f2
        if i == 2:
            acceleration += est[E_GRAVITY]
        est[E_X + i] += dt * est[E_X + 3 + i]
        est[E_X + 3 + i] += dt * acceleration
    # P = F P F^T + Q with F = I + dt A: A[p, v] = I, A[v, b] = -R (so F is I except those blocks)
    P = E_P
    S = E_S
    # S = F P: rows of position get dt x rows of velocity, rows of velocity get -dt R x rows of bias
    for c in range(N):
        for i in range(3):
            est[S + i * N + c] = est[P + i * N + c] + dt * est[P + (3 + i) * N + c]
            value = est[P + (3 + i) * N + c]
            for j in range(3):
                value -= dt * rotation[offset + 3 * i + j] * est[P + (6 + j) * N + c]
            est[S + (3 + i) * N + c] = value
            est[S + (6 + i) * N + c] = est[P + (6 + i) * N + c]
    # P = S F^T: the same on the columns
    for r in range(N):
        for i in range(3):
            est[P + r * N + i] = est[S + r * N + i] + dt * est[S + r * N + 3 + i]
            value = est[S + r * N + 3 + i]
            for j in range(3):
                value -= dt * rotation[offset + 3 * i + j] * est[S + r * N + 6 + j]
            est[P + r * N + 3 + i] = value
            est[P + r * N + 6 + i] = est[S + r * N + 6 + i]
    q_v = dt * dt * est[E_Q_ACC]
    q_b = dt * dt * est[E_Q_BIAS]
    for i in range(3):
        est[P + (3 + i) * N + 3 + i] += q_v
        est[P + (6 + i) * N + 6 + i] += q_b


@njit
def estimator_update(est):
    """The update with the newest message, where one arrived since the last step (`E_NEW`)."""
    if est[E_NEW] == 0.0:
        return
    est[E_NEW] = 0.0
    P = E_P
    S = E_S
    # the innovation covariance H P H^T + R (3 x 3) and its inverse, in closed form
    a = est[P + 0] + est[E_R]
    b = est[P + 1]
    c = est[P + 2]
    d = est[P + N + 0]
    e = est[P + N + 1] + est[E_R + 1]
    f = est[P + N + 2]
    g = est[P + 2 * N + 0]
    h = est[P + 2 * N + 1]
    k = est[P + 2 * N + 2] + est[E_R + 2]
    det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g)
    i00 = (e * k - f * h) / det
    i01 = (c * h - b * k) / det
    i02 = (b * f - c * e) / det
    i10 = (f * g - d * k) / det
    i11 = (a * k - c * g) / det
    i12 = (c * d - a * f) / det
    i20 = (d * h - e * g) / det
    i21 = (b * g - a * h) / det
    i22 = (a * e - b * d) / det
    y0 = est[E_Z] - est[E_X]
    y1 = est[E_Z + 1] - est[E_X + 1]
    y2 = est[E_Z + 2] - est[E_X + 2]
    # K = P H^T S^-1 (9 x 3) into the scratch's first 27 entries
    for r in range(N):
        p0 = est[P + r * N]
        p1 = est[P + r * N + 1]
        p2 = est[P + r * N + 2]
        est[S + 3 * r] = p0 * i00 + p1 * i10 + p2 * i20
        est[S + 3 * r + 1] = p0 * i01 + p1 * i11 + p2 * i21
        est[S + 3 * r + 2] = p0 * i02 + p1 * i12 + p2 * i22
    for r in range(N):
        est[E_X + r] += est[S + 3 * r] * y0 + est[S + 3 * r + 1] * y1 + est[S + 3 * r + 2] * y2
    # P = (I - K H) P = P - K P[0:3, :], the rows of H P kept in the scratch's next 27 entries
    for c2 in range(N):
        est[S + 27 + c2] = est[P + c2]
        est[S + 36 + c2] = est[P + N + c2]
        est[S + 45 + c2] = est[P + 2 * N + c2]
    for r in range(N):
        k0 = est[S + 3 * r]
        k1 = est[S + 3 * r + 1]
        k2 = est[S + 3 * r + 2]
        for c2 in range(N):
            est[P + r * N + c2] -= k0 * est[S + 27 + c2] + k1 * est[S + 36 + c2] + k2 * est[S + 45 + c2]


@njit
def estimator_step(est, k, position, noise, acc_counts_flu, rotation, offset):
    """INDI step k of the loop: record the true position (and a message on its steps); on the
    estimator's steps, predict with the accelerometer and update with a new message."""
    estimator_record(est, k, position, noise)
    if k % int(est[E_EVERY]) == 0:
        estimator_predict(est, acc_counts_flu, rotation, offset)
        estimator_update(est)
