"""Reference trajectories for the quadrotor flights: hover, lemniscate of Gerono, ascending spiral.

Section III-B-2 of the paper flies three tasks: "hovering flight, lemniscate of Gerono of
amplitude 5 m at 5 m/s, and an ascending spiral of radius 3 m at 4 m/s".  Each trajectory here
gives position, velocity, acceleration and jerk (analytic, mutually consistent) plus a yaw
reference, in the inertial north-east-down frame (z down, so altitude is -z).  Every trajectory
starts at rest at its `start` point and reaches its nominal speed through a smooth phase ramp
(see `smooth_phase`), so the flight does not begin with a step to 5 m/s.  Numpy only.

Choices the paper leaves open, stated here:

- Lemniscate speed reading.  "5 m/s" on a curve whose speed varies can be the *peak* path speed
  (`speed_reading="peak"`, the default), the *mean* speed = path length / period (`"mean"`), or
  a constant path speed (`"constant"`, an arc-length reparameterisation).  The default is "peak"
  because it is the reading that follows from the text alone: the craft never flies faster than
  the stated speed, as on the spiral, where the stated speed is the speed flown.  The mean
  reading runs the figure-eight about 1.45x faster in phase, so its accelerations are about 2.1x
  larger (peak thrust/weight 1.52 instead of 1.14, `peak_thrust_to_weight`); the choice changes which
  faults lose control, so the experiments expose it as a flag.  The constant-speed reading is
  the most demanding by far (thrust/weight 2.64): 5 m/s through the tight ends of the lobes.
- Spiral speed: 4 m/s is the *horizontal* speed on the 3 m circle (it sets the centripetal
  acceleration v^2/R and so the thrust demand); the climb rate is separate,
  `DEFAULT_CLIMB_RATE_M_S` = 0.5 m/s: a clearly ascending helix (2.4 m per turn) whose steady
  climb needs no extra thrust, so the spiral's demand stays the circle's (thrust/weight 1.14).
- Yaw: held constant (`yaw`, default 0 = north) on every trajectory; the faulty craft may be
  unable to hold it (allocation gives yaw up first), which is part of what is studied.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Protocol

import numpy as np

DEFAULT_START_POSITION = (0.0, 0.0, -2.0)  # NED [m]: 2 m above the origin
DEFAULT_RAMP_TIME_S = 3.0  # [s] from rest to the nominal phase rate (smooth_phase)
DEFAULT_CLIMB_RATE_M_S = 0.5  # [m/s] the spiral's climb, not given by the paper (stated above)

# Section III-B-2: the three tasks of the quadrotor study.
LEMNISCATE_AMPLITUDE_M = 5.0
LEMNISCATE_SPEED_M_S = 5.0
SPIRAL_RADIUS_M = 3.0
SPIRAL_SPEED_M_S = 4.0

SPEED_READINGS = ("peak", "mean", "constant")
TRAJECTORY_NAMES = ("hover", "lemniscate", "spiral")


@dataclasses.dataclass(frozen=True)
class TrajectorySample:
    """The reference at one instant: NED position [m], velocity [m/s], acceleration [m/s^2],
    jerk [m/s^3] (each shape (3,)), yaw [rad] and yaw rate [rad/s]."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    yaw: float = 0.0
    yaw_rate: float = 0.0


class Trajectory(Protocol):
    name: str

    def sample(self, t: float) -> TrajectorySample: ...

    def describe(self) -> dict: ...


