"""Every setting and open choice the reproduction's runs used: `settings` (JSON-ready, written as
``settings.json``) and `settings_markdown` (the report's last section)."""

from __future__ import annotations

from typing import Any, Mapping


def settings(options, parts, plan) -> dict[str, Any]:
    """Every setting and open choice the runs used, JSON-ready (also the report's last section)."""
    from mjcsd import __version__ as mjcsd_version

    out: dict[str, Any] = {
        "seeds": options.seeds, "factorial_seeds": options.factorial_seeds,
        "omega_max_seeds": options.omega_max_seeds, "vibration_seeds": options.vibration_seeds,
        "timeseries_seeds": options.timeseries_seeds, "parts": list(options.parts),
        "runs": {"requested": plan.requested, "distinct": len(plan.specs)},
        "mjcsd_version": mjcsd_version, "versions": _versions(),
    }
    for part in parts:
        entry: dict[str, Any] = {}
        for label, study in list(part.studies.items())[:1 if part.name != "variants" else None]:
            entry[label] = _study_settings(study)
        if part.name == "factorial":
            entry = {"combinations": list(part.studies), "first": entry}
        out[part.name] = entry
    return out


def _versions() -> dict[str, str]:
    """Python's and the simulation stack's versions (a run is reproducible on the same ones)."""
    import importlib.metadata
    import platform

    versions = {"python": platform.python_version()}
    for package in ("mujoco", "numpy", "scipy", "pandas", "casadi", "numba", "matplotlib"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def _study_settings(study) -> dict[str, Any]:
    from mjcsd.sweep import spec_params

    kind = type(study).__name__
    if kind == "CartPoleStudy":
        from mjcsd.systems.cartpole import CARTPOLE_INDICATOR

        return {"study": kind, "conditions": [c.name for c in study.conditions], "seeds": len(study.seeds),
                "duration_s": study.duration_s, "variant": spec_params(study.variant),
                "continue_after_escape": bool(getattr(study, "continue_after_escape", False)),
                "indicator": {"detrend_window": CARTPOLE_INDICATOR.detrend_window,
                              "window": CARTPOLE_INDICATOR.window, "estimator": study.variant.estimator}}
    if kind in ("LoeSweep", "RotorLimitStudy"):
        from mjcsd.studies.quadrotor.config import (AC1_WINDOW, ATTITUDE_LIMIT_DEG, DETREND_WINDOW,
                                                    POSITION_ERROR_LIMIT_M)

        entry = {"study": kind, "trajectories": list(study.trajectories), "lambdas": list(study.lambdas),
                 "seeds": len(study.seeds), "flight": study.base.describe(), "duration_s": study.base.duration_s,
                 "indicator": {"detrend_window": DETREND_WINDOW, "window": AC1_WINDOW},
                 "loss_of_control": {"position_error_limit_m": POSITION_ERROR_LIMIT_M,
                                     "attitude_limit_deg": ATTITUDE_LIMIT_DEG}}
        if kind == "RotorLimitStudy":
            entry["omega_max_values"] = list(study.omega_max_values)
        return entry
    if kind == "VibrationStudy":
        return {"study": kind, "trajectories": list(study.trajectories), "losses": list(study.losses),
                "scales": list(study.scales), "gyro_filters": list(study.gyro_filters), "seeds": len(study.seeds),
                "base": spec_params(study.base)}
    return {"study": kind}


def settings_markdown(settings: Mapping[str, Any]) -> str:
    """The settings as a Markdown section: one row per setting (flattened names)."""
    flat: list[tuple[str, Any]] = []

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping):
            for name, inner in value.items():
                walk(f"{prefix}.{name}" if prefix else str(name), inner)
        else:
            flat.append((prefix, value))

    walk("", settings)
    lines = ["## Settings", "", "Every setting the runs used (also `settings.json`); where the paper states one, "
             "it is the paper's, where it is silent the reading the README argues for.", "",
             "| setting | value |", "|---|---|"]
    for name, value in flat:
        text = ", ".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)
        lines.append(f"| `{name}` | {text.replace('|', '/')} |")
    return "\n".join(lines) + "\n"
