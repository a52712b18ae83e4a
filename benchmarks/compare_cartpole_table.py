"""Benchmark: is the paper's Table I statistically the same after a change to the NMPC solver?

A change that alters the solver's floating-point round-off can change individual runs (a chaotic
closed loop amplifies one last bit into another trajectory), so a per-run equality check is too
strict: this asks whether the table's numbers are the same *as statistics*.  It runs Table I
(both cart-pole experiments, Section III-A-3: 6 d values; III-A-4: 6 cart-mass rows and the 3
noise-free baseline runs; `mjcsd.studies.cartpole.study.run_study`, as `bench_cartpole_table.py`)
in two source trees with the same seeds and settings: ``--before DIR`` (another checkout, e.g.
``git worktree add DIR <commit>``) and this script's own tree, one after the other, each in a
subprocess with ``PYTHONPATH=<tree>`` (so each tree's own code and its own compiled NMPC run; the
solver cache is keyed by a hash of the generated source, so the trees share it safely).

For each Table I row it prints, before / after: runs, escapes, escape %, the two-sided Fisher
exact p of the escape counts, the mean escape time, the median AC1 (of the runs that stayed up)
and the mean MAE in theta, each with the Mann-Whitney U p of its per-run values (escape times of
the escaped runs, each stable run's median AC1, each non-diverged run's MAE), and the per-run
agreement: seeds with the same outcome, with the same escape time to the bit, and runs identical
in outcome, escape time, MAE and AC1.  Then which of the paper's Section III-A conclusions
(`mjcsd.studies.cartpole.analysis.conclusions`) hold in each tree, and a one-line verdict: does
any row's escape count differ at p < 0.05 (and after Bonferroni over the rows), do the
conclusions change.

Files in ``--out`` (default: a new temp folder): ``before/`` and ``after/`` (each tree's sweep
stores and tables, ``records.json``: its per-run records without time series, ``tree.json``: the
tree and a hash of its sources), ``runs.csv`` (both trees' per-run records, a ``tree`` column),
``comparison.csv``, ``comparison.md`` (what is printed) and ``verdict.json``.  A rerun with the same
``--out`` resumes both sweeps (finished runs are reused, more ``--seeds`` add runs); it refuses a
tree whose sources changed since its runs were made, and another ``--duration``.

    python benchmarks/compare_cartpole_table.py --before DIR             # 100 seeds, 10 s, --jobs 2
    python benchmarks/compare_cartpole_table.py --before DIR --seeds 10 --out /tmp/cmp   # a quicker look
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

ROOT = Path(__file__).resolve().parents[1]  # the tree this script belongs to: the "after" side
if str(ROOT) not in sys.path:  # this tree's mjcsd for the comparison itself, not an installed one
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from mjcsd import cli  # noqa: E402
from mjcsd.episode import DIVERGED  # noqa: E402
from mjcsd.studies.cartpole.config import (DEFAULT_DURATION_S, SEEDS_PER_CONDITION,  # noqa: E402
                                           destabilize_conditions, mass_conditions)
from mjcsd.systems.cartpole import ESCAPED, STABLE  # noqa: E402

ALPHA = 0.05
ESTIMATOR = "pearson"  # the paper's AC1 convention (Variant's default)
SIDES = ("before", "after")
MARKER = Path("mjcsd") / "studies" / "cartpole" / "study.py"  # what makes a folder a source tree here
SOURCE_SUFFIXES = (".py", ".c", ".h", ".xml")  # what a tree's source hash covers (mjcsd/ and assets/)

# What each tree's subprocess runs (`python -c`, PYTHONPATH and working folder the tree): only the
# calls bench_cartpole_table.py makes, so an older tree runs it too.  Arguments: tree, out, seeds,
# duration, jobs, progress (0/1).  Writes out/records.json (temp name, then os.replace).
WORKER = r'''
import inspect, json, math, os, sys
from pathlib import Path
tree, out, seeds, duration, jobs, progress = sys.argv[1:]
import mjcsd
imported = Path(mjcsd.__file__).resolve().parent.parent
if imported != Path(tree):
    sys.exit(f"the worker for {tree} imports mjcsd from {imported}")
from mjcsd.studies.cartpole.config import destabilize_conditions, mass_conditions
from mjcsd.studies.cartpole.study import run_study
extra = {"figures": False} if "figures" in inspect.signature(run_study).parameters else {}
options = {"jobs": int(jobs), "backend": "process", "progress": progress == "1"}
records, counts = [], []
for name, conditions in (("destabilize", destabilize_conditions()), ("mass", mass_conditions())):
    _, frame = run_study(conditions, list(range(int(seeds))), out=Path(out) / name, duration_s=float(duration),
                         sweep_options=options, title=f"Table I ({name})", **extra)
    flat = frame.drop(columns=[c for c in frame.columns if c.startswith("trace.") or c == "solve_times_us"])
    records += [dict(row, experiment_part=name) for row in flat.to_dict(orient="records")]
    sweep = frame.attrs.get("sweep", {})
    counts.append((sweep.get("skipped", 0), sweep.get("requested", len(frame))))

def clean(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value

def default(value):
    item = getattr(value, "item", None)
    return clean(item()) if item is not None else str(value)

text = json.dumps([{k: clean(v) for k, v in row.items()} for row in records], default=default, allow_nan=False)
target = Path(out) / "records.json"
temp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
temp.write_text(text + "\n", encoding="utf-8")
os.replace(temp, target)
print(f"reused {sum(c[0] for c in counts)} of {sum(c[1] for c in counts)} runs from the store", flush=True)
'''


# ---------------------------------------------------------------------------------------------
# The statistics (importable: tests/test_compare_cartpole_table.py)


def fisher_p(escaped_before: int, runs_before: int, escaped_after: int, runs_after: int) -> float:
    """Two-sided Fisher exact p of two escape counts (1 where both trees escaped alike, e.g. none)."""
    from scipy import stats

    if runs_before == 0 or runs_after == 0:
        return math.nan
    table = [[escaped_before, runs_before - escaped_before], [escaped_after, runs_after - escaped_after]]
    return float(min(1.0, stats.fisher_exact(table, alternative="two-sided").pvalue))


def mann_whitney_p(before: Sequence[float], after: Sequence[float]) -> float:
    """Two-sided Mann-Whitney U p of two samples' per-run values (non-finite ones dropped);
    NaN where either sample is empty, 1 where both are the same values."""
    from scipy import stats

    x = np.asarray(before, dtype=float)
    y = np.asarray(after, dtype=float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if not len(x) or not len(y):
        return math.nan
    if len(x) == len(y) and np.array_equal(np.sort(x), np.sort(y)):
        return 1.0  # U is n1 n2 / 2 exactly; scipy agrees, but not for one tied value in each
    return float(stats.mannwhitneyu(x, y, alternative="two-sided").pvalue)


def _values(runs, column: str) -> np.ndarray:
    import pandas as pd

    if column not in runs.columns:
        return np.full(len(runs), np.nan)
    return pd.to_numeric(runs[column], errors="coerce").to_numpy(dtype=float)


def _same(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise: equal to the bit, or both missing."""
    return (a == b) | (np.isnan(a) & np.isnan(b))


