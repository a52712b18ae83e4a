"""Faults as scheduled, labelled events: one vocabulary for the dm_control tasks and the Gymnasium envs.

A fault is a frozen, validated spec with a start time (seconds of episode time, never a step of
the agent's), so it happens at the same instant whatever a policy does.  The kinds:

- `LossOfEffectiveness` (quadrotor): rotor `rotor` (1..4) loses the fraction `target` of its
  thrust (the paper's eq. loe, lambda = 1 - target), from `start_s`, reached after `ramp_s`
  (profile "linear"; "step" is the whole loss at `start_s`).  Run by the plant's own fault
  schedule (`QuadrotorPlant`'s `fault_start_s` / `fault_ramp_s`), so an env flight and the
  package's flight are the same code.
- `BladeCut` (quadrotor): a propeller with `cut_fraction` of one blade's radius cut off
  (`mjcsd.systems.blade_damage.BladeDamage`): its thrust loss becomes the rotor's LOE and the
  removed tip's mass imbalance m_u r_u the plant's rotating `BladeImbalance` force (4 kHz
  physics).  The Python plant carries these two loads; the 1P aerodynamic hub moment and the
  ripple of `BladeDamage` are in the compiled flight loop only.
- `ParameterDrift` (cart-pole): the package's linear drift of d or M
  (`mjcsd.parameters.cartpole_drift`), run by `CartPolePlant(drift=...)`.
- `SensorNoise` (both): from `start_s`, extra white noise of `scale` times the nominal sensing
  standard deviations is added to what the controller and the agent see (drawn from the
  episode's fault stream, so the plant's own noise stream is untouched).
- `SensorDelay` (both): from `start_s`, what the controller and the agent see is `steps`
  control steps old.

The plant can hold one LOE schedule (one onset and one ramp) and one vibrating rotor, so the
LOE-type faults of one episode (LOE and blade cut) must share `start_s` and `ramp_s`, and at most
one may be a blade cut; several rotors may lose effectiveness together.  A `FaultSampler` draws
an episode's faults from the episode's fault stream (`reset(seed)`).  Faults may also be given
as dicts, ``{"kind": "loe", "rotor": 3, "target": 0.5, "start_s": 2.0, "ramp_s": 1.0}``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from mjcsd.parameters.cartpole_drift import DRIFT_PARAMETERS, ParameterDrift

ROTORS = (1, 2, 3, 4)
PROFILES = ("linear", "step")
QUADROTOR_KINDS = ("loe", "blade_cut", "sensor_noise", "sensor_delay")
CARTPOLE_KINDS = ("drift", "sensor_noise", "sensor_delay")


def _number(name: str, value: Any, *, minimum: float | None = None, below: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    value = float(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum:g}, got {value!r}")
    if below is not None and value >= below:
        raise ValueError(f"{name} must be < {below:g}, got {value!r}")
    return value


def _rotor(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) not in ROTORS:
        raise ValueError(f"rotor {value!r} does not exist: the quadrotor's rotors are 1..4")
    return int(value)


@dataclasses.dataclass(frozen=True)
class LossOfEffectiveness:
    """Rotor `rotor` loses the fraction `target` in [0, 1) of its thrust (lambda = 1 - target)
    from `start_s` [s]; with profile "linear" the loss grows from 0 to `target` over `ramp_s` [s]
    (0: a step), with "step" it is whole at `start_s` (ramp_s must be 0)."""

    rotor: int = 3
    target: float = 0.5
    start_s: float = 0.0
    ramp_s: float = 0.0
    profile: str = "linear"

    kind = "loe"

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotor", _rotor(self.rotor))
        object.__setattr__(self, "target", _number("LOE target (fraction of thrust lost)", self.target,
                                                   minimum=0.0, below=1.0))
        object.__setattr__(self, "start_s", _number("LOE start_s", self.start_s, minimum=0.0))
        ramp = _number("LOE ramp_s", self.ramp_s)
        if ramp < 0:
            raise ValueError(f"LOE ramp ends before it starts (ramp_s={ramp!r} < 0)")
        object.__setattr__(self, "ramp_s", ramp)
        if self.profile not in PROFILES:
            raise ValueError(f"LOE profile must be one of {PROFILES}, got {self.profile!r}")
        if self.profile == "step" and ramp > 0:
            raise ValueError(f"a step LOE has no ramp, got ramp_s={ramp!r}")

    @property
    def effectiveness(self) -> float:
        return 1.0 - self.target

    def severity(self, t: float) -> float:
        """The fraction of thrust lost at time t [s] (the plant's `ramped_effectiveness`)."""
        if t < self.start_s - 1e-9:
            return 0.0
        if self.ramp_s <= 0.0:
            return self.target
        return self.target * min(1.0, max(0.0, (t - self.start_s) / self.ramp_s))


@dataclasses.dataclass(frozen=True)
class BladeCut:
    """A propeller blade of rotor `rotor` cut by `cut_fraction` of its radius from `start_s` [s]
    (`BladeDamage`; `blades_cut` 1 or all three); its LOE and mass imbalance act on the plant."""

    rotor: int = 3
    cut_fraction: float = 0.1
    start_s: float = 0.0
    blades_cut: int = 1

    kind = "blade_cut"
    ramp_s = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotor", _rotor(self.rotor))
        object.__setattr__(self, "start_s", _number("blade cut start_s", self.start_s, minimum=0.0))
        self.damage()  # BladeDamage validates cut_fraction and blades_cut

    def damage(self):
        from mjcsd.systems.blade_damage import BladeDamage

        return BladeDamage(float(self.cut_fraction), blades_cut=self.blades_cut, rotor=self.rotor)

    @functools.cached_property
    def target(self) -> float:
        """The thrust fraction the cut rotor loses (the blade-element model's; computed once)."""
        return float(self.damage().loss_of_effectiveness())

    def severity(self, t: float) -> float:
        return self.target if t >= self.start_s - 1e-9 else 0.0


@dataclasses.dataclass(frozen=True)
class SensorNoise:
    """From `start_s` [s], extra white noise of `scale` x the nominal sensing sigmas on what the
    controller and the agent see."""

    scale: float = 1.0
    start_s: float = 0.0

    kind = "sensor_noise"

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", _number("sensor noise scale", self.scale, minimum=0.0))
        object.__setattr__(self, "start_s", _number("sensor noise start_s", self.start_s, minimum=0.0))

    def severity(self, t: float) -> float:
        return self.scale if t >= self.start_s - 1e-9 else 0.0


@dataclasses.dataclass(frozen=True)
class SensorDelay:
    """From `start_s` [s], what the controller and the agent see is `steps` control steps old."""

    steps: int = 1
    start_s: float = 0.0

    kind = "sensor_delay"

    def __post_init__(self) -> None:
        if isinstance(self.steps, bool) or not isinstance(self.steps, numbers.Integral) or not 0 <= self.steps <= 1000:
            raise ValueError(f"sensor delay steps must be a whole number in 0..1000, got {self.steps!r}")
        object.__setattr__(self, "steps", int(self.steps))
        object.__setattr__(self, "start_s", _number("sensor delay start_s", self.start_s, minimum=0.0))

    def severity(self, t: float) -> float:
        return float(self.steps) if t >= self.start_s - 1e-9 else 0.0


def _drift_severity(drift: ParameterDrift, t: float) -> float:
    """The drift's progress in [0, 1] at t (0 before its start, 1 from its end)."""
    if t >= drift.end_s:
        return 1.0
    if t <= drift.start_s:
        return 0.0
    return (t - drift.start_s) / drift.duration_s


Fault = LossOfEffectiveness | BladeCut | ParameterDrift | SensorNoise | SensorDelay
_BY_KIND = {"loe": LossOfEffectiveness, "blade_cut": BladeCut, "drift": ParameterDrift,
            "sensor_noise": SensorNoise, "sensor_delay": SensorDelay}
FAULT_KINDS = tuple(_BY_KIND)


def fault_kind(fault) -> str:
    return "drift" if isinstance(fault, ParameterDrift) else fault.kind


def fault_from_dict(spec: Mapping[str, Any]):
    """A fault spec from ``{"kind": ..., **fields}`` (kinds: `FAULT_KINDS`)."""
    if not isinstance(spec, Mapping) or "kind" not in spec:
        raise ValueError(f"a fault given as a dict needs a 'kind' (one of {FAULT_KINDS}), got {spec!r}")
    fields = {key: value for key, value in spec.items() if key != "kind"}
    cls = _BY_KIND.get(spec["kind"])
    if cls is None:
        raise ValueError(f"unknown fault kind {spec['kind']!r}; known: {', '.join(FAULT_KINDS)}")
    names = {field.name for field in dataclasses.fields(cls)}
    unknown = sorted(set(fields) - names)
    if unknown:
        raise ValueError(f"unknown field(s) for a {spec['kind']} fault: {', '.join(unknown)} (fields: {', '.join(sorted(names))})")
    return cls(**fields)


def as_faults(faults: Iterable[Any] | None, allowed: Sequence[str]) -> tuple:
    """Validated fault specs (objects or dicts) for a system whose kinds are `allowed`."""
    if faults is None:
        return ()
    if isinstance(faults, (Mapping, str)) or not isinstance(faults, Iterable):
        faults = [faults]
    out = []
    for fault in faults:
        if isinstance(fault, Mapping):
            fault = fault_from_dict(fault)
        if not isinstance(fault, tuple(_BY_KIND.values())):
            raise ValueError(f"a fault must be one of {', '.join(c.__name__ for c in _BY_KIND.values())} "
                             f"or a dict with a 'kind', got {fault!r}")
        if fault_kind(fault) not in allowed:
            raise ValueError(f"a {fault_kind(fault)} fault does not apply here (this system takes: {', '.join(allowed)})")
        out.append(fault)
    plant_faults = [fault for fault in out if fault_kind(fault) in ("loe", "blade_cut")]
    if len({(fault.start_s, fault.ramp_s) for fault in plant_faults}) > 1:
        raise ValueError("the quadrotor plant runs one LOE schedule: LOE and blade-cut faults of an episode "
                         "must share start_s and ramp_s")
    if len({fault.rotor for fault in plant_faults}) < len(plant_faults):
        raise ValueError("two LOE / blade-cut faults name the same rotor")
    if sum(fault_kind(fault) == "blade_cut" for fault in plant_faults) > 1:
        raise ValueError("at most one blade cut per episode (the plant has one vibrating rotor)")
    if sum(fault_kind(fault) == "drift" for fault in out) > 1:
        raise ValueError("at most one parameter drift per episode")
    for kind in ("sensor_noise", "sensor_delay"):
        if sum(fault_kind(fault) == kind for fault in out) > 1:
            raise ValueError(f"at most one {kind} fault per episode")
    return tuple(out)


def fault_record(fault, t: float) -> dict[str, Any]:
    """The ground truth of one fault at time t [s] (for ``info["fault"]``)."""
    if isinstance(fault, ParameterDrift):
        active, severity = t > fault.start_s or (fault.duration_s == 0 and t >= fault.start_s), _drift_severity(fault, t)
        return {"kind": "drift", "active": bool(active), "rotor": None, "parameter": fault.parameter,
                "severity": severity, "onset_s": fault.start_s}
    severity = fault.severity(t)
    return {"kind": fault.kind, "active": bool(t >= fault.start_s - 1e-9), "rotor": getattr(fault, "rotor", None),
            "severity": float(severity), "onset_s": fault.start_s}


def fault_info(faults: Sequence[Any], t: float) -> dict[str, Any]:
    """``info["fault"]``: whether any fault is active at t, and the first fault's kind, rotor,
    severity and onset (the one an early warning is scored against), with every fault's record.

    Read at the time t an observation is taken (the end of a control step), a record describes
    the fault as it acts over the coming control period: the plants hold a fault's value over each
    period at its value at the period's start (`QuadrotorPlant`'s ramp, `CartPolePlant`'s drift),
    which is t."""
    if not faults:  # (the common case, without the generic path's list work)
        return {"active": False, "kind": None, "rotor": None, "severity": 0.0, "onset_s": None, "faults": []}
    records = [fault_record(fault, t) for fault in faults]
    first = min(records, key=lambda record: record["onset_s"]) if records else None
    return {"active": any(record["active"] for record in records),
            "kind": None if first is None else first["kind"],
            "rotor": None if first is None else first["rotor"],
            "severity": 0.0 if first is None else first["severity"],
            "onset_s": None if first is None else first["onset_s"],
            "faults": records}


class FaultSampler:
    """Draws an episode's faults from the episode's fault stream: ``sampler(rng) -> faults``.

    Build one from a function of a `numpy.random.Generator`, or with `loss_of_effectiveness` /
    `drift` for uniform draws over ranges (a range is a ``(low, high)`` pair or one number).
    """

    def __init__(self, draw: Callable[[np.random.Generator], Sequence[Any]]):
        if not callable(draw):
            raise ValueError(f"FaultSampler needs a function of a numpy Generator, got {draw!r}")
        self._draw = draw

    def __call__(self, rng: np.random.Generator) -> list:
        faults = self._draw(rng)
        return list(as_faults(faults, FAULT_KINDS))

    @staticmethod
    def _uniform(rng: np.random.Generator, bounds, name: str) -> float:
        low, high = (bounds, bounds) if isinstance(bounds, numbers.Real) else tuple(bounds)
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"{name} range must be (low, high) with low <= high, got {bounds!r}")
        return float(low) if low == high else float(rng.uniform(low, high))

    @classmethod
    def loss_of_effectiveness(cls, target=(0.2, 0.9), start_s=(1.0, 5.0), ramp_s=(0.0, 2.0),
                              rotors: Sequence[int] = ROTORS, probability: float = 1.0) -> "FaultSampler":
        """With `probability`, one LOE on a rotor drawn from `rotors`, target / start / ramp uniform."""
        rotors = tuple(_rotor(rotor) for rotor in rotors)
        probability = _number("probability", probability, minimum=0.0)
        if probability > 1:
            raise ValueError(f"probability must be in [0, 1], got {probability!r}")
        LossOfEffectiveness(rotors[0], cls._uniform(np.random.default_rng(0), target, "target"),
                            cls._uniform(np.random.default_rng(0), start_s, "start_s"),
                            cls._uniform(np.random.default_rng(0), ramp_s, "ramp_s"))  # checks the ranges' ends

        def draw(rng):
            # Every number is drawn whether or not the fault happens, so the stream's use is fixed.
            happens = rng.random() < probability
            rotor = rotors[int(rng.integers(len(rotors)))]
            fault = LossOfEffectiveness(rotor, cls._uniform(rng, target, "target"),
                                        cls._uniform(rng, start_s, "start_s"), cls._uniform(rng, ramp_s, "ramp_s"))
            return [fault] if happens else []

        return cls(draw)

    @classmethod
    def drift(cls, parameter: str = "destabilizing_amplifier", final_value=(2.0, 4.0), start_s=(1.0, 3.0),
              duration_s=(2.0, 6.0), probability: float = 1.0) -> "FaultSampler":
        """With `probability`, one `ParameterDrift` of `parameter` with uniform final value, start, duration."""
        if parameter not in DRIFT_PARAMETERS:
            raise ValueError(f"drift parameter must be one of {DRIFT_PARAMETERS}, got {parameter!r}")
        probability = _number("probability", probability, minimum=0.0)
        if probability > 1:
            raise ValueError(f"probability must be in [0, 1], got {probability!r}")

        def draw(rng):
            happens = rng.random() < probability
            fault = ParameterDrift(parameter, cls._uniform(rng, final_value, "final_value"),
                                   cls._uniform(rng, start_s, "start_s"), cls._uniform(rng, duration_s, "duration_s"))
            return [fault] if happens else []

        return cls(draw)
