"""The closed-loop twin: the real flight controller's chain flown on TU Delft's 3-inch airframe,
written as the blackbox log the firmware writes, read back by the log reader and compared with
the craft's public flights statistic by statistic.

`fly_twin` flies one healthy flight (hover, i.e. position hold at a fixed setpoint, or the
Section IV lemniscate) on an airframe (`mjcsd.parameters.airframes`) through the real chain
(`mjcsd.flight.fly_compiled` with `TWIN_PROFILE`) and writes its `.BFL` (`mjcsd.flight.blackbox`).
`twin_rows` reads those files and `real_rows` the real logs with the same reader
(`mjcsd.logs.read_log`) and the same statistics (`mjcsd.studies.twin.analysis`);
`compare` puts each twin statistic beside the spread of the real flights.

`TWIN_PROFILE` is the published CineRat chain with its own log rate: ``blackbox_sample_rate =
1/4`` of the 2 kHz loop, 500 Hz, the rate of the public logs (the chain's default, 1 kHz, is the
paper's statement about its own craft).
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mjcsd.io import write_json_atomic
from mjcsd.parameters.airframes import airframe
from mjcsd.studies.twin import analysis
from mjcsd.systems.indiflight import IndiflightProfile

TWIN_PROFILE = IndiflightProfile(log_rate_hz=500.0)
TASKS = ("hover", "lemniscate_flight")
AIRFRAME_NAMES = ("tudelft-3inch", "paper")
# The public logs' two campaigns (folders of ``tudelft/indiflightSupport`` Documentation/Papers/Data).
CAMPAIGNS = {"LOG00472": "IMAV 2024"}
DEFAULT_CAMPAIGN = "IROS 2024"
# Statistics compared, with how they are summarised over rotors / axes.
COMPARED = ("median_omega", "ac1_omega", "ac1_omega_unfiltered", "median_motor", "gyro_floor_psd",
            "gyro_line_to_floor_db", "omega_unfiltered_floor_psd", "omega_unfiltered_line_to_floor_db",
            "rate_error_rms_roll", "rate_error_rms_pitch", "rate_error_rms_yaw", "acc_mean_g", "acc_rms_g",
            "acc_smooth_rms_g", "acc_floor_psd", "acc_line_to_floor_db", "acc_line_fraction")


def fly_twin(task: str, airframe_name: str, seed: int, duration_s: float, out: Path) -> Path:
    """Fly one healthy twin flight and write its blackbox log; returns the log's path."""
    from mjcsd.flight import fly_compiled
    from mjcsd.flight.blackbox import accelerometer_header, blackbox_fields, write_blackbox
    from mjcsd.studies.quadrotor.config import FlightConfig
    from mjcsd.studies.real_craft.config import RealCraftCondition

    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
    parameters = airframe(airframe_name)
    condition = RealCraftCondition(task=task, duration_s=duration_s, chain="indiflight-3inch")
    record = fly_compiled(condition.flight_config(), seed, chain=TWIN_PROFILE, parameters=parameters,
                          trajectory=condition.trajectory())
    if record.outcome != "tracked":
        raise RuntimeError(f"the twin's {task} flight on {airframe_name} (seed {seed}) did not track: {record.outcome}")
    # An airframe without a motor-command model (the paper's) logs the command as a fraction of its top speed.
    if parameters.esc_nonlinearity is None:
        limits = condition.flight_config().rotor_limits(parameters)
        parameters = parameters.replace(idle_rotor_speed=limits.omega_min, max_rotor_speed=limits.omega_max,
                                        esc_nonlinearity=0.0)
    fields = blackbox_fields(record, parameters, TWIN_PROFILE)
    path = Path(out) / f"twin_{airframe_name}_{task}_seed{seed}.BFL"
    write_blackbox(path, fields, header={**accelerometer_header(TWIN_PROFILE), "Craft name": f"mjcsd twin {airframe_name}",
                                         "twin_task": task, "twin_seed": seed})
    write_json_atomic(path.with_suffix(".json"), simulation_only_statistics(record))
    return path


