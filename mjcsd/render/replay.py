"""A real flight log as a record the videos replay: the logged pose drives the MuJoCo scene, the
logged rotor speeds the rotor discs, and the panels show the AC1 of the chosen rotor-speed field
computed from the log with the paper's settings for the real craft (Section IV: the log
resampled to 500 Hz, D = 6, W = 48), the alarm where a rule is given, and the gyro's spectrum.

Frames of the log, checked on the real logs (tests/test_render_replay.py): positions
(``extPos``: motion capture; ``pos``: the firmware's estimate) are NED, z negative above the
floor; the attitude ``quat`` (w, x, y, z) is body FRD -> NED (the craft's acceleration follows
its tilt that way); Betaflight logs the accelerometer with +1 g on z in level flight (the
opposite of the FRD specific force), which the replay does not use.  NED maps to the MuJoCo
world (x north, y west, z up) by S = diag(1, -1, -1) and the quaternion by S q S, as the plant
does (`mjcsd.systems.quadrotor.ned_to_world`, `mjcsd.maths.rotations.flipped_quaternion`).

Time is the log's own seconds.  The log is cut into segments wherever two rows are more than
`ReplaySettings.gap_s` apart (frames lost in the recorder); each segment is resampled onto its
own 500 Hz grid by linear interpolation (quaternions renormalised), the indicator restarts its
warm-up in each, and the gaps are recorded (``metadata["gaps_s"]``) so that the panels shade
them and no trace bridges them.  The rotor numbering is the log's ``omega[0..3]`` = rotors 1-4
(Betaflight's quad-X order, the plant's: 1 rear-right, 2 front-right, 3 rear-left, 4 front-left).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from mjcsd.episode import EpisodeRecord
from mjcsd.indicators import AlarmRule, IndicatorSettings, resilience_indicator
from mjcsd.systems.quadrotor import ROTOR_PROPS, ned_to_world

__all__ = ["LOG_OUTCOME", "ReplaySettings", "log_record", "replay_view"]

LOG_OUTCOME = "end of log"  # a log has no simulated outcome; the banner says where it ends
ROTORS = 4


@dataclasses.dataclass(frozen=True)
class ReplaySettings:
    """What a log replay reads and computes.

    `rotor_speeds`: the rotor-speed field whose AC1 is shown (``omega``: the firmware's filtered
    speeds; ``omegaUnfiltered``: the raw DShot telemetry), [rad/s]; `position`: ``extPos``
    (motion capture) or ``pos`` (the estimate), NED [m]; `attitude`: the quaternion field;
    `spectrum`: the field whose spectrogram is drawn (``gyroADC``, rad/s), None for none;
    `rate_hz` [Hz] the grid the log is resampled to; `detrend_window`, `window` the paper's D
    and W in samples of that grid; `alarm_threshold` (with `alarm_consecutive`) the alarm rule on
    the largest rotor's AC1, None for no alarm; `gap_s` [s] the longest step that is not a gap;
    `start_s`, `end_s` [s, log time] crop the replay (None: the whole log).
    """

    rotor_speeds: str = "omega"
    position: str = "extPos"
    attitude: str = "quat"
    spectrum: str | None = "gyroADC"
    rate_hz: float = 500.0  # paper Section IV
    detrend_window: int = 6  # paper Section IV, D at 500 Hz
    window: int = 48  # paper Section IV, W at 500 Hz
    estimator: str = "pearson"
    alarm_threshold: float | None = None
    alarm_consecutive: int = 1
    gap_s: float = 0.02  # [s] ten log periods of ~2 ms
    start_s: float | None = None
    end_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("rate_hz", "gap_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        IndicatorSettings(self.detrend_window, self.window, ("x",), self.estimator)
        if self.alarm_threshold is not None:
            AlarmRule(self.alarm_threshold, self.alarm_consecutive)
        if self.start_s is not None and self.end_s is not None and not self.end_s > self.start_s:
            raise ValueError(f"end_s must be after start_s, got {self.start_s!r} to {self.end_s!r}")


def _vector(log, field: str, count: int) -> list[str]:
    names = [f"{field}[{i}]" for i in range(count)]
    missing = [name for name in names if name not in log.fields]
    if missing:
        raise ValueError(f"the log has no {', '.join(missing)} (its vector fields: "
                         f"{', '.join(sorted({f.split('[')[0] for f in log.fields if '[' in f}))})")
    return names


def _segments(time: np.ndarray, gap_s: float) -> list[tuple[int, int]]:
    """Index ranges [a, b) of the rows between gaps (two rows more than `gap_s` apart)."""
    breaks = np.flatnonzero(np.diff(time) > gap_s) + 1
    edges = np.concatenate([[0], breaks, [len(time)]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b - a >= 2]


def log_record(log, settings: ReplaySettings = ReplaySettings()) -> EpisodeRecord:
    """The log as an `EpisodeRecord` on the `settings.rate_hz` grid (see the module docstring).

    `log` is a `mjcsd.logs.FlightLog` (anything with its ``fields``, ``time_s``, ``column`` and
    ``defined``).  The record's log holds ``qpos`` (the scene), ``position_ned``,
    ``rotor_speeds`` [rad/s] and, with `settings.spectrum`, ``spectrum`` (that field's columns).
    """
    fields = {"position": _vector(log, settings.position, 3), "attitude": _vector(log, settings.attitude, 4),
              "rotor_speeds": _vector(log, settings.rotor_speeds, ROTORS)}
    if settings.spectrum is not None:
        fields["spectrum"] = _vector(log, settings.spectrum, 3)
    time = np.asarray(log.time_s, dtype=float)
    usable = np.isfinite(time)
    for names in fields.values():
        for name in names:
            usable &= np.asarray(log.defined(name), dtype=bool)
    if settings.start_s is not None:
        usable &= time >= settings.start_s
    if settings.end_s is not None:
        usable &= time <= settings.end_s
    rows = np.flatnonzero(usable)
    if len(rows) < 2:
        raise ValueError("the log has fewer than two rows with every replayed field defined "
                         "(in the asked time range)")
    time = time[rows]
    columns = {key: np.stack([np.asarray(log.column(name), dtype=float)[rows] for name in names], axis=1)
               for key, names in fields.items()}

    grids, values, ac1, gaps = [], {key: [] for key in columns}, [], []
    channels = tuple(f"rotor{i + 1}" for i in range(ROTORS))
    indicator = IndicatorSettings(settings.detrend_window, settings.window, channels, settings.estimator)
    segments = _segments(time, settings.gap_s)
    for number, (a, b) in enumerate(segments):
        grid = time[a] + np.arange(int(math.floor((time[b - 1] - time[a]) * settings.rate_hz + 1e-9)) + 1) / settings.rate_hz
        for key, data in columns.items():
            values[key].append(np.stack([np.interp(grid, time[a:b], data[a:b, j]) for j in range(data.shape[1])], axis=1))
        ac1.append(resilience_indicator(values["rotor_speeds"][-1], settings.detrend_window, settings.window,
                                        settings.estimator))
        grids.append(grid)
        if number:
            gaps.append((float(grids[-2][-1]), float(grid[0])))
    grid = np.concatenate(grids)
    data = {key: np.concatenate(parts) for key, parts in values.items()}
    ac1 = np.concatenate(ac1)
    quaternion = data["attitude"] / np.linalg.norm(data["attitude"], axis=1, keepdims=True)
    # S q S: body FRD -> NED becomes MuJoCo body -> world (x north, y west, z up).
    qpos = np.concatenate([ned_to_world(data["position"]), quaternion * np.array([1.0, 1.0, -1.0, -1.0])], axis=1)
    record_log = {"qpos": qpos, "position_ned": data["position"], "rotor_speeds": data["rotor_speeds"]}
    if "spectrum" in data:
        record_log["spectrum"] = data["spectrum"]
    metadata = {"source": str(getattr(log, "source", "")), "log_index": getattr(log, "index", None),
                "start_time_s": float(grid[0]), "gaps_s": gaps, "replay": dataclasses.asdict(settings),
                "rotor_speed_field": settings.rotor_speeds, "spectrum_field": settings.spectrum}
    if settings.alarm_threshold is not None:
        rule = AlarmRule(settings.alarm_threshold, settings.alarm_consecutive)
        metadata["alarm_threshold"] = rule.threshold
        first = rule.first_alarm(ac1)
        if first is not None:
            metadata["alarm_time_s"] = float(grid[first])
    return EpisodeRecord(outcome=LOG_OUTCOME, nominal_outcome=LOG_OUTCOME, failure_time_s=None, failure_reason=None,
                         time=grid, log=record_log, monitored=data["rotor_speeds"], ac1=ac1, indicator=indicator,
                         seed=0, duration_s=float(grid[-1]), wall_time_s=0.0, metadata=metadata)


def replay_view(record: EpisodeRecord, model, *, camera="chase", rotor: int | None = 3, spectrum: bool = True,
                label: str | None = None, rotor_speed_range: tuple[float, float] = (0.0, 3500.0)):
    """A replayed log as one view of a video: the scene posed from the log with its path so far
    and rotor discs as dense as the logged speeds (`rotor_speed_range` [rad/s]), the AC1 panel
    (a lane per rotor, `rotor` bold) and the spectrogram with `rotor`'s 1P lines."""
    from mjcsd.render.scene import SceneDecorations
    from mjcsd.render.video import AC1Panel, SpectrumPanel, View

    name = Path(str(record.metadata.get("source", "log"))).name
    title = f"{name} log {record.metadata.get('log_index')}" if record.metadata.get("log_index") is not None else name
    panels = [AC1Panel(layout="lanes", emphasis=None if rotor is None else rotor - 1,
                       fault=f"{record.metadata.get('rotor_speed_field', 'rotor speed')} from the log", title=title)]
    if spectrum and "spectrum" in record.log:
        panels.append(SpectrumPanel(signal="spectrum", rotor=rotor, label=str(record.metadata.get("spectrum_field"))))
    decorations = SceneDecorations(trail=ned_to_world(record.log["position_ned"]), rotor_geoms=ROTOR_PROPS,
                                   rotor_speeds=record.log["rotor_speeds"], rotor_speed_range=rotor_speed_range)
    return View(record, model, camera, decorations, tuple(panels), label)
