"""Identify a craft on named flights, validate on the rest, replay every flight through two airframes, and report.

`run` (`mjcsd.identification.run`, imported here) does the work on `FlightSignals` (no files);
`write` puts the results in a folder atomically: ``identification.json`` (every estimate with
its standard error and 95 % interval),
``per_flight.csv`` (each flight identified alone: the spread between flights), ``validation.csv``
(the identified models on each held-out flight), ``replay.csv`` (each flight through each
airframe, per quantity and axis), ``report.md`` and its figures ``replay.png`` and
``effectiveness.png``.  The report compares the identified numbers with the airframe the twin
flies (`mjcsd.parameters.airframes.TUDELFT_3INCH`, from TU Delft's published model) and with the
firmware's own in-flight estimates in the logs, and states where they disagree; nothing is
adjusted to agree.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from mjcsd import io
from mjcsd.identification import airframe as af
from mjcsd.identification.regression import normal_quantile
from mjcsd.identification.run import IdentificationRun, run
from mjcsd.identification.signals import FlightSignals

__all__ = ["IdentificationRun", "REFERENCE_G2_YAW", "run", "write"]

# The yaw effectiveness of the rotors' own angular acceleration (G2), which the MuJoCo airframes
# do not model: tudelft/indiflightSupport, Documentation/Papers/IROS2024/generateFigures.py,
# ``G2_fromData`` (rows r, motors 1..4: -, +, +, -), "from genGMc.py" [rad/s^2 per rad/s^2].
REFERENCE_G2_YAW = 1.01124e-3
# The same file's bench test of the motor: tau = 0.02 s (the airframe flies genGMc's 0.025 s).
BENCH_TAU_S = 0.020


# --------------------------------------------------------------------------- results as data

def _reference_g1(parameters) -> np.ndarray:
    return parameters.torque_effectiveness() / np.asarray(parameters.inertia)[:, None]


def results(result: IdentificationRun) -> dict:
    """Everything identified, as JSON-ready data (values, standard errors, 95 % intervals)."""
    ident = result.identification
    thrust = ident.thrust
    eff = ident.effectiveness
    z = normal_quantile(0.95)
    return {
        "identified_on": list(result.identified_on), "held_out": list(result.held_out),
        "effectiveness_flights": list(ident.effectiveness_flights), "cutoff_hz": ident.cutoff_hz,
        "thrust": {"k_hover": thrust.thrust_coefficient.as_dict(), "k_with_bias": thrust.with_intercept.as_dict(),
                   "bias_m_s2": thrust.bias.as_dict(), "k_gravity_balance": thrust.gravity_balance,
                   "mass_kg": thrust.mass_kg, "mass_source": thrust.mass_source,
                   "hover_specific_force_m_s2": thrust.hover_specific_force,
                   "hover_rotor_speed_rad_s": math.sqrt(thrust.hover_sum_omega2 / 4.0),
                   "hover_samples": thrust.hover_samples, "hac_lags": thrust.fit.hac_lags,
                   "thrust_axis_tilt_deg": thrust.axis_tilt_deg()},
        "motors": [{"rotor": m.rotor, "tau_s": m.tau_s.as_dict(), "idle_rad_s": m.idle.as_dict(),
                    "top_speed_rad_s": m.top_speed.as_dict(), "esc_nonlinearity": m.nonlinearity.as_dict(),
                    "a": m.a.as_dict(), "b": m.b.as_dict(), "delay_samples": m.delay_samples, "delay_s": m.delay_s,
                    "r2": m.fit.r2, "hac_lags": m.fit.hac_lags} for m in ident.motors],
        "effectiveness": {"g1": eff.g1.tolist(), "g1_se": eff.g1_se.tolist(),
                          "g1_ci_low": (eff.g1 - z * eff.g1_se).tolist(), "g1_ci_high": (eff.g1 + z * eff.g1_se).tolist(),
                          "g2": eff.g2.tolist(), "g2_se": eff.g2_se.tolist(), "offset": eff.offset.tolist(),
                          "offset_se": eff.offset_se.tolist(), "rotor_delay_samples": eff.rotor_delay_samples,
                          "r2": [f.r2 for f in eff.fits], "hac_lags": [f.hac_lags for f in eff.fits],
                          "frame_check": af.frame_check(eff)},
        "references": {name: {"k": p.thrust_coefficient, "tau_s": p.motor_tau, "mass_kg": p.mass,
                              "g1": _reference_g1(p).tolist()} for name, p in result.references.items()},
        "reference_g2_yaw": REFERENCE_G2_YAW,
        "firmware_effectiveness": {name: {"g1": v[:, :4].tolist(), "g2": v[:, 4:].tolist()}
                                   for name, v in result.firmware_effectiveness.items()},
        "firmware_estimates": {name: {"a": v[:, 0].tolist(), "b": v[:, 1].tolist(), "w0": v[:, 2].tolist(),
                                      "tau_s": v[:, 3].tolist()} for name, v in result.firmware_estimates.items()},
        "frame_checks": result.frame_checks,
        "seconds_per_flight": list(result.seconds_per_flight),
        "sensitivity_to_cutoff": list(result.sensitivity),
        "tau_without_delay_s": list(result.tau_without_delay_s),
    }


def validation_rows(result: IdentificationRun) -> list[dict]:
    rows = []
    for v in result.validation:
        row = {"flight": v["flight"], "sensor_aligned": v["sensor_aligned"], "thrust_r2": v["thrust"]["r2"],
               "thrust_nrmse": v["thrust"]["nrmse"]}
        for rotor, metrics in v["motors"].items():
            row[f"motor{rotor}_r2"] = metrics["r2"]
            row[f"motor{rotor}_nrmse"] = metrics["nrmse"]
        for axis, metrics in v["effectiveness"].items():
            row[f"{axis}_r2"] = metrics["r2"]
            row[f"{axis}_nrmse"] = metrics["nrmse"]
        rows.append(row)
    return rows


def replay_rows(result: IdentificationRun) -> list[dict]:
    return [row | {"sensor_aligned": r.sensor_aligned, "identified_on": r.flight in result.identified_on}
            for r in result.replays for row in r.rows()]


def held_out_comparison(result: IdentificationRun) -> list[dict]:
    """Per axis p, q, r: median NRMSE over the held-out aligned flights of the identified model and
    of each replayed airframe."""
    flights = [v["flight"] for v in result.validation if v["sensor_aligned"]]
    if not flights:
        return []
    models = list(dict.fromkeys(r.model for r in result.replays))
    out = []
    for axis in af.AXES:
        row = {"axis": axis, "identified": float(np.median([v["effectiveness"][axis]["nrmse"] for v in result.validation
                                                             if v["flight"] in flights]))}
        for model in models:
            row[model] = float(np.median([r.angular_acceleration[axis]["nrmse"] for r in result.replays
                                          if r.model == model and r.flight in flights]))
        out.append(row)
    return out


def closeness(result: IdentificationRun) -> list[dict]:
    """Per quantity and axis: the median NRMSE over the flights for each model (aligned sensors only,
    but the thrust axis on every flight), and the ratio of the first model's to each other's."""
    models = list(dict.fromkeys(r.model for r in result.replays))
    table = {}
    for r in result.replays:
        for row in r.rows():
            if not math.isfinite(row["nrmse"]):
                continue
            table.setdefault((row["quantity"], row["axis"]), {}).setdefault(r.model, []).append(row["nrmse"])
    out = []
    for (quantity, axis), by_model in table.items():
        entry = {"quantity": quantity, "axis": axis}
        for model in models:
            values = by_model.get(model, [])
            entry[f"{model}_median_nrmse"] = float(np.median(values)) if values else float("nan")
            entry[f"{model}_flights"] = len(values)
        out.append(entry)
    return out


# --------------------------------------------------------------------------- report

def _fmt(value: float, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:.{digits}g}"


def _ci(estimate: af.Estimate, scale: float = 1.0, digits: int = 3) -> str:
    lo, hi = estimate.interval(0.95)
    return f"{_fmt(scale * estimate.value, digits)} [{_fmt(scale * lo, digits)}, {_fmt(scale * hi, digits)}]"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def findings(result: IdentificationRun) -> list[str]:
    """The report's summary, one bullet per identified quantity, computed from the numbers."""
    ident = result.identification
    real_name = next((n for n in result.references if n != "paper"), None)
    real = result.references.get(real_name)
    out = []
    k = ident.thrust.thrust_coefficient
    lo, hi = k.interval()
    per_flight = [row["k"] for row in result.per_flight]
    if real is not None:
        verdict = "inside" if lo <= real.thrust_coefficient <= hi else "outside"
        out.append(f"k = {_fmt(1e7 * k.value, 3)}e-7 N s^2 [{_fmt(1e7 * lo, 3)}, {_fmt(1e7 * hi, 3)}] with m = "
                   f"{ident.thrust.mass_kg:g} kg, {_fmt(100 * (k.value / real.thrust_coefficient - 1), 2)} % from the "
                   f"airframe's {_fmt(1e7 * real.thrust_coefficient, 3)}e-7 (which is {verdict} the interval); the flights "
                   f"alone give {_fmt(1e7 * min(per_flight), 3)}-{_fmt(1e7 * max(per_flight), 3)}e-7.  The accelerometer "
                   "agrees with gravity, so the gap is k / m: see the thrust section.")
    taus = [1e3 * m.tau_s.value for m in ident.motors]
    delays = [1e3 * m.delay_s for m in ident.motors]
    line = (f"Motor time constant {_fmt(min(taus), 3)}-{_fmt(max(taus), 3)} ms over the rotors, after a command-to-"
            f"telemetry delay of {_fmt(min(delays), 2)}-{_fmt(max(delays), 2)} ms (together "
            f"{_fmt(min(t + d for t, d in zip(taus, delays)), 3)}-{_fmt(max(t + d for t, d in zip(taus, delays)), 3)} ms)")
    if result.firmware_estimates:
        rls = [1e3 * float(np.median([v[i, 3] for v in result.firmware_estimates.values()])) for i in range(4)]
        line += (f"; the firmware's RLS, which has no delay term, gives {_fmt(min(rls), 3)}-{_fmt(max(rls), 3)} ms")
    if real is not None:
        line += f"; the airframe flies {_fmt(1e3 * real.motor_tau, 3)} ms, the bench test gave {_fmt(1e3 * BENCH_TAU_S, 3)} ms."
    out.append(line)
    if real is not None:
        eff = ident.effectiveness
        ref = _reference_g1(real)
        parts = []
        for j, axis in enumerate(("roll", "pitch", "yaw")):
            measured, model = float(np.mean(np.abs(eff.g1[j]))), float(np.mean(np.abs(ref[j])))
            parts.append(f"{axis} {_fmt(100 * (measured / model - 1), 2)} %")
        line = "G1 against the airframe (mean |G1| per row): " + ", ".join(parts)
        firmware = [result.firmware_effectiveness[n] for n in ident.effectiveness_flights if n in result.firmware_effectiveness]
        if firmware:
            firmware = np.median(np.array(firmware), axis=0)[:, :4]
            sides = []
            for j, axis in enumerate(("roll", "pitch", "yaw")):
                fw = float(np.mean(np.abs(firmware[j])))
                closer = abs(fw - np.mean(np.abs(eff.g1[j]))) < abs(fw - np.mean(np.abs(ref[j])))
                sides.append(f"{axis} {'the identification' if closer else 'the airframe'}")
            line += "; the firmware's own in-flight estimate is nearer to " + ", ".join(sides)
        yaw = np.abs(eff.g1[2])
        line += (f"; in the yaw row rotors 1 and 3 are {_fmt(float((yaw[0] + yaw[2]) / (yaw[1] + yaw[3])), 2)} times "
                 "rotors 2 and 4 (the airframe's +-CM k / I_z makes them equal).")
        out.append(line)
        yaw_g2 = float(np.mean(np.abs(eff.g2[2])))
        out.append(f"G2 (yaw) mean |G2| {_fmt(1e3 * yaw_g2, 3)}e-3 against TU Delft's "
                   f"{_fmt(1e3 * REFERENCE_G2_YAW, 3)}e-3; the roll and pitch G2 (zero in TU Delft's model) are at most "
                   f"{_fmt(100 * float(np.max(np.abs(eff.g2[:2]))) / yaw_g2, 2)} % of it.  Neither MuJoCo airframe has G2.")
    matches = [name for name, check in result.frame_checks.items() if check["matches_betaflight_order"]]
    contradicting = [name for name, check in result.frame_checks.items()
                     if any(p not in ("undetermined", b) for p, b in zip(check["positions"], check["betaflight_order"]))]
    out.append(f"Rotor order: G1's signs give the Betaflight layout on {len(matches)} of {len(result.frame_checks)} "
               "body-aligned flights; " + (f"{', '.join(contradicting)} contradict it." if contradicting else
                                           "the others leave a rotor undetermined (its interval spans zero), none contradicts it."))
    summary = {(s["quantity"], s["axis"]): s for s in closeness(result)}
    models = list(dict.fromkeys(r.model for r in result.replays))
    if len(models) >= 2 and ("angular_acceleration", "p") in summary:
        first, second = models[0], models[1]
        ratios = []
        for key, label in ((("angular_acceleration", "p"), "roll"), (("angular_acceleration", "q"), "pitch"),
                           (("angular_acceleration", "r"), "yaw acceleration"), (("specific_force", "thrust"), "thrust")):
            entry = summary.get(key)
            if entry:
                ratios.append(f"{label} {_fmt(entry[f'{first}_median_nrmse'] / entry[f'{second}_median_nrmse'], 2)}x")
        out.append(f"Replay: `{second}` is closer to the logs than `{first}` by " + ", ".join(ratios)
                   + " (median NRMSE ratio over the flights).")
    return out


