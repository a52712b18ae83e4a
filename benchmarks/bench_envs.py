"""Steps per second of the Gymnasium envs against Gymnasium's own `InvertedPendulum-v5`, in one run.

Per env, `gym.make(...)` (with its default wrappers: time limit, order enforcing, passive checker)
is stepped `--steps` times with a fixed list of actions (InvertedPendulum: uniform in its box;
Quadrotor "motors": hover +- 2 % of the range; "rates": the hover specific force +- 2 %, rates
+- 2 %; "position": uniform +- 0.05 (reference offsets of +- 10 cm); CartPole: uniform +- 0.1),
resetting when an episode ends.  Speed is steps per CPU second (`time.process_time`: other jobs on
a shared machine do not count) and per wall-clock second; the median of `--repeats` is printed,
and the ratios the issue asks for: Quadrotor "motors" / InvertedPendulum (goal >= 1),
"position" / InvertedPendulum (goal >= 0.5; the default, the compiled cascade inside the step's
kernel, and ``controller="python"``, the Python cascade), the same envs with the Python step
(``compiled_step=False``, the envs before their compiled step), and the package's Python
`QuadrotorPlant` stepped alone.

Vector envs: `gym.make_vec("mjcsd/Quadrotor-v0", num_envs=2, vectorization_mode="async")` (two
worker processes) against one env, in env steps per wall-clock second (CPU time of the parent
does not see the workers); goal >= 1.6x.  On a machine with fewer free cores than workers this
cannot be reached, whatever the code: the figures are printed as measured.

    .venv/bin/python benchmarks/bench_envs.py [--steps 3000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import numpy as np

import mjcsd.envs
from mjcsd import cli

gym.register_envs(mjcsd.envs)


def _actions(env, kind: str, steps: int, rng: np.random.Generator) -> list[np.ndarray]:
    shape = env.action_space.shape
    if kind == "motors":
        simulation = env.unwrapped.simulation
        limits = simulation.limits
        hover = (simulation.parameters.hover_rotor_speed() - limits.omega_min) / (limits.omega_max - limits.omega_min)
        values = (2 * hover - 1) + rng.uniform(-0.02, 0.02, (steps, *shape))
    elif kind == "rates":
        simulation = env.unwrapped.simulation
        values = rng.uniform(-0.02, 0.02, (steps, *shape))
        values[:, 0] += 2 * simulation.parameters.gravity / simulation.max_specific_force - 1
    elif kind == "position":
        values = rng.uniform(-0.05, 0.05, (steps, *shape))
    elif kind == "cartpole":
        values = rng.uniform(-0.1, 0.1, (steps, *shape))
    else:
        values = rng.uniform(env.action_space.low, env.action_space.high, (steps, *shape))
    return [np.asarray(value, dtype=env.action_space.dtype) for value in values]


def single(env_id: str, kind: str, steps: int, **kwargs) -> tuple[float, float]:
    """(steps per CPU second, steps per wall-clock second) of one env."""
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    actions = _actions(env, kind, steps, np.random.default_rng(0))
    cpu, wall = time.process_time(), time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    env.close()
    return steps / cpu, steps / wall


def plant_alone(steps: int) -> tuple[float, float]:
    """The ceiling: `QuadrotorPlant` stepped alone (step, observe, monitored, numerics_ok, the true
    state the loss-of-control check reads), under the "motors" benchmark's commands."""
    from mjcsd.systems.quadrotor import QuadrotorPlant

    plant = QuadrotorPlant(rotor_speed_noise=None)
    plant.reset(np.random.default_rng(0))
    hover = plant.parameters.hover_rotor_speed()
    commands = hover + np.random.default_rng(0).uniform(-38.0, 38.0, (steps, 4))  # +-2 % of the range
    cpu, wall = time.process_time(), time.perf_counter()
    for command in commands:
        plant.step(command)
        plant.observe()
        plant.monitored()
        plant.numerics_ok()
        _ = plant.position_ned, plant.euler
    return steps / (time.process_time() - cpu), steps / (time.perf_counter() - wall)


