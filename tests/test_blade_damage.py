"""Tests of the blade-element damage model and its hub-load kernel (mjcsd.systems.blade_damage).

References are independent of the module's own arithmetic: scipy quadrature of the sectional
loads, the ideal-twist rotor of momentum theory in closed form, a hover trim solved with the
paper's M_c, cross products for the load directions, FFTs of the kernel's output, and the MuJoCo
plant's own `_imbalance_forces`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from mjcsd.systems import blade_damage as bd
from mjcsd.systems.blade_damage import (
    BladeDamage,
    PropellerModel,
    hub_loads,
    hub_loads_in_wind,
    mass_imbalance_coefficients,
)
from mjcsd.parameters.quadrotor import ROTOR_YAW_SIGN, QuadrotorParameters

PROPELLER = PropellerModel()
PARAMETERS = QuadrotorParameters()
PAPER_LOSSES = (0.146, 0.215)  # Section IV: LOE of the cut propellers on the aft-left rotor


def loads(coefficients, phi, omega, dt=0.0, advance_ratio=0.0, flight_azimuth=None):
    out = np.full(5, np.nan)
    if flight_azimuth is None:
        hub_loads(coefficients, phi, omega, dt, advance_ratio, out)
    else:
        hub_loads_in_wind(coefficients, phi, omega, dt, advance_ratio, flight_azimuth, out)
    return out


# ---------------------------------------------------------------------- blade element model

@pytest.mark.parametrize("blades_present, start", [(3, None), (2, 0.6)])
def test_blade_element_integrals_match_scipy_quadrature(blades_present, start):
    """The Gauss-Legendre radial integrals equal scipy's adaptive quadrature of the same sections."""
    start = PROPELLER.hub_ratio if start is None else start
    ours = PROPELLER.blade_integrals(start, 1.0, blades_present)
    points = [s for s in PROPELLER.radial_stations if start < s < 1.0]
    for key in ("thrust", "torque", "drag", "thrust_per_speed"):
        reference, _ = integrate.quad(
            lambda r: float(PROPELLER.sectional_loads(np.array([r]), blades_present)[key][0]),
            start, 1.0, points=points or None, epsabs=1e-14, epsrel=1e-11, limit=200)
        assert ours[key] == pytest.approx(reference, rel=1e-8)
    moment, _ = integrate.quad(
        lambda r: r * float(PROPELLER.sectional_loads(np.array([r]), blades_present)["thrust"][0]),
        start, 1.0, points=points or None, epsabs=1e-14, epsrel=1e-11, limit=200)
    assert ours["lift_moment"] == pytest.approx(moment, rel=1e-8)


def test_ideal_twist_rotor_matches_momentum_theory():
    """Constant chord, ideal twist theta_tip / r, no tip loss, no drag: uniform inflow in closed form.

    4 lambda^2 = (sigma a / 2)(theta_tip - lambda), C_T = 2 lambda^2 (1 - r0^2), C_Q = lambda C_T
    (Leishman, Principles of Helicopter Aerodynamics, Sec. 3.3, the ideal rotor).
    """
    hub, chord, theta_tip, blades, slope = 0.15, 0.2, 0.12, 3, 5.7
    stations = tuple(np.linspace(hub, 1.0, 600))
    propeller = PropellerModel(hub_radius_m=hub * 0.0381, radial_stations=stations,
                               chord_ratios=(chord,) * len(stations), pitch_m=None,
                               twists_deg=tuple(np.degrees(theta_tip / np.array(stations))),
                               lift_slope_per_rad=slope, drag_coefficient=0.0, tip_loss=False,
                               nodes_per_segment=4)
    sigma_a = blades * chord / math.pi * slope
    inflow = sigma_a / 16.0 * (math.sqrt(1.0 + 32.0 * theta_tip / sigma_a) - 1.0)
    thrust = 2.0 * inflow ** 2 * (1.0 - hub ** 2)
    blade = propeller.healthy_blade()
    assert blades * blade["thrust"] == pytest.approx(thrust, rel=1e-4)
    assert blades * blade["torque"] == pytest.approx(inflow * thrust, rel=1e-4)
    np.testing.assert_allclose(propeller.inflow(np.linspace(hub, 0.99, 20), blades), inflow, rtol=1e-4)


