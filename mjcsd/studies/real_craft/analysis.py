"""Tables and the report of the real-craft study: the three questions, answered with numbers.

The per-condition table (`condition_table`) has one row per task x chain x LOE x damage variant:
run counts, loss of control (LOC, with a Wilson 95 % interval), flyaways, the damaged rotor's
and every rotor's median AC1 at both of the paper's indicator settings (columns
``ac1_250hz_*``: 250 Hz, D 3, W 24, the simulation's Section III-B-3; ``ac1_500hz_*``: 500 Hz,
D 6, W 48, the real flights' Section IV-A), rotor saturation and the damaged rotor's speed RMS
above 50 Hz (where its vibration lines land).  Median AC1s are over the runs that kept control,
LOC % over those that did not diverge.

`report` answers, from that table and the per-run rows:
1. how much of the sim-to-real AC1 difference the signal chain alone explains, with no vibration
   (split into the chain's dynamics at the same indicator and the indicator's own rate/settings);
2. which damage term, if any, raises AC1 on the real chain, and which causes loss of control in
   the lemniscate at 21.5 % LOE;
3. whether the paper's hover finding holds (no difference between 0 % and 14.6 %, higher AC1 at
   21.5 %).
"Raises"/"differs" are judged per run, by a Mann-Whitney U test of the per-run median AC1s
(scipy.stats; two-sided for a difference, one-sided for "higher"), at the 5 % level: with five
flights a side the smallest one-sided p-value such a test can give is 1/252, so it can call a
clear separation significant and says "not detectable" otherwise.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
import pandas as pd

from mjcsd.report import finite_median, format_number, markdown_table
from mjcsd.report.stats import wilson_interval  # re-exported: it lived here before
from mjcsd.report.verdicts import SIGNIFICANCE, groups_differ  # the one rule: mjcsd.report.verdicts
from mjcsd.studies.quadrotor.analysis import flight_outcomes
from mjcsd.studies.quadrotor.config import LOSS_OF_CONTROL, TRACKED
from mjcsd.studies.real_craft.config import (DAMAGE_VARIANTS, FLYAWAY_CLIMB_M, INDICATOR_250HZ, INDICATOR_500HZ,
                                             PAPER_AIRFRAME, PAPER_CHAIN, REAL_CHAIN)
from mjcsd.studies.vibration.config import VIBRATION_BAND_HZ

CONDITION_KEYS = ("task", "airframe", "chain", "loe_pct", "damage")
RATES = (INDICATOR_250HZ[0], INDICATOR_500HZ[0])


def condition_table(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per condition (module docstring); runs whose code raised are counted in ``n_errors``."""
    rows = []
    runs = with_airframe(runs)
    errors = runs[runs["outcome"] == "error"]
    runs = runs[runs["outcome"] != "error"]
    for values, group in runs.groupby(list(CONDITION_KEYS), sort=False):
        row: dict[str, Any] = dict(zip(CONDITION_KEYS, values))
        rotor = int(group["rotor"].iloc[0])
        diverged, lost, tracked, counts = flight_outcomes(group)
        low, high = wilson_interval(counts["n_loc"], counts["n_runs"] - counts["n_diverged"])
        row.update(counts)
        row.update({"loc_pct_low": low, "loc_pct_high": high,
                    "n_flyaway": int(group.loc[~diverged, "flyaway"].astype(bool).sum())})
        for rate in RATES:
            damaged = group.loc[tracked, f"ac1_{rate:g}hz_rotor{rotor}"].to_numpy(float)
            damaged = damaged[np.isfinite(damaged)]
            row[f"ac1_{rate:g}hz_damaged"] = finite_median(damaged)
            row[f"ac1_{rate:g}hz_damaged_min"] = float(damaged.min()) if len(damaged) else math.nan
            row[f"ac1_{rate:g}hz_damaged_max"] = float(damaged.max()) if len(damaged) else math.nan
            row[f"ac1_{rate:g}hz_max_rotor"] = finite_median(group.loc[tracked, f"ac1_{rate:g}hz_max_rotor"])
            for j in (1, 2, 3, 4):
                row[f"ac1_{rate:g}hz_rotor{j}"] = finite_median(group.loc[tracked, f"ac1_{rate:g}hz_rotor{j}"])
            row[f"rms_above_band_{rate:g}hz_damaged"] = finite_median(group.loc[tracked, f"rms_above_band_{rate:g}hz_damaged"])
        for column in [c for c in group.columns if c.startswith("ac1_500hz_omega")]:
            row[column] = finite_median(group.loc[tracked, column])
        for column in ("logged_rotor_speed", "other_rotor_speed"):
            if column in group:
                row[column] = group[column].iloc[0]
        row["any_rotor_saturated_pct"] = finite_median(group.loc[~diverged, "any_rotor_saturated_pct"])
        row["damaged_rotor_saturated_pct"] = finite_median(group.loc[~diverged, "damaged_rotor_saturated_pct"])
        row["median_max_climb_m"] = finite_median(group.loc[~diverged, "max_climb_above_reference_m"])
        row["median_rms_position_error_m"] = finite_median(group.loc[tracked, "rms_position_error_m"])
        row["median_real_time_factor"] = finite_median(group["real_time_factor"])
        for column in ("acc_clip_pct", "acc_z_bias_m_s2"):  # (stores from before these measures lack them)
            row[f"median_{column}"] = finite_median(group.loc[~diverged, column]) if column in group else math.nan
        for column in ("median_rotor_speed_rad_s", "damaged_rotor_median_speed_rad_s", "loe_from_hover_speed_pct"):
            row[column] = finite_median(group.loc[tracked, column]) if column in group else math.nan
        matching = errors
        for key, value in zip(CONDITION_KEYS, values):
            if key in matching:
                matching = matching[matching[key] == value]
        row["n_errors"] = len(matching)
        row["rotor"] = rotor
        row["damaged_rotor_frequency_hz"] = finite_median(group["damaged_rotor_frequency_hz"])
        for rate in RATES:
            row[f"aliased_1p_at_{rate:g}hz"] = finite_median(group[f"aliased_1p_at_{rate:g}hz"])
        rows.append(row)
    return pd.DataFrame(rows)


