"""The paper reproduced in one command: every study of the paper and the factorial over its open
choices in one resumable sweep, then results/paper/report.md and a self-contained report.html.

    python experiments/reproduce_paper.py              # 20 seeds per condition
    python experiments/reproduce_paper.py --seeds 100  # the paper's count

Flags: `mjcsd.cli.paper` (``--help``).
"""

from __future__ import annotations

if __name__ == "__main__":  # first, before the heavy imports: a Ctrl-C while importing is one line, exit 130
    import _interrupt

    _interrupt.install()

from mjcsd import cli  # noqa: E402
from mjcsd.cli import paper  # noqa: E402


def main(argv=None):
    return paper.main(argv)


if __name__ == "__main__":
    cli.exit_on_interrupt(main)()
