"""The paper's quadrotor LOE study (Section III-B-4): {hover, lemniscate, spiral} x lambda x 100 seeds.

Writes DIR/table.csv, DIR/comparison.md (the paper's statements beside this simulator's),
the paper's figures 5 and 6 as PNG and the resumable per-run store in DIR.
Example: `python experiments/quad_loe_sweep.py --jobs 2 --out results/quad_loe_sweep`;
`--omega-max-study` adds the loss-of-control rate against the rotor limit.
"""

from mjcsd.cli import exit_on_interrupt
from mjcsd.cli.quadrotor import sweep_main

if __name__ == "__main__":
    exit_on_interrupt(sweep_main)()
