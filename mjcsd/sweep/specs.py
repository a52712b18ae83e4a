"""What a run is: `RunSpec` (a condition, its parameters, a seed) with its stable key, the grids of specs,
the config <-> parameters codec of the studies (`spec_params` / `from_spec_params`) and `RunResult`."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import operator
import re
from typing import Any, Iterable, Mapping, Sequence

from mjcsd.io import json_default

_RESERVED_COLUMNS = ("key", "condition", "seed", "outcome", "error")
_KEY_SLUG = re.compile(r"[^A-Za-z0-9._=+-]+")

def _canonical_json(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False,
                      default=json_default)


@dataclasses.dataclass(frozen=True, eq=False)
class RunSpec:
    """One run: a condition (a readable name and its parameters) and a seed.

    `params` must be JSON-serialisable with finite numbers; it is stored normalised as its JSON
    image (tuples become lists, numpy scalars Python numbers), so a spec read back from a store
    equals the one that was asked for.  Note that JSON keeps 1 and 1.0 apart: they give
    different keys.  Two specs are equal when condition, params and seed are.  Treat `params`
    as read-only: the key is computed once.
    """

    condition: str
    params: Mapping[str, Any]
    seed: int

    def __post_init__(self) -> None:
        if not isinstance(self.condition, str) or not self.condition.strip():
            raise ValueError(f"condition must be a non-empty string, got {self.condition!r}")
        if "\n" in self.condition:
            raise ValueError(f"condition must be one line, got {self.condition!r}")
        if isinstance(self.seed, bool):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")
        try:
            seed = operator.index(self.seed)
        except TypeError:
            raise ValueError(f"seed must be an integer, got {self.seed!r}") from None
        if seed < 0:
            raise ValueError(f"seed must be non-negative, got {seed}")
        if not isinstance(self.params, Mapping):
            raise ValueError(f"params must be a mapping, got {type(self.params).__name__}")
        for name in self.params:
            if not isinstance(name, str):
                raise ValueError(f"parameter names must be strings, got {name!r}")
            if name in _RESERVED_COLUMNS:
                raise ValueError(f"parameter name {name!r} is reserved for the result table")
        try:
            params = json.loads(_canonical_json(dict(self.params)))
        except (TypeError, ValueError) as error:
            raise ValueError(f"params of condition {self.condition!r} are not JSON-serialisable "
                             f"with finite numbers: {error}") from None
        object.__setattr__(self, "seed", int(seed))
        object.__setattr__(self, "params", params)

    def to_json(self) -> dict[str, Any]:
        return {"condition": self.condition, "params": dict(self.params), "seed": self.seed}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> "RunSpec":
        return cls(condition=data["condition"], params=data["params"], seed=data["seed"])

    @functools.cached_property
    def canonical(self) -> str:
        """The spec as canonical JSON (sorted keys, no spaces): what the key hashes."""
        return _canonical_json(self.to_json())

    @functools.cached_property
    def key(self) -> str:
        """A stable, file-name-safe key: ``<condition slug>-s<seed>-<12 hex digits of SHA-256>``.

        The digest covers condition, params and seed (their canonical JSON), so it is the same
        in every process and on every machine, and differs whenever any of them differs.
        """
        slug = _KEY_SLUG.sub("_", self.condition).strip("._-")[:48] or "run"
        digest = hashlib.sha256(self.canonical.encode("ascii")).hexdigest()[:12]
        return f"{slug}-s{self.seed}-{digest}"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RunSpec):
            return NotImplemented
        return self.canonical == other.canonical

    def __hash__(self) -> int:
        return hash(self.canonical)


def spec_params(config: Any, *, omit_defaults: Iterable[str] = ()) -> dict[str, Any]:
    """The fields of the dataclass `config` as a run's parameters (the one codec of the studies).

    Nested dataclasses become dicts (`dataclasses.asdict`), in field order; the fields named in
    `omit_defaults` are left out while they hold their default, so a store made before such a
    field was added still resumes.  `from_spec_params` reads them back.
    """
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise ValueError(f"spec_params needs a dataclass instance, got {type(config).__name__}")
    params = dataclasses.asdict(config)
    defaults = {field.name: field.default for field in dataclasses.fields(config)}
    for name in omit_defaults:
        if name not in params:
            raise ValueError(f"{type(config).__name__} has no field {name!r}")
        if getattr(config, name) == defaults[name]:
            del params[name]
    return params


def from_spec_params(cls: type, params: Mapping[str, Any]) -> Any:
    """The dataclass `cls` from `spec_params`' parameters (absent fields take their defaults).

    A field whose declared type is a dataclass (or one of a union, e.g. ``Imbalance | None``)
    and whose value is a mapping is rebuilt from it.  Unknown names raise `ValueError`.
    """
    import typing

    names = {field.name for field in dataclasses.fields(cls)}
    unknown = sorted(set(params) - names)
    if unknown:
        raise ValueError(f"{cls.__name__} has no field {', '.join(map(repr, unknown))}")
    fields: dict[str, Any] = {}
    for name, value in params.items():
        if isinstance(value, Mapping):
            hint = typing.get_type_hints(cls)[name]
            kinds = typing.get_args(hint) or (hint,)
            nested = [kind for kind in kinds if dataclasses.is_dataclass(kind)]
            if len(nested) == 1:
                value = from_spec_params(nested[0], value)
        fields[name] = value
    return cls(**fields)


def grid(conditions: Mapping[str, Mapping[str, Any]] | Sequence[tuple[str, Mapping[str, Any]]],
         seeds: int | Iterable[int]) -> list[RunSpec]:
    """Every condition with every seed, condition-major: ``[c0 s0, c0 s1, .., c1 s0, ..]``.

    `conditions` maps a readable name to its parameters (or is a sequence of such pairs, for
    an order of your own); `seeds` is a count N (seeds 0 .. N-1) or the seeds themselves.
    """
    pairs = list(conditions.items()) if isinstance(conditions, Mapping) else list(conditions)
    if not pairs:
        raise ValueError("grid needs at least one condition")
    names = [name for name, _ in pairs]
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ValueError(f"condition names must be unique, repeated: {', '.join(map(str, repeated))}")
    if isinstance(seeds, bool):
        raise ValueError(f"seeds must be a count or a sequence of seeds, got {seeds!r}")
    if isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"the number of seeds must be positive, got {seeds}")
        seed_list = list(range(seeds))
    else:
        seed_list = list(seeds)
        if not seed_list:
            raise ValueError("grid needs at least one seed")
        if len(set(seed_list)) != len(seed_list):
            raise ValueError("seeds must be unique")
    return [RunSpec(name, params, seed) for name, params in pairs for seed in seed_list]


def conditions_product(axes: Mapping[str, Sequence[Any]], *, fixed: Mapping[str, Any] | None = None,
                       separator: str = "/") -> dict[str, dict[str, Any]]:
    """Every combination of the values of `axes`, named ``name=value`` joined by `separator`.

    ``conditions_product({"trajectory": ["hover", "lemniscate"], "loss_of_effectiveness": [0.0, 0.8]},
    fixed={"duration_s": 20.0})`` -> ``{"trajectory=hover/loss_of_effectiveness=0.0": {...}, ..}``:
    the first axis varies slowest; each condition's parameters are its axis values plus `fixed`
    (which must not repeat an axis).  Floats are named by their shortest exact form (``repr``),
    so two different values never share a name.
    """
    if not axes:
        raise ValueError("conditions_product needs at least one axis")
    fixed = dict(fixed or {})
    clash = sorted(set(fixed) & set(axes))
    if clash:
        raise ValueError(f"fixed parameters repeat the axes {', '.join(clash)}")
    combinations: list[tuple[list[str], dict[str, Any]]] = [([], {})]
    for axis, values in axes.items():
        values = list(values)
        if not values:
            raise ValueError(f"axis {axis!r} has no values")
        combinations = [(names + [f"{axis}={_value_name(value)}"], {**params, axis: value})
                        for names, params in combinations for value in values]
    conditions: dict[str, dict[str, Any]] = {}
    for names, params in combinations:
        name = separator.join(names)
        if name in conditions:
            raise ValueError(f"axis values repeat: condition {name!r} appears twice")
        conditions[name] = {**params, **fixed}
    return conditions


def _value_name(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    if hasattr(value, "item") and callable(value.item):  # a numpy scalar
        return _value_name(value.item())
    return str(value)


@dataclasses.dataclass
class RunResult:
    """What a run function may return: a flat JSON-serialisable summary and, optionally, a time series.

    `timeseries` (a pandas DataFrame) is stored as Parquet only when the sweep asks for it
    (``keep_timeseries``); otherwise it is dropped in the worker, never shipped back.
    """

    summary: Mapping[str, Any]
    timeseries: Any = None
