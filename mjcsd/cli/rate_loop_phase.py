"""The command line of `experiments/rate_loop_phase.py`: the phase lag each stage of the rate loop's feedback path adds, real craft's chain beside the paper's.

For each frequency it prints the phase [deg] (negative = lag) of every stage of
`mjcsd.systems.sensing.rate_loop_stages`: soft mount (when `--soft-mount FN,ZETA` is given), the
gyro's 8 kHz -> 2 kHz averaging, the RPM notches at hover (the paper airframe's 1104 rad/s,
176 Hz, on all four motors unless `--motor-hz`), the PT1 100 Hz gyro low-pass, INDI's backward
difference and 15 Hz synchronous low-pass, the inner loop's 250 us offset and the 2 kHz output
hold; then the two Indiflight paths (rate error, INDI angular-acceleration feedback) and the paper
chain's 250 Hz path (this project's `CascadedINDI`: backward difference, 20 Hz Butterworth,
output hold).  `--check` also runs the compiled kernels on a sine at each frequency and prints
the measured phase of both gyro paths beside the sum of the designs' phases.
Example: `python experiments/rate_loop_phase.py --check --figure rate_loop_phase.png`.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from mjcsd.cli.common import comma_list, positive_float, write_figure_atomic
from mjcsd.systems import sensing
from mjcsd.systems.indiflight import IndiflightProfile, SoftMount
from mjcsd.parameters.quadrotor import QuadrotorParameters

DEFAULT_FREQUENCIES = "1,2,5,10,20,30,50,80,100,150"
STAGE_LABELS = {
    "soft_mount": "mount", "gyro_average": "avg", "rpm_notches": "notch", "gyro_lowpass": "LPF1",
    "derivative_lag": "d/dt", "indi_sync_lowpass": "sync", "inner_loop_offset": "offset",
    "output_hold": "hold", "paper_derivative_lag": "p d/dt", "paper_rate_filter": "p LPF",
    "paper_output_hold": "p hold",
}


def phase_deg(response) -> np.ndarray:
    """Phase in degrees, continuous from 0 at low frequency (the responses here start near 1)."""
    return np.degrees(np.unwrap(np.angle(np.atleast_1d(response))))


def phase_table(profile: IndiflightProfile, freqs: np.ndarray, motor_hz: np.ndarray, physics_rate_hz: float) -> dict:
    """Phase [deg] of each stage and path at `freqs` (1-D, increasing)."""
    stages = sensing.rate_loop_stages(profile, freqs, motor_hz, physics_rate_hz)
    table = {name: phase_deg(value) for name, value in stages.items()}
    for path_name, path in (("rate_error_path", sensing.RATE_ERROR_PATH), ("indi_path", sensing.INDI_PATH),
                            ("paper_path", sensing.PAPER_PATH)):
        table[path_name] = phase_deg(sensing.path_response(stages, path))
        table[path_name + "_sum_of_stages"] = sum(table[name] for name in path)
    return table


def parse_soft_mount(text: str) -> SoftMount:
    try:
        natural, damping = (float(v) for v in text.split(","))
        return SoftMount(natural, damping)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"must be NATURAL_HZ,DAMPING with 0 < damping <= 1, got {text!r}"
                                         + (f" ({error})" if "must" in str(error) else "")) from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Phase lag each stage of the rate loop's feedback path adds, real craft's chain beside the paper's.",
        prog="rate_loop_phase.py")
    parser.add_argument("--freqs", type=comma_list(positive_float), default=DEFAULT_FREQUENCIES,
                        help=f"frequencies [Hz], comma-separated (default {DEFAULT_FREQUENCIES})")
    parser.add_argument("--motor-hz", type=comma_list(positive_float, allow_duplicates=True), default=None,
                        help="four motor frequencies [Hz] the notches sit on (default: the paper's hover)")
    parser.add_argument("--soft-mount", type=parse_soft_mount, default=None, metavar="FN,ZETA",
                        help="add a soft-mounted IMU, e.g. 200,0.1 (typical 80-400 Hz, 0.05-0.2)")
    parser.add_argument("--physics-rate", type=positive_float, default=8000.0, help="physics rate [Hz]")
    parser.add_argument("--check", action="store_true",
                        help="measure both gyro paths with the compiled kernels and compare")
    parser.add_argument("--figure", default=None, help="write a phase-vs-frequency figure (png/pdf/svg)")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    freqs, motor_hz, profile = _checked(parser, args)
    table = phase_table(profile, freqs, motor_hz, args.physics_rate)
    _print_table(args, freqs, motor_hz, table)
    if args.check:
        _print_check(args, profile, freqs, motor_hz, table)
    if args.figure:
        _write_figure(args, profile, freqs, motor_hz)
    return 0


def _checked(parser: argparse.ArgumentParser, args: argparse.Namespace):
    """The frequencies (sorted), the four motor frequencies and the profile the flags ask for;
    `parser.error` for flags that do not fit together."""
    freqs = np.array(sorted(args.freqs if isinstance(args.freqs, list) else comma_list(positive_float)(args.freqs)))
    if args.motor_hz is None:
        motor_hz = np.full(4, QuadrotorParameters().hover_rotor_speed() / (2 * math.pi))
    elif len(args.motor_hz) != 4:
        parser.error(f"argument --motor-hz: needs 4 frequencies, got {len(args.motor_hz)}")
    else:
        motor_hz = np.array(args.motor_hz)
    try:
        profile = IndiflightProfile(soft_mount=args.soft_mount)
        sensing.gyro_sample_plan(profile, args.physics_rate)
        if freqs[-1] >= 0.5 * profile.filter_rate_hz:
            raise ValueError(f"frequencies must be below the filter rate's Nyquist frequency "
                             f"{0.5 * profile.filter_rate_hz:g} Hz, got {freqs[-1]:g}")
    except ValueError as error:
        parser.error(str(error))
    return freqs, motor_hz, profile


def _print_table(args: argparse.Namespace, freqs: np.ndarray, motor_hz: np.ndarray, table: dict) -> None:
    """Each stage's and path's phase per frequency, the paths' delays, and each path against the sum of its stages."""
    print(f"Rate-loop feedback phase [deg] (negative = lag); notches at {', '.join(f'{v:.1f}' for v in motor_hz)} Hz, "
          f"physics {args.physics_rate:g} Hz, soft mount {args.soft_mount or 'off'}")
    names = [n for n in STAGE_LABELS]
    header = f"{'f [Hz]':>7} " + " ".join(f"{STAGE_LABELS[n]:>7}" for n in names) \
        + f" {'rate':>7} {'INDI':>7} {'paper':>7}"
    print(header)
    for i, f in enumerate(freqs):
        row = " ".join(f"{table[n][i]:7.2f}" for n in names)
        print(f"{f:7.1f} {row} {table['rate_error_path'][i]:7.2f} {table['indi_path'][i]:7.2f} "
              f"{table['paper_path'][i]:7.2f}")
    low = freqs[0]
    print("equivalent delay at {:g} Hz [ms]: rate-error path {:.3f}, INDI path {:.3f}, paper path {:.3f}".format(
        low, *(-table[k][0] / (360.0 * low) * 1e3 for k in ("rate_error_path", "indi_path", "paper_path"))))
    for path in ("rate_error_path", "indi_path", "paper_path"):
        gap = np.max(np.abs(table[path] - table[path + "_sum_of_stages"]))
        print(f"{path}: |product phase - sum of stage phases| <= {gap:.2e} deg")


