"""The command line of `experiments/reproduce_paper.py`: the paper reproduced in one sweep.

The common sweep flags (`mjcsd.cli.common`: ``--seeds`` default 20, ``--jobs``, ``--backend``,
``--dask-address``, ``--out`` default ``results/paper``, ``--quiet``) plus the seeds of the
smaller parts, ``--parts`` / ``--skip-factorial`` to run a subset, and shorter durations for a
quick look.  Turns them into `mjcsd.studies.paper.config.PaperOptions` and calls
`mjcsd.studies.paper.study.run_paper`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

from mjcsd import cli
from mjcsd.studies.paper.config import (DEFAULT_FACTORIAL_SEEDS, DEFAULT_OMEGA_MAX_SEEDS, DEFAULT_SEEDS,
                                        DEFAULT_TIMESERIES_SEEDS, DEFAULT_VIBRATION_SEEDS, PAPER_SEEDS, PARTS,
                                        PaperOptions)

DESCRIPTION = f"""Reproduce the paper in one command: Table I (both halves and the noise-free baseline),
the cart-pole variants, the LOE study (Section III-B-4), the rotor-limit study, the vibration study
and the full factorial over the open choices, as one resumable sweep (one progress bar, one store:
kill it and run the same command again to resume), then OUT/report.md, a self-contained
OUT/report.html (figures embedded), OUT/settings.json, OUT/tables/*.csv and OUT/figures/*.png.

    python experiments/reproduce_paper.py                 # {DEFAULT_SEEDS} seeds per condition
    python experiments/reproduce_paper.py --seeds {PAPER_SEEDS}     # the paper's count
"""


def parser() -> argparse.ArgumentParser:
    result = argparse.ArgumentParser(prog="reproduce_paper.py", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    seeds = cli.int_in(1, cli.MAX_SEEDS, why="seeds per condition")
    group = result.add_argument_group("what runs")
    group.add_argument("--parts", type=cli.choice_list(PARTS), default=list(PARTS), metavar="NAMES",
                       help=f"comma-separated parts to run, always in the paper's order (default: all: {','.join(PARTS)})")
    group.add_argument("--skip-factorial", action="store_true", help="leave out the factorial (and its matrix)")
    group.add_argument("--factorial-seeds", type=seeds, default=DEFAULT_FACTORIAL_SEEDS, metavar="N",
                       help=f"seeds per combination of the factorial (default: {DEFAULT_FACTORIAL_SEEDS})")
    group.add_argument("--omega-max-seeds", type=seeds, default=DEFAULT_OMEGA_MAX_SEEDS, metavar="N",
                       help=f"seeds per point of the rotor-limit study (default: {DEFAULT_OMEGA_MAX_SEEDS})")
    group.add_argument("--vibration-seeds", type=seeds, default=DEFAULT_VIBRATION_SEEDS, metavar="N",
                       help=f"seeds per condition of the vibration study (default: {DEFAULT_VIBRATION_SEEDS}; its flights "
                            "step the physics at 4 kHz)")
    group.add_argument("--timeseries-seeds", type=cli.int_in(0, cli.MAX_SEEDS), default=DEFAULT_TIMESERIES_SEEDS,
                       metavar="K", help="LOE flights per condition whose time series are kept for figure 5 "
                                         f"(default: {DEFAULT_TIMESERIES_SEEDS})")
    group.add_argument("--cartpole-duration", type=cli.float_in(0.02, cli.MAX_DURATION_S, why="at least one NMPC step"),
                       default=None, metavar="S", help="cart-pole episode length in s (default: the study's, 10)")
    group.add_argument("--flight-duration", type=cli.float_in(0.0, cli.MAX_DURATION_S, open_minimum=True),
                       default=None, metavar="S", help="quadrotor flight length in s (default: the studies', 20)")
    result.add_argument("--publish", type=cli.out_folder, default=None, metavar="DOCS",
                        help="also write the report as DOCS/results.md with its figures in DOCS/results/, stamped "
                             "with the commit, the machine and this command (the README's results: "
                             "--publish docs)")
    cli.add_common_arguments(result, sweep=True, seeds_default=DEFAULT_SEEDS, duration_default=None,
                             out_default=Path("results") / "paper",
                             experiment="reproduce_paper")
    return result


def publish(out: Path, docs: Path) -> Path:
    """The report written to `out` (``report.md``, ``figures/*.png``, ``timing.json``) as
    ``docs/results.md`` and ``docs/results/*.png``, stamped (`mjcsd.report.publish`), with this
    run's times appended (the report itself leaves them out so that it is the same bytes on every
    run)."""
    import json

    from mjcsd.report.publish import provenance, publish_page

    markdown = (out / "report.md").read_text(encoding="utf-8")
    figures = {path.stem: path.read_bytes() for path in sorted((out / "figures").glob("*.png"))}
    timing = json.loads((out / "timing.json").read_text(encoding="utf-8"))
    overhead = timing.get("sweep_overhead_fraction")
    markdown += (f"\n## This run's time\n\n{timing['runs_distinct']} distinct runs ({timing['runs_ran']} run now, "
                 f"{timing['runs_skipped']} already stored) in {timing['total_wall_s']:.0f} s of wall time with "
                 f"{timing['jobs']} jobs; the runs themselves took {timing['sum_run_wall_s']:.0f} CPU-s"
                 + (f", the sweep engine's overhead {100 * overhead:.2f} % of the workers' time" if overhead is not None
                    else "") + ".\n")
    return publish_page(markdown, figures, docs, "results.md", stamp=provenance())


def options_from_arguments(args: argparse.Namespace) -> PaperOptions:
    parts = [part for part in args.parts if not (args.skip_factorial and part == "factorial")]
    return PaperOptions(seeds=args.seeds, first_seed=args.first_seed, factorial_seeds=args.factorial_seeds,
                        omega_max_seeds=args.omega_max_seeds, vibration_seeds=args.vibration_seeds,
                        timeseries_seeds=args.timeseries_seeds, cartpole_duration_s=args.cartpole_duration,
                        flight_duration_s=args.flight_duration, parts=tuple(parts))


def main(argv: Sequence[str] | None = None) -> dict:
    """Parse, run, write; prints the report's summary and the files written."""
    command = parser()
    args = cli.parse_arguments(command, argv)
    try:
        options = options_from_arguments(args)
    except ValueError as error:
        command.error(str(error))
    from mjcsd.studies.paper.study import run_paper

    with cli.sweep_errors(command):
        paths = run_paper(options, args.out, sweep_options=cli.sweep_options(args))
    if args.publish is not None:
        paths["published"] = publish(Path(args.out), args.publish)
    if not args.quiet:
        if "published" in paths:
            print(f"published {paths['published']} and its figures")
        print(f"wrote {paths['report.md']}, {paths['report.html'].name}, {paths['settings'].name}, "
              f"{sum(1 for name in paths if name.startswith('table '))} tables and "
              f"{sum(1 for name in paths if name.startswith('figure '))} figures")
    return paths