def test_propeller_numbers_are_those_documented():
    assert PROPELLER.radius_m == pytest.approx(0.0381)
    assert PROPELLER.blade_count == 3
    chords_mm = np.array(PROPELLER.chord_ratios) * PROPELLER.radius_m * 1e3
    np.testing.assert_allclose(chords_mm, [6.604, 10.16, 4.064], atol=1e-3)
    # The blade mass is density x chord x thickness integrated directly.
    def density(x):
        chord = np.interp(x / PROPELLER.radius_m, PROPELLER.radial_stations, PROPELLER.chord_ratios) * PROPELLER.radius_m
        thickness = np.interp(x, [PROPELLER.hub_radius_m, PROPELLER.radius_m], [1.5e-3, 0.6e-3])
        return 1200.0 * chord * thickness
    mass, _ = integrate.quad(density, PROPELLER.hub_radius_m, PROPELLER.radius_m, points=[0.573333 * 0.0381])
    assert PROPELLER.blade_mass_kg() == pytest.approx(mass, rel=1e-9)
    assert 0.2e-3 < mass < 0.5e-3
    # Hover consistency: m g / 4 at 20000 rpm within 2 % (the documented check on the pitch).
    omega = 20000.0 * 2.0 * math.pi / 60.0
    thrust = 1.225 * math.pi * 0.0381 ** 2 * (omega * 0.0381) ** 2 * 3 * PROPELLER.healthy_blade()["thrust"]
    assert thrust == pytest.approx(PARAMETERS.mass * PARAMETERS.gravity / 4.0, rel=0.02)
    # Cut tip mass moment against a direct integral of density x radius.
    damage = BladeDamage(0.3)
    moment, _ = integrate.quad(lambda x: density(x) * x, 0.7 * 0.0381, 0.0381)
    assert damage.imbalance_kg_m() == pytest.approx(moment, rel=1e-9)


# ---------------------------------------------------------------------- loss of effectiveness

@pytest.mark.parametrize("blades_cut", [1, 3])
@pytest.mark.parametrize("reading", bd.READINGS)
def test_loss_of_effectiveness_rises_with_the_cut(blades_cut, reading):
    cuts = np.linspace(0.0, 0.84, 43)
    losses = [BladeDamage(float(x), blades_cut=blades_cut).loss_of_effectiveness(reading) for x in cuts]
    assert losses[0] == 0.0
    assert np.all(np.diff(losses) > 0)
    assert losses[-1] < 1.0
    if blades_cut == 1:  # one blade of three cannot cost more than about a third
        assert losses[-1] < 0.34


@pytest.mark.parametrize("blades_cut", [1, 3])
@pytest.mark.parametrize("reading", bd.READINGS)
@pytest.mark.parametrize("loss", PAPER_LOSSES)
def test_paper_losses_round_trip(loss, reading, blades_cut):
    damage = BladeDamage.from_loss_of_effectiveness(loss, reading=reading, blades_cut=blades_cut)
    assert damage.blades_cut == blades_cut and 0 < damage.cut_fraction < 1
    assert damage.loss_of_effectiveness(reading) == pytest.approx(loss, abs=1e-10)


def test_even_cut_needs_less_radius_than_a_one_blade_cut():
    for loss in PAPER_LOSSES:
        one = BladeDamage.from_loss_of_effectiveness(loss)
        every = BladeDamage.from_loss_of_effectiveness(loss, blades_cut=3)
        assert every.cut_fraction < one.cut_fraction / 2


