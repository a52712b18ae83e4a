"""The paper's quadrotor LOE study (Section III-B-4): {hover, lemniscate, spiral} x lambda x 100 seeds.

Writes DIR/table.csv, DIR/comparison.md (the paper's statements beside this simulator's),
the paper's figures 5 and 6 as PNG and the resumable per-run store in DIR.
Example: `python experiments/quad_loe_sweep.py --jobs 2 --out results/quad_loe_sweep`;
`--omega-max-study` adds the loss-of-control rate against the rotor limit.
"""

if __name__ == "__main__":  # first, before the heavy imports: a Ctrl-C while importing is one line, exit 130
    import _interrupt

    _interrupt.install()

from mjcsd.cli import exit_on_interrupt  # noqa: E402
from mjcsd.cli.quadrotor import sweep_main  # noqa: E402

if __name__ == "__main__":
    exit_on_interrupt(sweep_main)()