def smooth_phase(t: float, rate: float, ramp_time: float) -> tuple[float, float, float, float]:
    """Phase phi(t) and its first three time derivatives for a start from rest.

    The phase rate follows the quintic smooth step rate * s(t / ramp_time),
    s(u) = 10 u^3 - 15 u^4 + 6 u^5, whose first and second derivatives vanish at both ends: the
    reference jerk is continuous, and after the ramp phi = rate (t - ramp_time / 2).  Before
    t = 0 the phase is 0 (at rest on the start point).  `ramp_time` = 0 starts at full rate.
    """
    if t <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if t >= ramp_time:
        return rate * (t - 0.5 * ramp_time), rate, 0.0, 0.0
    u = t / ramp_time
    u2 = u * u
    u3 = u2 * u
    phase = rate * ramp_time * u2 * u2 * (2.5 - 3.0 * u + u2)
    phase_rate = rate * u3 * (10.0 - 15.0 * u + 6.0 * u2)
    phase_acceleration = rate / ramp_time * 30.0 * u2 * (1.0 - 2.0 * u + u2)
    phase_jerk = rate / ramp_time**2 * 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2)
    return phase, phase_rate, phase_acceleration, phase_jerk


def _check_position(position) -> tuple[float, float, float]:
    array = np.asarray(position, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"start position must be three finite numbers, got {position!r}")
    return tuple(float(v) for v in array)


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")


def _check_common(trajectory) -> None:
    object.__setattr__(trajectory, "start", _check_position(trajectory.start))
    if not (math.isfinite(trajectory.yaw)):
        raise ValueError(f"yaw must be finite, got {trajectory.yaw!r}")


def _compose(start, curve, phase_rate, phase_acc, phase_jerk, yaw) -> TrajectorySample:
    """Chain rule from a curve r(phi) to time derivatives.

    `curve` holds four 3-vectors: the offset r(phi) - start and the phi-derivatives d1, d2, d3
    of r.  With phase derivatives phi1, phi2, phi3: v = d1 phi1, a = d2 phi1^2 + d1 phi2,
    j = d3 phi1^3 + 3 d2 phi1 phi2 + d1 phi3 (one 4 x 4 product: cheaper than 3-vector maths).
    """
    chain = np.array([[1.0, 0.0, 0.0, 0.0],
                      [0.0, phase_rate, 0.0, 0.0],
                      [0.0, phase_acc, phase_rate * phase_rate, 0.0],
                      [0.0, phase_jerk, 3.0 * phase_rate * phase_acc, phase_rate**3]])
    # The start is added to the offset before the product, on floats: the product's first row
    # is 1 * r + 0 * d1 + 0 * d2 + 0 * d3 = r exactly, so this is the sum adding it afterwards
    # gave, without two numpy calls.
    (x, y, z), d1, d2, d3 = curve
    north, east, down = start
    out = chain @ np.array(((x + north, y + east, z + down), d1, d2, d3))
    return TrajectorySample(out[0], out[1], out[2], out[3], yaw, 0.0)


@dataclasses.dataclass(frozen=True)
class Hover:
    """Hold `start` (NED [m]) at heading `yaw` [rad]."""

    name: ClassVar[str] = "hover"
    start: tuple[float, float, float] = DEFAULT_START_POSITION
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _check_common(self)

    def sample(self, t: float) -> TrajectorySample:
        zero = np.zeros(3)
        return TrajectorySample(np.array(self.start), zero, zero.copy(), zero.copy(), self.yaw, 0.0)

    def describe(self) -> dict:
        return {"name": self.name, "start": list(self.start), "yaw": self.yaw}


def hover(position=DEFAULT_START_POSITION, yaw: float = 0.0) -> Hover:
    """Hover at `position` (NED [m])."""
    return Hover(start=tuple(position), yaw=yaw)


_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)