def agreement(before_runs, after_runs, estimator: str = ESTIMATOR) -> dict[str, int]:
    """Per-seed agreement of one row's runs in the two trees (paired by seed): ``paired`` seeds run
    in both; ``same_outcome``; ``both_escaped`` and, of those, ``same_escape_time`` (to the bit);
    ``identical``: same outcome, escape time, MAE and median AC1 (to the bit, missing = missing)."""
    columns = ["seed", "outcome", "escape_time_s", "mae_theta_rad", f"median_ac1_{estimator}"]
    left = before_runs.reindex(columns=columns)
    right = after_runs.reindex(columns=columns)
    pairs = left.merge(right, on="seed", suffixes=("_b", "_a"))
    outcome = (pairs["outcome_b"] == pairs["outcome_a"]).to_numpy()
    escaped = ((pairs["outcome_b"] == ESCAPED) & (pairs["outcome_a"] == ESCAPED)).to_numpy()
    same = {c: _same(_values(pairs, f"{c}_b"), _values(pairs, f"{c}_a")) for c in columns[2:]}
    return {
        "paired": int(len(pairs)),
        "same_outcome": int(outcome.sum()),
        "both_escaped": int(escaped.sum()),
        "same_escape_time": int((escaped & same["escape_time_s"]).sum()),
        "identical": int((outcome & same["escape_time_s"] & same["mae_theta_rad"]
                          & same[f"median_ac1_{estimator}"]).sum()),
    }