def markdown(result: IdentificationRun, *, stamp: str, figures: dict[str, str]) -> str:
    """The report (Markdown): one section after the other, each from its own function below."""
    real_name = next((n for n in result.references if n != "paper"), None)
    real = result.references.get(real_name)
    paper = result.references.get("paper")
    lines = [*_introduction(result, stamp), *_frames_section(result), *_thrust_section(result, real_name, real, paper),
             *_motors_section(result, real_name, real), *_effectiveness_section(result, real_name, real, figures),
             *_per_flight_section(result), *_validation_section(result), *_replay_section(result, figures)]
    return "\n".join(line for line in lines if line is not None) + "\n"


def _introduction(result: IdentificationRun, stamp: str) -> list[str]:
    ident = result.identification
    return [
        "# Identification of the real craft from its blackbox logs",
        "",
        f"Generated by `experiments/identify_real_craft.py` ({stamp}); do not edit by hand.",
        "",
        f"Identified on {', '.join(result.identified_on)}; held out for validation: "
        f"{', '.join(result.held_out) or 'none'}.  Method and its choices: `mjcsd/identification/` "
        f"(module docstrings).  Every regression low-passes both of its sides with the same zero-phase "
        f"Butterworth filter ({ident.cutoff_hz:g} Hz); confidence intervals are 95 %, from Newey-West "
        "standard errors (the filtered residuals are autocorrelated).",
        "",
        "## Findings",
        "",
        *[f"- {line}" for line in findings(result)],
        "",
    ]


