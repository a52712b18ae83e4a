"""The compiled INDI's flat layouts and their packing (plain Python and numpy; no numba).

The offsets of the controller's `params` vector (`P_*`: its settings and what is derived from them
once), of its memory `state` (`S_*`), of the `measurement` (`M_*`) and `reference` (`R_*`) vectors,
the kernel's status codes (`STATUS_*`), and `pack_indi` / `new_indi_state`, which build the first
two.  The kernels that read these arrays (`mjcsd.control.indi_allocation`,
`mjcsd.control.indi_cascade`) compile the offsets in as constants, so this file is in their cache
digests (`mjcsd.control.indi_kernel`, "Caching"), which re-exports every name here.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from mjcsd.control.indi import INDIConfig, butterworth_lowpass, check_controller_arguments
from mjcsd.parameters.quadrotor import CONTROL_RATE_HZ, QuadrotorParameters, RotorLimits


class _Layout:
    """Consecutive named slices of a flat array: `field(n)` returns the next offset."""

    def __init__(self) -> None:
        self.size = 0

    def field(self, length: int = 1) -> int:
        offset = self.size
        self.size += length
        return offset


# --- params: the controller's settings and what is derived from them once --------------------
_params = _Layout()
P_INVERSE_DT = _params.field()  # 1 / control_dt [1/s]
P_MINUS_INVERSE_DT = _params.field()  # -1 / control_dt [1/s] (the backward difference's weight)
P_POSITION_GAIN = _params.field()  # K_p [1/s]
P_VELOCITY_GAIN = _params.field()  # K_v [1/s]
P_ATTITUDE_GAIN = _params.field()  # K_att [1/s]
P_YAW_GAIN = _params.field()  # [1/s]
P_RATE_GAIN = _params.field()  # K_rate [1/s]
P_YAW_RATE_GAIN = _params.field()  # [1/s]
P_MIN_VERTICAL_SPECIFIC_FORCE = _params.field()  # [m/s^2]
P_TAN_MAX_TILT = _params.field()  # tan(max_tilt_deg)
P_RATE_FEEDFORWARD = _params.field()  # 1.0 on, 0.0 off
P_SPECIFIC_FORCE_SOURCE = _params.field()  # SOURCE_VELOCITY, SOURCE_ROTOR_MODEL or SOURCE_ACCELEROMETER
P_ALLOCATION = _params.field()  # ALLOCATION_YAW_LAST or ALLOCATION_LEAST_SQUARES
P_MASS = _params.field()  # m [kg]
P_GRAVITY = _params.field()  # g [m/s^2]
P_THRUST_COEFFICIENT = _params.field()  # kappa [N s^2]
P_INERTIA = _params.field(3)  # I_v diagonal [kg m^2]
P_TORQUE_MATRIX = _params.field(12)  # M_c (3 x 4, row-major) [N m s^2]
P_INVERSE = _params.field(16)  # G^-1 (4 x 4, row-major; columns thrust, roll, pitch, yaw)
P_COLLECTIVE_PER_NEWTON = _params.field()  # G^-1[0, 0] [s^-2 / N]
P_YAW_PER_NEWTON_METRE = _params.field()  # |G^-1[0, 3]| [s^-2 / (N m)]
P_YAW_SIGNS = _params.field(4)  # sign of G^-1[:, 3] per rotor (+1.0 or -1.0)
P_YAW_PLUS = _params.field(2)  # rotor indices (as floats) of yaw sign +1, ascending
P_YAW_MINUS = _params.field(2)  # rotor indices of yaw sign -1, ascending
P_U_MIN = _params.field()  # omega_min^2 [rad^2/s^2]
P_U_MAX = _params.field()  # omega_max^2 [rad^2/s^2]
P_LS_WEIGHTS = _params.field(4)  # 1 / authority per channel (thrust, roll, pitch, yaw)
P_LS_COLUMNS = _params.field(16)  # G transposed (row i: rotor i's column of G), row-major
P_LS_NORMAL = _params.field(16)  # normal matrix of the weighted problem (4 x 4, row-major)
# Inverse of the normal matrix restricted to each set of free rotors, a k x k block stored at
# P_LS_FREE_INVERSES + 16 * mask (mask = sum of 1 << i over the free rotors i, ascending order),
# row r, column c at + 4 r + c.  Mask 0 (no free rotor) is unused.
P_LS_FREE_INVERSES = _params.field(16 * 16)
P_RATE_FILTER = _params.field(5)  # b0, b1, b2, a1, a2 of the rate-loop filter
P_FORCE_FILTER = _params.field(5)  # b0, b1, b2, a1, a2 of the thrust-loop filter
PARAMS_SIZE = _params.size

SOURCE_VELOCITY, SOURCE_ROTOR_MODEL, SOURCE_ACCELEROMETER = 0.0, 1.0, 2.0
ALLOCATION_YAW_LAST, ALLOCATION_LEAST_SQUARES = 0.0, 1.0

# --- state: the controller's memory and the latest call's diagnostics -------------------------
_state = _Layout()
S_FIRST_CALL = _state.field()  # 1.0 until the first call (which settles the filters), then 0.0
S_PREVIOUS = _state.field(10)  # previous body rates (3), NED velocity (3), omega^2 (4)
S_RATE_BANK = _state.field(14)  # rate-loop biquads: s1 of 7 channels, then s2 of 7
S_FORCE_BANK = _state.field(14)  # thrust-loop biquads: s1, then s2
S_THRUST = _state.field()  # thrust demand [N]
S_TORQUE = _state.field(3)  # torque demand (roll, pitch, yaw) [N m]
S_RATE_COMMAND = _state.field(3)  # body-rate reference [rad/s]
S_ANGULAR_ACCELERATION = _state.field(3)  # filtered angular acceleration [rad/s^2]
S_SPECIFIC_FORCE = _state.field()  # measured specific force along -b3 [m/s^2]
S_THRUST_AXIS = _state.field(3)  # desired body z axis in NED
STATE_SIZE = _state.size

FILTER_CHANNELS = 7  # per bank: three derivatives, then the four rotors' mean omega^2

# --- measurement and reference vectors ---------------------------------------------------------
M_POSITION, M_VELOCITY, M_ROTATION, M_BODY_RATES, M_ROTOR_SPEEDS = 0, 3, 6, 15, 18
MEASUREMENT_SIZE = 22
# With accelerometer thrust feedback (`pack_indi(thrust_feedback="accelerometer")`) the measurement
# is longer: the accelerometer's specific force in body FRD [m/s^2] follows the rotor speeds.
M_SPECIFIC_FORCE = 22
MEASUREMENT_SIZE_WITH_ACCELEROMETER = 25
R_POSITION, R_VELOCITY, R_ACCELERATION, R_JERK, R_YAW, R_YAW_RATE = 0, 3, 6, 9, 12, 13
REFERENCE_SIZE = 14

STATUS_OK = 0
STATUS_NONFINITE_MEASUREMENT = 1
STATUS_NONFINITE_REFERENCE = 2
STATUS_BAD_LENGTH = 3

LEAST_SQUARES_ITERATIONS = 20  # the active-set iteration's cap, as in `CascadedINDI`


# --- packing -----------------------------------------------------------------------------------
def _filter_coefficients(filter_override, cutoff_hz: float, sample_rate_hz: float,
                         name: str) -> list[float]:
    """(b0, b1, b2, a1, a2): the override, checked, or the Butterworth design at `cutoff_hz`."""
    if filter_override is None:
        b, a = butterworth_lowpass(cutoff_hz, sample_rate_hz)
        # The same float conversions `CascadedINDI`'s filters make.
        return [float(b[0]), float(b[1]), float(b[2]), float(a[1]), float(a[2])]
    try:
        values = [float(v) for v in filter_override]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be five numbers (b0, b1, b2, a1, a2), got {filter_override!r}"
                         ) from None
    if len(values) != 5 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name} must be five finite numbers (b0, b1, b2, a1, a2), "
                         f"got {filter_override!r}")
    b0, b1, b2, a1, a2 = values
    # Poles inside the unit circle (the stability triangle of z^2 + a1 z + a2).
    if not (abs(a2) < 1.0 and abs(a1) < 1.0 + a2):
        raise ValueError(f"{name} must be a stable biquad (|a2| < 1, |a1| < 1 + a2), got {values!r}")
    # Unit DC gain: the first call settles the filter with output = input, and the INDI increment
    # compares filtered omega^2 with the filtered derivative on the same scale.
    dc_gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
    if not abs(dc_gain - 1.0) <= 1e-9:
        raise ValueError(f"{name} must have unit DC gain, got {dc_gain!r}")
    return values


def pack_indi(parameters: QuadrotorParameters, rotor_limits: RotorLimits,
              config: INDIConfig = INDIConfig(), control_dt: float = 1.0 / CONTROL_RATE_HZ, *,
              rate_filter=None, force_filter=None, thrust_feedback: str = "velocity") -> np.ndarray:
    """The controller's settings as the flat float64 `params` vector of `indi_step` (`P_*`).

    The derived quantities are computed with the same numpy expressions as `CascadedINDI`, so the
    two hold the same bits.  `rate_filter` / `force_filter`: optional (b0, b1, b2, a1, a2), a0 = 1,
    replacing the second-order Butterworth at `config.angular_acceleration_cutoff_hz` /
    `config.specific_force_cutoff_hz`; they must be stable and of unit DC gain.
    `thrust_feedback`: "velocity" (the velocity derivative, `config.specific_force_source`) or
    "accelerometer" (the measurement's specific force, `M_SPECIFIC_FORCE`: `indi.check_controller_arguments`).
    """
    check_controller_arguments(parameters, rotor_limits, config, control_dt, thrust_feedback)
    control_dt = float(control_dt)
    sample_rate = 1.0 / control_dt
    params = np.zeros(PARAMS_SIZE)
    _pack_gains(params, config, control_dt, thrust_feedback)
    effectiveness = _pack_airframe_and_yaw_last(params, parameters)
    _pack_least_squares(params, effectiveness, rotor_limits)
    params[P_RATE_FILTER:P_RATE_FILTER + 5] = _filter_coefficients(
        rate_filter, config.angular_acceleration_cutoff_hz, sample_rate, "rate_filter")
    params[P_FORCE_FILTER:P_FORCE_FILTER + 5] = _filter_coefficients(
        force_filter, config.specific_force_cutoff_hz, sample_rate, "force_filter")
    return params


def _pack_gains(params: np.ndarray, config: INDIConfig, control_dt: float, thrust_feedback: str) -> None:
    """The sample time's weights, the loops' gains and limits and the two switches (P_INVERSE_DT ..
    P_ALLOCATION)."""
    params[P_INVERSE_DT] = 1.0 / control_dt
    params[P_MINUS_INVERSE_DT] = -1.0 / control_dt
    params[P_POSITION_GAIN] = config.position_gain
    params[P_VELOCITY_GAIN] = config.velocity_gain
    params[P_ATTITUDE_GAIN] = config.attitude_gain
    params[P_YAW_GAIN] = config.yaw_gain
    params[P_RATE_GAIN] = config.rate_gain
    params[P_YAW_RATE_GAIN] = config.yaw_rate_gain
    params[P_MIN_VERTICAL_SPECIFIC_FORCE] = config.min_vertical_specific_force
    params[P_TAN_MAX_TILT] = math.tan(math.radians(config.max_tilt_deg))
    params[P_RATE_FEEDFORWARD] = 1.0 if config.rate_feedforward else 0.0
    params[P_SPECIFIC_FORCE_SOURCE] = (SOURCE_ACCELEROMETER if thrust_feedback == "accelerometer"
                                       else SOURCE_VELOCITY if config.specific_force_source == "velocity"
                                       else SOURCE_ROTOR_MODEL)
    params[P_ALLOCATION] = (ALLOCATION_YAW_LAST if config.allocation == "yaw-last"
                            else ALLOCATION_LEAST_SQUARES)


def _pack_airframe_and_yaw_last(params: np.ndarray, parameters: QuadrotorParameters) -> np.ndarray:
    """The nominal airframe (P_MASS .. P_TORQUE_MATRIX) and the yaw-last allocation's G^-1 with its
    quad-X structure (P_INVERSE .. P_YAW_MINUS); returns the effectiveness G (4 x 4: thrust, roll,
    pitch, yaw rows).  ValueError unless G is the symmetric quad-X layout."""
    torque_matrix = parameters.torque_effectiveness()
    effectiveness = np.vstack([np.full(4, parameters.thrust_coefficient), torque_matrix])
    inverse = np.linalg.inv(effectiveness)
    collective_per_newton = float(inverse[0, 0])
    yaw_per_newton_metre = float(abs(inverse[0, 3]))
    yaw_signs = [1.0 if v > 0 else -1.0 for v in inverse[:, 3]]
    if not (np.allclose(inverse[:, 0], collective_per_newton)
            and np.allclose(inverse[:, 3], yaw_per_newton_metre * np.array(yaw_signs))):
        raise ValueError("the nominal effectiveness must be the symmetric quad-X layout")
    yaw_plus = [i for i, sign in enumerate(yaw_signs) if sign > 0]
    yaw_minus = [i for i, sign in enumerate(yaw_signs) if sign < 0]
    if len(yaw_plus) != 2:
        raise ValueError("the nominal effectiveness must have two rotors of each yaw sense")
    params[P_MASS] = parameters.mass
    params[P_GRAVITY] = parameters.gravity
    params[P_THRUST_COEFFICIENT] = parameters.thrust_coefficient
    params[P_INERTIA:P_INERTIA + 3] = [float(v) for v in parameters.inertia]
    params[P_TORQUE_MATRIX:P_TORQUE_MATRIX + 12] = torque_matrix.ravel()
    params[P_INVERSE:P_INVERSE + 16] = inverse.ravel()
    params[P_COLLECTIVE_PER_NEWTON] = collective_per_newton
    params[P_YAW_PER_NEWTON_METRE] = yaw_per_newton_metre
    params[P_YAW_SIGNS:P_YAW_SIGNS + 4] = yaw_signs
    params[P_YAW_PLUS:P_YAW_PLUS + 2] = yaw_plus
    params[P_YAW_MINUS:P_YAW_MINUS + 2] = yaw_minus
    return effectiveness


def _pack_least_squares(params: np.ndarray, effectiveness: np.ndarray, rotor_limits: RotorLimits) -> None:
    """The rotor bounds (P_U_MIN, P_U_MAX) and the least-squares allocation's authority weights,
    columns of G, normal matrix and its inverse on every set of free rotors (P_LS_*)."""
    u_min = rotor_limits.omega_min**2
    u_max = rotor_limits.omega_max**2
    authority = np.abs(effectiveness).sum(axis=1) * (u_max - u_min)
    weighted = effectiveness / authority[:, None]
    normal = weighted.T @ weighted
    params[P_U_MIN] = u_min
    params[P_U_MAX] = u_max
    params[P_LS_WEIGHTS:P_LS_WEIGHTS + 4] = 1.0 / authority
    params[P_LS_COLUMNS:P_LS_COLUMNS + 16] = effectiveness.T.ravel()
    params[P_LS_NORMAL:P_LS_NORMAL + 16] = normal.ravel()
    for k in range(1, 5):
        for free in itertools.combinations(range(4), k):
            block = np.linalg.inv(normal[np.ix_(free, free)])
            start = P_LS_FREE_INVERSES + 16 * sum(1 << i for i in free)
            for r in range(k):
                params[start + 4 * r:start + 4 * r + k] = block[r]


def new_indi_state(params: np.ndarray) -> np.ndarray:
    """A fresh controller memory for `params`: the next `indi_step` settles its filters."""
    params = np.asarray(params)
    if params.shape != (PARAMS_SIZE,):
        raise ValueError(f"params must have shape ({PARAMS_SIZE},) (from pack_indi), got {params.shape}")
    state = np.zeros(STATE_SIZE)
    state[S_FIRST_CALL] = 1.0
    return state
