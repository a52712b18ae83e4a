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
        # --- filtered feedback, rate loop and thrust loop: CascadedINDI.act's stages
        alpha, u_rate_loop, acceleration, u_thrust_loop = self._filtered_feedback(rates, velocity, omega)
        torque = self._rate_loop_torque(rates, (rate_x, rate_y, rate_z), alpha, u_rate_loop)
        thrust_model, specific_force_measured = self._measured_specific_force(rotation, acceleration, u_thrust_loop)
        thrust = self._mass * (thrust_model + specific_force - specific_force_measured)
        if self.config.allocation == "yaw-last":
            u = self._allocate_yaw_last(thrust, torque)
        else:
            u = self._allocate_least_squares(thrust, torque)
        command = np.array(list(map(math.sqrt, u)))
        self.last = {"thrust": thrust, "torque": torque, "rate_command": (rate_x, rate_y, rate_z),
                     "angular_acceleration": alpha, "specific_force": specific_force_measured}
        return command