def _frames_section(result: IdentificationRun) -> list[str]:
    return [
        "## Frames and rotor order",
        "",
        "Betaflight and the Indiflight builds of the IROS 2024 logs write the gyro and accelerometer in the sensor "
        "frame forward-left-up (a level craft reads +1 g on z), later builds forward-right-down; each log's frame is "
        "decided from the sign of its in-flight accelerometer z (column 'sensor frame') and FLU signals are turned "
        "to FRD by negating y and z.  In FRD the signs of each flight's identified G1 put the rotors at:",
        "",
        _table(["flight", "sensor frame", "thrust-axis tilt (deg)", "rotor positions from G1", "yaw-torque signs"],
               [[row["flight"], row["sensor_frame"], _fmt(row["thrust_axis_tilt_deg"], 3),
                 " ".join(result.frame_checks[row["flight"]]["positions"]) if row["flight"] in result.frame_checks
                 else "not body-aligned: G1 not identified",
                 " ".join(result.frame_checks[row["flight"]]["yaw_torque_signs"]) if row["flight"] in result.frame_checks
                 else ""] for row in result.per_flight]),
        "",
        "The Betaflight order is rear-right, front-right, rear-left, front-left (motors 1..4).  A flight whose "
        "thrust axis is tilted more than "
        f"{af.ALIGNED_SENSOR_TILT_DEG:g} deg from body -z has an accelerometer (and gyro) not aligned with the "
        "body: its k and motor models are identified (they need no frame), its G1 and per-axis replay are not.",
        "",
    ]


