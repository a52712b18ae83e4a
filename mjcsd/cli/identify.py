"""The identification command (`experiments/identify_real_craft.py`): identify the real craft's airframe on
named blackbox logs, validate on the rest, replay every log through the paper's and the real airframe,
and write the report (`mjcsd.identification.report`).

Every input is checked before anything is written: the folder, every log in it (read, and turned
into signals), the names given to ``--identify``, the numbers.  A refusal is one line on stderr,
``<prog>: error: ...``, exit 2, and no file.
"""

from __future__ import annotations

import argparse
import os
import subprocess
from pathlib import Path
from typing import Sequence

from mjcsd import cli

DEFAULT_IDENTIFY = ("LOG00230", "LOG00231", "LOG00257", "LOG00259")  # the first four IROS 2024 flights
LOG_SUFFIXES = (".bfl", ".bbl", ".txt")
ENVIRONMENT = "MJCSD_REAL_LOGS"


def parser() -> argparse.ArgumentParser:
    from mjcsd.parameters.airframes import TUDELFT_3INCH

    parser = argparse.ArgumentParser(
        description="Identify the real craft's airframe (thrust coefficient, motor time constant and input "
                    "nonlinearity, INDI's G1 and G2) from its blackbox logs, validate on the logs not used, replay "
                    "every log through the paper's and the real MuJoCo airframe, and write DIR/report.md, "
                    "DIR/identification.json, DIR/per_flight.csv, DIR/validation.csv, DIR/replay.csv and figures.")
    parser.add_argument("--logs", type=Path, default=None, metavar="DIR",
                        help=f"folder of blackbox logs (.BFL/.BBL/.TXT; default: ${ENVIRONMENT})")
    parser.add_argument("--identify", type=cli.comma_list(str), default=list(DEFAULT_IDENTIFY), metavar="NAMES",
                        help="comma-separated log names (file stems) to identify on; the others are held out "
                             f"(default: {','.join(DEFAULT_IDENTIFY)})")
    parser.add_argument("--mass", type=cli.float_in(0.0, 100.0, open_minimum=True), default=TUDELFT_3INCH.mass,
                        metavar="KG", help=f"the craft's mass in kg, which the accelerometer cannot see (default: "
                                            f"{TUDELFT_3INCH.mass:g}, TU Delft's genGMc.py, 'after modifications')")
    parser.add_argument("--cutoff", type=cli.float_in(0.0, 100.0, open_minimum=True), default=20.0, metavar="HZ",
                        help="the zero-phase low-pass applied to both sides of every regression (default: 20)")
    parser.add_argument("--gyro-field", choices=("gyroADC", "gyroADCafterRpm"), default="gyroADC",
                        help="which logged gyro to differentiate (default: gyroADC)")
    parser.add_argument("--doc", type=Path, default=None, metavar="PATH",
                        help="also write the report there (e.g. docs/identification.md), figures in its figures/")
    parser.add_argument("--out", type=Path, default=Path("results") / "identification", metavar="DIR",
                        help="output folder (default: results/identification)")
    return parser


def _stamp() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "commit unknown (not a git checkout)"
    return f"commit {commit}{' with uncommitted changes' if dirty else ''}"


def _read_flights(folder: Path, gyro_field: str) -> dict:
    from mjcsd.identification.logs import signals_from_log
    from mjcsd.logs import read_log

    if not folder.is_dir():
        raise ValueError(f"--logs: {folder} is not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in LOG_SUFFIXES and p.is_file())
    if not files:
        raise ValueError(f"--logs: {folder} holds no blackbox logs ({', '.join(LOG_SUFFIXES)})")
    flights = {}
    for path in files:
        logs = read_log(path)
        for log in logs:
            name = path.stem if len(logs) == 1 else f"{path.stem}.{log.index}"
            flights[name] = signals_from_log(log, name=name, gyro_field=gyro_field)
    return flights


def main(argv: Sequence[str] | None = None):
    arguments = parser()
    args = arguments.parse_args(argv)
    folder = args.logs if args.logs is not None else (Path(os.environ[ENVIRONMENT]) if os.environ.get(ENVIRONMENT) else None)
    if folder is None:
        arguments.error(f"--logs: give the folder of logs (or set ${ENVIRONMENT})")
    try:
        out = cli.check_out_dir(args.out)
        if args.doc is not None:
            cli.check_output_file(args.doc)
    except ValueError as error:
        arguments.error(" ".join(str(error).split()))
    from mjcsd.identification import report
    from mjcsd.parameters.airframes import PAPER, TUDELFT_3INCH
    from mjcsd.systems.quadrotor import load_model

    try:
        flights = _read_flights(folder.expanduser(), args.gyro_field)
        missing = [name for name in args.identify if name not in flights]
        if missing:
            raise ValueError(f"--identify: no log named {missing[0]!r} in {folder} (there are {', '.join(flights)})")
        models = {"paper": load_model(PAPER, lag_actuators=False, damage_actuators=False),
                  TUDELFT_3INCH.name: load_model(TUDELFT_3INCH, lag_actuators=False, damage_actuators=False)}
        result = report.run(flights, args.identify, mass_kg=args.mass,
                            mass_source="given" if args.mass != TUDELFT_3INCH.mass else "TU Delft genGMc.py",
                            models=models, references={"paper": PAPER, TUDELFT_3INCH.name: TUDELFT_3INCH},
                            cutoff_hz=args.cutoff)
    except ValueError as error:  # includes mjcsd.logs.LogError
        arguments.error(" ".join(str(error).split()))
    paths = report.write(result, flights, out, stamp=_stamp(), doc=args.doc)
    thrust = result.identification.thrust.thrust_coefficient
    lo, hi = thrust.interval()
    print(f"k = {thrust.value:.4g} N s^2 (95 % CI {lo:.4g} .. {hi:.4g}), tau = "
          + ", ".join(f"{1e3 * m.tau_s.value:.1f}" for m in result.identification.motors) + " ms")
    for name, path in paths.items():
        print(f"{name}: {path}")
    return result
