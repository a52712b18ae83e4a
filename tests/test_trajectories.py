"""Reference trajectories: derivatives consistent by finite differences, the speed readings,
the smooth start, and the peak thrust figures the trajectories' docstring quotes."""

import math

import numpy as np
import pytest

from mjcsd.trajectories import (AscendingSpiral, Hover, LemniscateOfGerono, hover,
                                make_trajectory, peak_thrust_to_weight, smooth_phase)

ALL = [
    ("hover", {}),
    ("lemniscate", {"speed_reading": "peak"}),
    ("lemniscate", {"speed_reading": "mean"}),
    ("lemniscate", {"speed_reading": "constant"}),
    ("spiral", {}),
    ("spiral", {"climb_rate_m_s": 1.5, "ramp_time_s": 1.0}),
]


@pytest.mark.parametrize("name, options", ALL)
def test_derivatives_agree_with_central_differences(name, options):
    trajectory = make_trajectory(name, **options)
    step = 1e-5  # central differences: truncation ~1e-10, round-off ~1e-10
    # Times inside the ramp and after it (not at its end, where the snap jumps by design).
    for t in np.concatenate([np.linspace(0.05, 2.95, 7), np.linspace(3.2, 25.0, 11)]):
        here, ahead, behind = (trajectory.sample(float(s)) for s in (t, t + step, t - step))
        for value, derivative in (("position", "velocity"), ("velocity", "acceleration"),
                                  ("acceleration", "jerk")):
            difference = (getattr(ahead, value) - getattr(behind, value)) / (2 * step)
            np.testing.assert_allclose(difference, getattr(here, derivative), atol=1e-5,
                                       err_msg=f"{value}' at t={t}")


@pytest.mark.parametrize("name, options", ALL)
def test_starts_at_rest_on_the_start_point(name, options):
    trajectory = make_trajectory(name, **options)
    sample = trajectory.sample(0.0)
    np.testing.assert_allclose(sample.position, [0.0, 0.0, -2.0])
    for field in ("velocity", "acceleration", "jerk"):
        np.testing.assert_allclose(getattr(sample, field), 0.0, atol=1e-12)
    # Just after the start everything is still small (no step in any derivative).
    early = trajectory.sample(1e-3)
    assert np.linalg.norm(early.velocity) < 1e-6
    assert np.linalg.norm(trajectory.sample(1e-7).jerk) < 1e-4


def path_speeds(trajectory, t0, t1, dt=1e-3):
    return np.array([np.linalg.norm(trajectory.sample(t).velocity) for t in np.arange(t0, t1, dt)])


def test_peak_reading_peak_speed_is_the_stated_speed():
    trajectory = LemniscateOfGerono(speed_reading="peak")
    speeds = path_speeds(trajectory, 4.0, 4.0 + 2 * trajectory.describe()["period_s"])
    assert speeds.max() == pytest.approx(5.0, rel=1e-6)


def test_mean_reading_path_length_over_period_is_the_stated_speed():
    trajectory = LemniscateOfGerono(speed_reading="mean")
    period = trajectory.describe()["period_s"]
    # Path length by summing position steps over one period after the ramp (independent of
    # the quadrature that set the phase rate).
    times = np.linspace(5.0, 5.0 + period, 20_001)  # chords: relative error ~1e-8
    points = np.array([trajectory.sample(t).position for t in times])
    length = np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))
    assert length / period == pytest.approx(5.0, rel=1e-6)
    # A closed curve: one period later the craft is where it was.
    np.testing.assert_allclose(points[-1], points[0], atol=1e-9)
    # The readings differ by the ratio the docstring quotes (about 1.45 in phase rate).
    peak = LemniscateOfGerono(speed_reading="peak")
    assert trajectory.phase_rate / peak.phase_rate == pytest.approx(1.45, abs=0.01)


def test_constant_reading_holds_the_speed_after_the_ramp():
    speeds = path_speeds(LemniscateOfGerono(speed_reading="constant"), 3.0, 12.0, dt=0.01)
    np.testing.assert_allclose(speeds, 5.0, rtol=1e-9)