def _thrust_section(result: IdentificationRun, real_name, real, paper) -> list[str]:
    thrust = result.identification.thrust
    return [
        "## Thrust coefficient",
        "",
        _table(["estimate", "k [1e-7 N s^2]", "note"], [
            ["hover, through the origin", _ci(thrust.thrust_coefficient, 1e7),
             f"{thrust.hover_samples} hover samples, mass {thrust.mass_kg:g} kg ({thrust.mass_source})"],
            ["level flight, with accelerometer bias", _ci(thrust.with_intercept, 1e7),
             f"bias along the thrust axis {_ci(thrust.bias, 1.0)} m/s^2"],
            ["gravity balance m g / mean(sum omega^2)", _fmt(1e7 * thrust.gravity_balance, 4),
             f"needs no accelerometer; hover at {_fmt(math.sqrt(thrust.hover_sum_omega2 / 4), 4)} rad/s"],
            *([[f"airframe `{real_name}`", _fmt(1e7 * real.thrust_coefficient, 4), "what the twin flies"]] if real else []),
            *([["paper's airframe", _fmt(1e7 * paper.thrust_coefficient, 4), ""]] if paper else []),
        ]),
        "",
        f"The accelerometer reads {_fmt(thrust.hover_specific_force, 4)} m/s^2 along the thrust axis in hover "
        f"(g = {af.GRAVITY:g}); the hover estimate exceeds the gravity balance by that ratio, "
        f"{_fmt(thrust.hover_specific_force / af.GRAVITY, 4)}, so the accelerometer and gravity tell the same "
        "story and the hover k is set by the mass: the accelerometer sees k / m only.  "
        + (f"With the airframe's k = {_fmt(1e7 * real.thrust_coefficient, 4)}e-7 the same hover would need a mass of "
           f"{_fmt(real.thrust_coefficient / thrust.k_over_m.value, 4)} kg instead of {thrust.mass_kg:g} kg "
           f"({_fmt(100 * (real.thrust_coefficient / thrust.k_over_m.value / thrust.mass_kg - 1), 2)} %): either the "
           "craft flew lighter than TU Delft's figure, or its rotors give that much more thrust per omega^2 than the "
           "genGMc model (k = Tmax / omega_max^2 from a bench thrust; air density alone moves k by 0.35 % per kelvin).  "
           if real else "")
        + (f"Hover is at a median {_fmt(thrust.hover_height_m, 3)} m above the motion-capture origin (the floor, "
           "where the craft lands), over 15 rotor diameters: no ground effect."
           if math.isfinite(thrust.hover_height_m) else ""),
        "",
    ]