def compare_row(name: str, before, after, estimator: str = ESTIMATOR) -> dict[str, Any]:
    """One Table I row (condition `name`) of the two trees' per-run records (DataFrames with
    ``condition``, ``seed``, ``outcome`` and `run_metrics`' columns): counts, the table's numbers
    (as `summarize` computes them) and their tests, and the per-seed `agreement`."""
    rows = {}
    for side, frame in zip(SIDES, (before, after)):
        runs = frame[frame["condition"] == name]
        outcome = runs["outcome"]
        escaped, stable, not_diverged = runs[outcome == ESCAPED], runs[outcome == STABLE], runs[outcome != DIVERGED]
        rows[side] = {
            "runs": runs,
            "n": int(len(runs)),
            "escaped": int(len(escaped)),
            "diverged": int((outcome == DIVERGED).sum()),
            "escape_times": _values(escaped, "escape_time_s"),
            "ac1": _values(stable, f"median_ac1_{estimator}"),
            "mae": _values(not_diverged, "mae_theta_rad"),
        }
    b, a = rows["before"], rows["after"]

    def finite_stat(values, stat):
        values = values[np.isfinite(values)]
        return float(stat(values)) if len(values) else math.nan

    out: dict[str, Any] = {"condition": name, "runs_before": b["n"], "runs_after": a["n"]}
    for key in ("escaped", "diverged"):
        out[f"{key}_before"], out[f"{key}_after"] = b[key], a[key]
    for side, row in rows.items():
        out[f"escaped_pct_{side}"] = 100.0 * row["escaped"] / row["n"] if row["n"] else math.nan
    out["fisher_p"] = fisher_p(b["escaped"], b["n"], a["escaped"], a["n"])
    for key, column, stat in (("escape_times", "mean_escape_time_s", np.mean), ("ac1", "median_ac1", np.median),
                              ("mae", "mae_theta_rad", np.mean)):
        for side, row in rows.items():
            out[f"{column}_{side}"] = finite_stat(row[key], stat)
        out[f"{column}_mwu_p"] = mann_whitney_p(b[key], a[key])
    out.update(agreement(b["runs"], a["runs"], estimator))
    return out


def compare(before, after, names: Sequence[str], estimator: str = ESTIMATOR):
    """`compare_row` for every condition name, in order, as a DataFrame; plus the Bonferroni-
    adjusted Fisher p over the rows compared (``fisher_p_bonferroni``)."""
    import pandas as pd

    table = pd.DataFrame([compare_row(name, before, after, estimator) for name in names])
    tested = int(table["fisher_p"].notna().sum())
    table["fisher_p_bonferroni"] = (table["fisher_p"] * tested).clip(upper=1.0)
    return table


def conclusion_changes(before, after, conditions, estimator: str = ESTIMATOR) -> list[dict[str, Any]]:
    """The paper's Section III-A conclusions (`analysis.conclusions`) on each tree's Table I
    (`analysis.summarize` of its runs over `conditions`): id, holds before / after, changed, evidence."""
    from mjcsd.studies.cartpole.analysis import conclusions, summarize

    found = {}
    for side, runs in zip(SIDES, (before, after)):
        found[side] = conclusions(summarize(runs, conditions, estimator), runs)
    return [{"id": b["id"], "holds_before": b["holds"], "holds_after": a["holds"], "changed": b["holds"] != a["holds"],
             "evidence_before": b["evidence"], "evidence_after": a["evidence"]}
            for b, a in zip(found["before"], found["after"])]


