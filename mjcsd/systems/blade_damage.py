"""A cut propeller blade as loads on the rotor hub: loss of thrust, mass imbalance, 1P moment, ripple.

One damage description (`BladeDamage`: how much of one blade's radius, or of every blade's, is
cut from the tip) drives every load through one blade-element model of a 3-inch tri-blade
propeller (`PropellerModel`): the thrust fraction the rotor loses (its loss of effectiveness,
the paper's eq. loe), the mass imbalance m_u r_u of the removed tip, the once-per-revolution (1P)
in-plane hub moment from the lift the cut blade no longer carries, the in-plane force from the
drag it no longer carries, optional 2P / 3P lines at chosen fractions of 1P, and the 1P thrust
ripple in forward flight, proportional to the advance ratio.  `BladeDamage.load_coefficients`
packs the loads per squared rotor speed into a (3, 6) float64 array and the compiled kernel
`hub_loads` turns it into the mean loads over one physics substep, with the same sinc averaging
the MuJoCo plant uses for its `BladeImbalance` force.  MuJoCo-free (numpy, scipy, numba).

Blade-element model (hover, first order in angles), after Leishman, *Principles of Helicopter
Aerodynamics* (2nd ed., Sec. 3.3, blade element momentum theory, eqs. 3.123-3.131), and the
damage model of de Alvear Cardenas & de Visser (github `joigalcar3/Blade_damage`: `Blade.py`
removes the blade sections beyond the cut and scales the blade mass with the remaining area;
`BladeSection.py` integrates lift and drag per section and takes the moment r x dT of each
section's thrust about the hub; `Propeller.py` turns the shifted centre of mass into a
centrifugal force m r_cg omega^2 rotating with the propeller).  Here, per blade and per unit
r = radius / R, with chord c(r), twist theta(r), lift slope a, profile drag c_d, local inflow
ratio lambda(r) = v_i / (Omega R):

    dC_T/dr = (c / (2 pi R)) a (theta r^2 - lambda r)                   (thrust, per blade)
    dC_Q/dr = (c / (2 pi R)) (a (theta r - lambda) lambda r + c_d r^3)  (torque, per blade)
    dC_H/dr = dC_Q/dr / r                                                (in-plane drag force)

in units of rho pi R^2 (Omega R)^2 (times R for torque).  The inflow of each annulus follows
from momentum with the n blades present there (local solidity sigma_n = n c / (pi R)) and
Prandtl's tip loss F:  4 F lambda^2 r = (sigma_n a / 2)(theta r^2 - lambda r), i.e.
lambda = (sigma_n a / (16 F)) (sqrt(1 + 32 F theta r / (sigma_n a)) - 1),
F = (2 / pi) arccos(exp(-(n / 2)(r_tip - r) / lambda)), solved by fixed-point iteration.  A
blade cut from r_cut = (1 - cut_fraction) to its tip leaves n = B - 1 blades in the outer
annulus, whose inflow drops so the intact blades carry a little more there (de Alvear simply
drops the sections; the momentum balance is the one refinement).  When every blade is cut the
rotor is a smaller rotor with its tip at r_cut.  Only ratios of these integrals are used: the
absolute thrust is the quadrotor's kappa omega^2 (the paper's model), so a, c_d and the
geometry shape the distribution, not the level.

Frames and signs (the MuJoCo plant's, `mjcsd.systems.quadrotor`): the loads act at the rotor
hub (site rotorN_hub) in the body frame x forward, y left, z up, thrust along +z.  phi is the
plant's rotor angle about body z-up (phi-dot = spin omega, spin = +1 counter-clockwise seen
from above, `ROTOR_YAW_SIGN`), and it is the direction in which the mass-imbalance force points:
the removed tip lies at psi_c = phi + pi, on the cut blade, and the force of the remaining
rotor's offset centre of mass points away from it (phase 0, the plant's `BladeImbalance`
convention).  The lift missing at psi_c is a downward force there, whose moment about the hub
r x (0, 0, -dT) points along psi_c + pi / 2 = phi - pi / 2 (modulo 2 pi) in the rotor plane,
perpendicular to the cut blade, whichever way the rotor spins.  The drag missing on the cut
blade leaves a net in-plane force along the cut blade's direction of motion,
psi_c + spin pi / 2 = phi + pi + spin pi / 2.  In forward flight the cut blade's lost lift
grows as it advances, so the thrust dips when it advances: for flight along body +x the ripple
is cos(phi + spin pi / 2) in phase.  See docs/blade-damage.md for the derivations.

The per-substep load kernels (`hub_loads`, `hub_loads_in_wind`, `mass_imbalance_coefficients`) are
in `mjcsd.systems.blade_loads`, re-exported here.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from mjcsd.parameters.quadrotor import ROTOR_YAW_SIGN, QuadrotorParameters
# The load kernels the flight loop and the plant run per substep live in `blade_loads` (re-exported).
from mjcsd.systems.blade_loads import (FORCE, FORCE_PHASE, HARMONICS, MOMENT, MOMENT_PHASE,  # noqa: F401
                                       RIPPLE, RIPPLE_PHASE, _is_number, _wrap, hub_loads, hub_loads_in_wind,
                                       mass_imbalance_coefficients)

READINGS = ("thrust", "rotor_speed")

_INCH = 0.0254  # [m]


# de Alvear Cardenas' measured Parrot Bebop 2 tri-blade (joigalcar3/Blade_damage, user_input.py and
# README.md): radius 75 mm, hub radius 11 mm, chord 13 mm at the hub, 20 mm a further 32 mm out,
# 8 mm at the tip.
_BEBOP_RADIUS = 0.075
_BEBOP_STATIONS = (0.011 / _BEBOP_RADIUS, 0.043 / _BEBOP_RADIUS, 1.0)
_BEBOP_CHORDS = (0.013 / _BEBOP_RADIUS, 0.020 / _BEBOP_RADIUS, 0.008 / _BEBOP_RADIUS)  # c / R


@dataclasses.dataclass(frozen=True)
class PropellerModel:
    """A 3-inch tri-blade propeller for the blade-element damage model.

    Geometry: radius 38.1 mm (a 3-inch, 76.2 mm, propeller), 3 blades (3-inch craft commonly fly
    tri-blades; the paper's craft is a 3-inch quadrotor, Section IV, and does not name its
    propeller).  Planform: de Alvear Cardenas' measured Bebop 2 tri-blade (github
    `joigalcar3/Blade_damage`, `user_input.py`: radius 75 mm, hub radius 11 mm, chords 13 / 20 /
    8 mm at the hub / 32 mm further out / the tip) scaled to R: hub radius 5.6 mm, chords 6.6 /
    10.2 / 4.1 mm at r / R = 0.147 / 0.573 / 1, piecewise linear; solidity B c_mean / (pi R) =
    0.19.  Twist: a helix of pitch 2.5 inch (tan theta = P / (2 pi r R); 3-inch props are sold
    with 1.6-3.5 inch pitch, e.g. "3025" for 3 x 2.5 inch).  An estimate, and a consistency
    check rather than a fit: with this planform the blade-element model below lifts 1.06 N per
    rotor, m g / 4 at the paper's 0.433 kg, at 20000 rpm, the hover speed the TU Delft 3-inch
    Indiflight profile assumes (tudelft/indiflightSupport,
    Documentation/Drones/CineRat/MTKS_CineRat_profile.txt: indi_act_hover_rpm = 20000).  The
    cut that gives a loss depends on the pitch only mildly: from 1.6 to 3 inch the one-blade
    cut for the paper's 14.6 % LOE goes from 0.40 to 0.35 R, for 21.5 % from 0.71 to 0.56 R.
    (De Alvear's measured twist, 26.39 -> 4.46 deg, has a much flatter tip; `twists_deg` takes
    any station-wise twist instead of `pitch_m`.)

    Aerodynamics (estimates, not measured for this propeller): lift slope a = 5.7 /rad (0.9 x
    2 pi, a thin cambered section at the Reynolds numbers of 1e4-5e4 a 3-inch tip sees), profile
    drag c_d = 0.03, Prandtl tip loss on.  Only ratios of blade-element integrals are used
    (thrust and torque fractions, centres of lift), so these set the shape of the load
    distribution, not its level.

    Mass: polycarbonate, density 1200 kg/m^3 (the usual 1.20 g/cm^3 of PC; glass-filled nylon
    props are 1.1-1.4), solid cross-section c(r) t(r) with thickness tapering linearly from
    1.5 mm at the hub radius to 0.6 mm at the tip (estimates).  That is 0.72-1.8 kg/m^2 of blade
    area, around the 1.14 kg/m^2 of de Alvear's measured blade (1.11 g over 976 mm^2), and a
    blade of about 0.3 g.

    radial_stations : r / R of the planform stations, from hub_radius / radius up to 1.
    chord_ratios : chord / R at each station.
    pitch_m : helical pitch P [m] (twist tan theta = P / (2 pi r R)); or None with
    twists_deg : geometric pitch angle theta [deg] at each station (piecewise linear).
    """

    radius_m: float = 3.0 * _INCH / 2.0  # R [m]
    blade_count: int = 3  # B
    hub_radius_m: float = _BEBOP_STATIONS[0] * 3.0 * _INCH / 2.0  # [m]
    radial_stations: tuple[float, ...] = _BEBOP_STATIONS
    chord_ratios: tuple[float, ...] = _BEBOP_CHORDS
    pitch_m: float | None = 2.5 * _INCH  # P [m]: helical twist tan(theta) = P / (2 pi r R)
    twists_deg: tuple[float, ...] | None = None  # theta [deg] at the stations, instead of pitch_m
    lift_slope_per_rad: float = 5.7  # a [1/rad]
    drag_coefficient: float = 0.03  # c_d [-]
    tip_loss: bool = True
    material_density_kg_m3: float = 1200.0
    thickness_hub_m: float = 1.5e-3
    thickness_tip_m: float = 0.6e-3
    nodes_per_segment: int = 48  # Gauss-Legendre nodes per piece of the radial integrals

    def __post_init__(self) -> None:
        for name in ("radius_m", "hub_radius_m", "lift_slope_per_rad", "material_density_kg_m3",
                     "thickness_hub_m", "thickness_tip_m"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"PropellerModel.{name} must be a positive finite number, got {value!r}")
        if not (_is_number(self.drag_coefficient) and math.isfinite(self.drag_coefficient)
                and self.drag_coefficient >= 0):
            raise ValueError(f"PropellerModel.drag_coefficient must be >= 0, got {self.drag_coefficient!r}")
        if not (isinstance(self.blade_count, int) and not isinstance(self.blade_count, bool)
                and self.blade_count >= 2):
            raise ValueError(f"PropellerModel.blade_count must be an integer >= 2, got {self.blade_count!r}")
        if not (isinstance(self.nodes_per_segment, int) and self.nodes_per_segment >= 4):
            raise ValueError(f"PropellerModel.nodes_per_segment must be an integer >= 4, got {self.nodes_per_segment!r}")
        if not isinstance(self.tip_loss, bool):
            raise ValueError(f"PropellerModel.tip_loss must be True or False, got {self.tip_loss!r}")
        if self.hub_radius_m >= self.radius_m:
            raise ValueError(f"PropellerModel.hub_radius_m ({self.hub_radius_m!r}) must be below radius_m ({self.radius_m!r})")
        stations = np.asarray(self.radial_stations, dtype=float)
        n = len(stations)
        if n < 2 or len(self.chord_ratios) != n:
            raise ValueError("PropellerModel.radial_stations and chord_ratios must be equally long (>= 2)")
        if not (np.all(np.isfinite(stations)) and np.all(np.diff(stations) > 0)):
            raise ValueError(f"PropellerModel.radial_stations must increase strictly, got {self.radial_stations!r}")
        if abs(stations[0] - self.hub_radius_m / self.radius_m) > 1e-9 or abs(stations[-1] - 1.0) > 1e-12:
            raise ValueError("PropellerModel.radial_stations must run from hub_radius_m / radius_m to 1")
        chords = np.asarray(self.chord_ratios, dtype=float)
        if not (np.all(np.isfinite(chords)) and np.all(chords > 0)):
            raise ValueError(f"PropellerModel.chord_ratios must be positive, got {self.chord_ratios!r}")
        if (self.pitch_m is None) == (self.twists_deg is None):
            raise ValueError("PropellerModel needs exactly one of pitch_m and twists_deg")
        if self.pitch_m is not None:
            if not _is_number(self.pitch_m) or not math.isfinite(self.pitch_m) or self.pitch_m <= 0:
                raise ValueError(f"PropellerModel.pitch_m must be a positive finite number, got {self.pitch_m!r}")
        else:
            twists = np.asarray(self.twists_deg, dtype=float)
            if len(twists) != n:
                raise ValueError("PropellerModel.twists_deg must have one angle per radial station")
            if not (np.all(np.isfinite(twists)) and np.all(twists > 0) and np.all(twists < 90)):
                raise ValueError(f"PropellerModel.twists_deg must lie in (0, 90), got {self.twists_deg!r}")

    # ------------------------------------------------------------------ geometry

    @property
    def hub_ratio(self) -> float:
        """Hub radius / R."""
        return self.radial_stations[0]

    def chord_ratio(self, r) -> np.ndarray:
        """c / R at r = radius / R (piecewise linear between the stations)."""
        return np.interp(r, self.radial_stations, self.chord_ratios)

    def twist_rad(self, r) -> np.ndarray:
        """theta [rad] at r = radius / R: the helix of pitch_m, or piecewise linear between the stations."""
        if self.pitch_m is not None:
            return np.arctan(self.pitch_m / (2.0 * math.pi * np.asarray(r, dtype=float) * self.radius_m))
        return np.radians(np.interp(r, self.radial_stations, self.twists_deg))

    def mass_per_length_kg_m(self, r) -> np.ndarray:
        """Blade mass per unit span [kg/m] at r = radius / R: density x chord x thickness."""
        r = np.asarray(r, dtype=float)
        hub = self.hub_ratio
        thickness = self.thickness_hub_m + (self.thickness_tip_m - self.thickness_hub_m) * (r - hub) / (1.0 - hub)
        return self.material_density_kg_m3 * self.chord_ratio(r) * self.radius_m * thickness

    def blade_mass_kg(self) -> float:
        """Mass of one healthy blade [kg] (hub excluded)."""
        nodes, weights = self._nodes(self.hub_ratio, 1.0)
        return float(np.sum(weights * self.mass_per_length_kg_m(nodes)) * self.radius_m)

    def tip_mass_moment(self, cut_ratio: float) -> tuple[float, float]:
        """(m_u [kg], m_u r_u [kg m]) of one blade's part beyond r = cut_ratio."""
        if cut_ratio >= 1.0:
            return 0.0, 0.0
        nodes, weights = self._nodes(max(cut_ratio, self.hub_ratio), 1.0)
        density = weights * self.mass_per_length_kg_m(nodes) * self.radius_m
        return float(np.sum(density)), float(np.sum(density * nodes) * self.radius_m)

    # ------------------------------------------------------------------ blade elements

    def inflow(self, r, blades_present: int, tip_ratio: float = 1.0) -> np.ndarray:
        """Local inflow ratio lambda(r) = v_i / (Omega R) in hover (blade element momentum theory).

        `blades_present` blades sweep the annulus at r; Prandtl's tip loss counts them and takes
        the tip at r = tip_ratio.  Fixed-point iteration on F (Leishman, Sec. 3.3.7).
        """
        r = np.asarray(r, dtype=float)
        sigma_a = blades_present * self.chord_ratio(r) / math.pi * self.lift_slope_per_rad
        theta = self.twist_rad(r)
        loss = np.ones_like(r)
        for _ in range(200):
            # k (sqrt(1 + 2 theta r / k) - 1) without the cancellation where F -> 0
            lam = 2.0 * theta * r / (np.sqrt(1.0 + 2.0 * theta * r * 16.0 * loss / sigma_a) + 1.0)
            if not self.tip_loss:
                return lam
            f = 0.5 * blades_present * (tip_ratio - r) / np.maximum(lam, 1e-300)
            new_loss = np.maximum((2.0 / math.pi) * np.arccos(np.exp(-np.maximum(f, 0.0))), 1e-12)
            if np.max(np.abs(new_loss - loss)) < 1e-14:
                loss = new_loss
                break
            loss = new_loss
        return 2.0 * theta * r / (np.sqrt(1.0 + 2.0 * theta * r * 16.0 * loss / sigma_a) + 1.0)

    def sectional_loads(self, r, blades_present: int, tip_ratio: float = 1.0) -> dict[str, np.ndarray]:
        """Per-blade loads per unit r at r = radius / R, in rho pi R^2 (Omega R)^2 units.

        Keys: "thrust" dC_T/dr, "torque" dC_Q/dr (x R), "drag" dC_H/dr (the in-plane force along
        the blade's motion, opposite to it on the blade), "thrust_per_speed" d(dC_T/dr)/du: the
        change of the thrust with the section's tangential speed u = U_T / (Omega R) at fixed
        inflow, for the forward-flight ripple.
        """
        r = np.asarray(r, dtype=float)
        lam = self.inflow(r, blades_present, tip_ratio)
        solidity = self.chord_ratio(r) / (2.0 * math.pi)
        theta, a = self.twist_rad(r), self.lift_slope_per_rad
        lift = a * (theta * r - lam)  # a alpha r
        drag = solidity * (lift * lam + self.drag_coefficient * r * r)
        return {"thrust": solidity * lift * r, "torque": drag * r, "drag": drag,
                "thrust_per_speed": solidity * a * (2.0 * theta * r - lam), "inflow": lam}

    def _nodes(self, start: float, stop: float) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Legendre nodes and weights on [start, stop], split at the planform stations."""
        breaks = [start] + [s for s in self.radial_stations if start < s < stop] + [stop]
        # Prandtl's F goes as sqrt(distance to the tip): pieces halving towards the end.
        last = breaks[-2]
        breaks[-1:] = [stop - (stop - last) * 0.5 ** k for k in range(1, 13)] + [stop]
        base, base_weights = np.polynomial.legendre.leggauss(self.nodes_per_segment)
        nodes, weights = [], []
        for low, high in zip(breaks[:-1], breaks[1:]):
            nodes.append(0.5 * (high - low) * base + 0.5 * (high + low))
            weights.append(0.5 * (high - low) * base_weights)
        return np.concatenate(nodes), np.concatenate(weights)

    def blade_integrals(self, start: float, stop: float, blades_present: int,
                        tip_ratio: float = 1.0) -> dict[str, float]:
        """Per-blade integrals over r in [start, stop] of the sectional loads (see `sectional_loads`).

        Adds "lift_moment": the integral of r dC_T/dr (first moment of the thrust about the hub, / R).
        """
        if stop <= start:
            return {"thrust": 0.0, "torque": 0.0, "drag": 0.0, "thrust_per_speed": 0.0, "lift_moment": 0.0}
        nodes, weights = self._nodes(start, stop)
        loads = self.sectional_loads(nodes, blades_present, tip_ratio)
        result = {key: float(np.sum(weights * loads[key])) for key in ("thrust", "torque", "drag", "thrust_per_speed")}
        result["lift_moment"] = float(np.sum(weights * loads["thrust"] * nodes))
        return result

    def healthy_blade(self) -> dict[str, float]:
        """One blade's integrals on the healthy rotor."""
        return self.blade_integrals(self.hub_ratio, 1.0, self.blade_count)

    def thrust_centre_ratio(self) -> float:
        """Centre of lift of a healthy blade, r / R."""
        blade = self.healthy_blade()
        return blade["lift_moment"] / blade["thrust"]


