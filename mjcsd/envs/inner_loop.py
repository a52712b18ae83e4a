"""The INDI inner loop alone: collective specific force and body-rate commands -> rotor speeds.

`RateINDI` is `mjcsd.control.indi.CascadedINDI` entered below its attitude loop: the agent of
the ``"rates"`` control mode gives what the cascade's attitude loop would (the body-rate command
Omega_c, FRD [rad/s]) and what its position loop would (the desired specific force along -b3,
c_desired [m/s^2]); the synchronised filters, the rate-loop INDI (torque = M_c u_f +
I_v (K_rate (Omega_c - Omega) - alpha_f)), the thrust-loop INDI (c_c = kappa sum(u_f) / m +
c_desired - c_measured) and the yaw-last allocation are the cascade's own (its filters, gains
and allocation methods).  The operations are those of `CascadedINDI.act` from its filter step
on, in its order; tests/test_envs_quadrotor.py checks that, fed the cascade's own rate command
and specific force, it returns the cascade's rotor commands.
"""

from __future__ import annotations

import math

import numpy as np

from mjcsd.control.indi import CascadedINDI, NonFiniteMeasurement


class RateINDI(CascadedINDI):
    """`CascadedINDI` driven by (specific force along -b3 [m/s^2], body rates [rad/s]) commands."""

    def act_rates(self, measurement, specific_force: float, rates_command) -> np.ndarray:
        """Rotor-speed commands [rad/s] (4,) within the limits, for one control step."""
        rates = [float(v) for v in np.asarray(measurement.body_rates, dtype=float).reshape(3)]
        velocity = [float(v) for v in np.asarray(measurement.velocity, dtype=float).reshape(3)]
        omega = [float(v) for v in np.asarray(measurement.rotor_speeds, dtype=float).reshape(4)]
        rotation = np.asarray(measurement.rotation, dtype=float).reshape(3, 3).tolist()
        rate_x, rate_y, rate_z = (float(v) for v in np.asarray(rates_command, dtype=float).reshape(3))
        specific_force = float(specific_force)
        if not math.isfinite(sum(rates + velocity + omega + rotation[0] + rotation[1] + rotation[2])):
            raise NonFiniteMeasurement(f"measurement at t={measurement.time!r} holds NaN or inf")
        if not math.isfinite(specific_force + rate_x + rate_y + rate_z):
            raise ValueError("rate-mode command holds NaN or inf")
        config = self.config
        gravity = self._gravity
        # --- filtered feedback, as in CascadedINDI.act
        p, q, r = rates
        vx, vy, vz = velocity
        w1, w2, w3, w4 = omega
        stacked = (p, q, r, vx, vy, vz, w1 * w1, w2 * w2, w3 * w3, w4 * w4)
        if self._previous is None:
            self._previous = stacked
            zero = self._inverse_dt + self._minus_inverse_dt
            steady = [v * zero for v in stacked[:6]] + list(stacked[6:])
            self._rate_filter.settle(steady[0:3] + steady[6:10])
            self._force_filter.settle(steady[3:10])
        now, before = self._inverse_dt, self._minus_inverse_dt
        pp, pq, pr, pvx, pvy, pvz, pu1, pu2, pu3, pu4 = self._previous
        u1, u2, u3, u4 = stacked[6:]
        mean_u = (u1 * 0.5 + pu1 * 0.5, u2 * 0.5 + pu2 * 0.5, u3 * 0.5 + pu3 * 0.5, u4 * 0.5 + pu4 * 0.5)
        self._previous = stacked
        alpha_x, alpha_y, alpha_z, *u_rate_loop = self._rate_filter(
            (p * now + pp * before, q * now + pq * before, r * now + pr * before, *mean_u))
        acceleration_x, acceleration_y, acceleration_z, *u_thrust_loop = self._force_filter(
            (vx * now + pvx * before, vy * now + pvy * before, vz * now + pvz * before, *mean_u))
        # --- rate loop (INDI)
        ix, iy, iz = self._inertia_list
        (g11, g12, g13, g14), (g21, g22, g23, g24), (g31, g32, g33, g34) = self._torque_rows
        f1, f2, f3, f4 = u_rate_loop
        torque = (
            sum((g11 * f1, g12 * f2, g13 * f3, g14 * f4)) + ix * (config.rate_gain * (rate_x - p) - alpha_x),
            sum((g21 * f1, g22 * f2, g23 * f3, g24 * f4)) + iy * (config.rate_gain * (rate_y - q) - alpha_y),
            sum((g31 * f1, g32 * f2, g33 * f3, g34 * f4)) + iz * (config.yaw_rate_gain * (rate_z - r) - alpha_z),
        )
        # --- thrust loop (INDI on specific force along -b3)
        bx, by, bz = rotation[0][2], rotation[1][2], rotation[2][2]
        thrust_model = self._kappa * sum(u_thrust_loop) / self._mass
        if config.specific_force_source == "velocity":
            specific_force_measured = -(acceleration_x * bx + acceleration_y * by + (acceleration_z - gravity) * bz)
        else:
            specific_force_measured = thrust_model
        thrust = self._mass * (thrust_model + specific_force - specific_force_measured)
        if config.allocation == "yaw-last":
            u = self._allocate_yaw_last(thrust, torque)
        else:
            u = self._allocate_least_squares(thrust, torque)
        command = np.array(list(map(math.sqrt, u)))
        self.last = {"thrust": thrust, "torque": torque, "rate_command": (rate_x, rate_y, rate_z),
                     "angular_acceleration": (alpha_x, alpha_y, alpha_z), "specific_force": specific_force_measured}
        return command