def simulation_only_statistics(record) -> dict[str, float]:
    """What only a simulation can say, for finding the reasons of a difference: the AC1 (D 6, W 48,
    500 Hz log) of INDI's filtered telemetry before the blackbox rounds it to whole rad/s, of the
    raw telemetry before rounding, and of the true rotor speeds; the median over rotors."""
    from mjcsd import indicators

    def ac1(values):
        values = np.asarray(values, dtype=float)
        if len(values) < analysis.DETREND + analysis.WINDOW:
            return math.nan
        return float(np.median(indicators.median_ac1(indicators.resilience_indicator(
            values, analysis.DETREND, analysis.WINDOW))))

    return {"ac1_omega_unrounded": ac1(record.log["rotor_speeds_indi_filtered"]),
            "ac1_omega_unfiltered_unrounded": ac1(record.log["rotor_speeds_telemetry"]),
            "ac1_true_rotor_speed": ac1(record.log["rotor_speeds"])}


def _rows_of(path: Path, source: dict[str, Any]) -> list[dict[str, Any]]:
    from mjcsd.logs import read_log

    rows = []
    for log in read_log(path):
        for segment, mask in analysis.segments(log).items():
            if mask.sum() < analysis.DETREND + analysis.WINDOW:
                continue
            stats = analysis.segment_statistics(log, mask)
            stats.pop("_spectra")
            rows.append({**source, "log": path.stem, "segment": segment, **stats})
    return rows


def real_rows(folder: os.PathLike) -> list[dict[str, Any]]:
    """The statistics of every segment of every `.BFL` log in `folder`."""
    paths = sorted(Path(folder).glob("*.BFL"))
    if not paths:
        raise ValueError(f"no .BFL logs in {folder}")
    return [row for path in paths
            for row in _rows_of(path, {"source": "real", "campaign": CAMPAIGNS.get(path.stem, DEFAULT_CAMPAIGN),
                                       "airframe": "tudelft-3inch", "task": "flight"})]


