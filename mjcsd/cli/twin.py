"""The closed-loop twin's command line (`experiments/twin.py`): fly the twin on both airframes, write
its blackbox logs, compare them with the real logs, and (unless told not to) run Section IV on both
airframes; writes the results, and with ``--docs`` the generated page `docs/twin.md`."""

from __future__ import annotations

import argparse
import os
import subprocess
from pathlib import Path
from typing import Sequence

import pandas as pd

from mjcsd import cli
from mjcsd.io import write_csv_atomic, write_figure_atomic, write_text_atomic
from mjcsd.studies.real_craft.config import (AIRFRAMES, DAMAGE_VARIANTS, FLIGHT_LOSS_OF_EFFECTIVENESS, REAL_CHAIN,
                                             TASKS, RealCraftCondition, study_conditions)

DEFAULT_SECTION_IV_DAMAGE = ("none", "all")
DEFAULT_REAL_LOGS = Path("..") / "shared" / "real-logs"


def parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Closed-loop twin: the real flight controller's chain on TU Delft's 3-inch airframe (and, beside "
                    "it, on the paper's), written as Indiflight blackbox logs and compared with the craft's public "
                    "flights (hover omega, AC1 of omega and omegaUnfiltered, gyro and telemetry spectra, rate "
                    "tracking); then the paper's Section IV on both airframes.  Writes DIR/logs/*.BFL, "
                    "DIR/rows.csv, DIR/comparison.csv, DIR/report.md, DIR/section_iv/, and with --docs the page.")
    parser.add_argument("--real-logs", type=Path, default=None, metavar="DIR",
                        help="folder of the real .BFL logs (default: $MJCSD_REAL_LOGS, else ../shared/real-logs)")
    parser.add_argument("--docs", type=Path, default=None, metavar="FILE",
                        help="also write the generated page here (e.g. docs/twin.md), its figures beside it in figures/")
    group = parser.add_argument_group("Section IV on both airframes (the real-craft study, real chain)")
    group.add_argument("--no-section-iv", action="store_true", help="skip it")
    group.add_argument("--section-iv-seeds", type=cli.int_in(1, 100), default=5, metavar="N",
                       help="flights per condition (default 5, the paper's)")
    group.add_argument("--section-iv-damage", type=cli.choice_list(DAMAGE_VARIANTS),
                       default=list(DEFAULT_SECTION_IV_DAMAGE), metavar="NAMES",
                       help="damage variants (default: none,all)")
    cli.add_common_arguments(parser, sweep=True, seeds_default=3, duration_default=20.0,
                             out_default=Path("results") / "twin")
    return parser