def _motors_section(result: IdentificationRun, real_name, real) -> list[str]:
    ident = result.identification
    return [
        "## Motors",
        "",
        "omega + tau omega-dot = w0 + a d + b sqrt(d) (the firmware's own form), from `omegaUnfiltered` and `motor[i]`.",
        "",
        _table(["rotor", "tau [ms]", "idle w0 [rad/s]", "top w0+a+b [rad/s]", "k_ESC a/(a+b)", "delay [ms]", "R^2",
                "firmware RLS tau [ms] (median over flights)"],
               [[str(m.rotor), _ci(m.tau_s, 1e3), _ci(m.idle, 1.0, 4), _ci(m.top_speed, 1.0, 4), _ci(m.nonlinearity),
                 _fmt(1e3 * m.delay_s, 3), _fmt(m.fit.r2, 4),
                 _fmt(1e3 * float(np.median([v[m.rotor - 1, 3] for v in result.firmware_estimates.values()])), 3)
                 if result.firmware_estimates else "n/a"] for m in ident.motors]),
        "",
        (f"Airframe `{real_name}`: tau {_fmt(1e3 * real.motor_tau, 3)} ms, idle {_fmt(real.idle_rotor_speed, 4)} rad/s, "
         f"top {_fmt(real.max_rotor_speed, 4)} rad/s, k_ESC {_fmt(real.esc_nonlinearity, 3)} (a thrust-domain "
         "nonlinearity, T/Tmax = k u^2 + (1 - k) u, not the speed-domain one fitted here); the bench test gave "
         f"tau {_fmt(1e3 * BENCH_TAU_S, 3)} ms." if real else ""),
        "",
        (f"The same fit with the delay held at zero (the firmware's form, which has no delay term) gives tau = "
         + ", ".join(_fmt(1e3 * t, 3) for t in result.tau_without_delay_s)
         + " ms: a lag absorbs the delay, and the firmware's estimates above are of this kind."
         if result.tau_without_delay_s else ""),
        "",
    ]