def twin_rows(paths: Sequence[Path], sources: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The statistics of the twin's logs, with `simulation_only_statistics` (its .json beside the log)."""
    import json

    rows = []
    for path, source in zip(paths, sources):
        extra = Path(path).with_suffix(".json")
        more = json.loads(extra.read_text()) if extra.exists() else {}
        rows += [{**row, **more} for row in _rows_of(path, {"source": "twin", **source})]
    return rows


def compare(rows: Sequence[dict[str, Any]], *, segment: str = "hold") -> list[dict[str, Any]]:
    """Per twin (airframe, task) and statistic: the twin's median over seeds, the real flights'
    range per campaign and over all of them (their `segment`), and whether the twin is inside."""
    import pandas as pd

    frame = pd.DataFrame(rows)
    real = frame[(frame["source"] == "real") & (frame["segment"] == segment)]
    twin = frame[(frame["source"] == "twin") & (frame["segment"] == ("hold" if segment == "hold" else "flight"))]
    out = []
    for (airframe_name, task), group in twin.groupby(["airframe", "task"], sort=False):
        for statistic in COMPARED:
            if statistic not in group or statistic not in real:
                continue
            value = float(np.nanmedian(group[statistic].to_numpy(float)))
            entry = {"airframe": airframe_name, "task": task, "statistic": statistic, "twin": value,
                     "twin_seeds": int(group[statistic].notna().sum())}
            values = real[statistic].to_numpy(float)
            entry["real_min"], entry["real_max"] = float(np.nanmin(values)), float(np.nanmax(values))
            for campaign, part in real.groupby("campaign"):
                part_values = part[statistic].to_numpy(float)
                entry[f"{campaign} min"] = float(np.nanmin(part_values))
                entry[f"{campaign} max"] = float(np.nanmax(part_values))
            entry["inside"] = bool(entry["real_min"] <= value <= entry["real_max"]) if math.isfinite(value) else False
            out.append(entry)
    return out


def spectra_panels(paths: Sequence[Path], labels: Sequence[str], *, segment: str = "hold"):
    """Welch spectra of the gyro and of omegaUnfiltered, one curve per log (its `segment`, else its flight)."""
    from mjcsd.logs import read_log

    panels = {"gyro": [], "omega_unfiltered": []}
    for path, label in zip(paths, labels):
        log = read_log(path)[0]
        found = analysis.segments(log)
        mask = found.get(segment, found["flight"])
        spectra = analysis.segment_statistics(log, mask)["_spectra"]
        for name in panels:
            panels[name].append((label, *spectra[name]))
    return panels


def spectra_figure(panels, *, title: str = ""):
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 6.2), layout="constrained")
    axes = figure.subplots(2, 1)
    names = {"gyro": ("gyroADCafterRpm (mean of 3 axes)", "PSD [(rad/s)$^2$/Hz]"),
             "omega_unfiltered": ("omegaUnfiltered (mean of 4 rotors)", "PSD [(rad/s)$^2$/Hz]")}
    for axis, (name, curves) in zip(axes, panels.items()):
        for label, frequencies, density in curves:
            if label.startswith("twin"):
                style = dict(linewidth=1.4, color="tab:red", linestyle="-" if "tudelft" in label else "--")
            else:
                style = dict(linewidth=0.7, alpha=0.7)
            axis.semilogy(frequencies, density, label=label, **style)
        axis.set_title(names[name][0], fontsize=9)
        axis.set_ylabel(names[name][1])
        axis.set_xlim(0, analysis.RATE_HZ / 2)
        axis.grid(alpha=0.3)
    axes[-1].set_xlabel("frequency [Hz] (500 Hz log)")
    axes[0].legend(fontsize=7, ncol=3)
    if title:
        figure.suptitle(title, fontsize=10)
    return figure


def _number(value: Any, digits: int = 3) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "**no**"
    if isinstance(value, (int, float)) and math.isfinite(float(value)):
        value = float(value)
        return f"{value:.{digits}g}" if abs(value) < 100 else f"{value:.0f}"
    return "n/a" if not isinstance(value, str) else value