def test_rotor_speed_reading_is_the_trimmed_hover_of_the_paper_quadrotor():
    """Solve the four rotor speeds of level hover with M_c (eq. appE_rtrlcl_model_M) directly.

    The damaged rotor's thrust gear is lambda_T kappa and its yaw gear lambda_Q nu.
    """
    damage = BladeDamage(0.35)
    lambdas = np.ones(4)
    lambdas[damage.rotor - 1] = damage.thrust_fraction()
    effectiveness = PARAMETERS.torque_effectiveness(lambdas)
    effectiveness[2, damage.rotor - 1] *= damage.torque_fraction()
    thrust_row = PARAMETERS.thrust_coefficient * lambdas
    system = np.vstack([thrust_row, effectiveness])
    target = np.array([PARAMETERS.mass * PARAMETERS.gravity, 0.0, 0.0, 0.0])
    squared = np.linalg.solve(system, target)
    ratio = math.sqrt(squared[damage.rotor - 1]) / PARAMETERS.hover_rotor_speed()
    assert damage.hover_speed_ratio() == pytest.approx(ratio, rel=1e-12)
    assert damage.loss_of_effectiveness("rotor_speed") == pytest.approx(1.0 - ratio ** -2, rel=1e-12)
    # Equal thrust and torque fractions: the two readings agree.
    assert (1.0 - (3 * damage.thrust_fraction() + damage.thrust_fraction()) / 4.0
            == pytest.approx(damage.loss_of_effectiveness("thrust"), rel=1e-12))


# ---------------------------------------------------------------------- the loads

def test_centre_of_lost_lift_lies_between_the_cut_and_the_tip():
    for cut in (0.05, 0.2, 0.4):
        damage = BladeDamage(cut)
        centre = damage.centre_of_lost_lift_m() / PROPELLER.radius_m
        assert 1.0 - cut < centre < 1.0
        assert centre > PROPELLER.thrust_centre_ratio()
        assert damage.lost_lift_fraction() > 0
        # The intact blades take up a little of the lost lift: epsilon exceeds the rotor's LOE
        # (which is net of that), but not by more than the lost fraction itself.
        assert damage.loss_of_effectiveness() < damage.lost_lift_fraction() < 2 * damage.loss_of_effectiveness()
    assert math.isnan(BladeDamage(0.0).centre_of_lost_lift_m())


def test_no_damage_or_no_terms_gives_exactly_zero_loads():
    switched_off = dict(mass=False, aerodynamic=False, ripple=False, harmonics=(0.5, 0.5))
    for damage in (BladeDamage(0.0), BladeDamage(0.0, harmonics=(0.3, 0.2)), BladeDamage(0.3, **switched_off)):
        coefficients = damage.load_coefficients()
        assert coefficients.shape == (3, 6) and coefficients.dtype == np.float64
        assert np.all(coefficients == 0.0)
        for phi in (0.0, 1.3, 5.0):
            out = loads(coefficients, phi, 1200.0, 2.5e-4, 0.2, flight_azimuth=0.7)
            assert np.all(out[:4] == 0.0) and out[4] == 1.0
    assert BladeDamage(0.0).loss_of_effectiveness() == 0.0


def test_even_cut_on_all_blades_gives_only_the_loss_of_effectiveness():
    damage = BladeDamage(0.1, blades_cut=3, harmonics=(0.3, 0.1))
    assert np.all(damage.load_coefficients() == 0.0)
    assert damage.imbalance_kg_m() == 0.0 and damage.lost_lift_fraction() == 0.0
    assert damage.loss_of_effectiveness() > 0.1
    assert damage.removed_mass_kg() == pytest.approx(3 * BladeDamage(0.1).removed_mass_kg())