@dataclasses.dataclass(frozen=True)
class LemniscateOfGerono:
    """Horizontal figure-eight x = A sin(phi), y = A sin(phi) cos(phi) about `start` (NED).

    This is the lemniscate of Gerono x^4 = A^2 (x^2 - y^2) (with x and y swapped to fly the long
    axis north), started at its crossing point, where the path is straight (zero curvature), so
    the ramp-in (`smooth_phase`, `ramp_time_s`) only accelerates along the path at first.
    Amplitude A [m] is the half-length; the half-width is A/2.  The path speed is
    A phi' sqrt(cos^2 phi + cos^2 2 phi), largest (A phi' sqrt 2) at the crossing.

    `speed_reading` says what `speed_m_s` means (module docstring): "peak" maximum path speed,
    "mean" path length / period, "constant" constant path speed (arc-length parameterised).
    """

    name: ClassVar[str] = "lemniscate"
    amplitude_m: float = LEMNISCATE_AMPLITUDE_M
    speed_m_s: float = LEMNISCATE_SPEED_M_S
    speed_reading: str = "peak"
    ramp_time_s: float = DEFAULT_RAMP_TIME_S
    start: tuple[float, float, float] = DEFAULT_START_POSITION
    yaw: float = 0.0
    # Derived in __post_init__.
    phase_rate: float = dataclasses.field(init=False, repr=False)  # [rad/s] for peak/mean
    path_length_m: float = dataclasses.field(init=False, repr=False)
    _arc_table: np.ndarray = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_common(self)
        _check_positive("amplitude_m", self.amplitude_m)
        _check_positive("speed_m_s", self.speed_m_s)
        if not (math.isfinite(self.ramp_time_s) and self.ramp_time_s >= 0):
            raise ValueError(f"ramp_time_s must be >= 0, got {self.ramp_time_s!r}")
        if self.speed_reading not in SPEED_READINGS:
            raise ValueError(
                f"speed_reading must be one of {SPEED_READINGS}, got {self.speed_reading!r}")
        # Arc length at 4096 phase nodes, each segment by 8-point Gauss-Legendre (exact to
        # round-off for this smooth integrand); used for "mean" and to invert for "constant".
        nodes = np.linspace(0.0, 2.0 * math.pi, 4097)
        half = 0.5 * (nodes[1] - nodes[0])
        points = (nodes[:-1, None] + half) + half * _GAUSS_NODES[None, :]
        segments = half * (self._path_speed_factor(points) @ _GAUSS_WEIGHTS)
        arc = np.concatenate([[0.0], np.cumsum(segments)])
        object.__setattr__(self, "_arc_table", np.vstack([nodes, arc]))
        object.__setattr__(self, "path_length_m", float(arc[-1]))
        if self.speed_reading == "peak":
            rate = self.speed_m_s / (self.amplitude_m * math.sqrt(2.0))
        elif self.speed_reading == "mean":
            rate = 2.0 * math.pi * self.speed_m_s / self.path_length_m
        else:  # constant speed: "rate" is the path speed; phase follows from the arc length
            rate = math.nan
        object.__setattr__(self, "phase_rate", rate)

    def _path_speed_factor(self, phase):
        """|dr/dphi| [m/rad]."""
        return self.amplitude_m * np.sqrt(np.cos(phase) ** 2 + np.cos(2.0 * phase) ** 2)

    def _curve(self, phase: float):
        a = self.amplitude_m
        s1, c1 = math.sin(phase), math.cos(phase)
        s2, c2 = math.sin(2.0 * phase), math.cos(2.0 * phase)
        return ((a * s1, 0.5 * a * s2, 0.0), (a * c1, a * c2, 0.0),
                (-a * s1, -2.0 * a * s2, 0.0), (-a * c1, -4.0 * a * c2, 0.0))

    def _arc_length(self, phase: float) -> float:
        """Path length [m] from phase 0 to `phase` (any real phase)."""
        turns, remainder = divmod(phase, 2.0 * math.pi)
        nodes, arc = self._arc_table
        index = min(int(remainder / nodes[1]), len(nodes) - 2)
        half = 0.5 * (remainder - nodes[index])
        points = nodes[index] + half + half * _GAUSS_NODES
        partial = half * float(self._path_speed_factor(points) @ _GAUSS_WEIGHTS)
        return turns * self.path_length_m + arc[index] + partial

    def _phase_at_arc_length(self, length: float) -> float:
        turns, remainder = divmod(length, self.path_length_m)
        nodes, arc = self._arc_table
        phase = float(np.interp(remainder, arc, nodes)) + 2.0 * math.pi * turns
        for _ in range(3):  # Newton on arc(phase) = length; starts within ~1e-7 rad
            phase -= (self._arc_length(phase) - length) / float(self._path_speed_factor(phase))
        return phase

    def sample(self, t: float) -> TrajectorySample:
        if self.speed_reading != "constant":
            phase, rate, acc, jerk = smooth_phase(t, self.phase_rate, self.ramp_time_s)
            return _compose(self.start, self._curve(phase), rate, acc, jerk, self.yaw)
        # Constant path speed: the arc length s(t) follows the smooth ramp, and phi(s) inverts
        # the arc length; phi's s-derivatives from g = |r'(phi)|: phi_s = 1/g,
        # phi_ss = -g'/g^3, phi_sss = (3 g'^2 / g - g'') / g^4.
        length, ds, dds, ddds = smooth_phase(t, self.speed_m_s, self.ramp_time_s)
        phase = self._phase_at_arc_length(length)
        curve = self._curve(phase)
        d1, d2, d3 = (np.array(v) for v in curve[1:])
        g = math.sqrt(d1 @ d1)
        g1 = (d1 @ d2) / g
        g2 = (d2 @ d2 + d1 @ d3) / g - (d1 @ d2) ** 2 / g**3
        phi_s = 1.0 / g
        phi_ss = -g1 / g**3
        phi_sss = (3.0 * g1 * g1 / g - g2) / g**4
        rate = phi_s * ds
        acc = phi_ss * ds * ds + phi_s * dds
        jerk = phi_sss * ds**3 + 3.0 * phi_ss * ds * dds + phi_s * ddds
        return _compose(self.start, curve, rate, acc, jerk, self.yaw)

    def describe(self) -> dict:
        if self.speed_reading == "constant":
            peak_speed = mean_speed = self.speed_m_s
            period = self.path_length_m / self.speed_m_s
        else:
            peak_speed = self.amplitude_m * math.sqrt(2.0) * self.phase_rate
            period = 2.0 * math.pi / self.phase_rate
            mean_speed = self.path_length_m / period
        return {"name": self.name, "amplitude_m": self.amplitude_m, "speed_m_s": self.speed_m_s,
                "speed_reading": self.speed_reading, "ramp_time_s": self.ramp_time_s,
                "start": list(self.start), "yaw": self.yaw, "path_length_m": self.path_length_m,
                "period_s": period, "peak_speed_m_s": peak_speed, "mean_speed_m_s": mean_speed}