@dataclasses.dataclass(frozen=True)
class _RotorLoads:
    """Blade-element integrals of a damaged rotor (per-blade, rho pi R^2 (Omega R)^2 units)."""

    healthy_thrust: float  # C_T of the healthy rotor
    healthy_torque: float  # C_Q of the healthy rotor
    thrust: float  # C_T of the damaged rotor
    torque: float  # C_Q of the damaged rotor
    lost_thrust: float  # T_intact - T_cut (per blade): thrust the cut blade no longer carries
    lost_lift_moment: float  # its first moment about the hub (/ R)
    lost_drag: float  # H_intact - H_cut: the in-plane drag the cut blade no longer carries
    lost_thrust_per_speed: float  # S_intact - S_cut: the forward-flight sensitivity it lacks


@functools.lru_cache(maxsize=256)
def _damaged_rotor(prop: PropellerModel, cut_fraction: float, blades_cut: int) -> _RotorLoads:
    """Blade-element integrals of a rotor with `blades_cut` blades cut at r = 1 - cut_fraction."""
    count, hub, cut = prop.blade_count, prop.hub_ratio, 1.0 - cut_fraction
    healthy = prop.healthy_blade()
    healthy_thrust, healthy_torque = count * healthy["thrust"], count * healthy["torque"]
    if cut_fraction == 0.0:
        return _RotorLoads(healthy_thrust, healthy_torque, healthy_thrust, healthy_torque, 0.0, 0.0, 0.0, 0.0)
    if blades_cut == count:  # a smaller rotor: tip at the cut, nothing asymmetric
        blade = prop.blade_integrals(hub, cut, count, tip_ratio=cut)
        return _RotorLoads(healthy_thrust, healthy_torque, count * blade["thrust"], count * blade["torque"],
                           0.0, 0.0, 0.0, 0.0)
    inner = prop.blade_integrals(hub, cut, count)  # every blade sweeps the inner annulus
    outer = prop.blade_integrals(cut, 1.0, count - 1)  # the intact blades alone sweep the outer one
    # Inboard of the cut the intact and cut blades carry the same loads, so what the cut blade
    # lacks against an intact one is the intact blades' outer part.
    return _RotorLoads(healthy_thrust, healthy_torque,
                       count * inner["thrust"] + (count - 1) * outer["thrust"],
                       count * inner["torque"] + (count - 1) * outer["torque"],
                       outer["thrust"], outer["lift_moment"], outer["drag"], outer["thrust_per_speed"])