def test_mass_only_equals_the_plant_imbalance_forces():
    """hub_loads with only the mass term is the plant's `_imbalance_forces` for the same m_u r_u."""
    from mjcsd.systems.quadrotor import BladeImbalance, QuadrotorPlant
    from mjcsd.parameters.quadrotor import QuadrotorSensing

    damage = BladeDamage(0.25, aerodynamic=False, ripple=False, rotor=3)
    coefficients = damage.load_coefficients()
    assert np.all(coefficients[:, [1, 2]] == 0.0) and np.all(coefficients[1:] == 0.0)
    assert coefficients[0, 0] == damage.imbalance_kg_m() and coefficients[0, 3] == 0.0
    np.testing.assert_array_equal(coefficients, mass_imbalance_coefficients(damage.imbalance_kg_m()))
    imbalance = BladeImbalance(rotor=3, imbalance_mass_kg=damage.imbalance_kg_m(), imbalance_radius_m=1.0)
    quiet = QuadrotorSensing(sigma_attitude=0.0, sigma_velocity=0.0, sigma_rate=0.0)
    plant = QuadrotorPlant(vibration=imbalance, sensing=quiet, rotor_speed_noise=None, rotor_limits=None)
    plant.reset(np.random.default_rng(1))
    rng = np.random.default_rng(2)
    hover = PARAMETERS.hover_rotor_speed()
    for _ in range(7):  # leave the rotors off their commands, at some angle
        plant.step(hover * (1.0 + 0.1 * rng.standard_normal(4)))
    command = tuple((hover * (1.0 + 0.1 * rng.standard_normal(4))).tolist())
    speeds = plant.rotor_speeds
    offset = tuple((speeds - np.array(command)).tolist())
    expected = plant._imbalance_forces(command, offset)
    rotor, tau, spin = 2, PARAMETERS.motor_tau, ROTOR_YAW_SIGN[2]
    h = plant.control_dt / plant.substeps
    c, d = command[rotor], offset[rotor]
    assert len(expected) == plant.substeps
    for k, (force_x, force_y) in enumerate(expected):
        t = (k + 0.5) * h
        omega = c + d * math.exp(-t / tau)
        phi = plant.rotor_angles[rotor] + spin * (c * t + d * tau * (1.0 - math.exp(-t / tau)))
        out = loads(coefficients, phi, omega, h)
        assert out[0] == pytest.approx(force_x, rel=1e-12, abs=1e-15)
        assert out[1] == pytest.approx(force_y, rel=1e-12, abs=1e-15)
        assert np.all(out[2:4] == 0.0) and out[4] == 1.0


@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
def test_load_directions_follow_the_cut_blade(rotor):
    """At rotor angle phi the cut blade is at psi_c = phi + pi; directions from cross products."""
    damage = BladeDamage(0.3, rotor=rotor)
    spin = ROTOR_YAW_SIGN[rotor - 1]
    omega, lost_thrust = 1100.0, damage.lost_lift_fraction() * PARAMETERS.thrust_coefficient * 1100.0 ** 2
    centre = damage.centre_of_lost_lift_m()
    mass_only = BladeDamage(0.3, rotor=rotor, aerodynamic=False, ripple=False).load_coefficients()
    aero_only = BladeDamage(0.3, rotor=rotor, mass=False, ripple=False).load_coefficients()
    for phi in np.linspace(0.0, 2.0 * math.pi, 7, endpoint=False):
        cut_blade = np.array([math.cos(phi + math.pi), math.sin(phi + math.pi), 0.0])
        # The removed mass: the rest of the rotor pulls away from it.
        force = loads(mass_only, phi, omega)[0:2]
        np.testing.assert_allclose(force, -damage.imbalance_kg_m() * omega ** 2 * cut_blade[:2], rtol=1e-12, atol=1e-12)
        # The missing lift is a downward force at r_c on the cut blade.
        moment = np.cross(centre * cut_blade, [0.0, 0.0, -lost_thrust])
        aero = loads(aero_only, phi, omega)
        np.testing.assert_allclose(aero[2:4], moment[:2], rtol=1e-12, atol=1e-15)
        # The missing drag leaves a net force along the cut blade's motion.
        motion = spin * np.cross([0.0, 0.0, 1.0], cut_blade)[:2]
        assert np.dot(aero[0:2], motion) == pytest.approx(np.linalg.norm(aero[0:2]), rel=1e-12)


@pytest.mark.parametrize("rotor", [2, 3])
def test_forward_flight_ripple_dips_when_the_cut_blade_advances(rotor):
    damage = BladeDamage(0.3, rotor=rotor, mass=False, aerodynamic=False)
    coefficients = damage.load_coefficients()
    spin = ROTOR_YAW_SIGN[rotor - 1]
    for flight in (0.0, 2.0):  # flight direction in the body frame [rad]
        phis = np.linspace(0.0, 2.0 * math.pi, 3600, endpoint=False)
        thrust = np.array([loads(coefficients, p, 1100.0, 0.0, 0.1, flight_azimuth=flight)[4] for p in phis])
        worst = phis[np.argmin(thrust)] + math.pi  # the cut blade's azimuth there
        motion = spin * np.array([-math.sin(worst), math.cos(worst)])
        np.testing.assert_allclose(motion, [math.cos(flight), math.sin(flight)], atol=2e-3)
        assert thrust.min() == pytest.approx(1.0 - 0.1 * damage.ripple_per_advance_ratio(), rel=1e-6)