@dataclasses.dataclass(frozen=True)
class AscendingSpiral:
    """Helix: a horizontal circle of `radius_m` flown at horizontal speed `speed_m_s`, climbing at
    `climb_rate_m_s` (altitude rate, so NED z falls).

    The circle passes through `start`, where it heads north and turns east (clockwise seen from
    above): r(phi) = start + (R sin phi, R (1 - cos phi), -climb phi / phi'_nominal).  The climb
    shares the phase ramp, so the craft starts at rest.
    """

    name: ClassVar[str] = "spiral"
    radius_m: float = SPIRAL_RADIUS_M
    speed_m_s: float = SPIRAL_SPEED_M_S
    climb_rate_m_s: float = DEFAULT_CLIMB_RATE_M_S
    ramp_time_s: float = DEFAULT_RAMP_TIME_S
    start: tuple[float, float, float] = DEFAULT_START_POSITION
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _check_common(self)
        _check_positive("radius_m", self.radius_m)
        _check_positive("speed_m_s", self.speed_m_s)
        if not math.isfinite(self.climb_rate_m_s):
            raise ValueError(f"climb_rate_m_s must be finite, got {self.climb_rate_m_s!r}")
        if not (math.isfinite(self.ramp_time_s) and self.ramp_time_s >= 0):
            raise ValueError(f"ramp_time_s must be >= 0, got {self.ramp_time_s!r}")

    @property
    def phase_rate(self) -> float:
        """Nominal angular rate on the circle [rad/s] = v / R."""
        return self.speed_m_s / self.radius_m

    def sample(self, t: float) -> TrajectorySample:
        phase, rate, acc, jerk = smooth_phase(t, self.phase_rate, self.ramp_time_s)
        r = self.radius_m
        climb = -self.climb_rate_m_s / self.phase_rate  # NED z per radian of phase
        s, c = math.sin(phase), math.cos(phase)
        curve = ((r * s, r * (1.0 - c), climb * phase), (r * c, r * s, climb),
                 (-r * s, r * c, 0.0), (-r * c, -r * s, 0.0))
        return _compose(self.start, curve, rate, acc, jerk, self.yaw)

    def describe(self) -> dict:
        return {"name": self.name, "radius_m": self.radius_m, "speed_m_s": self.speed_m_s,
                "speed_meaning": "horizontal", "climb_rate_m_s": self.climb_rate_m_s,
                "ramp_time_s": self.ramp_time_s, "start": list(self.start), "yaw": self.yaw,
                "period_s": 2.0 * math.pi / self.phase_rate}