def with_airframe(frame: pd.DataFrame) -> pd.DataFrame:
    """`frame` with an ``airframe`` column: runs stored before the airframe factor flew the paper's."""
    if "airframe" in frame:
        return frame.assign(airframe=frame["airframe"].fillna(PAPER_AIRFRAME))
    return frame.assign(airframe=PAPER_AIRFRAME)


def _runs_of(runs: pd.DataFrame, **where) -> pd.DataFrame:
    mask = runs["outcome"] == TRACKED
    for key, value in where.items():
        mask &= np.isclose(runs[key], value) if isinstance(value, float) else runs[key] == value
    return runs[mask]


def _signed(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:+.3f}"


def _ac1_column(rate: float, rotor: int | None) -> str:
    return f"ac1_{rate:g}hz_max_rotor" if rotor is None else f"ac1_{rate:g}hz_rotor{rotor}"


def _question_1(table: pd.DataFrame, runs: pd.DataFrame, rotor: int) -> list[str]:
    lines = ["## 1. How much of the sim-to-real AC1 difference does the signal chain alone explain?", "",
             ("No vibration (damage `none`: the thrust loss alone).  *Sim* is the paper's chain with its own "
              "indicator (250 Hz, D 3, W 24); *real* is the real craft's chain with the real flights' indicator "
              "(500 Hz, D 6, W 48).  The difference splits into the chain's dynamics read with the same "
              "250 Hz indicator, and the indicator's rate and windows on the real chain's signal."), "",
             ("The real chain's log holds two rotor speeds (the blackbox's `omega`, the INDI-filtered telemetry, "
              "and `omegaUnfiltered`, the raw telemetry); the paper does not say which its AC1 used.  The columns "
              "from *real AC1 (250 Hz)* to *real > sim* read the profile's logged field; the last column reads the "
              "other one."), "",
             "| task | LOE % | sim AC1 (250 Hz) | real AC1 (250 Hz) | real AC1 (500 Hz) | total | chain dynamics "
             "| indicator rate/windows | real > sim (p) | real AC1 (500 Hz), other field |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    none = table[table["damage"] == "none"]
    for (task, loe), rows in none.groupby(["task", "loe_pct"], sort=False):
        sim, real = rows[rows["chain"] == PAPER_CHAIN], rows[rows["chain"] == REAL_CHAIN]
        if sim.empty or real.empty:
            continue
        sim_250 = float(sim[f"ac1_250hz_rotor{rotor}"].iloc[0])
        real_250 = float(real[f"ac1_250hz_rotor{rotor}"].iloc[0])
        real_500 = float(real[f"ac1_500hz_rotor{rotor}"].iloc[0])
        p = groups_differ(_runs_of(runs, task=task, chain=REAL_CHAIN, damage="none", loe_pct=float(loe))[f"ac1_500hz_rotor{rotor}"],
                          _runs_of(runs, task=task, chain=PAPER_CHAIN, damage="none", loe_pct=float(loe))[f"ac1_250hz_rotor{rotor}"],
                          "greater").p_value
        other = real["other_rotor_speed"].iloc[0] if "other_rotor_speed" in real else None
        column = f"ac1_500hz_{other}_rotor{rotor}"
        other_text = f"{format_number(float(real[column].iloc[0]))} (`{other}`)" if column in real else "n/a"
        lines.append(f"| {task} | {loe:g} | {format_number(sim_250)} | {format_number(real_250)} | {format_number(real_500)} | "
                     f"{_signed(real_500 - sim_250)} | {_signed(real_250 - sim_250)} | {_signed(real_500 - real_250)} | "
                     f"{format_number(p, 2)} | {other_text} |")
    return lines + [""]


def _question_2(table: pd.DataFrame, runs: pd.DataFrame, rotor: int) -> list[str]:
    lines = ["## 2. Which damage term raises AC1 on the real chain, and which causes loss of control?", "",
             (f"Change of the damaged rotor's median AC1 (500 Hz, D 6, W 48) from the same LOE without vibration, "
              f"with the one-sided Mann-Whitney p-value of the per-run medians (raised if p < {SIGNIFICANCE:g}); "
              "LOC is the number of flights that lost control of those that did not diverge."), ""]
    real = table[table["chain"] == REAL_CHAIN]
    raising: list[str] = []
    tests = 0
    for (task, loe), rows in real[real["loe_pct"] > 0].groupby(["task", "loe_pct"], sort=False):
        base = rows[rows["damage"] == "none"]
        if base.empty:
            continue
        base_ac1 = float(base[f"ac1_500hz_rotor{rotor}"].iloc[0])
        base_runs = _runs_of(runs, task=task, chain=REAL_CHAIN, damage="none", loe_pct=float(loe))
        parts = []
        for damage in DAMAGE_VARIANTS[1:]:
            row = rows[rows["damage"] == damage]
            if row.empty:
                continue
            row = row.iloc[0]
            raised = groups_differ(_runs_of(runs, task=task, chain=REAL_CHAIN, damage=damage, loe_pct=float(loe))[
                f"ac1_500hz_rotor{rotor}"], base_runs[f"ac1_500hz_rotor{rotor}"], "greater")
            p = raised.p_value
            tests += raised.holds is not None
            if raised.holds:
                raising.append(f"`{damage}` ({task}, {loe:g} %)")
            parts.append(f"`{damage}` {_signed(float(row[f'ac1_500hz_rotor{rotor}']) - base_ac1)} (p {format_number(p, 2)}), "
                         f"LOC {int(row['n_loc'])}/{int(row['n_runs'] - row['n_diverged'])}, "
                         f"flyaways {int(row['n_flyaway'])}")
        lines.append(f"- **{task}, LOE {loe:g} %** (no vibration: AC1 {format_number(base_ac1)}, LOC "
                     f"{int(base['n_loc'].iloc[0])}/{int(base['n_runs'].iloc[0] - base['n_diverged'].iloc[0])}): "
                     + "; ".join(parts) + ".")
    lines += ["", "Raises AC1 significantly: " + (", ".join(raising) if raising else "no damage term, in any condition flown")
              + f" ({len(raising)} of {tests} tests; about {SIGNIFICANCE * tests:.1f} would pass at "
              f"{SIGNIFICANCE:g} by chance alone, so a few isolated passes are no evidence; read the size of the "
              "change beside it)."]
    worst = real[(real["task"] == "lemniscate_flight") & np.isclose(real["loe_pct"], real["loe_pct"].max())]
    if not worst.empty:
        losing = worst[worst["n_loc"] > 0]
        loe = float(worst["loe_pct"].iloc[0])
        lines.append(f"Loss of control in the lemniscate at {loe:g} % LOE on the real chain: " + (
            ", ".join(f"`{r['damage']}` {int(r['n_loc'])}/{int(r['n_runs'] - r['n_diverged'])} "
                      f"(Wilson 95 % {r['loc_pct_low']:.0f}-{r['loc_pct_high']:.0f} %)" for _, r in losing.iterrows())
            if not losing.empty else "none of the variants (the paper: five of five flights lost, three crashes "
                                     "and two flyaways)") + ".")
    return lines + [""]


def _question_3(table: pd.DataFrame, runs: pd.DataFrame, rotor: int) -> list[str]:
    lines = ["## 3. Does the paper's hover finding hold?", "",
             ("The paper (Section IV-B): hover AC1 shows no apparent difference between 0 % and 14.6 % LOE, and is "
              "significantly higher at 21.5 %.  Per chain and damage variant, read on the damaged rotor and on the "
              "largest of the four rotors' AC1 (the paper does not say which signal), with the Mann-Whitney "
              "p-values of 14.6 % vs 0 % (two-sided) and 21.5 % > 0 % (one-sided)."), "",
             "| chain | indicator | damage | signal | AC1 0 % | AC1 14.6 % | AC1 21.5 % | p(14.6 vs 0) | p(21.5 > 0) | holds |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    hover = table[table["task"] == "hover"]
    losses = sorted({float(v) for v in hover["loe_pct"]})
    if len(losses) < 3:
        return lines + ["", "(needs the three LOE levels flown at hover)", ""]
    zero, middle, top = losses[0], losses[1], losses[-1]
    verdicts = []
    for chain in (PAPER_CHAIN, REAL_CHAIN):
        rate = INDICATOR_250HZ[0] if chain == PAPER_CHAIN else INDICATOR_500HZ[0]
        for damage in DAMAGE_VARIANTS:
            if hover[(hover["chain"] == chain) & (hover["damage"] == damage)].empty:
                continue
            signals = [("damaged rotor", _ac1_column(rate, rotor)), ("max over rotors", _ac1_column(rate, None))]
            if chain == REAL_CHAIN and "other_rotor_speed" in runs:
                other = runs.loc[runs["chain"] == REAL_CHAIN, "other_rotor_speed"].dropna()
                if len(other):
                    signals.append((f"damaged rotor, `{other.iloc[0]}`", f"ac1_500hz_{other.iloc[0]}_rotor{rotor}"))
            for signal, column in signals:
                samples = {}
                for loe in (zero, middle, top):
                    # At 0 % LOE every damage variant is the undamaged flight.
                    samples[loe] = _runs_of(runs, task="hover", chain=chain, loe_pct=loe,
                                            damage=damage if loe > 0 else "none")[column].to_numpy(float)
                if any(len(v) == 0 for v in samples.values()):
                    continue
                same = groups_differ(samples[middle], samples[zero], "two-sided")
                higher = groups_differ(samples[top], samples[zero], "greater")
                p_same, p_higher = same.p_value, higher.p_value
                holds = same.holds is False and higher.holds is True
                verdicts.append((chain, damage, signal, holds))
                lines.append(f"| {chain} | {rate:g} Hz | {damage} | {signal} | {format_number(finite_median(samples[zero]))} | "
                             f"{format_number(finite_median(samples[middle]))} | {format_number(finite_median(samples[top]))} | {format_number(p_same, 2)} | "
                             f"{format_number(p_higher, 2)} | {'yes' if holds else 'no'} |")
    holding = [f"{c} / {d} / {s}" for c, d, s, ok in verdicts if ok]
    lines += ["", "The finding holds for: " + ("; ".join(holding) if holding else "no chain, damage variant and signal flown")
              + f" ({len(holding)} of {len(verdicts)} readings; each needs one test to pass and one to fail, so an "
              "isolated pass is weak evidence: read the AC1 columns beside it)."]
    return lines + [""]


def _next_candidates(table: pd.DataFrame, runs: pd.DataFrame, rotor: int) -> list[str]:
    """What to model next when no damage term reproduces the real flights (said only then)."""
    real = table[(table["chain"] == REAL_CHAIN) & (table["damage"] != "none")]
    if real.empty:
        return []
    raised = False
    for (task, loe), rows in real.groupby(["task", "loe_pct"], sort=False):
        base = _runs_of(runs, task=task, chain=REAL_CHAIN, damage="none", loe_pct=float(loe))[f"ac1_500hz_rotor{rotor}"]
        for damage in rows["damage"]:
            shaken = _runs_of(runs, task=task, chain=REAL_CHAIN, damage=damage, loe_pct=float(loe))[f"ac1_500hz_rotor{rotor}"]
            raised |= groups_differ(shaken, base, "greater").holds is True
    lost = bool((real["n_loc"] > 0).any())
    if raised and lost:
        return []
    missing = " and ".join(([] if raised else ["raises AC1"]) + ([] if lost else ["causes loss of control"]))
    return ["## If no modelled term does it: the next candidates", "",
            (f"No damage term flown here {missing} on the real chain.  Candidates this testbed does not model yet, "
             "roughly in order of how directly they reach the rotor-speed signal: (1) the airframe's operating point "
             "(the public logs of TU Delft's 3-inch craft hover near 1950 rad/s, not the ~1100 rad/s the paper's "
             "simulated thrust coefficient gives, so their rotor lines, telemetry resolution and thrust margin "
             "differ; `docs/real-craft-chain.md`); (2) the accelerometer: Indiflight's thrust INDI feeds back a "
             "vibrating accelerometer where this loop differentiates the velocity; (3) frame and IMU-mount "
             "resonances near the rotor lines (the profile's `SoftMount` stage, off by default, is the place to "
             "start); (4) the motor and ESC: a cut propeller's changed inertia and drag torque inside the ESC's own "
             "speed loop, and the firmware's actuator model (25 ms, nonlinearity) that this INDI replaces by "
             "measured speeds."), ""]


def airframe_changes(table: pd.DataFrame) -> list[str]:
    """What changes from the paper's airframe to the others, condition by condition (empty with one airframe)."""
    table = with_airframe(table)
    others = [a for a in dict.fromkeys(table["airframe"]) if a != PAPER_AIRFRAME]
    if PAPER_AIRFRAME not in set(table["airframe"]) or not others:
        return []
    lines = ["## What changes on the other airframe", "",
             ("Each condition on the paper's airframe beside the same condition on the other: the median rotor "
              "speed, the damaged rotor's median AC1 at the chain's own indicator (paper chain 250 Hz, real chain "
              "500 Hz), losses of control and flyaways, and the paper's reading of the LOE, from the change of the "
              "damaged rotor's hover speed, 1 - (omega_healthy / omega_damaged)^2 (the true LOE is the row's)."), "",
             "| airframe | task | chain | LOE % | damage | median omega [rad/s] | AC1 damaged rotor | LOC | flyaways "
             "| LOE read from hover speed % |", "|---|---|---|---|---|---|---|---|---|---|"]
    for other in others:
        for _, row in table[table["airframe"] == other].iterrows():
            match = table[(table["airframe"] == PAPER_AIRFRAME) & (table["task"] == row["task"])
                          & (table["chain"] == row["chain"]) & np.isclose(table["loe_pct"], row["loe_pct"])
                          & (table["damage"] == row["damage"])]
            rate = INDICATOR_250HZ[0] if row["chain"] == PAPER_CHAIN else INDICATOR_500HZ[0]
            column = f"ac1_{rate:g}hz_damaged"
            for label, entry in (("paper", match.iloc[0] if not match.empty else None), (other, row)):
                if entry is None:
                    continue
                lines.append(
                    f"| {label} | {row['task']} | {row['chain']} | {row['loe_pct']:g} | {row['damage']} | "
                    f"{format_number(float(entry.get('median_rotor_speed_rad_s', math.nan)), 4)} | "
                    f"{format_number(float(entry[column]))} | {int(entry['n_loc'])}/{int(entry['n_runs'])} | "
                    f"{int(entry['n_flyaway'])} | {format_number(float(entry.get('loe_from_hover_speed_pct', math.nan)), 3)} |")
    return lines + [""]


def hover_finding(table: pd.DataFrame, runs: pd.DataFrame) -> list[str]:
    """Question 3 (does the paper's hover finding hold?) per airframe, as Markdown lines."""
    table, runs = with_airframe(table), with_airframe(runs)
    rotor = int(table["rotor"].iloc[0])
    lines = []
    for airframe in dict.fromkeys(table["airframe"]):
        part = _question_3(table[table["airframe"] == airframe], runs[runs["airframe"] == airframe], rotor)
        lines += [part[0].replace("## 3.", f"### Airframe `{airframe}`:"), *part[1:]]
    return lines


def report(table: pd.DataFrame, runs: pd.DataFrame, *, seeds: int, duration_s: float) -> str:
    """The study's Markdown report: the three answers (per airframe), what the airframe changes, then every
    condition."""
    if table.empty:
        return "# Real-craft study\n\nNo runs.\n"
    table, runs = with_airframe(table), with_airframe(runs)
    rotor = int(table["rotor"].iloc[0])
    lines = ["# Real-craft study: can a damaged blade's vibration explain the sim-to-real gap?", "",
             (f"{seeds} flight{'s' if seeds != 1 else ''} of {duration_s:g} s per condition, damaged rotor {rotor}; "
              f"median AC1 over the flights that kept control; flyaway: more than {FLYAWAY_CLIMB_M:g} m above the "
              "reference altitude.  Chains, damage terms and sources: `docs/real-craft-chain.md`, "
              "`docs/blade-damage.md`."), ""]
    airframes = list(dict.fromkeys(table["airframe"]))
    for airframe in airframes:
        if len(airframes) > 1:
            lines += [f"# Airframe `{airframe}`", ""]
        part, part_runs = table[table["airframe"] == airframe], runs[runs["airframe"] == airframe]
        lines += (_question_1(part, part_runs, rotor) + _question_2(part, part_runs, rotor)
                  + _question_3(part, part_runs, rotor))
        lines += _next_candidates(part, part_runs, rotor)
    lines += airframe_changes(table)
    columns = ["task", "airframe", "chain", "loe_pct", "damage", "n_runs", "n_diverged", "n_loc", "n_flyaway",
               "median_rotor_speed_rad_s", "ac1_250hz_damaged", "ac1_500hz_damaged", "ac1_500hz_max_rotor",
               "loe_from_hover_speed_pct", "damaged_rotor_saturated_pct",
               "median_max_climb_m", f"rms_above_band_500hz_damaged", "median_real_time_factor"]
    columns = [c for c in columns if c in table]
    lines += ["## All conditions", "",
              (f"`rms_above_band_*`: the damaged rotor's measured speed RMS above {VIBRATION_BAND_HZ:g} Hz "
               "[rad/s]; `*_saturated_pct`: share of the flight a rotor command sat at a limit."), "",
              markdown_table(table, columns), ""]
    return "\n".join(lines)


def worst_flights(runs: pd.DataFrame, count: int) -> pd.DataFrame:
    """The `count` worst flights: losses of control first (earliest first), then the largest position errors."""
    flown = runs[runs["outcome"].isin([TRACKED, LOSS_OF_CONTROL])].copy()
    flown["_lost"] = flown["outcome"] == LOSS_OF_CONTROL
    flown["_time"] = flown["loc_time_s"].astype(float).fillna(math.inf)
    flown = flown.sort_values(["_lost", "_time", "max_position_error_m"], ascending=[False, True, False])
    return flown.head(count).drop(columns=["_lost", "_time"])


def spectrum(signal: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Welch power spectral density [(rad/s)^2/Hz] of a finite, mean-removed signal (1 s segments)."""
    from scipy import signal as scipy_signal

    values = np.asarray(signal, dtype=float)
    values = values[np.isfinite(values)]
    if len(values) < 16:
        return np.empty(0), np.empty(0)
    return scipy_signal.welch(values - values.mean(), fs=rate_hz, nperseg=min(len(values), int(rate_hz)))


def line_positions(rotor_frequency_hz: float, rate_hz: float, harmonics: Sequence[int] = (1, 2, 3)) -> list[tuple[int, float]]:
    """Where the hP lines of a rotor at `rotor_frequency_hz` appear when sampled at `rate_hz`."""
    from mjcsd.studies.vibration.config import aliased_frequency

    return [(h, aliased_frequency(h * rotor_frequency_hz, rate_hz)) for h in harmonics]