def test_ripple_is_the_first_order_of_the_blade_element_sum_in_forward_flight():
    """Sum the three blades' thrust (theta u^2 - lambda u at fixed inflow) round the disc at small mu."""
    damage = BladeDamage(0.35)
    prop, cut = PROPELLER, damage.cut_ratio
    nodes = np.linspace(prop.hub_ratio, 1.0, 4001)
    mu, spin = 1e-4, damage.spin
    inflow_all = prop.inflow(nodes, 3)
    inflow_outer = prop.inflow(nodes, 2)
    factor = prop.chord_ratio(nodes) / (2.0 * math.pi) * prop.lift_slope_per_rad
    theta = prop.twist_rad(nodes)
    phis = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
    total = []
    for phi in phis:
        thrust = 0.0
        for blade in range(3):
            azimuth = phi + math.pi + 2.0 * math.pi * blade / 3.0  # blade 0 is the cut one
            u = nodes + mu * math.cos(azimuth + spin * math.pi / 2.0)  # flight along body +x
            lam = np.where(nodes < cut, inflow_all, inflow_outer)
            section = factor * (theta * u * u - lam * u)
            if blade == 0:
                section = np.where(nodes < cut, section, 0.0)
            thrust += integrate.simpson(section, x=nodes)
        total.append(thrust)
    total = np.array(total)
    line = np.fft.rfft(total)[1] * 2.0 / len(total)
    ripple = abs(line) / total.mean() / mu
    assert ripple == pytest.approx(damage.ripple_per_advance_ratio(), rel=2e-3)


def test_hub_load_spectrum_has_lines_at_1p_2p_3p_with_the_stated_amplitudes():
    damage = BladeDamage.from_loss_of_effectiveness(0.146, harmonics=(0.3, 0.1), rotor=2)
    coefficients = damage.load_coefficients()
    omega, samples, mu = 1200.0, 72, 0.08
    dt = 2.0 * math.pi / (samples * omega)  # one substep per sample, one revolution in all
    phis = 2.0 * math.pi * np.arange(samples) / samples
    out = np.array([loads(coefficients, p, omega, dt, mu) for p in phis])
    force = np.fft.fft(out[:, 0] + 1j * out[:, 1]) / samples
    moment = np.fft.fft(out[:, 2] + 1j * out[:, 3]) / samples
    ripple = np.fft.fft(out[:, 4] - 1.0) / samples
    for h in (1, 2, 3):
        average = np.sinc(h * omega * dt / 2.0 / np.pi)
        row = coefficients[h - 1]
        fraction = 1.0 if h == 1 else damage.harmonics[h - 2]
        assert row[0] == pytest.approx(fraction * coefficients[0, 0], rel=1e-15)
        assert force[h] == pytest.approx(row[0] * omega ** 2 * average * np.exp(1j * row[3]), rel=1e-9)
        assert moment[h] == pytest.approx(row[1] * omega ** 2 * average * np.exp(1j * row[4]), rel=1e-9)
        assert 2.0 * ripple[h] == pytest.approx(row[2] * mu * average * np.exp(1j * row[5]), rel=1e-9)
    others = [k for k in range(samples) if k not in (1, 2, 3, samples - 1, samples - 2, samples - 3)]
    scale = abs(force[1])
    assert np.max(np.abs(force[others + [samples - 1, samples - 2, samples - 3]])) < 1e-12 * scale
    assert np.max(np.abs(moment[others + [samples - 1, samples - 2, samples - 3]])) < 1e-12 * abs(moment[1])
    assert np.max(np.abs(ripple[others])) < 1e-12 * abs(ripple[1])


def test_hover_amplitudes_of_the_paper_losses_are_physical():
    weight = PARAMETERS.mass * PARAMETERS.gravity
    for loss in PAPER_LOSSES:
        damage = BladeDamage.from_loss_of_effectiveness(loss)
        summary = damage.hover_loads()
        omega = summary["rotor_speed_rad_s"]
        assert summary["force_n"] == pytest.approx(damage.load_coefficients()[0, 0] * omega ** 2)
        # The moment is epsilon T r_c with T = kappa omega^2, r_c within the blade.
        expected = (damage.lost_lift_fraction() * PARAMETERS.thrust_coefficient * omega ** 2
                    * damage.centre_of_lost_lift_m())
        assert summary["moment_n_m"] == pytest.approx(expected, rel=1e-9)
        assert summary["force_fraction_of_weight"] == pytest.approx(summary["force_n"] / weight)