def _effectiveness_section(result: IdentificationRun, real_name, real, figures: dict[str, str]) -> list[str]:
    ident = result.identification
    eff = ident.effectiveness
    lines = [
        "## Control effectiveness (INDI's G1 and G2)",
        "",
        f"Identified on {', '.join(ident.effectiveness_flights)}; rotor-speed delay against the gyro "
        f"{eff.rotor_delay_samples:g} samples.  G1 in 1e-6 rad/s^2 per rad^2/s^2, "
        "95 % interval in brackets; below each row the firmware's own in-flight RLS estimate (`fx_p/q/r_rls_x`, median "
        "over those flights of its value at the end of each flight) and the airframe the twin flies:",
        "",
    ]
    g1_rows = []
    z = normal_quantile(0.95)
    ref_g1 = _reference_g1(real) if real else None
    firmware = [result.firmware_effectiveness[n] for n in ident.effectiveness_flights if n in result.firmware_effectiveness]
    firmware = np.median(np.array(firmware), axis=0) if firmware else None
    for j, axis in enumerate(af.AXES):
        g1_rows.append([f"{axis} identified"] + [f"{1e6 * eff.g1[j, i]:.1f} [{1e6 * (eff.g1[j, i] - z * eff.g1_se[j, i]):.1f}, "
                                                  f"{1e6 * (eff.g1[j, i] + z * eff.g1_se[j, i]):.1f}]" for i in range(4)]
                       + [_fmt(eff.fits[j].r2, 3)])
        if firmware is not None:
            g1_rows.append([f"{axis} firmware RLS"] + [f"{1e6 * firmware[j, i]:.1f}" for i in range(4)] + [""])
        if ref_g1 is not None:
            g1_rows.append([f"{axis} `{real_name}`"] + [f"{1e6 * ref_g1[j, i]:.1f}" for i in range(4)] + [""])
    lines += [_table(["row", "rotor 1", "rotor 2", "rotor 3", "rotor 4", "R^2"], g1_rows), ""]
    g2_rows = []
    for j, axis in enumerate(af.AXES):
        g2_rows.append([f"{axis} identified"] + [f"{1e3 * eff.g2[j, i]:.2f} [{1e3 * (eff.g2[j, i] - z * eff.g2_se[j, i]):.2f}, "
                                                  f"{1e3 * (eff.g2[j, i] + z * eff.g2_se[j, i]):.2f}]" for i in range(4)])
        if firmware is not None:
            g2_rows.append([f"{axis} firmware RLS"] + [f"{1e3 * firmware[j, 4 + i]:.2f}" for i in range(4)])
    lines += ["G2 in 1e-3 (rad/s^2 per rad/s^2); TU Delft's model gives the yaw row "
              f"-, +, +, - {REFERENCE_G2_YAW * 1e3:.2f} and zero roll and pitch rows; neither MuJoCo airframe models it:",
              "", _table(["row", "rotor 1", "rotor 2", "rotor 3", "rotor 4"], g2_rows), ""]
    check = af.frame_check(eff)
    ratio_ref = (float(np.mean(np.abs(ref_g1[0]))) / float(np.mean(np.abs(ref_g1[1])))) if ref_g1 is not None else float("nan")
    lines += [f"Roll over pitch effectiveness: identified {_fmt(check['roll_over_pitch_effectiveness'], 3)}, "
              f"airframe {_fmt(ratio_ref, 3)} ((l_y / I_x) / (l_x / I_y) of the 127 x 91 mm layout).", ""]
    if "effectiveness" in figures:
        lines += [f"![G1 per flight]({figures['effectiveness']})", ""]
    if result.sensitivity:
        lines += ["The same identification at half and twice the low-pass cut-off (the choice of filter should not "
                  "decide the numbers):", "",
                  _table(["cut-off [Hz]", "k [1e-7]", "tau 1..4 [ms]", "mean abs(G1) roll / pitch / yaw [1e-6]",
                          "mean abs(G2) yaw [1e-3]"],
                         [[_fmt(row["cutoff_hz"], 3), _fmt(1e7 * row["k"], 4), " ".join(_fmt(t, 3) for t in row["tau_ms"]),
                           " / ".join(_fmt(1e6 * g, 3) for g in row["g1_rows"]), _fmt(1e3 * row["g2_yaw"], 3)]
                          for row in result.sensitivity]), ""]
    return lines