def report(rows: Sequence[dict[str, Any]], comparison: Sequence[dict[str, Any]], *, commit: str, seeds: int,
           duration_s: float, figure: str | None, section_iv: str = "") -> str:
    """The twin page (docs/twin.md): per-flight table, the comparison and (if given) Section IV on both airframes."""
    import pandas as pd

    frame = pd.DataFrame(rows)
    real_logs = frame.loc[frame["source"] == "real", ["log", "campaign"]].drop_duplicates()
    campaigns = " and ".join(sorted(set(real_logs["campaign"])))
    lines = ["# The closed-loop twin: the real chain on TU Delft's 3-inch airframe", "",
             f"Generated by `experiments/twin.py` at commit `{commit}` (do not edit by hand).", "",
             (f"The twin flies the real flight controller's chain (`docs/real-craft-chain.md`, logging at the CineRat "
              f"profile's 500 Hz) on the airframe of `mjcsd.parameters.airframes.TUDELFT_3INCH`, {seeds} seed(s) of "
              f"{duration_s:g} s per task, and writes each flight as an Indiflight blackbox log "
              f"(`mjcsd.flight.blackbox`); the public logs of the same craft ({len(real_logs)} flights, {campaigns}) and "
              "the twin's logs are read by the same reader (`mjcsd.logs.read_log`) and reduced by the same "
              "statistics (`mjcsd.studies.twin.analysis`: segments, AC1 D 6 / W 48 at 500 Hz, Welch spectra, "
              "rate-tracking error).  The same chain on the paper's airframe is flown beside it, to measure how "
              "much of the sim-to-real gap the airframe explains."), "",
             "## Every flight and segment", "",
             ("`hold`: the longest stretch of at least 2 s within 0.3 m of the position setpoint; `flight`: mean "
              "omega above 800 rad/s (throw, learning and landing included for the real logs; the twin's whole "
              "flight is its hold).  AC1 columns are "
              "rotors 1-4 (Betaflight order: rear-right, front-right, rear-left, front-left)."), "",
             "| source | log | segment | s | median omega [rad/s] | AC1 omega (1-4) | AC1 omegaUnfiltered (1-4) | "
             "gyro floor [(rad/s)^2/Hz] | omegaUnf. floor | rate error RMS r/p/y [rad/s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for _, row in frame.iterrows():
        if row["source"] == "twin" and row["segment"] == "flight":
            continue  # the twin's whole flight is its hold
        name = row["log"] if row["source"] == "real" else f"{row['airframe']} {row['task']} seed {int(row['seed'])}"
        label = row["campaign"] if row["source"] == "real" else "twin"
        ac1 = " ".join(_number(row[f"ac1_omega_rotor{i}"], 3) for i in range(1, 5))
        raw = " ".join(_number(row[f"ac1_omega_unfiltered_rotor{i}"], 2) for i in range(1, 5))
        rates = "/".join(_number(row.get(f"rate_error_rms_{a}", math.nan), 2) for a in ("roll", "pitch", "yaw"))
        lines.append(f"| {label} | {name} | {row['segment']} | {row['duration_s']:.1f} | {row['median_omega']:.0f} | "
                     f"{ac1} | {raw} | {_number(row['gyro_floor_psd'], 2)} | "
                     f"{_number(row['omega_unfiltered_floor_psd'], 2)} | {rates} |")
    lines += ["", "## The twin against the real flights' spread (hold segments)", "",
              "| airframe | task | statistic | twin | real min | real max | IROS 2024 | IMAV 2024 | inside |",
              "|---|---|---|---|---|---|---|---|---|"]
    for entry in comparison:
        iros = f"{_number(entry.get('IROS 2024 min'))}-{_number(entry.get('IROS 2024 max'))}"
        imav = f"{_number(entry.get('IMAV 2024 min'))}-{_number(entry.get('IMAV 2024 max'))}"
        lines.append(f"| {entry['airframe']} | {entry['task']} | `{entry['statistic']}` | {_number(entry['twin'])} | "
                     f"{_number(entry['real_min'])} | {_number(entry['real_max'])} | {iros} | {imav} | "
                     f"{_number(entry['inside'])} |")
    lines += ["", _gap_paragraph(comparison), "", *_reasons(frame, comparison)]
    if figure:
        lines += [f"![Spectra of the twin and of the real flights]({figure})", ""]
    if section_iv:
        lines += [section_iv, ""]
    return "\n".join(lines)


def _gap_paragraph(comparison: Sequence[dict[str, Any]]) -> str:
    """How much of the real-vs-simulated AC1 gap the airframe closes, per rotor-speed field (hover)."""
    parts = []
    by = {(e["airframe"], e["task"], e["statistic"]): e for e in comparison}
    for statistic, field in (("ac1_omega", "`omega`"), ("ac1_omega_unfiltered", "`omegaUnfiltered`")):
        paper, twin = by.get(("paper", "hover", statistic)), by.get(("tudelft-3inch", "hover", statistic))
        if not paper or not twin:
            continue

        def distance(value, entry):
            return 0.0 if entry["real_min"] <= value <= entry["real_max"] else min(
                abs(value - entry["real_min"]), abs(value - entry["real_max"]))

        parts.append(f"{field}: paper airframe {paper['twin']:.3f}, twin {twin['twin']:.3f} against the real hold "
                     f"range {twin['real_min']:.3f}-{twin['real_max']:.3f} (distance to the range "
                     f"{distance(paper['twin'], paper):.3f} -> {distance(twin['twin'], twin):.3f})")
    return ("How much of the gap the airframe explains, at hover (real chain on both airframes, same seeds): "
            + "; ".join(parts) + ".") if parts else ""


def _reasons(frame, comparison: Sequence[dict[str, Any]]) -> list[str]:
    """The measured reasons for the statistics of the twin outside the real spread (hover, TU Delft airframe)."""
    outside = [e for e in comparison if e["airframe"] == "tudelft-3inch" and e["task"] == "hover" and not e["inside"]]
    twin = frame[(frame["source"] == "twin") & (frame["airframe"] == "tudelft-3inch") & (frame["task"] == "hover")
                 & (frame["segment"] == "hold")]
    real = frame[(frame["source"] == "real") & (frame["segment"] == "hold")]
    if twin.empty or real.empty:
        return []
    med = lambda rows, column: float(np.nanmedian(rows[column].to_numpy(float))) if column in rows else math.nan  # noqa: E731
    iros = real[real["campaign"] == DEFAULT_CAMPAIGN]
    lines = ["## Where the twin differs, and the measured reason", "",
             ("Statistics of the twin's hover outside the real flights' spread: "
              + (", ".join(f"`{e['statistic']}`" for e in outside) if outside else "none") + "."), ""]
    gyro_ratio = med(real, "gyro_floor_psd") / med(twin, "gyro_floor_psd")
    lines.append(
        f"- **Gyro noise floor** ({med(twin, 'gyro_floor_psd'):.2g} against a real median "
        f"{med(real, 'gyro_floor_psd'):.2g} (rad/s)^2/Hz, {gyro_ratio:.0f}x).  The twin's only broadband source "
        "on the gyro is the white sensor noise of the paper's sigma_rate (0.009 rad/s per 8 kHz sample), after "
        "the firmware's averaging, notches and low-pass; its airframe moves only as the controller moves it.  "
        "The real craft's gyro sees a broadband disturbance that is missing here (turbulence and prop wash, "
        "frame and propeller vibration); which one is not identified.  Missing stage, not a number to tune.")
    raw_ratio = med(iros, "omega_unfiltered_floor_psd") / med(twin, "omega_unfiltered_floor_psd")
    lines.append(
        f"- **omegaUnfiltered noise floor** ({med(twin, 'omega_unfiltered_floor_psd'):.2g} against "
        f"{med(iros, 'omega_unfiltered_floor_psd'):.2g} in the IROS 2024 holds, {raw_ratio:.1f}x, and "
        f"{med(real[real['campaign'] != DEFAULT_CAMPAIGN], 'omega_unfiltered_floor_psd'):.2g} in the IMAV 2024 "
        "one).  The twin's telemetry varies by the ESC's period quantisation (7 rad/s steps at 1986 rad/s), its "
        "0.5 us jitter and the rotors' response to the commands; the real rotors also fluctuate at a steady "
        "command (motor and ESC speed ripple, aerodynamic load), which the twin does not model.")
    if "ac1_omega_unrounded" in twin:
        lines.append(
            f"- **AC1 of `omega`** (twin {med(twin, 'ac1_omega'):.3f}; IROS 2024 holds "
            f"{iros['ac1_omega'].min():.3f}-{iros['ac1_omega'].max():.3f}).  The firmware logs `omega` rounded to "
            f"whole rad/s; the same twin flights read before that rounding give {med(twin, 'ac1_omega_unrounded'):.3f}.  "
            "The twin's 15 Hz-filtered telemetry varies so little that the rounding's white noise lowers its AC1; "
            "the real craft's larger rotor-speed fluctuation (the floor above) keeps the rounding small beside it.  "
            "So the same missing stage accounts for this gap.  It does not account for the IMAV 2024 flight, whose "
            "noisier telemetry goes with a lower AC1 of `omega`: a different firmware build (June 2024), not "
            "explained here.")
    if "median_motor" in twin:
        lines.append(
            f"- **Motor command at hover** ({med(twin, 'median_motor'):.3f} of the output range against "
            f"{real['median_motor'].min():.3f}-{real['median_motor'].max():.3f}).  It is the twin's ESC model "
            "(TU Delft's idle speed, top speed and nonlinearity, `docs/airframes.md`) evaluated at the hover "
            "speed; it is written to the log only and does not act on the flight.  The logs' in-flight estimates of "
            "each motor's curve (`motor_i_rls_x`) are the evidence to identify it from.")
    if "acc_rms_g" in twin and "acc_rms_g" in real:
        lines += _accelerometer_reasons(twin, real, iros, med)
    lines.append("- **The lemniscate rows** compare a manoeuvre with the real flights' position holds (the public "
                 "logs hold no lemniscate): read them as the twin's own numbers, not as a match.")
    return lines + [""]


def _accelerometer_reasons(twin, real, iros, med) -> list[str]:
    """The measured reasons for the twin's accelerometer against the real holds (`_reasons`)."""
    chip_floor = TWIN_PROFILE.accelerometer.noise_density_g ** 2  # one-sided density [g^2/Hz]
    axes = [med(iros, f"acc_line_rms_g_axis{axis}") for axis in range(3)]
    in_plane = 0.5 * (iros["acc_line_rms_g_axis0"].to_numpy(float) + iros["acc_line_rms_g_axis1"].to_numpy(float))
    thrust_axis = iros["acc_line_rms_g_axis2"].to_numpy(float) / in_plane
    return [
        f"- **Accelerometer RMS at hover** (twin {med(twin, 'acc_rms_g'):.4f} g against "
        f"{real['acc_rms_g'].min():.2f}-{real['acc_rms_g'].max():.2f} g, root of the summed per-axis variances "
        f"of the reading before the 25 Hz low-pass; after it {med(twin, 'acc_smooth_rms_g'):.4f} against "
        f"{real['acc_smooth_rms_g'].min():.3f}-{real['acc_smooth_rms_g'].max():.3f} g).  "
        f"{real['acc_line_fraction'].min():.0%}-{real['acc_line_fraction'].max():.0%} of the real variance lies "
        "within 8 Hz of the rotors' 1P line (its alias in the 500 Hz log), the twin's "
        f"{med(twin, 'acc_line_fraction'):.1%}: the twin's healthy rotors carry no imbalance (the plant applies "
        "vibration loads only with damage) and its airframe is rigid.  In the IROS 2024 holds the line's RMS is "
        f"{axes[0]:.2f} / {axes[1]:.2f} / {axes[2]:.2f} g on x / y / z (medians), along the thrust axis "
        f"{np.nanmin(thrust_axis):.1f}-{np.nanmax(thrust_axis):.1f} times the in-plane axes' mean: a rotating "
        "imbalance on a rigid body shakes x and y only, so a large part of it is the structure (arms and the flight controller's mounting flexing at 1P, per-revolution "
        "thrust differences between blades), not a mass imbalance one could add to the rigid plant.  The rest is "
        f"a broadband floor ({med(real, 'acc_floor_psd'):.2g} g^2/Hz median, against the twin's "
        f"{med(twin, 'acc_floor_psd'):.2g}, the chip's {chip_floor:.2g} g^2/Hz white noise after its anti-alias "
        "filter): the same missing broadband disturbance as the gyro's.  Missing stages, not numbers to tune.",
        f"- **Accelerometer mean** (twin {med(twin, 'acc_mean_g'):.4f} g, the model's 9.81 m/s^2 over the "
        f"9.80665 of acc_1G; real {real['acc_mean_g'].min():.3f}-{real['acc_mean_g'].max():.3f} g).  A hold's "
        "mean specific force is 1 g; the real logs read 1-5 % less.  Not explained here: the chip's sensitivity "
        "error and the firmware's calibration trims are not modelled.",
    ]
