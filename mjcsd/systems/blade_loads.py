"""The cut blade's and an imbalance's hub loads over one physics substep: the kernels the flight loop and the plant run.

`mjcsd.systems.blade_damage` describes the damage and derives its (3, 6) coefficients (rows 1P,
2P, 3P: force [N s^2], moment [N m s^2], ripple per advance ratio, and their phases); these
kernels turn coefficients into the mean loads over a substep (its module docstring has the
conventions; docs/blade-damage.md the derivations).  Re-exported from `blade_damage`.
"""

from __future__ import annotations

import math
import numbers

import numba
import numpy as np

HARMONICS = 3  # rows of a coefficient array: the 1P, 2P and 3P lines
# its columns: force [N s^2], moment [N m s^2], ripple per advance ratio, and their phases [rad]
FORCE, MOMENT, RIPPLE, FORCE_PHASE, MOMENT_PHASE, RIPPLE_PHASE = range(6)


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def mass_imbalance_coefficients(imbalance_kg_m: float) -> np.ndarray:
    """The (3, 6) coefficients of a pure mass imbalance m_u r_u [kg m] (the plant's `BladeImbalance`)."""
    if not _is_number(imbalance_kg_m) or not math.isfinite(imbalance_kg_m) or imbalance_kg_m < 0:
        raise ValueError(f"imbalance must be a non-negative finite number [kg m], got {imbalance_kg_m!r}")
    coefficients = np.zeros((HARMONICS, 6))
    coefficients[0, FORCE] = float(imbalance_kg_m)
    return coefficients


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def hub_loads_in_wind(coefficients, phi, omega, substep_dt, advance_ratio, flight_azimuth, out):
    """`hub_loads` with the in-plane flight direction [rad] (body x forward, y left) given.

    The forward-flight ripple of harmonic h is cos(h (phi - flight_azimuth) + ripple phase):
    what matters is where the cut blade is relative to the relative wind.
    """
    omega_squared = omega ** 2
    force_x = 0.0
    force_y = 0.0
    moment_x = 0.0
    moment_y = 0.0
    ripple = 0.0
    for row in range(coefficients.shape[0]):
        harmonic = row + 1.0
        # Mean of cos / sin over a substep in which the angle h phi turns by h omega dt.
        half_turn = 0.5 * harmonic * omega * substep_dt
        average = np.sinc(half_turn / np.pi)
        angle = harmonic * phi
        force = coefficients[row, 0]
        if force != 0.0:
            amplitude = force * omega_squared * average
            force_x += amplitude * math.cos(angle + coefficients[row, 3])
            force_y += amplitude * math.sin(angle + coefficients[row, 3])
        moment = coefficients[row, 1]
        if moment != 0.0:
            amplitude = moment * omega_squared * average
            moment_x += amplitude * math.cos(angle + coefficients[row, 4])
            moment_y += amplitude * math.sin(angle + coefficients[row, 4])
        ripple_coefficient = coefficients[row, 2]
        if ripple_coefficient != 0.0 and advance_ratio != 0.0:
            ripple += ripple_coefficient * advance_ratio * average * math.cos(
                harmonic * (phi - flight_azimuth) + coefficients[row, 5])
    out[0] = force_x
    out[1] = force_y
    out[2] = moment_x
    out[3] = moment_y
    out[4] = 1.0 + ripple


@numba.njit(cache=True)
def hub_loads(coefficients, phi, omega, substep_dt, advance_ratio, out):
    """Mean damage loads on the rotor hub over one physics substep.

    coefficients : (3, 6) float64 from `BladeDamage.load_coefficients` (or
        `mass_imbalance_coefficients`).
    phi : rotor angle [rad] at the substep's midpoint (the plant's phi, about body z-up).
    omega : rotor speed [rad/s] at the midpoint (>= 0).
    substep_dt : physics substep [s]; the rotor turns by omega substep_dt in it.
    advance_ratio : mu = in-plane airspeed / (omega R), flight along body +x assumed (see
        `hub_loads_in_wind` for any other direction).
    out : float64[5] written: in-plane force x, y [N], in-plane moment x, y [N m] (body frame x
        forward, y left; at the hub) and the thrust multiplier 1 + ripple.

    Harmonic h with amplitude A and phase p gives A omega^2 sinc(h omega dt / 2) (cos, sin)(h phi + p)
    (np.sinc's normalised argument h omega dt / (2 pi)): the mean of the rotating vector over
    the substep, the convention of the plant's `_imbalance_forces`.
    """
    hub_loads_in_wind(coefficients, phi, omega, substep_dt, advance_ratio, 0.0, out)