def _per_flight_section(result: IdentificationRun) -> list[str]:
    return ["## Each flight alone", "",
            _table(["flight", "k [1e-7]", "k gravity balance [1e-7]", "hover omega [rad/s]", "tau 1..4 [ms]",
                    "mean abs(G1) roll / pitch / yaw [1e-6]", "mean abs(G2) yaw [1e-3]", "s"],
                   [[row["flight"], _fmt(1e7 * row["k"], 4), _fmt(1e7 * row["k_gravity_balance"], 4),
                     _fmt(row["hover_rotor_speed"], 4),
                     " ".join(_fmt(row[f"tau_{i}_ms"], 3) for i in range(1, 5)),
                     " / ".join(_fmt(1e6 * row[k], 3) for k in ("g1_roll", "g1_pitch", "g1_yaw")) if "g1_roll" in row else "n/a",
                     _fmt(1e3 * row["g2_yaw"], 3) if "g2_yaw" in row else "n/a", _fmt(sec, 2)]
                    for row, sec in zip(result.per_flight, result.seconds_per_flight)]), "",
            "s: CPU seconds to identify that flight alone (thrust, motors, G1 / G2; one core of the machine that "
            "generated this page).", ""]


def _validation_section(result: IdentificationRun) -> list[str]:
    return ["## Held-out validation", "",
            "The models identified above, predicting flights they were not fitted on: thrust (k / m sum omega^2 "
            "against the specific force along the thrust axis, level flight), each motor simulated from its commands "
            "(not one step ahead) against the measured speed, and G1 omega^2 + G2 omega-dot + c against the "
            "differentiated gyro.", "",
            _table(["flight", "thrust R^2 / NRMSE", "motors R^2 (1..4)", "p R^2 / NRMSE", "q R^2 / NRMSE", "r R^2 / NRMSE"],
                   [[v["flight"], f"{_fmt(v['thrust']['r2'])} / {_fmt(v['thrust']['nrmse'])}",
                     " ".join(_fmt(v["motors"][i]["r2"]) for i in range(1, 5))]
                    + [f"{_fmt(v['effectiveness'][a]['r2'])} / {_fmt(v['effectiveness'][a]['nrmse'])}" for a in af.AXES]
                    for v in result.validation]), ""]


def _replay_section(result: IdentificationRun, figures: dict[str, str]) -> list[str]:
    models = list(dict.fromkeys(r.model for r in result.replays))
    lines = ["## Open-loop replay through the MuJoCo airframes", "",
             "Teacher-forced: at every logged sample the model's state is the log's (attitude, body rates) and its "
             "rotor speeds the measured `omegaUnfiltered`; `mj_forward` gives the body angular acceleration and the "
             "specific force, compared with the differentiated gyro and the accelerometer through the same low-pass "
             "(`mjcsd/identification/replay.py` says why a free-running replay would measure drift instead).  "
             "NRMSE (RMSE over the measured standard deviation; 1 = no better than the mean); R^2 in `replay.csv`.", ""]
    rows = []
    for flight in dict.fromkeys(r.flight for r in result.replays):
        for model in models:
            r = next(x for x in result.replays if x.flight == flight and x.model == model)
            rows.append([flight, model] + [_fmt(r.angular_acceleration[a]["nrmse"]) for a in "pqr"]
                        + [_fmt(r.specific_force[a]["nrmse"]) for a in "xyz"]
                        + [_fmt(r.thrust_axis["nrmse"]), f"{r.thrust_axis['mean_predicted']:.2f} / {r.thrust_axis['mean_measured']:.2f}"])
    lines += [_table(["flight", "airframe", "p", "q", "r", "f_x", "f_y", "f_z", "f thrust axis",
                      "mean thrust / mass: model / measured [m/s^2]"], rows), ""]
    summary = closeness(result)
    if len(models) >= 2:
        first, second = models[0], models[1]
        lines += [f"Median NRMSE over the flights, `{first}` against `{second}` (ratio = how many times closer "
                  f"`{second}` is):", "",
                  _table(["quantity", "axis", first, second, "ratio"],
                         [[s["quantity"], s["axis"], _fmt(s[f"{first}_median_nrmse"]), _fmt(s[f"{second}_median_nrmse"]),
                           _fmt(s[f"{first}_median_nrmse"] / s[f"{second}_median_nrmse"])
                           if s[f"{second}_median_nrmse"] > 0 else "n/a"] for s in summary]), ""]
    held = held_out_comparison(result)
    if held:
        lines += ["On the held-out flights with a body-aligned sensor, median NRMSE of the angular acceleration: the "
                  "identified linear model (G1 omega^2 + G2 omega-dot + c) against each MuJoCo airframe:", "",
                  _table(["axis", "identified"] + models,
                         [[row["axis"], _fmt(row["identified"])] + [_fmt(row[m]) for m in models] for row in held]), ""]
    if "replay" in figures:
        lines += [f"![replay]({figures['replay']})", ""]
    lines += ["Neither airframe has drag, so f_x and f_y are predicted as zero and their NRMSE is about 1 for both; "
              "the yaw axis misses the rotors' spin-up reaction (G2 above), which the identified model has.", ""]
    return lines


