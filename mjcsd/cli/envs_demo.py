"""The environments' demo (`experiments/envs_demo.py`): a random policy and the built-in INDI on
``mjcsd/Quadrotor-v0`` with a loss-of-effectiveness ramp, recorded with Gymnasium's `RecordVideo`.

Both policies fly the "position" mode: the built-in controller is action 0 (the package's own
flight), the random policy steers the reference at random; each action is held for `--repeat` control steps
(10: a 25 Hz agent and a 25 frames/s video).  The fault is the same for both (the
episode's fault stream, `mjcsd.envs.streams`).  Per policy it prints the outcome, the time of the
loss of control, the first alarm of the in-step AC1 monitor and the lead time (loss of control
minus alarm); the alarm's threshold is first calibrated on healthy flights of the same craft.  The default fault is severe on purpose, so that the craft is lost: rotor 3 loses up
to 90 % of its thrust over 3 s from t = 1 s with a top rotor speed of 1150 rad/s (4 % above
hover; `--omega-max`).  Without OpenGL or without moviepy (which `RecordVideo` needs) it says so
and runs without video.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from mjcsd import cli

DEFAULT_OMEGA_MAX = 1150.0  # [rad/s] a weak motor: the default fault is then lost, so there is a lead time
HEALTHY_FLIGHTS = 3  # healthy flights the alarm threshold is calibrated on
ALARM_CONSECUTIVE = 5  # samples above the threshold in a row (20 ms at 250 Hz)


def parser() -> argparse.ArgumentParser:
    out = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    out.add_argument("--seed", type=cli.non_negative_int, default=0, help="episode seed (default: 0)")
    out.add_argument("--duration", type=cli.float_in(0.1, 60.0), default=8.0, metavar="S",
                     help="longest episode, in s (default: 8)")
    out.add_argument("--loe", type=cli.fraction_open, default=0.9, metavar="F",
                     help="final loss of effectiveness of rotor 3, in [0, 1) (default: 0.9)")
    out.add_argument("--fault-start", type=cli.non_negative_float, default=1.0, metavar="S",
                     help="start of the LOE ramp, in s (default: 1)")
    out.add_argument("--ramp", type=cli.non_negative_float, default=3.0, metavar="S",
                     help="length of the LOE ramp, in s (default: 3)")
    out.add_argument("--omega-max", type=cli.positive_float, default=DEFAULT_OMEGA_MAX, metavar="RAD_S",
                     help=f"top rotor speed, rad/s (default: {DEFAULT_OMEGA_MAX:g})")
    out.add_argument("--out", type=Path, default=Path("renders") / "envs_demo", metavar="DIR",
                     help="folder of the videos (default: renders/envs_demo)")
    out.add_argument("--no-video", action="store_true", help="do not record videos")
    out.add_argument("--repeat", type=cli.int_in(1, 250), default=10, metavar="K",
                     help="hold each action for K control steps, a frame skip (default: 10: 25 frames/s)")
    out.add_argument("--size", type=cli.size_wh, default=(320, 320), metavar="WxH",
                     help="video frame size (default: 320x320)")
    return out


def _video_problem() -> str | None:
    from mjcsd._gl import render_available

    available, reason = render_available()
    if not available:
        return reason
    try:
        import moviepy  # noqa: F401  (Gymnasium's RecordVideo writes with it)
    except ImportError:
        return "Gymnasium's RecordVideo needs moviepy (pip install 'moviepy<2'; moviepy 2 pins an older Pillow)"
    return None


def _action_repeat(env, repeat: int):
    """`env` with each action held for `repeat` control steps (a frame skip: the video then has
    250 / `repeat` frames per second, and rendering, which dominates a recorded run, is cut as much)."""
    import gymnasium as gym

    class ActionRepeat(gym.Wrapper):
        def __init__(self, inner):
            super().__init__(inner)
            self.metadata = {**inner.metadata, "render_fps": inner.metadata["render_fps"] / repeat}

        def step(self, action):
            total = 0.0
            for _ in range(repeat):
                observation, reward, terminated, truncated, info = self.env.step(action)
                total += reward
                if terminated or truncated:
                    break
            return observation, total, terminated, truncated, info

    return ActionRepeat(env)


def calibrated_alarm(args: argparse.Namespace):
    """The alarm rule calibrated on healthy flights of the built-in controller (no fault; seeds
    after the demo's), at one false alarm per hour (`mjcsd.indicators.calibrate_alarm`; with
    less than an hour of healthy data the target allows none: the threshold is then the highest
    healthy score)."""
    import gymnasium as gym

    import mjcsd.envs
    from mjcsd.indicators import AlarmRule, calibrate_alarm

    gym.register_envs(mjcsd.envs)
    steps = max(1, int(round(args.duration * 250)))
    series = []
    for run in range(HEALTHY_FLIGHTS):
        env = gym.make("mjcsd/Quadrotor-v0", control_mode="position", omega_max=args.omega_max,
                       max_episode_steps=steps, alarm=None)
        env.reset(seed=args.seed + 1 + run)
        rows, terminated, truncated = [], False, False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
            indicators = info["indicators"]
            rows.append(np.where(indicators["ac1_valid"], indicators["ac1"], np.nan))
        series.append(np.array(rows))
        env.close()
    calibration = calibrate_alarm(series, sample_rate_hz=250.0, false_alarms_per_hour=1.0,
                                  consecutive=ALARM_CONSECUTIVE, channel="max")
    return AlarmRule(calibration.threshold, ALARM_CONSECUTIVE, "max")


def fly(policy: str, args: argparse.Namespace, video: bool, alarm) -> dict[str, Any]:
    """One episode of `policy` ("builtin" or "random"); returns its outcome and alarm times."""
    import gymnasium as gym

    import mjcsd.envs
    from mjcsd.envs import LossOfEffectiveness

    gym.register_envs(mjcsd.envs)
    fault = LossOfEffectiveness(rotor=3, target=args.loe, start_s=args.fault_start, ramp_s=args.ramp)
    steps = max(1, int(round(args.duration * 250)))
    width, height = args.size
    env = gym.make("mjcsd/Quadrotor-v0", control_mode="position", faults=[fault], omega_max=args.omega_max,
                   max_episode_steps=steps, render_mode="rgb_array" if video else None, width=width,
                   height=height, indicator_panel=True, alarm=alarm)
    env = _action_repeat(env, args.repeat)
    if video:
        env = gym.wrappers.RecordVideo(env, str(args.out), name_prefix=f"quadrotor_{policy}_seed{args.seed}",
                                       episode_trigger=lambda episode: True)
    env.action_space.seed(args.seed)
    _, info = env.reset(seed=args.seed)
    terminated = truncated = False
    while not (terminated or truncated):
        action = np.zeros(3, dtype=np.float32) if policy == "builtin" else env.action_space.sample()
        _, _, terminated, truncated, info = env.step(action)
    env.close()
    alarm = info["indicators"]["alarm_time_s"]
    failure = info["failure_time_s"]
    lead = failure - alarm if alarm is not None and failure is not None else math.nan
    return {"policy": policy, "outcome": info["outcome"], "time_s": info["time_s"], "failure_time_s": failure,
            "alarm_time_s": alarm, "lead_time_s": lead, "fault_onset_s": info["fault"]["onset_s"]}


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    args = cli.parse_arguments(parser(), argv)
    video = not args.no_video
    if video:
        problem = _video_problem()
        if problem:
            print(f"no video: {problem}")
            video = False
        else:
            cli.prepare_out_dir(args.out)
    rule = calibrated_alarm(args)
    print(f"alarm: AC1 above {rule.threshold:.3f} on any rotor for {rule.consecutive} steps (calibrated on "
          f"{HEALTHY_FLIGHTS} healthy flights of {args.duration:g} s, the highest healthy score)")
    results = []
    for policy in ("builtin", "random"):
        result = fly(policy, args, video, rule)
        results.append(result)
        alarm = "no alarm" if result["alarm_time_s"] is None else f"alarm at {result['alarm_time_s']:.3f} s"
        if result["alarm_time_s"] is not None and result["alarm_time_s"] < result["fault_onset_s"]:
            alarm += " (before the fault: a false alarm)"
        lost = ("no loss of control" if result["failure_time_s"] is None
                else f"{result['outcome']} at {result['failure_time_s']:.3f} s")
        lead = "" if math.isnan(result["lead_time_s"]) else f", lead time {result['lead_time_s']:.3f} s"
        print(f"{policy:>8}: {lost}; {alarm}{lead} (LOE ramp from {result['fault_onset_s']:g} s)")
    if video:
        print(f"  videos: {args.out}")
    return results
