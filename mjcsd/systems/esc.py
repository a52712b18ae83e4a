"""The ESC command path: INDI's rotor-speed command -> the firmware's motor command -> a DShot value -> the ESC's speed.

In Indiflight (read with the search tools, no code taken: ``src/main/fc/core.c``,
``src/main/flight/indi.c``, ``src/main/drivers/dshot.c``, ``src/main/pg/motor.c``,
``src/main/drivers/dshot_dpwm.c``) the inner loop's output per motor is a normalised command
d = ``indiRun.d``, clipped to [0, 1] (``constrainf``), scaled onto the mixer's output range
[``motorOutputLow``, ``motorOutputHigh``] and rounded to an integer DShot throttle value
(``lrintf``).  The range's bottom is ``DSHOT_MIN_THROTTLE`` (48) plus the digital idle,
``dshot_idle_value`` 550 = 5.5 % of ``DSHOT_RANGE`` (1999): 157.945, which the public logs'
header prints as ``motorOutput:158,2047``; its top is 2047 less (1 - ``motor_output_limit``) x
1999.  The ESC turns the value into a steady rotor speed by its own curve, which TU Delft's
bench test and the logs' motor model give (`mjcsd.parameters.quadrotor.QuadrotorParameters.
steady_rotor_speed`: the idle speed at the range's bottom, omega_max at 2047, the input
nonlinearity k_ESC in between).

Here, for each rotor-speed command c of this project's INDI (which commands rotor speeds, not
normalised thrust):

1. d = the airframe's curve inverted at c (`QuadrotorParameters.motor_command`): the command the
   firmware sends for that speed when its thrust linearisation matches the ESC.  A stated
   idealisation: the firmware linearises with its own ``indi_act_nonlinearity`` (0.5, no idle
   term), and its INDI, incremental on its own actuator-state model, integrates the mismatch
   away; this INDI is incremental on the *measured* rotor speeds, so a mismatched curve here
   would leave a steady thrust error the firmware does not have;
2. d clipped to [0, 1];
3. the DShot value lrintf(low + d (high - low)), low and high as above (``lrintf`` rounds half to
   even, as ``np.rint``);
4. the ESC's speed for that value: the curve at (value - low) / (2047 - low).

What this adds to a flight: the 1999-step quantisation of the command (about 1.8 rad/s a step at
the 3-inch craft's hover), the idle floor at the range's bottom and the output limit.  The
speed goes on to the plant, whose rotor lag follows it.  The DShot values are logged.
"""

from __future__ import annotations

import math

import numpy as np

from mjcsd.maths._jit import njit

DSHOT_MIN_THROTTLE = 48
DSHOT_MAX_THROTTLE = 2047
DSHOT_RANGE = DSHOT_MAX_THROTTLE - DSHOT_MIN_THROTTLE
DIGITAL_IDLE = 0.055  # ``dshot_idle_value`` 550 / 10000 (Betaflight's default; the logs' header: 550)

C_ON = 0
C_IDLE = 1  # [rad/s] the ESC's speed at the range's bottom
C_MAX = 2  # [rad/s] at DShot 2047
C_K = 3  # the input nonlinearity k_ESC
C_LOW = 4  # motorOutputLow
C_HIGH = 5  # motorOutputHigh
C_DSHOT = 6  # 4: the last DShot values sent (the path's output, logged)
ESC_PARAMS_SIZE = 10


def pack_esc(on: bool, parameters=None, output_limit: float = 1.0, digital_idle: float = DIGITAL_IDLE) -> np.ndarray:
    """The command path's parameters (zeros and off when `on` is False); `parameters` the airframe
    (it needs its idle and top speeds and k_ESC), `output_limit` ``motor_output_limit`` in (0, 1]."""
    p = np.zeros(ESC_PARAMS_SIZE)
    if not on:
        return p
    if parameters is None or parameters.max_rotor_speed is None or parameters.idle_rotor_speed is None \
            or parameters.esc_nonlinearity is None:
        name = getattr(parameters, "name", None)
        raise ValueError(f"the ESC command path needs an airframe with idle and top speeds and esc_nonlinearity "
                         f"(e.g. 'tudelft-3inch'); {name!r} has none")
    if not (0.0 < output_limit <= 1.0):
        raise ValueError(f"output_limit must be in (0, 1], got {output_limit!r}")
    p[C_ON] = 1.0
    p[C_IDLE] = parameters.idle_rotor_speed
    p[C_MAX] = parameters.max_rotor_speed
    p[C_K] = parameters.esc_nonlinearity
    p[C_LOW] = DSHOT_MIN_THROTTLE + digital_idle * DSHOT_RANGE
    p[C_HIGH] = DSHOT_MAX_THROTTLE - DSHOT_RANGE * (1.0 - output_limit)
    return p


@njit
def esc_command(params, raw):
    """The path (module docstring) on the four commands `raw` [rad/s], in place; the DShot
    values sent go to params[C_DSHOT:C_DSHOT + 4].  Off (params[C_ON] 0): nothing changes."""
    if params[C_ON] == 0.0:
        return
    idle = params[C_IDLE]
    span = params[C_MAX] - idle
    k = params[C_K]
    low = params[C_LOW]
    high = params[C_HIGH]
    for i in range(4):
        c = raw[i]
        if not (-math.inf < c < math.inf):
            continue  # a non-finite command stays one (the loop's divergence check sees it)
        fraction = (c - idle) / span
        fraction = 0.0 if fraction < 0.0 else (1.0 if fraction > 1.0 else fraction)
        fraction = fraction * fraction  # (omega - idle)^2 / span^2 = k d^2 + (1 - k) d
        if k == 0.0:
            d = fraction
        else:
            d = (-(1.0 - k) + math.sqrt((1.0 - k) * (1.0 - k) + 4.0 * k * fraction)) / (2.0 * k)
        d = 0.0 if d < 0.0 else (1.0 if d > 1.0 else d)
        value = np.rint(low + d * (high - low))
        params[C_DSHOT + i] = value
        e = (value - low) / (DSHOT_MAX_THROTTLE - low)
        e = 0.0 if e < 0.0 else e
        raw[i] = idle + span * math.sqrt(k * e * e + (1.0 - k) * e)