def _print_check(args: argparse.Namespace, profile: IndiflightProfile, freqs: np.ndarray, motor_hz: np.ndarray,
                 table: dict) -> None:
    """Both gyro paths measured with the compiled kernels beside the designs' phases (`--check`)."""
    print("measured with the kernels (phase [deg]; design = sum of the stages inside the kernels):")
    print(f"{'f [Hz]':>7} {'rate meas':>10} {'rate design':>12} {'INDI meas':>10} {'INDI design':>12}")
    inside_rate = [n for n in sensing.RATE_ERROR_PATH if n not in ("inner_loop_offset", "output_hold")]
    inside_indi = [n for n in sensing.INDI_PATH if n not in ("inner_loop_offset", "output_hold")]
    worst = 0.0
    measured_rate, measured_indi = [], []
    for i, f in enumerate(freqs):
        m = sensing.measure_gyro_paths(profile, float(f), motor_hz, args.physics_rate)
        measured_rate.append(m["rate_error"])
        measured_indi.append(m["indi"])
    rate = phase_deg(np.array(measured_rate))
    indi = phase_deg(np.array(measured_indi))
    design_rate = sum(table[n] for n in inside_rate)
    design_indi = sum(table[n] for n in inside_indi)
    for i, f in enumerate(freqs):
        print(f"{f:7.1f} {rate[i]:10.3f} {design_rate[i]:12.3f} {indi[i]:10.3f} {design_indi[i]:12.3f}")
    worst = max(np.max(np.abs(rate - design_rate)), np.max(np.abs(indi - design_indi)))
    print(f"largest |measured - design| = {worst:.2e} deg")


def _write_figure(args: argparse.Namespace, profile: IndiflightProfile, freqs: np.ndarray, motor_hz: np.ndarray) -> None:
    """The phase-vs-frequency figure of the stages and paths (`--figure`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.geomspace(freqs[0], freqs[-1], 200)
    dense = phase_table(profile, grid, motor_hz, args.physics_rate)
    figure, axis = plt.subplots(figsize=(7, 4.2))
    for name in sensing.INDI_PATH + ("gyro_lowpass",):
        if name == "soft_mount" and profile.soft_mount is None:
            continue
        axis.semilogx(grid, dense[name], lw=1, label=STAGE_LABELS[name])
    axis.semilogx(grid, dense["rate_error_path"], "k--", lw=2, label="rate-error path")
    axis.semilogx(grid, dense["indi_path"], "k", lw=2, label="INDI path")
    axis.semilogx(grid, dense["paper_path"], "r", lw=2, label="paper chain (250 Hz)")
    axis.set(xlabel="frequency [Hz]", ylabel="phase [deg]", title="Rate-loop feedback phase by stage")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=7, ncol=2)
    figure.tight_layout()
    write_figure_atomic(args.figure, figure, dpi=120)
    plt.close(figure)
    print(f"wrote {args.figure}")
