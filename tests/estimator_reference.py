"""The estimator of `mjcsd.systems.estimator` written with numpy matrices: the reference its kernels are checked against."""

from __future__ import annotations

import numpy as np


class ReferenceEstimator:
    """p, v (NED), b (body FRD accelerometer bias); Euler prediction, Kalman update on position."""

    def __init__(self, position, velocity, *, dt, q_acc, q_bias, r, gravity, counts_per_g, p0):
        self.x = np.concatenate([position, velocity, np.zeros(3)]).astype(float)
        self.P = np.eye(9) * p0
        self.dt, self.q_acc, self.q_bias = dt, q_acc, q_bias
        self.R = np.diag(r)
        self.gravity, self.counts_per_g = gravity, counts_per_g

    def predict(self, counts_flu, rotation):
        dt = self.dt
        f = np.array([counts_flu[0], -counts_flu[1], -counts_flu[2]]) * self.gravity / self.counts_per_g
        acceleration = rotation @ (f - self.x[6:9]) + np.array([0.0, 0.0, self.gravity])
        self.x[0:3] = self.x[0:3] + dt * self.x[3:6]
        self.x[3:6] = self.x[3:6] + dt * acceleration
        F = np.eye(9)
        F[0:3, 3:6] = dt * np.eye(3)
        F[3:6, 6:9] = -dt * rotation
        Q = np.zeros((9, 9))
        Q[3:6, 3:6] = dt * dt * self.q_acc * np.eye(3)
        Q[6:9, 6:9] = dt * dt * self.q_bias * np.eye(3)
        self.P = F @ self.P @ F.T + Q

    def update(self, z):
        H = np.zeros((3, 9))
        H[:, 0:3] = np.eye(3)
        S = H @ self.P @ H.T + self.R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (np.asarray(z) - self.x[0:3])
        self.P = (np.eye(9) - K @ H) @ self.P
