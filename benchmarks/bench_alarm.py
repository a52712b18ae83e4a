"""Cost of the early-warning monitor in the compiled flight loop (target: <= 2 us per control step).

Printed in one run, as medians of `--repeats` interleaved repeats (a busy machine slows all of
them alike) of the process's CPU time:

- whole flights (`mjcsd.flight.fly_compiled`, 20 s at 250 Hz = 5,000 control steps, a lemniscate
  with an LOE ramping from 0 to 90 % from 2 s to 14 s): without the monitor, with the monitor
  and an alarm rule that never fires (the streaming AC1 of the four rotor speeds and the rule
  every step: the whole cost of watching), and with a rule that fires at once and the safe
  mode after it (the warped-time reference every step from then on); per pair the median
  difference per control step [us] and the ratio of the medians.  A flight takes ~10 us per
  step, so a difference of a fraction of a microsecond sits near the repeats' spread: the
  second measure isolates it;
- the monitor's kernels alone, in a compiled loop over the same flight's 5,000 logged rotor
  speeds (`monitor_push` + `alarm_step`; `warped_reference`): ns per step, the median of the
  repeats.

    python benchmarks/bench_alarm.py [--repeats 30]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from mjcsd import cli
from mjcsd import indicators
from mjcsd.flight import fly_compiled
from mjcsd.flight import monitor as flight_monitor
from mjcsd.flight._jit import njit
from mjcsd.flight.monitor import FlightMonitor, SafeMode
from mjcsd.tasks.quadrotor import FlightConfig

CONFIG = FlightConfig(trajectory="lemniscate", loss_of_effectiveness=0.9, fault_start_s=2.0, fault_ramp_s=12.0,
                      duration_s=20.0)
STEPS = 5000


@njit
def _monitor_loop(samples, alarm_settings, alarm_flags, ac1):
    raw, values, sums, counters = flight_monitor.new_monitor_state(alarm_flags)
    alarms = 0
    for t in range(samples.shape[0]):
        flight_monitor.monitor_push(samples[t], raw, values, sums, counters, alarm_settings, alarm_flags, ac1)
        value, alarm = flight_monitor.alarm_step(ac1, counters, alarm_settings, alarm_flags)
        alarms += alarm
    return alarms


@njit
def _warp_loop(references, dt, out):
    for row in range(1, references.shape[0]):
        flight_monitor.warped_reference(references, dt, 1, row, 0.3, 0.5, out)
    return out[0]


def _timed(function) -> float:
    """CPU seconds of this process for `function()` (less sensitive than wall time to other
    processes on a shared machine; the flight is single-threaded)."""
    started = time.process_time()
    function()
    return time.process_time() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=30)
    args = parser.parse_args(argv)

    quiet = FlightMonitor(indicators.AlarmRule(threshold=2.0, consecutive=1, channel="max"))  # never fires
    firing = FlightMonitor(indicators.AlarmRule(threshold=-2.0, consecutive=1, channel="max"))  # fires at once
    variants = {"plain": dict(), "monitor": dict(monitor=quiet),
                "monitor + safe mode": dict(monitor=firing, safe_mode=SafeMode(0.3, 0.5))}
    for options in variants.values():  # compile and warm the caches
        fly_compiled(CONFIG, 0, **options)
    times = {name: [] for name in variants}
    for repeat in range(args.repeats):
        for name, options in variants.items():
            times[name].append(_timed(lambda: fly_compiled(CONFIG, repeat, **options)))
    record = fly_compiled(CONFIG, 0, monitor=quiet)
    assert record.time.size == STEPS and record.metadata["alarm_index"] is None

    print(f"20 s lemniscate flights, LOE ramp 0 -> 90 % over 2..14 s, {STEPS} control steps, "
          f"{args.repeats} interleaved repeats (medians):")
    plain = statistics.median(times["plain"])
    print(f"  plain                {plain * 1e3:8.2f} ms   {plain / STEPS * 1e6:6.2f} us/step")
    for name in ("monitor", "monitor + safe mode"):
        median = statistics.median(times[name])
        differences = [(a - b) / STEPS * 1e6 for a, b in zip(times[name], times["plain"])]
        print(f"  {name:20s} {median * 1e3:8.2f} ms   {median / STEPS * 1e6:6.2f} us/step   ratio {median / plain:.4f}"
              f"   paired difference {statistics.median(differences):+.3f} us/step "
              f"(quartiles {np.quantile(differences, 0.25):+.3f} .. {np.quantile(differences, 0.75):+.3f})")

    samples = np.ascontiguousarray(record.monitored)
    settings, flags = flight_monitor.alarm_arrays(quiet, None)
    ac1 = np.empty(4)
    references = np.ascontiguousarray(flight_monitor_table())
    out = np.empty(14)
    _monitor_loop(samples, settings, flags, ac1)
    _warp_loop(references, 1.0 / 250.0, out)
    monitor_ns = statistics.median(_timed(lambda: _monitor_loop(samples, settings, flags, ac1))
                                   for _ in range(args.repeats * 10)) / STEPS * 1e9
    warp_ns = statistics.median(_timed(lambda: _warp_loop(references, 1.0 / 250.0, out))
                                for _ in range(args.repeats * 10)) / (references.shape[0] - 1) * 1e9
    print("kernels alone, over the flight's logged rotor speeds (medians):")
    print(f"  streaming AC1 of 4 channels + alarm rule   {monitor_ns:7.1f} ns/step   (target <= 2000 ns)")
    print(f"  safe mode's warped reference               {warp_ns:7.1f} ns/step")
    return 0


def flight_monitor_table() -> np.ndarray:
    """The flight's reference table (as `fly_compiled` builds it)."""
    from mjcsd.trajectories import sample_table

    return sample_table(CONFIG.make_trajectory(), np.arange(STEPS + 1) / 250.0)


if __name__ == "__main__":
    raise SystemExit(main())
