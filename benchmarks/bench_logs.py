"""Blackbox decoding rate of `mjcsd.logs.read_log` against orangebox's on the same log (target: at
least 10x), in one run.

Both decode the whole log, every frame and field (orangebox: iterating `Parser.frames()`; here:
`read_log`, which builds the `FlightLog` too).  Printed: each one's median over `--repeats`
interleaved repeats of the process's CPU time (a busy machine slows both alike), its frames per
second and bytes per second, and the ratio of the medians.  The first `read_log` (numba loading
its cached machine code, or compiling it once) is timed separately and left out.

The log: the first in ``$MJCSD_REAL_LOGS`` or ``../shared/real-logs`` (real Indiflight logs), or
``--log PATH``; without one, a synthetic log the tests' writer makes.  orangebox cannot be pip-
installed as published; its wheel is downloaded into ``.cache/oracle/`` and imported from there.

    python benchmarks/bench_logs.py [--log PATH] [--repeats 5]
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import _log_oracle as oracle  # noqa: E402 - the tests' oracle loader (downloads the wheel once)

from mjcsd import cli, logs  # noqa: E402


def _cpu(function) -> float:
    start = time.process_time()
    function()
    return time.process_time() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", type=Path, help="the blackbox log to decode")
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=5)
    args = parser.parse_args(argv)
    path = args.log
    if path is None:
        real = oracle.real_logs()
        if real:
            path = real[0]
        else:
            from test_logs_synthetic import write_log

            data, _, _ = write_log(0, full=False, frames=5000)
            path = Path(tempfile.mkdtemp()) / "SYNTHETIC.BFL"
            path.write_bytes(data)
    try:
        orangebox = oracle.orangebox()
    except BaseException as error:  # pytest.skip raises a BaseException subclass
        print(f"orangebox unavailable: {error}")
        return 1
    logging.getLogger("orangebox").setLevel(logging.CRITICAL)

    def decode_orangebox():
        parser = orangebox.Parser.load(str(path))
        return sum(1 for _ in parser.frames())

    def decode_ours():
        return sum(len(log) for log in logs.read_log(path))

    first = _cpu(decode_ours)
    frames = decode_ours()
    assert decode_orangebox() == frames, "the two decoders disagree on the number of frames"
    ours, theirs = [], []
    for _ in range(args.repeats):
        theirs.append(_cpu(decode_orangebox))
        ours.append(_cpu(decode_ours))
    size = path.stat().st_size
    print(f"log: {path.name}, {size / 1e6:.2f} MB, {frames} frames; median of {args.repeats} repeats, CPU time")
    for name, times in (("orangebox 0.5.0", theirs), ("mjcsd.logs.read_log", ours)):
        median = statistics.median(times)
        print(f"  {name:<20} {median:8.3f} s   {frames / median:12,.0f} frames/s   {size / median / 1e6:8.2f} MB/s")
    print(f"  first read_log (numba cache load or compile): {first:.2f} s")
    print(f"  ratio: {statistics.median(theirs) / statistics.median(ours):.1f}x orangebox's rate")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
