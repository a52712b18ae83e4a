"""Rewrite tests/golden/flight_regression.json from flights of the code as it is now.

    .venv/bin/python tests/regenerate_golden.py                 # rewrites the golden file
    .venv/bin/python tests/regenerate_golden.py --output FILE   # writes elsewhere (to compare)

Only for a change that is meant to change flights; say so in the commit.  The flights are the
ones listed in tests/regression_flights.py.  The check itself is the slow test
(``pytest -m slow tests/test_flight_regression.py``), at 1e-9 relative: a regenerated file can
differ from the committed one in the last digits of its sums (another BLAS, another summation
order) without any flight having changed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import regression_flights  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=regression_flights.GOLDEN_FILE,
                        help="where to write (default: the golden file itself)")
    args = parser.parse_args(argv)
    cases = regression_flights.golden_cases()
    for case in cases:
        case["numbers"] = regression_flights.numbers(regression_flights.fly_case(case))
    text = regression_flights.golden_text(cases)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text)
    print(f"wrote {args.output} ({len(cases)} flights)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