def test_lemniscate_is_gerono_with_the_stated_amplitude():
    trajectory = LemniscateOfGerono(amplitude_m=5.0)
    points = np.array([trajectory.sample(t).position for t in np.arange(4, 14, 0.002)])
    x, y = points[:, 0], points[:, 1]
    # x^4 = A^2 (x^2 - y^2): the implicit equation of the lemniscate of Gerono.
    np.testing.assert_allclose(x**4, 25.0 * (x**2 - y**2), atol=1e-9)
    assert np.max(np.abs(x)) == pytest.approx(5.0, abs=1e-3)
    assert np.max(np.abs(y)) == pytest.approx(2.5, abs=1e-3)
    np.testing.assert_allclose(points[:, 2], -2.0)


def test_spiral_radius_speed_and_climb():
    trajectory = AscendingSpiral()
    for t in np.arange(3.0, 20.0, 0.37):
        sample = trajectory.sample(t)
        centre = np.array([0.0, 3.0])
        assert np.linalg.norm(sample.position[:2] - centre) == pytest.approx(3.0, rel=1e-12)
        assert np.linalg.norm(sample.velocity[:2]) == pytest.approx(4.0, rel=1e-12)
        assert -sample.velocity[2] == pytest.approx(0.5, rel=1e-12)  # altitude rate, NED z down
        assert np.linalg.norm(sample.acceleration[:2]) == pytest.approx(16.0 / 3.0, rel=1e-12)


@pytest.mark.parametrize("name, options, expected", [
    ("hover", {}, 1.0),
    ("spiral", {}, 1.14),
    ("lemniscate", {"speed_reading": "peak"}, 1.14),
    ("lemniscate", {"speed_reading": "mean"}, 1.5),
])
def test_peak_thrust_matches_design_figures(name, options, expected):
    ratio = peak_thrust_to_weight(make_trajectory(name, **options), duration=20.0)
    assert ratio == pytest.approx(expected, abs=0.03)


def test_peak_thrust_independent_check_for_the_circle():
    # Steady circle: |a| = v^2 / R, so T/W = sqrt(1 + (v^2 / (R g))^2).
    expected = math.sqrt(1.0 + (16.0 / 3.0 / 9.81) ** 2)
    ratio = peak_thrust_to_weight(AscendingSpiral(ramp_time_s=0.0), duration=10.0)
    assert ratio == pytest.approx(expected, rel=1e-9)


def test_smooth_phase_after_ramp_and_continuity():
    rate, ramp = 0.7, 3.0
    assert smooth_phase(10.0, rate, ramp) == (rate * (10.0 - 1.5), rate, 0.0, 0.0)
    before = smooth_phase(ramp - 1e-9, rate, ramp)
    after = smooth_phase(ramp + 1e-9, rate, ramp)
    np.testing.assert_allclose(before, after, atol=1e-7)


def test_hover_and_factory():
    assert make_trajectory("hover").sample(5.0).position.tolist() == [0.0, 0.0, -2.0]
    assert hover((1.0, 2.0, -3.0)).sample(0.0).position.tolist() == [1.0, 2.0, -3.0]
    assert isinstance(make_trajectory("lemniscate"), LemniscateOfGerono)
    assert make_trajectory("spiral", climb_rate_m_s=1.0).climb_rate_m_s == 1.0
    assert Hover().describe()["name"] == "hover"


@pytest.mark.parametrize("call", [
    lambda: make_trajectory("circle"),
    lambda: make_trajectory("spiral", amplitude_m=3.0),
    lambda: LemniscateOfGerono(speed_reading="median"),
    lambda: LemniscateOfGerono(amplitude_m=-1.0),
    lambda: AscendingSpiral(speed_m_s=float("nan")),
    lambda: AscendingSpiral(ramp_time_s=-1.0),
    lambda: hover((0.0, 0.0)),
    lambda: peak_thrust_to_weight(Hover(), duration=0.0),
])
def test_rejects_bad_input(call):
    with pytest.raises(ValueError):
        call()


def test_samples_are_fresh_arrays():
    trajectory = Hover()
    first = trajectory.sample(0.0)
    first.position[0] = 99.0
    assert trajectory.sample(0.0).position[0] == 0.0
