"""The report's summary, "What holds, what does not, why", written from the claims checked on this
run (`mjcsd.studies.paper.claims`) and, for a claim that fails, from the factorial's matrices."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, Mapping

if TYPE_CHECKING:
    from mjcsd.studies.paper.analysis import PartResult


def summary_markdown(results: Mapping[str, PartResult]) -> str:
    """"What holds, what does not, why", generated from the claims (`mjcsd.studies.paper.claims`)
    checked on this run: on Table I and the LOE study (the testbed's reading of the open choices,
    at the main seeds), then, from the factorial's matrices, under which combinations each claim
    that fails there holds and which factor levels those combinations share (the why), and the
    combinations under which every claim holds, or that none does and what the closest break."""
    lines = ["## What holds, what does not, why", ""]
    main = [results[name].extra["claims"] for name in ("table1", "loe") if name in results]
    held = [(claim, entry["verdicts"][claim.id]) for entry in main for claim in entry["claims"]
            if entry["verdicts"][claim.id].status == "holds"]
    failed = [(claim, entry["verdicts"][claim.id]) for entry in main for claim in entry["claims"]
              if entry["verdicts"][claim.id].status == "fails"]
    undecided = [(claim, entry["verdicts"][claim.id]) for entry in main for claim in entry["claims"]
                 if entry["verdicts"][claim.id].status == "n/a"]
    if main:
        part_words = {"table1": "Table I", "loe": "the LOE study"}
        seeds = ", ".join(f"{len(next(iter(results[name].runs.values()))['seed'].unique())} seeds per condition "
                          f"in {part_words[name]}" for name in ("table1", "loe") if name in results)
        lines += [f"Under the testbed's reading of the open choices ({seeds}), {len(held)} of the paper's "
                  f"{len(held) + len(failed) + len(undecided)} claims hold and {len(failed)} do not"
                  + (f" ({len(undecided)} cannot be decided on these runs)" if undecided else "") + ".", ""]
    factorial = results.get("factorial")
    if held:
        lines += ["**Holds:**", ""] + [f"- *{claim.id}*: {verdict.numbers}." for claim, verdict in held] + [""]
    if failed:
        lines += ["**Does not hold:**", ""]
        for claim, verdict in failed:
            lines.append(f"- *{claim.id}* (the paper: {claim.paper}): {verdict.numbers}."
                         + (f" {_why_claim(factorial, claim)}" if factorial is not None else ""))
        lines.append("")
    if undecided:
        lines += ["**Not decided:**", ""] + [f"- *{claim.id}*: {verdict.numbers}." for claim, verdict in undecided]
        lines.append("")
    if factorial is not None:
        lines += ["**Under which combination of the open choices does every claim hold?**", ""]
        lines += [f"- {text}" for text in _every_claim(factorial)] + [""]
    other = _other_parts(results)
    if other:
        lines += ["**Beside the claims:**", ""] + [f"- {text}" for text in other] + [""]
    return "\n".join(lines)


def _levels(combination) -> dict[str, Any]:
    return {field.name: getattr(combination, field.name) for field in dataclasses.fields(combination)}


def _why_claim(factorial: PartResult, claim) -> str:
    """Why a claim fails, from the factorial: the combinations under which it holds, and the factor
    levels every one of them shares (the choices the claim needs); or that it holds under none."""
    matrix = factorial.extra.get(f"{claim.system}_matrix")
    if matrix is None or claim.id not in matrix.index:
        return ""
    combinations = factorial.extra[f"{claim.system}_combinations"]
    holding = [label for label in matrix.columns if str(matrix.loc[claim.id, label]).startswith("holds:")]
    total = len(matrix.columns)
    if not holding:
        return (f"It holds under none of the {total} combinations of the open choices tried, so no reading of "
                "those choices explains the difference: it lies in the model or in what the paper did not state.")
    if len(holding) == total:
        return f"It holds under every one of the {total} combinations (at the factorial's fewer seeds)."
    shared = {}
    for factor, value in _levels(combinations[holding[0]]).items():
        values = {_levels(combinations[label])[factor] for label in holding}
        every = {_levels(combination)[factor] for combination in combinations.values()}
        if len(values) == 1 and len(every) > 1:
            shared[factor] = value
    needs = (" Every one of them has " + ", ".join(f"{factor} = {value}" for factor, value in shared.items())
             + (": the claim needs that choice." if len(shared) == 1 else ": the claim needs those choices.")
             ) if shared else " No single level is common to all of them."
    return f"It holds under {len(holding)} of the {total} combinations, e.g. `{holding[0]}`.{needs}"


def _every_claim(factorial: PartResult) -> list[str]:
    from mjcsd.studies.paper import claims

    out = []
    for system, name in (("cartpole", "Cart-pole"), ("quadrotor", "Quadrotor")):
        matrix = factorial.extra.get(f"{system}_matrix")
        if matrix is None:
            continue
        every = claims.combinations_where_all_hold(matrix)
        if every:
            out.append(f"{name}: every one of the {len(matrix.index)} claims holds under {len(every)} of the "
                       f"{len(matrix.columns)} combinations: " + ", ".join(f"`{label}`" for label in every) + ".")
            continue
        ranked = claims.closest_combinations(matrix)
        best = ranked[0]
        ties = [entry for entry in ranked if entry["holds"] == best["holds"]]
        text = (f"{name}: no combination of the {len(matrix.columns)} makes all {len(matrix.index)} claims hold. "
                f"The closest hold {best['holds']}: ")
        text += "; ".join(f"`{entry['combination']}` breaks {', '.join(f'*{i}*' for i in entry['broken'])}"
                          for entry in ties[:5])
        if len(ties) > 5:
            text += f"; and {len(ties) - 5} more as close"
        out.append(text + ".")
    return out


def _other_parts(results: Mapping[str, PartResult]) -> list[str]:
    """One sentence each from the rotor-limit and vibration studies' findings (data their own
    analysis returns: `quadrotor.analysis.omega_max_findings`, `vibration.analysis.vibration_findings`)."""
    out: list[str] = []
    if "omega_max" in results:
        rows = results["omega_max"].extra.get("findings", [])
        all_four = [entry["omega_max"] for entry in rows if entry["all_four"].holds is True]
        if rows:
            out.append("Rotor limit: the four loss-of-control statements of Section III-B-4 all hold at "
                       + (", ".join(f"{omega:g} rad/s" for omega in all_four) if all_four
                          else "none of the top rotor speeds tried ("
                          + ", ".join(f"{entry['omega_max']:g}" for entry in rows) + " rad/s)")
                       + "; losing control needs a rotor at its limit, so these statements hang on a number the "
                         "paper does not give.")
    if "vibration" in results:
        findings = results["vibration"].extra.get("findings", [])
        out += ["Vibration: " + finding["text"] for finding in findings
                if finding["id"] in ("ac1_direction", "loss_of_control")]
    return out