def test_hub_loads_is_callable_from_compiled_code():
    """The flight loop calls the kernel from its own njit loop."""
    import numba

    @numba.njit
    def revolution(coefficients, omega, samples, out):
        total = np.zeros(5)
        for k in range(samples):
            hub_loads(coefficients, 2.0 * np.pi * k / samples, omega, 0.0, 0.0, out)
            for i in range(5):
                total[i] += out[i]
        return total / samples

    coefficients = BladeDamage(0.3).load_coefficients()
    mean = revolution(coefficients, 1100.0, 64, np.zeros(5))
    np.testing.assert_allclose(mean[:4], 0.0, atol=1e-12)  # a rotating load averages out
    assert mean[4] == 1.0


def test_describe_is_a_flat_record():
    record = BladeDamage.from_loss_of_effectiveness(0.146).describe()
    assert record["loss_of_effectiveness"] == pytest.approx(0.146)
    assert all(isinstance(value, (int, float, bool, str)) for value in record.values())
    assert BladeDamage(0.0).describe()["centre_of_lost_lift_m"] == 0.0


# ---------------------------------------------------------------------- bad input

@pytest.mark.parametrize("options, match", [
    (dict(cut_fraction=-0.1), "negative"),
    (dict(cut_fraction=1.0), r"\[0"),
    (dict(cut_fraction=0.9), "hub"),
    (dict(cut_fraction=float("nan")), "finite"),
    (dict(cut_fraction="0.2"), "finite"),
    (dict(cut_fraction=0.2, blades_cut=2), "blades_cut"),
    (dict(cut_fraction=0.2, blades_cut=0), "blades_cut"),
    (dict(cut_fraction=0.2, rotor=5), "rotor"),
    (dict(cut_fraction=0.2, rotor=0), "rotor"),
    (dict(cut_fraction=0.2, harmonics=(-0.1, 0.0)), "harmonics"),
    (dict(cut_fraction=0.2, harmonics=(0.1,)), "harmonics"),
    (dict(cut_fraction=0.2, mass="yes"), "mass"),
    (dict(cut_fraction=0.2, propeller="3-inch"), "propeller"),
])
def test_bad_damage_is_refused_with_one_line(options, match):
    with pytest.raises(ValueError, match=match) as error:
        BladeDamage(**options)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("options, match", [
    (dict(radius_m=-1.0), "radius_m"),
    (dict(blade_count=1), "blade_count"),
    (dict(twists_deg=(20.0, 15.0, 10.0)), "exactly one"),
    (dict(pitch_m=None), "exactly one"),
    (dict(radial_stations=(0.2, 0.5, 1.0)), "hub_radius"),
    (dict(chord_ratios=(0.1, -0.1, 0.1)), "chord"),
    (dict(drag_coefficient=-0.01), "drag"),
])
def test_bad_propeller_is_refused_with_one_line(options, match):
    with pytest.raises(ValueError, match=match) as error:
        PropellerModel(**options)
    assert "\n" not in str(error.value)


def test_bad_loss_and_reading_are_refused():
    for loss in (-0.1, float("nan"), 0.5):
        with pytest.raises(ValueError, match="loss of effectiveness"):
            BladeDamage.from_loss_of_effectiveness(loss)
    with pytest.raises(ValueError, match="reading"):
        BladeDamage.from_loss_of_effectiveness(0.1, reading="rpm")
    with pytest.raises(ValueError, match="reading"):
        BladeDamage(0.2).loss_of_effectiveness("rpm")
    with pytest.raises(ValueError, match="cut_fraction"):
        BladeDamage.from_loss_of_effectiveness(0.1, cut_fraction=0.2)
    with pytest.raises(ValueError, match="QuadrotorParameters"):
        BladeDamage(0.2).load_coefficients("paper")
    with pytest.raises(ValueError, match="imbalance"):
        mass_imbalance_coefficients(-1e-7)
