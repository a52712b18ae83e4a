"""Named airframes: the paper's simulated craft and TU Delft's 3-inch Indiflight craft.

The paper's craft (Section III-B-2) is `QuadrotorParameters()` itself.  TU Delft's 3-inch
craft, whose public blackbox logs (IROS 2024 and IMAV 2024 experiment data) show the real
flight controller's chain at work, is a different craft: lighter rotors on a wider, shorter
frame, hovering at ~1986 rad/s instead of 1104.  Every number below is written once, beside
its source (read with the search tools; no code taken):

  [G]  ``tudelft/indiflightSupport`` ``Documentation/Utils/indi/genGMc.py`` (the model behind
       the G1 matrices of the craft's IROS / IMAV 2024 papers): ``m = 0.428`` ("after
       modifications"), ``width = 127e-3``, ``length = 91e-3`` (motor axle to axle), rotor
       positions ``X = 0.5 [[-length, +width], [+length, +width], [-length, -width],
       [+length, -width]]`` (x forward, y right, thrust along -z: FRD, in the Betaflight rotor
       order 1 rear-right, 2 front-right, 3 rear-left, 4 front-left), ``Ixx = 7.2058e-4``,
       ``Iyy = 7.7569e-4``, ``Izz = 8.8603e-4`` (pendulum periods), ``tau = 0.025``,
       ``Tmax = 4.5``, ``k = 2.66e-7``, ``CM = 0.01`` (yaw moment = CM x thrust),
       ``k_ESC = 0.45`` (T / Tmax = k u^2 + (1 - k) u), ``direc = [-1, 1, 1, -1]`` (spin,
       positive right-handed about the thrust vector; its comment says "FL, FR, RR, RL", but
       the array is used with ``X`` above, in the Betaflight order, and the craft's profile
       agrees, see [P]).
  [F]  ``tudelft/indiflightSupport`` ``Documentation/Papers/IROS2024/generateFigures.py``
       ("from prop bench test"): ``omegaMax = 4113.06``, ``k = 0.46``, ``omega0 = 449.7``
       (idle), ``tau = 0.02``.
  [P]  ``tudelft/indiflightSupport`` ``Documentation/Drones/CineRat/MTKS_CineRat_profile.txt``,
       indiprofile 0: ``indi_act_g1_roll = -4000, -4000, 4000, 4000``,
       ``indi_act_g1_pitch = -2600, 2600, -2600, 2600``, ``indi_act_g1_yaw = -510, 510, 510,
       -510`` (motors 1..4): roll levers on the right negative, pitch levers at the rear
       negative, yaw reaction about z-down -, +, +, - (the opposite of the paper's M_c,
       +, -, -, +); roll / pitch = 1.54, the [G] geometry gives (63.5 / Ixx) / (45.5 / Iyy)
       = 1.50.

Rotor order in the logs: the blackbox's ``motor[i]``, ``omega[i]`` and ``omegaUnfiltered[i]``
are motor i + 1 in this order.  Checked on LOG00262 (IROS 2024 data) by least squares of the
differentiated, 20 Hz low-passed gyro on each rotor's omega^2 increment: the roll column has
signs -, -, +, +, as [G] and [P]; pitch and yaw come out +, -, +, - and +, -, -, + against
``gyroADC``, and the firmware's own angular acceleration ``alpha`` and attitude ``quat`` show
why: they are FRD, and ``gyroADC`` / ``gyroADCafterRpm`` are logged in Betaflight's sensor
frame, forward-left-up (pitch and yaw negated; corr(alpha, d gyroADC / dt) = +0.92, -0.92,
-0.90 for roll, pitch, yaw).  In FRD the signs are those of [G] and [P].

Choices (each stated):
- tau: 25 ms ([G], and the firmware's own actuator model, ``indi_act_time_constant_ms = 25``
  in [P]) rather than the bench test's 20 ms ([F]): the twin flies the model the craft's
  controller was designed on; the identification from the logs decides between them.
- k_ESC: 0.45 ([G], "at around 60 % charge"; the bench test [F] gives 0.46).
- idle speed 449.7 rad/s and top speed 4113.06 rad/s from the bench test [F]; the top speed
  equals sqrt(Tmax / k) of [G] (4113.06), so thrust-to-weight (omega_max / omega_hover)^2 = 4.29.
- the yaw torque is CM kappa omega^2 (nu = 2.66e-9 N m s^2); a loss of effectiveness scales
  kappa only (the paper's eq. loe), on this craft as on the paper's.
- the propellers' and motors' own inertia (gyroscopic and omega-dot terms, [G]'s B2) is not
  modelled, as on the paper's craft.
"""

from __future__ import annotations

from mjcsd.parameters.quadrotor import QuadrotorParameters

_WIDTH_M = 127e-3  # [G] motor axle to axle, across (body y)
_LENGTH_M = 91e-3  # [G] motor axle to axle, along (body x)

TUDELFT_3INCH = QuadrotorParameters(
    name="tudelft-3inch",
    mass=0.428,  # [G] kg
    inertia=(7.2058e-4, 7.7569e-4, 8.8603e-4),  # [G] kg m^2
    # `arm` is the paper's square-layout lever; with rotor_positions given it only labels the
    # craft: the mean lever, (width + length) / 4.
    arm=(_WIDTH_M + _LENGTH_M) / 4.0,
    rotor_positions=((-_LENGTH_M / 2, _WIDTH_M / 2), (_LENGTH_M / 2, _WIDTH_M / 2),
                     (-_LENGTH_M / 2, -_WIDTH_M / 2), (_LENGTH_M / 2, -_WIDTH_M / 2)),  # [G] FRD m
    thrust_coefficient=2.66e-7,  # [G] k, N s^2
    yaw_coefficient=None,
    yaw_moment_per_thrust=0.01,  # [G] CM, m
    rotor_yaw_signs=(-1.0, 1.0, 1.0, -1.0),  # [G] B1 yaw = -CM direc_i (-1) = CM direc_i; [P] g1_yaw signs
    motor_tau=0.025,  # [G] s (bench [F]: 0.020)
    idle_rotor_speed=449.725817910626,  # [F] omega0, rad/s
    max_rotor_speed=4113.063728303113,  # [F] omegaMax, rad/s
    esc_nonlinearity=0.45,  # [G] k_ESC (bench [F]: 0.46)
)

PAPER = QuadrotorParameters()

AIRFRAMES = {PAPER.name: PAPER, TUDELFT_3INCH.name: TUDELFT_3INCH}


def airframe(name: str) -> QuadrotorParameters:
    """The named airframe ("paper" or "tudelft-3inch"); ValueError for any other name."""
    try:
        return AIRFRAMES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown airframe {name!r}; choose one of {', '.join(AIRFRAMES)}") from None