def verdict(table, changes: Sequence[dict[str, Any]], alpha: float = ALPHA) -> dict[str, Any]:
    """Which rows' escape counts differ (Fisher p < `alpha`; and with Bonferroni over the rows
    tested), which conclusions change, and the one line that says so (``line``)."""
    tested = table[table["fisher_p"].notna()]
    flagged = [str(c) for c in tested.loc[tested["fisher_p"] < alpha, "condition"]]
    bonferroni = [str(c) for c in tested.loc[tested["fisher_p_bonferroni"] < alpha, "condition"]]
    changed = [c["id"] for c in changes if c["changed"]]
    if len(tested):
        smallest = tested.loc[tested["fisher_p"].idxmin()]
        least = f"smallest Fisher p {_p(smallest['fisher_p'])} ({smallest['condition']})"
    else:
        least = "no row run in both trees"
    escapes = (f"escape counts differ at p < {alpha:g} in {', '.join(flagged)}" if flagged else
               f"no row's escape count differs at p < {alpha:g}")
    corrected = (f"Bonferroni over {len(tested)} rows (p < {alpha / max(len(tested), 1):.2g}): "
                 + (", ".join(bonferroni) if bonferroni else "none"))
    tally = {True: 0, False: 0, None: 0}
    for c in changes:
        tally[c["holds_after"]] += 1
    if changed:
        words = "CHANGE: " + ", ".join(
            f"{c['id']} {_holds(c['holds_before'])} -> {_holds(c['holds_after'])}" for c in changes if c["changed"])
    else:
        words = (f"unchanged ({len(changes)} checked: {tally[True]} hold, {tally[False]} do not, "
                 f"{tally[None]} undecided, in both trees)")
    same = not flagged and not changed
    line = (f"verdict: {'UNCHANGED' if same else 'DIFFERENT'}: {escapes} ({least}; {corrected}); "
            f"the paper's conclusions from Table I: {words}")
    return {"unchanged": same, "rows_differing": flagged, "rows_differing_bonferroni": bonferroni,
            "conclusions_changed": changed, "alpha": alpha, "rows_tested": int(len(tested)), "line": line}


def _p(value: float) -> str:
    if not math.isfinite(value):
        return "-"
    return "1" if value >= 0.9995 else (f"{value:.3f}" if value >= 0.001 else f"{value:.1e}")


def _holds(value) -> str:
    return {True: "holds", False: "fails", None: "undecided"}[value]


def _pair(row, column: str, style: str) -> str:
    def one(value):
        if value is None or not math.isfinite(float(value)):
            return "-"
        return {"pct": f"{value:.0f}", "f2": f"{value:.2f}", "f3": f"{value:.3f}", "e": f"{value:.2e}"}[style]

    return f"{one(row[f'{column}_before'])} / {one(row[f'{column}_after'])}"