@dataclasses.dataclass(frozen=True)
class BladeDamage:
    """A cut propeller: the fraction of the radius cut off the tip of one blade (or of all blades).

    cut_fraction : fraction of the radius R removed from the tip, in [0, 1 - hub / R); the cut
        blade ends at (1 - cut_fraction) R.
    blades_cut : 1 (one blade cut: LOE plus every asymmetric load) or the blade count (an even
        cut on all blades: only the LOE; no imbalance, no 1P moment, no ripple).
    mass : the mass imbalance m_u r_u omega^2 of the removed tip (1P in-plane force).
    aerodynamic : the 1P hub moment of the lift the cut blade no longer carries and the 1P
        in-plane force of the drag it no longer carries.
    harmonics : (h2, h3), amplitudes of the 2P and 3P lines as fractions of the 1P line, applied
        to the force, the moment and the ripple alike (0, 0 by default: no source fixes them).
    ripple : the 1P thrust (and, through the same actuator, yaw-torque) ripple in forward flight,
        proportional to the advance ratio.
    rotor : the damaged rotor, 1..4 (default 3, the aft-left one, as in the paper's flights).
    propeller : the `PropellerModel`.
    """

    cut_fraction: float
    blades_cut: int = 1
    mass: bool = True
    aerodynamic: bool = True
    harmonics: tuple[float, float] = (0.0, 0.0)
    ripple: bool = True
    rotor: int = 3
    propeller: PropellerModel = PropellerModel()

    def __post_init__(self) -> None:
        if not isinstance(self.propeller, PropellerModel):
            raise ValueError(f"propeller must be a PropellerModel, got {self.propeller!r}")
        limit = 1.0 - self.propeller.hub_ratio
        value = self.cut_fraction
        if not _is_number(value) or not math.isfinite(value):
            raise ValueError(f"cut_fraction must be a finite number, got {value!r}")
        if value < 0:
            raise ValueError(f"cut_fraction must be >= 0 (negative damage), got {value!r}")
        if value >= 1 or value >= limit:
            raise ValueError(f"cut_fraction must be in [0, {limit:.4g}) (the hub is at {self.propeller.hub_ratio:.4g} R), got {value!r}")
        if self.blades_cut not in (1, self.propeller.blade_count) or isinstance(self.blades_cut, bool):
            raise ValueError(f"blades_cut must be 1 or {self.propeller.blade_count} (all), got {self.blades_cut!r}")
        for name in ("mass", "aerodynamic", "ripple"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        harmonics = self.harmonics
        if (not isinstance(harmonics, (tuple, list)) or len(harmonics) != 2
                or not all(_is_number(h) and math.isfinite(h) and h >= 0 for h in harmonics)):
            raise ValueError(f"harmonics must be two non-negative fractions (h2, h3) of 1P, got {harmonics!r}")
        object.__setattr__(self, "harmonics", (float(harmonics[0]), float(harmonics[1])))
        object.__setattr__(self, "cut_fraction", float(value))
        if self.rotor not in (1, 2, 3, 4) or isinstance(self.rotor, bool):
            raise ValueError(f"rotor must be 1..4, got {self.rotor!r}")

    # ------------------------------------------------------------------ construction from the LOE

    @classmethod
    def from_loss_of_effectiveness(cls, loss: float, *, reading: str = "thrust", **options) -> "BladeDamage":
        """The damage whose `loss_of_effectiveness(reading)` is `loss` (e.g. the paper's 0.146, 0.215).

        Solves for cut_fraction (the LOE rises monotonically with it); `options` are the other
        fields (blades_cut, mass, ..., propeller).
        """
        from scipy.optimize import brentq

        if reading not in READINGS:
            raise ValueError(f"reading must be one of {READINGS}, got {reading!r}")
        if not _is_number(loss) or not math.isfinite(loss) or loss < 0:
            raise ValueError(f"loss of effectiveness must be a finite number >= 0, got {loss!r}")
        if "cut_fraction" in options:
            raise ValueError("from_loss_of_effectiveness sets cut_fraction itself; do not pass it")
        if loss == 0:
            return cls(0.0, **options)
        propeller = options.get("propeller", PropellerModel())
        largest = (1.0 - propeller.hub_ratio) * (1.0 - 1e-9)
        top = cls(largest, **options).loss_of_effectiveness(reading)
        if loss >= top:
            raise ValueError(f"loss of effectiveness {loss!r} is not reachable by this cut (at most {top:.4g})")
        cut = brentq(lambda x: cls(x, **options).loss_of_effectiveness(reading) - loss, 0.0, largest,
                     xtol=1e-14, rtol=1e-14)
        return cls(float(cut), **options)

    # ------------------------------------------------------------------ blade-element results

    @property
    def cut_ratio(self) -> float:
        """r / R where the cut blade(s) end."""
        return 1.0 - self.cut_fraction

    @property
    def spin(self) -> float:
        """Spin of the damaged rotor about body z-up on the paper's airframe: +1 counter-clockwise
        seen from above (`spin_on` for another airframe)."""
        return float(ROTOR_YAW_SIGN[self.rotor - 1])

    def spin_on(self, parameters: QuadrotorParameters) -> float:
        """Spin of the damaged rotor about body z-up on the airframe `parameters`."""
        return float(parameters.spin_signs()[self.rotor - 1])

    def _rotor_loads(self) -> _RotorLoads:
        return _damaged_rotor(self.propeller, self.cut_fraction, self.blades_cut)

    # ------------------------------------------------------------------ summaries

    def thrust_fraction(self) -> float:
        """lambda_T = T_damaged / T_healthy at the same rotor speed (kappa_dmg = lambda kappa, eq. loe)."""
        loads = self._rotor_loads()
        return loads.thrust / loads.healthy_thrust

    def torque_fraction(self) -> float:
        """lambda_Q = Q_damaged / Q_healthy at the same rotor speed (the drag torque the cut leaves)."""
        loads = self._rotor_loads()
        return loads.torque / loads.healthy_torque

    def hover_speed_ratio(self) -> float:
        """omega_damaged / omega_healthy of the damaged rotor in trimmed level hover.

        On the symmetric X quadrotor, zero roll and pitch moments force T1 = T4 and T2 = T3
        whichever rotor is damaged; zero yaw moment with yaw reactions nu omega^2 (lambda_Q nu on
        the damaged rotor) then gives the damaged rotor T = m g / (3 + lambda_Q / lambda_T), so
        (omega_d / omega_h)^2 = 4 / (3 lambda_T + lambda_Q).
        """
        return math.sqrt(4.0 / (3.0 * self.thrust_fraction() + self.torque_fraction()))

    def loss_of_effectiveness(self, reading: str = "thrust") -> float:
        """Loss of effectiveness 1 - lambda of the damaged rotor.

        reading "thrust" (default): 1 - lambda_T, the thrust the rotor loses at a given speed,
            which is what the paper's eq. loe scales (kappa_dmg = lambda kappa) and what the
            simulated plant's loss_of_effectiveness means.
        reading "rotor_speed": the paper's estimate from the real flights, "the proportional change
            in rotor speed of the affected motor required to sustain hovering flight", read as
            lambda = (omega_healthy / omega_damaged)^2 with omega_damaged from the trimmed hover
            (`hover_speed_ratio`): 1 - (3 lambda_T + lambda_Q) / 4.  It equals the thrust
            reading when the cut costs the same fraction of torque as of thrust.
        """
        if reading == "thrust":
            return 1.0 - self.thrust_fraction()
        if reading == "rotor_speed":
            return 1.0 - self.hover_speed_ratio() ** -2
        raise ValueError(f"reading must be one of {READINGS}, got {reading!r}")

    def lost_lift_fraction(self) -> float:
        """epsilon: the thrust the cut blade no longer carries (vs an intact blade), / T_healthy."""
        loads = self._rotor_loads()
        return loads.lost_thrust / loads.healthy_thrust

    def centre_of_lost_lift_m(self) -> float:
        """r_c [m]: where the lift the cut blade no longer carries acts (nan when none is lost)."""
        loads = self._rotor_loads()
        if loads.lost_thrust == 0.0:
            return math.nan
        return loads.lost_lift_moment / loads.lost_thrust * self.propeller.radius_m

    def removed_mass_kg(self) -> float:
        """Mass m_u of the removed tip(s) [kg] (all of them when every blade is cut)."""
        return self.propeller.tip_mass_moment(self.cut_ratio)[0] * self.blades_cut

    def imbalance_kg_m(self) -> float:
        """m_u r_u [kg m] of the removed tip: 0 for an even cut on all blades."""
        if self.blades_cut == self.propeller.blade_count or self.cut_fraction == 0.0:
            return 0.0
        return self.propeller.tip_mass_moment(self.cut_ratio)[1]

    def ripple_per_advance_ratio(self) -> float:
        """1P thrust ripple amplitude per unit advance ratio, as a fraction of the damaged thrust.

        Blade element at fixed inflow: a section's thrust goes with U_T (2 theta U_T - U_P); in
        forward flight at advance ratio mu its tangential speed is Omega r + mu Omega R
        cos(azimuth of its motion - flight direction), so to first order in mu each blade adds
        mu S_k cos(...) with S_k = the integral of d(dC_T/dr)/du.  Symmetric blades cancel; the
        cut blade's missing (S_intact - S_cut) leaves a 1P ripple.
        """
        loads = self._rotor_loads()
        return loads.lost_thrust_per_speed / loads.thrust

    # ------------------------------------------------------------------ loads for the flight loop

    def load_coefficients(self, parameters: QuadrotorParameters = QuadrotorParameters()) -> np.ndarray:
        """(3, 6) float64: rows 1P, 2P, 3P; columns force [N s^2], moment [N m s^2], ripple per
        advance ratio [-], force phase, moment phase, ripple phase [rad] (see `hub_loads`).

        Thrust-based loads scale with the healthy rotor's kappa (parameters.thrust_coefficient):
        a fraction x of the healthy thrust at speed omega is x kappa omega^2.  The loss of
        effectiveness itself is not in the array: the plant scales the damaged rotor's kappa by
        `thrust_fraction()`.
        """
        if not isinstance(parameters, QuadrotorParameters):
            raise ValueError(f"parameters must be QuadrotorParameters, got {parameters!r}")
        coefficients = np.zeros((HARMONICS, 6))
        if self.cut_fraction == 0.0 or self.blades_cut == self.propeller.blade_count:
            return coefficients
        loads = self._rotor_loads()
        per_thrust = parameters.thrust_coefficient / loads.healthy_thrust  # N s^2 per unit C_T
        spin = self.spin_on(parameters)
        force = complex(0.0, 0.0)
        if self.mass:
            force += self.imbalance_kg_m()  # phase 0: away from the removed tip
        if self.aerodynamic:
            # Missing drag: net force along the cut blade's motion, psi_c + spin pi/2 = phi + pi + spin pi/2.
            force += loads.lost_drag * per_thrust * np.exp(1j * (math.pi + spin * math.pi / 2.0))
            moment = loads.lost_lift_moment * per_thrust * self.propeller.radius_m
            coefficients[0, MOMENT] = moment
            coefficients[0, MOMENT_PHASE] = -math.pi / 2.0  # psi_c + pi/2 = phi + 3 pi / 2
        if force != 0:
            coefficients[0, FORCE] = abs(force)
            coefficients[0, FORCE_PHASE] = math.atan2(force.imag, force.real)
        if self.ripple:
            coefficients[0, RIPPLE] = self.ripple_per_advance_ratio()
            coefficients[0, RIPPLE_PHASE] = spin * math.pi / 2.0  # thrust dips as the cut blade advances
        for row, fraction in ((1, self.harmonics[0]), (2, self.harmonics[1])):
            harmonic = row + 1
            for amplitude, phase in ((FORCE, FORCE_PHASE), (MOMENT, MOMENT_PHASE), (RIPPLE, RIPPLE_PHASE)):
                if fraction > 0 and coefficients[0, amplitude] > 0:
                    coefficients[row, amplitude] = fraction * coefficients[0, amplitude]
                    # A chosen convention (not derived): the hP line peaks where the 1P line does.
                    coefficients[row, phase] = _wrap(harmonic * coefficients[0, phase])
        return coefficients

    def hover_loads(self, parameters: QuadrotorParameters = QuadrotorParameters()) -> dict[str, float]:
        """1P load amplitudes at the damaged rotor's trimmed hover speed (a summary for reports).

        The speed is `hover_speed_ratio()` times the healthy hover speed of `parameters`, i.e. with
        the cut blade's torque fraction in the yaw balance.
        """
        omega = parameters.hover_rotor_speed() * self.hover_speed_ratio()
        coefficients = self.load_coefficients(parameters)
        weight = parameters.mass * parameters.gravity
        return {"rotor_speed_rad_s": omega, "frequency_hz": omega / (2.0 * math.pi),
                "force_n": coefficients[0, FORCE] * omega ** 2,
                "force_fraction_of_weight": coefficients[0, FORCE] * omega ** 2 / weight,
                "moment_n_m": coefficients[0, MOMENT] * omega ** 2,
                "moment_fraction_of_weight_times_arm": coefficients[0, MOMENT] * omega ** 2 / (weight * parameters.arm),
                "mass_force_n": self.imbalance_kg_m() * omega ** 2 if self.mass else 0.0}

    def describe(self, parameters: QuadrotorParameters = QuadrotorParameters()) -> dict[str, float | int | bool | str]:
        """Flat record of the damage and everything derived from it (for tables and episode metadata)."""
        centre = self.centre_of_lost_lift_m()
        record = {"cut_fraction": self.cut_fraction, "cut_length_m": self.cut_fraction * self.propeller.radius_m,
                  "blades_cut": self.blades_cut, "rotor": self.rotor, "mass": self.mass,
                  "aerodynamic": self.aerodynamic, "ripple": self.ripple,
                  "harmonic_2": self.harmonics[0], "harmonic_3": self.harmonics[1],
                  "loss_of_effectiveness": self.loss_of_effectiveness("thrust"),
                  "loss_of_effectiveness_rotor_speed": self.loss_of_effectiveness("rotor_speed"),
                  "thrust_fraction": self.thrust_fraction(), "torque_fraction": self.torque_fraction(),
                  "lost_lift_fraction": self.lost_lift_fraction(),
                  "centre_of_lost_lift_m": centre if math.isfinite(centre) else 0.0,
                  "removed_mass_kg": self.removed_mass_kg(), "imbalance_kg_m": self.imbalance_kg_m(),
                  "ripple_per_advance_ratio": self.ripple_per_advance_ratio()}
        record.update({f"hover_{key}": float(value) for key, value in self.hover_loads(parameters).items()})
        return record
