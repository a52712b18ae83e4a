"""Early-warning study: does AC1 of the actuator signals warn of a loss of control in time?

Quadrotor (default airframe limit 1950 rad/s, the regime where the paper's losses occur; rotor
speeds measured exactly, 30 s flights): rotor 3's effectiveness ramps from 1 to 0.2 / 0.1 over 5 s from 2 s,
or steps there at a seed-drawn time, on hover, lemniscate and spiral; healthy flights of each task
set the alarm thresholds (calibration seeds) and measure false alarms (evaluation seeds), 3 h of each
per system by default, every rate with its exact 95 % interval; cart-pole d and cart-mass drifts; an
offline sweep over the alarm's k.  Writes DIR/table.csv, DIR/k_sweep.csv, DIR/report.md, DIR/roc.png,
DIR/lead_times.png, DIR/ac1_traces.png, videos under renders/ and the resumable store DIR/runs.
Example: `python experiments/early_warning.py --jobs 2 --out results/early_warning`.
"""

if __name__ == "__main__":  # first, before the heavy imports: a Ctrl-C while importing is one line, exit 130
    import _interrupt

    _interrupt.install()

from mjcsd.cli import exit_on_interrupt  # noqa: E402
from mjcsd.cli.early_warning import main  # noqa: E402

if __name__ == "__main__":
    exit_on_interrupt(main)()