def markdown(table, changes: Sequence[dict[str, Any]], result: dict[str, Any], *, title: str) -> str:
    """The comparison as Markdown: the rows, the agreement, the conclusions, the verdict."""
    header = ("| condition | runs | escaped | escaped % | Fisher p | mean escape time s | MWU p | median AC1 "
              "| MWU p | MAE theta rad | MWU p | same outcome | same escape time | identical runs |")
    lines = [f"## {title}", "", "Each pair is before / after; MWU: two-sided Mann-Whitney U of the per-run values "
             "(escape times of the escaped runs, median AC1 of the stable runs, MAE of the runs that did not "
             "diverge); agreement per seed, to the bit.", "", header, "|" + "---|" * 14]
    for _, row in table.iterrows():
        runs = (f"{row['runs_before']}" if row["runs_before"] == row["runs_after"]
                else f"{row['runs_before']} / {row['runs_after']}")
        lines.append(
            f"| {row['condition']} | {runs} | {row['escaped_before']} / {row['escaped_after']}"
            f" | {_pair(row, 'escaped_pct', 'pct')} | {_p(row['fisher_p'])}"
            f" | {_pair(row, 'mean_escape_time_s', 'f2')} | {_p(row['mean_escape_time_s_mwu_p'])}"
            f" | {_pair(row, 'median_ac1', 'f3')} | {_p(row['median_ac1_mwu_p'])}"
            f" | {_pair(row, 'mae_theta_rad', 'e')} | {_p(row['mae_theta_rad_mwu_p'])}"
            f" | {row['same_outcome']}/{row['paired']} | {row['same_escape_time']}/{row['both_escaped']}"
            f" | {row['identical']}/{row['paired']} |")
    total = {k: int(table[k].sum()) for k in ("paired", "same_outcome", "both_escaped", "same_escape_time", "identical")}
    lines += ["", f"Per-run agreement over every row: same outcome {total['same_outcome']} of {total['paired']} "
              f"seeds; same escape time {total['same_escape_time']} of {total['both_escaped']} escaped in both; "
              f"identical runs {total['identical']} of {total['paired']}."]
    diverged = table[(table["diverged_before"] != table["diverged_after"])]
    if len(diverged):
        lines.append("Diverged runs differ: " + ", ".join(
            f"{r['condition']} {r['diverged_before']} / {r['diverged_after']}" for _, r in diverged.iterrows()) + ".")
    tested = (("escape time", "mean_escape_time_s"), ("AC1", "median_ac1"), ("MAE", "mae_theta_rad"))
    other = []
    for _, r in table.iterrows():
        which = [label for label, column in tested if r[f"{column}_mwu_p"] < ALPHA]
        if which:
            other.append(f"{r['condition']} ({', '.join(which)})")
    lines.append(f"Rows with a per-run distribution that differs at MWU p < {ALPHA:g}: "
                 + (", ".join(other) if other else "none") + " (uncorrected; the conclusions below decide).")
    lines += ["", "| conclusion (analysis.conclusions) | before | after | evidence (before; after where it differs) |",
              "|---|---|---|---|"]
    for c in changes:
        mark = " **changed**" if c["changed"] else ""
        evidence = c["evidence_before"] if c["evidence_after"] == c["evidence_before"] else \
            f"before: {c['evidence_before']}; after: {c['evidence_after']}"
        lines.append(f"| {c['id']}{mark} | {_holds(c['holds_before'])} | {_holds(c['holds_after'])} | {evidence} |")
    lines += ["", result["line"]]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# Running the two trees


def source_hash(tree: Path) -> str:
    """SHA-256 (first 16 hex digits) of the tree's sources that make a run: mjcsd/ and assets/."""
    digest = hashlib.sha256()
    for folder in ("mjcsd", "assets"):
        for path in sorted((tree / folder).rglob("*")):
            if path.suffix in SOURCE_SUFFIXES and path.is_file() and "__pycache__" not in path.parts:
                digest.update(str(path.relative_to(tree)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def _git_head(tree: Path) -> str | None:
    result = subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], capture_output=True, text=True, check=False)
    return result.stdout.strip() if result.returncode == 0 else None


def _claim(parser: argparse.ArgumentParser, out: Path, trees: dict[str, Path], duration: float) -> dict[str, Any]:
    """Each side's identity (tree, git HEAD, `source_hash`, duration), checked against the
    ``out/<side>/tree.json`` of an earlier run (other sources or another duration: refused,
    exit 2, before anything is written), then written there."""
    from mjcsd.io import write_json_atomic

    identities = {}
    for side, tree in trees.items():
        identity = {"side": side, "tree": str(tree), "git_head": _git_head(tree), "source_hash": source_hash(tree),
                    "duration_s": duration}
        marker = out / side / "tree.json"
        if marker.is_file():
            try:
                found = json.loads(marker.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                found = {}
            if found.get("source_hash") != identity["source_hash"]:
                parser.error(f"--out {out}: its {side} runs were made from other sources "
                             f"({found.get('tree')}, hash {found.get('source_hash')}; now {tree}, hash "
                             f"{identity['source_hash']}); use another --out, or remove {out / side}")
            if found.get("duration_s") != duration:
                held = found.get("duration_s")
                held = f"{held:g}" if isinstance(held, (int, float)) else repr(held)
                parser.error(f"--out {out}: its runs are {held} s long, not {duration:g} s; "
                             "use another --out")
        identities[side] = identity
    for side, identity in identities.items():
        (out / side).mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / side / "tree.json", identity)
    return identities