def make_trajectory(name: str, **options) -> Trajectory:
    """Build a trajectory by name ("hover", "lemniscate", "spiral") with keyword overrides."""
    classes = {"hover": Hover, "lemniscate": LemniscateOfGerono, "spiral": AscendingSpiral}
    if name not in classes:
        raise ValueError(f"unknown trajectory {name!r}; choose one of {TRAJECTORY_NAMES}")
    cls = classes[name]
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(options) - known)
    if unknown:
        raise ValueError(f"trajectory {name!r} has no option(s) {unknown}; options: {sorted(known)}")
    return cls(**options)


def peak_thrust_to_weight(trajectory: Trajectory, duration: float, gravity: float = 9.81,
                          sample_period: float = 1.0 / 250.0) -> float:
    """Largest |a_ref - g e_z| / g over [0, duration]: the peak thrust/weight the reference asks.

    The thrust that flies the reference exactly (no drag in the paper's model, eq. V-dot) is
    m (a - g e_z) in NED, so the ratio to the weight m g does not depend on the mass.
    Sampled every `sample_period` seconds [s].
    """
    _check_positive("duration", duration)
    _check_positive("gravity", gravity)
    _check_positive("sample_period", sample_period)
    times = np.arange(0.0, duration + 0.5 * sample_period, sample_period)
    gravity_vector = np.array([0.0, 0.0, gravity])
    peak = 0.0
    for t in times:
        specific_thrust = trajectory.sample(float(t)).acceleration - gravity_vector
        peak = max(peak, float(np.sqrt(specific_thrust @ specific_thrust)))
    return peak / gravity


def _smooth_phase_table(t: np.ndarray, rate: float, ramp_time: float) -> np.ndarray:
    """`smooth_phase` at each of the times `t` (1-D), (4, n): the same operations, elementwise."""
    out = np.zeros((4, t.size))
    after = t >= ramp_time
    after &= t > 0.0
    out[0, after] = rate * (t[after] - 0.5 * ramp_time)
    out[1, after] = rate
    during = (t > 0.0) & ~after
    if during.any():
        u = t[during] / ramp_time
        u2 = u * u
        u3 = u2 * u
        out[0, during] = rate * ramp_time * u2 * u2 * (2.5 - 3.0 * u + u2)
        out[1, during] = rate * u3 * (10.0 - 15.0 * u + 6.0 * u2)
        out[2, during] = rate / ramp_time * 30.0 * u2 * (1.0 - 2.0 * u + u2)
        out[3, during] = rate / ramp_time**2 * 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2)
    return out