def vector(num_envs: int, mode: str, steps: int, env_id: str = "mjcsd/Quadrotor-v0") -> float:
    """Env steps per wall-clock second of a `make_vec` of `num_envs` envs (Quadrotor-v0: "position")."""
    kwargs = {"control_mode": "position"} if env_id == "mjcsd/Quadrotor-v0" else {}
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode, **kwargs)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    size = envs.single_action_space.shape[0]
    actions = rng.uniform(-0.05, 0.05, (steps, num_envs, size)).astype(np.float32)
    wall = time.perf_counter()
    for action in actions:
        envs.step(action)  # autoreset: an ended episode restarts on the next step
    wall = time.perf_counter() - wall
    envs.close()
    return num_envs * steps / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=cli.int_in(1, 10**7, why="env steps per timed run"), default=3000)
    parser.add_argument("--repeats", type=cli.int_in(1, cli.MAX_REPEATS, why="repeats of a measurement"), default=3)
    args = parser.parse_args()
    cases = [("InvertedPendulum-v5", "InvertedPendulum-v5", "uniform", {}),
             ("Quadrotor-v0 motors", "mjcsd/Quadrotor-v0", "motors", {"control_mode": "motors"}),
             ("Quadrotor-v0 rates", "mjcsd/Quadrotor-v0", "rates", {"control_mode": "rates"}),
             ("Quadrotor-v0 position", "mjcsd/Quadrotor-v0", "position", {"control_mode": "position"}),
             # the position mode's cascade in Python (`controller="python"`, the default before the
             # compiled cascade went into the step's kernel) on the compiled step
             ("position, Python INDI", "mjcsd/Quadrotor-v0", "position",
              {"control_mode": "position", "controller": "python"}),
             # the same envs with the Python step (`compiled_step=False`): what the compiled step gains
             ("motors, Python step", "mjcsd/Quadrotor-v0", "motors", {"control_mode": "motors", "compiled_step": False}),
             ("position, Python step", "mjcsd/Quadrotor-v0", "position",
              {"control_mode": "position", "compiled_step": False}),
             ("CartPole-v0 force", "mjcsd/CartPole-v0", "cartpole", {"control_mode": "force"}),
             ("CartPole-v0 nmpc_residual", "mjcsd/CartPole-v0", "cartpole", {"control_mode": "nmpc_residual"})]
    results: dict[str, tuple[float, float]] = {}
    runs: dict[str, list[tuple[float, float]]] = {name: [] for name, *_ in cases}
    runs["QuadrotorPlant alone"] = []
    for _ in range(args.repeats):  # interleaved, so a change of load hits every case alike
        for name, env_id, kind, kwargs in cases:
            runs[name].append(single(env_id, kind, args.steps, **kwargs))
        runs["QuadrotorPlant alone"].append(plant_alone(args.steps))
    print(f"{'env':28s} {'steps/CPU s':>12s} {'steps/wall s':>13s}   (median of {args.repeats} x {args.steps} steps; "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f})")
    for name, values in runs.items():
        results[name] = (statistics.median(v[0] for v in values), statistics.median(v[1] for v in values))
        print(f"{name:28s} {results[name][0]:12.0f} {results[name][1]:13.0f}")
    pendulum = results["InvertedPendulum-v5"][0]
    print(f"ratio motors / InvertedPendulum-v5:   {results['Quadrotor-v0 motors'][0] / pendulum:.2f} (goal >= 1)")
    print(f"ratio position / InvertedPendulum-v5: {results['Quadrotor-v0 position'][0] / pendulum:.2f} (goal >= 0.5); "
          f"with the Python INDI (controller='python'): {results['position, Python INDI'][0] / pendulum:.2f}")
    print(f"ratio QuadrotorPlant alone / InvertedPendulum-v5: {results['QuadrotorPlant alone'][0] / pendulum:.2f} "
          "(the Python plant's step alone)")
    print(f"with the Python step (compiled_step=False): motors {results['motors, Python step'][0] / pendulum:.2f}, "
          f"position {results['position, Python step'][0] / pendulum:.2f}")
    vector_steps = max(200, args.steps // 3)
    one, two, sync = [], [], []
    for _ in range(args.repeats):  # interleaved
        one.append(single("mjcsd/Quadrotor-v0", "position", vector_steps, control_mode="position")[1])
        two.append(vector(2, "async", vector_steps))
        sync.append(vector(2, "sync", vector_steps))
    one_s, two_s, sync = statistics.median(one), statistics.median(two), statistics.median(sync)
    print(f"Quadrotor-v0 position: one env {one_s:.0f} steps/wall s; sync x2 {sync:.0f}; async x2 {two_s:.0f} "
          f"env steps/wall s -> async speed-up {two_s / one_s:.2f}x (goal >= 1.6)")
    # The same measurement of Gymnasium's own env: what two worker processes gain on this machine now.
    pendulum_one = single("InvertedPendulum-v5", "uniform", 5 * vector_steps)[1]
    pendulum_two = vector(2, "async", 5 * vector_steps, "InvertedPendulum-v5")
    print(f"InvertedPendulum-v5 (reference): one env {pendulum_one:.0f} steps/wall s; async x2 {pendulum_two:.0f} "
          f"-> {pendulum_two / pendulum_one:.2f}x")


if __name__ == "__main__":
    main()