def figures(result: IdentificationRun, flights: dict[str, FlightSignals]) -> dict:
    """Matplotlib figures: the replay of the first held-out aligned flight, and |G1| per flight."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    out = {}
    aligned = [r for r in result.replays if r.sensor_aligned]
    pick = next((r.flight for r in aligned if r.flight in result.held_out), aligned[0].flight if aligned else None)
    if pick is not None:
        chosen = [r for r in result.replays if r.flight == pick]
        fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
        base = chosen[0].series
        t = base["time_s"]
        window = t <= t[0] + 4.0
        axes[0].plot(t[window], base["angular_measured"][window, 0], "k", lw=1.2, label="measured (d gyro / dt)")
        axes[1].plot(t[window], -base["force_measured"][window, 2], "k", lw=1.2, label="measured (accelerometer)")
        for r in chosen:
            axes[0].plot(t[window], r.series["angular_predicted"][window, 0], lw=1, label=r.model)
            axes[1].plot(t[window], -r.series["force_predicted"][window, 2], lw=1, label=r.model)
        axes[0].set_ylabel("roll acceleration [rad/s^2]")
        axes[1].set_ylabel("-f_z [m/s^2]")
        axes[1].set_xlabel("time [s]")
        axes[0].legend(fontsize=8)
        axes[0].set_title(f"{pick}: teacher-forced replay, first 4 s in flight")
        fig.tight_layout()
        out["replay"] = fig
    rows = [row for row in result.per_flight if "g1_roll" in row]
    if rows:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        x = np.arange(len(rows))
        for offset, key in ((-0.25, "g1_roll"), (0.0, "g1_pitch"), (0.25, "g1_yaw")):
            ax.bar(x + offset, [1e6 * row[key] for row in rows], width=0.25, label=key.replace("g1_", "|G1| "))
        real = next((p for n, p in result.references.items() if n != "paper"), None)
        if real is not None:
            ref = _reference_g1(real)
            for value, style in zip(np.mean(np.abs(ref), axis=1), ("C0", "C1", "C2")):
                ax.axhline(1e6 * value, color=style, ls="--", lw=1)
        ax.set_xticks(x, [row["flight"] for row in rows], rotation=30, fontsize=8)
        ax.set_ylabel("1e-6 rad/s^2 per rad^2/s^2")
        ax.set_title("mean |G1| per row, each flight alone (dashed: the airframe)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        out["effectiveness"] = fig
    return out


def write(result: IdentificationRun, flights: dict[str, FlightSignals], out: str | os.PathLike[str], *, stamp: str,
          doc: str | os.PathLike[str] | None = None) -> dict[str, Path]:
    """Write the results to folder `out` (atomically, file by file) and, if `doc` is given, the
    report there too with its figures beside it in ``figures/``."""
    import pandas as pd
    from matplotlib import pyplot as plt

    out = Path(out)
    paths = {"json": out / "identification.json", "per_flight": out / "per_flight.csv",
             "validation": out / "validation.csv", "replay": out / "replay.csv", "report": out / "report.md"}
    io.write_json_atomic(paths["json"], results(result) | {"stamp": stamp})
    io.write_csv_atomic(paths["per_flight"], pd.DataFrame(list(result.per_flight)))
    io.write_csv_atomic(paths["validation"], pd.DataFrame(validation_rows(result)))
    io.write_csv_atomic(paths["replay"], pd.DataFrame(replay_rows(result)))
    made = figures(result, flights)
    names = {}
    for key, fig in made.items():
        paths[f"figure_{key}"] = io.write_figure_atomic(out / f"{key}.png", fig, dpi=110)
        names[key] = f"{key}.png"
    io.write_text_atomic(paths["report"], markdown(result, stamp=stamp, figures=names))
    if doc is not None:
        doc = Path(doc)
        doc_names = {}
        for key, fig in made.items():
            target = doc.parent / "figures" / f"identification_{key}.png"
            paths[f"doc_figure_{key}"] = io.write_figure_atomic(target, fig, dpi=90)
            doc_names[key] = f"figures/identification_{key}.png"
        paths["doc"] = io.write_text_atomic(doc, markdown(result, stamp=stamp, figures=doc_names))
    for fig in made.values():
        plt.close(fig)
    return paths