def run_tree(side: str, tree: Path, folder: Path, args, started: float) -> list[dict[str, Any]]:
    """Table I in `tree` (a subprocess, ``PYTHONPATH=tree``), its stores under `folder`; its records."""
    environment = dict(os.environ, PYTHONPATH=str(tree))
    command = [sys.executable, "-c", WORKER, str(tree), str(folder), str(args.seeds), repr(args.duration),
               str(args.jobs), "0" if args.quiet else "1"]
    say = (lambda text: None) if args.quiet else (lambda text: print(text, flush=True))
    say(f"[{side}] {tree}: Table I, {args.seeds} seeds x {args.duration:g} s, --jobs {args.jobs} "
        f"(elapsed {time.perf_counter() - started:.0f} s)")
    began = time.perf_counter()
    result = subprocess.run(command, env=environment, cwd=tree, check=False,
                            stdout=subprocess.DEVNULL if args.quiet else None)
    if result.returncode != 0:
        print(f"{Path(sys.argv[0]).name}: error: the {side} tree ({tree}) ended with exit status "
              f"{result.returncode} (above); its finished runs stay in {folder} and a rerun resumes them",
              file=sys.stderr)
        raise SystemExit(130 if result.returncode in (130, -2) else 1)
    say(f"[{side}] done in {time.perf_counter() - began:.1f} s (elapsed {time.perf_counter() - started:.0f} s)")
    return json.loads((folder / "records.json").read_text(encoding="utf-8"))


def _frame(records: list[dict[str, Any]]):
    import pandas as pd

    frame = pd.DataFrame(records)
    for column in ("escape_time_s", "mae_theta_rad", f"median_ac1_{ESTIMATOR}"):
        if column in frame.columns:
            frame[column] = pd.to_numeric(frame[column], errors="coerce")
    return frame


@cli.exit_on_interrupt
def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", required=True, metavar="DIR", help="the source tree to compare with")
    parser.add_argument("--seeds", type=cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition"),
                        default=SEEDS_PER_CONDITION, metavar="N")
    parser.add_argument("--duration", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True),
                        default=DEFAULT_DURATION_S, metavar="S")
    parser.add_argument("--jobs", type=cli.int_in(1, cli.MAX_JOBS), default=2, metavar="K",
                        help="parallel runs in each tree (the trees run one after the other)")
    parser.add_argument("--out", type=cli.out_folder, default=None, metavar="DIR",
                        help="where to write (a rerun resumes it; default: a new temp folder)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    before = Path(args.before).expanduser()
    if not (before / MARKER).is_file():
        parser.error(f"--before {args.before}: not a source tree of mjcsd (no {MARKER.as_posix()})")
    trees = {"before": before.resolve(), "after": ROOT}
    out = Path(tempfile.mkdtemp(prefix="compare_cartpole_")) if args.out is None else cli.prepare_out_dir(args.out)
    identities = _claim(parser, out, trees, args.duration)

    started = time.perf_counter()
    frames = {side: _frame(run_tree(side, tree, out / side, args, started)) for side, tree in trees.items()}
    wall = time.perf_counter() - started

    import pandas as pd

    conditions = destabilize_conditions() + mass_conditions()
    table = compare(frames["before"], frames["after"], [c.name for c in conditions])
    changes = conclusion_changes(frames["before"], frames["after"], conditions)
    result = verdict(table, changes)
    title = (f"Table I before / after: {args.seeds} seeds, {args.duration:g} s episodes "
             f"(before {trees['before']}, after {trees['after']})")
    text = markdown(table, changes, result, title=title)
    both = pd.concat([frame.assign(tree=side) for side, frame in frames.items()], ignore_index=True)
    cli.write_csv_atomic(out / "runs.csv", both)
    cli.write_csv_atomic(out / "comparison.csv", table)
    cli.write_text_atomic(out / "comparison.md", text)
    cli.write_json_atomic(out / "verdict.json", {**result, "conclusions": changes, "trees": identities,
                                                 "seeds": args.seeds, "duration_s": args.duration,
                                                 "jobs": args.jobs, "wall_time_s": wall})
    print()
    print(text, end="")
    print(f"\nboth trees in {wall:.1f} s (--jobs {args.jobs} each, one after the other; load average "
          f"{os.getloadavg()[0]:.2f}); outputs in {out}")


if __name__ == "__main__":
    main()
