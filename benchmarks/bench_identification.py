"""Cost of identifying one blackbox log (target: <= 10 s per log) and of replaying it through MuJoCo.

For each log in the folder (default ``$MJCSD_REAL_LOGS``), printed in one run as medians of
`--repeats` repeats of the process's CPU time (a busy machine slows wall time, not CPU time as
much): reading it (`mjcsd.logs.read_log`, after a first read that compiles the decoder),
turning it into signals, identifying it alone (thrust, motors, G1 / G2: what the report's
"each flight alone" table does) and replaying it through one MuJoCo airframe; and the ratio of
the flight's logged duration to the identification's CPU time (how many times faster than the
flight lasted).  scipy's import is paid before the first timing.

    python benchmarks/bench_identification.py [--logs DIR] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from mjcsd import cli


def _cpu(function):
    start = time.process_time()
    value = function()
    return time.process_time() - start, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=Path, default=Path(os.environ.get("MJCSD_REAL_LOGS", "../shared/real-logs")))
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=3)
    args = parser.parse_args()
    import scipy.signal  # noqa: F401 - paid once, before any timing

    from mjcsd.identification import airframe as af
    from mjcsd.identification.logs import signals_from_log
    from mjcsd.identification.replay import replay
    from mjcsd.logs import read_log
    from mjcsd.parameters.airframes import TUDELFT_3INCH
    from mjcsd.systems.quadrotor import load_model

    model = load_model(TUDELFT_3INCH, lag_actuators=False, damage_actuators=False)
    paths = sorted(args.logs.glob("*.BFL"))
    if not paths:
        raise SystemExit(f"no .BFL logs in {args.logs}")
    read_log(paths[0])  # compiles the decoder
    print(f"{'log':10s} {'flight s':>8s} {'read s':>7s} {'signals s':>9s} {'identify s':>10s} {'replay s':>8s} "
          f"{'flight/identify':>15s}")
    for path in paths:
        times = {"read": [], "signals": [], "identify": [], "replay": []}
        for _ in range(args.repeats):
            seconds, logs = _cpu(lambda: read_log(path))
            times["read"].append(seconds)
            seconds, flight = _cpu(lambda: signals_from_log(logs[0]))
            times["signals"].append(seconds)

            def identify():
                af.identify_thrust(flight, TUDELFT_3INCH.mass, "benchmark")
                af.identify_motors(flight)
                if af.thrust_axis_tilt_deg(flight) <= af.ALIGNED_SENSOR_TILT_DEG:
                    af.identify_effectiveness(flight)

            times["identify"].append(_cpu(identify)[0])
            times["replay"].append(_cpu(lambda: replay(model, flight, model_name="tudelft-3inch"))[0])
        median = {k: statistics.median(v) for k, v in times.items()}
        duration = float(af.in_flight_mask(flight).sum() / flight.sample_rate_hz)
        print(f"{path.stem:10s} {duration:8.1f} {median['read']:7.2f} {median['signals']:9.2f} {median['identify']:10.2f} "
              f"{median['replay']:8.2f} {duration / median['identify']:15.1f}")


if __name__ == "__main__":
    main()