def _compose_table(start, curve: np.ndarray, phases: np.ndarray) -> np.ndarray:
    """`_compose` for many instants: `curve` (n, 4, 3) (offset, d1, d2, d3), `phases` (4, n).

    The chain-rule matrices are multiplied by numpy's (batched) matmul, as `_compose` does one by
    one, so the samples are the same numbers (a test checks them to the bit).
    """
    _, rate, acc, jerk = phases
    n = rate.size
    chain = np.zeros((n, 4, 4))
    chain[:, 0, 0] = 1.0
    chain[:, 1, 1] = rate
    chain[:, 2, 1] = acc
    chain[:, 2, 2] = rate * rate
    chain[:, 3, 1] = jerk
    chain[:, 3, 2] = 3.0 * rate * acc
    # Python's float power (C pow), as `_compose` computes phase_rate**3: numpy's array power rounds
    # differently.
    chain[:, 3, 3] = [value**3 for value in rate.tolist()]
    curve = curve.copy()
    curve[:, 0, :] += np.asarray(start, dtype=float)
    return chain @ curve


def sample_table(trajectory: Trajectory, times) -> np.ndarray:
    """The reference at each of `times` [s] as an (n, 14) array: NED position, velocity,
    acceleration, jerk (3 each), yaw, yaw rate; row k equals ``trajectory.sample(times[k])``.

    The hover, the lemniscate (peak and mean speed readings) and the spiral are evaluated on
    whole arrays (a flight's 5,000 samples in ~1 ms instead of ~25 ms); any other trajectory,
    and the constant-speed lemniscate (a Newton inversion per instant), sample by sample.
    """
    times = np.asarray(times, dtype=float).ravel()
    if not np.all(np.isfinite(times)):
        raise ValueError("times must be finite")
    out = np.zeros((times.size, 14))
    if isinstance(trajectory, Hover) and type(trajectory).sample is Hover.sample:
        out[:, 0:3] = trajectory.start
        out[:, 12] = trajectory.yaw
        return out
    if type(trajectory) is LemniscateOfGerono and trajectory.speed_reading != "constant":
        phases = _smooth_phase_table(times, trajectory.phase_rate, trajectory.ramp_time_s)
        phase = phases[0]
        a = trajectory.amplitude_m
        s1, c1 = np.sin(phase), np.cos(phase)
        s2, c2 = np.sin(2.0 * phase), np.cos(2.0 * phase)
        curve = np.zeros((times.size, 4, 3))
        curve[:, 0, 0], curve[:, 0, 1] = a * s1, 0.5 * a * s2
        curve[:, 1, 0], curve[:, 1, 1] = a * c1, a * c2
        curve[:, 2, 0], curve[:, 2, 1] = -a * s1, -2.0 * a * s2
        curve[:, 3, 0], curve[:, 3, 1] = -a * c1, -4.0 * a * c2
    elif type(trajectory) is AscendingSpiral:
        phases = _smooth_phase_table(times, trajectory.phase_rate, trajectory.ramp_time_s)
        phase = phases[0]
        r = trajectory.radius_m
        climb = -trajectory.climb_rate_m_s / trajectory.phase_rate
        s, c = np.sin(phase), np.cos(phase)
        curve = np.zeros((times.size, 4, 3))
        curve[:, 0, 0], curve[:, 0, 1], curve[:, 0, 2] = r * s, r * (1.0 - c), climb * phase
        curve[:, 1, 0], curve[:, 1, 1], curve[:, 1, 2] = r * c, r * s, climb
        curve[:, 2, 0], curve[:, 2, 1] = -r * s, r * c
        curve[:, 3, 0], curve[:, 3, 1] = -r * c, -r * s
    else:
        for k, t in enumerate(times.tolist()):
            sample = trajectory.sample(t)
            out[k] = np.concatenate([sample.position, sample.velocity, sample.acceleration, sample.jerk,
                                     [sample.yaw, sample.yaw_rate]])
        return out
    out[:, 0:12] = _compose_table(trajectory.start, curve, phases).reshape(times.size, 12)
    out[:, 12] = trajectory.yaw
    return out