def _commit() -> str:
    try:
        root = Path(__file__).resolve().parents[2]
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True,
                                check=True, timeout=30).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True, timeout=30).stdout.strip()
        return commit + ("+uncommitted changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _real_logs(args: argparse.Namespace) -> Path:
    folder = args.real_logs or (Path(os.environ["MJCSD_REAL_LOGS"]) if os.environ.get("MJCSD_REAL_LOGS")
                                else DEFAULT_REAL_LOGS)
    if not folder.is_dir() or not sorted(folder.glob("*.BFL")):
        raise ValueError(f"no real .BFL logs in {folder} (give --real-logs DIR or set MJCSD_REAL_LOGS)")
    return folder


def main(argv: Sequence[str] | None = None) -> pd.DataFrame:
    from mjcsd.studies.twin import study

    arguments = parser()
    args = cli.parse_arguments(arguments, argv)
    try:
        real_folder = _real_logs(args)
        if args.docs is not None and args.docs.suffix != ".md":
            raise ValueError(f"--docs must name a .md file, got {args.docs}")
        import mjcsd.logs  # noqa: F401  (the one reader of real and twin logs)
    except ImportError:
        arguments.error("the blackbox reader mjcsd.logs is not installed in this checkout")
    except ValueError as error:
        arguments.error(str(error))
    out = Path(args.out)
    seeds = cli.seeds_from_arguments(args)
    paths, sources = [], []
    for airframe_name in study.AIRFRAME_NAMES:
        for task in study.TASKS:
            for seed in seeds:
                paths.append(study.fly_twin(task, airframe_name, seed, args.duration, out / "logs"))
                sources.append({"airframe": airframe_name, "task": task, "seed": seed})
    rows = study.real_rows(real_folder) + study.twin_rows(paths, sources)
    comparison = study.compare(rows)
    outputs = {"rows": write_csv_atomic(out / "rows.csv", pd.DataFrame(rows)),
               "comparison": write_csv_atomic(out / "comparison.csv", pd.DataFrame(comparison))}
    section_iv, table = "", None
    if not args.no_section_iv:
        section_iv, table = _section_iv(args, out / "section_iv")
    figures = {}
    target = args.docs.parent / "figures" if args.docs is not None else out
    real_paths = sorted(real_folder.glob("*.BFL"))
    twin_hover = [p for p, s in zip(paths, sources) if s["task"] == "hover" and s["seed"] == seeds[0]]
    labels = [p.stem for p in real_paths] + [f"twin {s['airframe']}" for s in sources
                                             if s["task"] == "hover" and s["seed"] == seeds[0]]
    figures["spectra"] = write_figure_atomic(target / "twin_spectra.png", study.spectra_figure(
        study.spectra_panels(real_paths + twin_hover, labels),
        title="Hold segments: real flights (thin) and the twin's hover (red: TU Delft's airframe solid, the paper's "
              "dashed)"), dpi=90)
    if table is not None and not table.empty:
        from mjcsd.plots import real_craft as plots

        figures["section_iv"] = write_figure_atomic(target / "twin_section_iv_ac1.png", plots.ac1_against_loe_figure(
            table, damaged_rotor=RealCraftCondition().damaged_rotor,
            title="Section IV on both airframes: median AC1 of the damaged rotor (real chain, 500 Hz, D 6, W 48)"),
            dpi=90)
    relative = (lambda p: os.path.relpath(p, args.docs.parent)) if args.docs is not None else (lambda p: Path(p).name)
    if "section_iv" in figures:
        section_iv += f"\n![Section IV on both airframes]({relative(figures['section_iv'])})\n"
    text = study.report(rows, comparison, commit=_commit(), seeds=len(seeds), duration_s=args.duration,
                        figure=relative(figures["spectra"]), section_iv=section_iv)
    outputs["report"] = write_text_atomic(out / "report.md", text)
    if args.docs is not None:
        outputs["docs"] = write_text_atomic(args.docs, text)
    frame = pd.DataFrame(comparison)
    if not args.quiet:
        print(frame[["airframe", "task", "statistic", "twin", "real_min", "real_max", "inside"]].to_string(index=False))
        for name, path in {**outputs, **figures}.items():
            print(f"{name}: {path}")
    return frame


def _section_iv(args: argparse.Namespace, out: Path):
    """The real-craft study on both airframes (real chain); its 'what changes' section and table."""
    from mjcsd.studies.real_craft import analysis
    from mjcsd.studies.real_craft.study import RealCraftStudy, run_study

    base = RealCraftCondition(duration_s=args.duration)
    conditions = study_conditions(TASKS, FLIGHT_LOSS_OF_EFFECTIVENESS, (REAL_CHAIN,), args.section_iv_damage,
                                  base=base, airframes=AIRFRAMES)
    seeds = list(range(args.first_seed, args.first_seed + args.section_iv_seeds))
    _, table = run_study(RealCraftStudy(out=out, seeds=seeds, conditions=conditions,
                                        damaged_rotor=base.damaged_rotor, duration_s=args.duration,
                                        sweep=cli.sweep_options(args)))
    lines = ["## Section IV on both airframes", "",
             (f"The real-craft study (`experiments/quad_real_craft.py --airframes paper,tudelft-3inch`) on the real "
              f"chain: hover and the 2 m / 2.5 m/s lemniscate at 0 / 14.6 / 21.5 % LOE of rotor "
              f"{base.damaged_rotor}, damage variants {', '.join(args.section_iv_damage)}, {len(seeds)} flights of "
              f"{args.duration:g} s per condition.  Its full report is `section_iv/report.md` of the run.")]
    lines += [""] + analysis.airframe_changes(table)
    runs = pd.read_csv(out / "runs.csv")
    lines += ["## The paper's hover finding on both airframes", ""] + analysis.hover_finding(table, runs)
    return "\n".join(lines), table
