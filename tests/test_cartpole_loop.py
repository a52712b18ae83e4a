"""The compiled cart-pole loop (`mjcsd.cartpole_loop.run_compiled_episode`) against the Python loop
it replaces, `mjcsd.episode.run_episode` with the same plant, NMPC and task: the same record to
the bit (outcome, failure time and reason, every logged number, the AC1, the metadata) and the
same solves (iterations, convergence), over the Table I conditions that stay up and escape,
the variants (robust start, multiple shooting, swapped weights, measurement delay, no actuator,
no noise) and a run continued after its escape."""

from __future__ import annotations

import numpy as np
import pytest

from mjcsd.cartpole_loop import run_compiled_episode
from mjcsd.control.nmpc import CartPoleNMPC, NMPCConfig
from mjcsd.episode import run_episode
from mjcsd.parameters.cartpole import CONTROL_HOLD_STEPS, CartPoleParameters, CartPoleSensing
from mjcsd.systems.cartpole import CARTPOLE_INDICATOR, CartPolePlant, CartPoleTask
from mjcsd.systems.cartpole_drift import ParameterDrift

NOMINAL = CartPoleParameters()

CASES = {
    "nominal": (NOMINAL, {}, {}, (0.1, 0.0, 0.0, 0.0), 2.0, 0, True),
    "d=2.5-escapes": (NOMINAL.replace(destabilizing_amplifier=2.5), {}, {}, (0.1, 0.0, 0.0, 0.0), 3.0, 0, True),
    "M=0.1": (NOMINAL.replace(cart_mass=0.1), {}, {}, (0.0, 0.0, 0.0, 0.0), 2.0, 1, True),
    "robust": (NOMINAL.replace(destabilizing_amplifier=2.5), {"initial_guess": "robust"}, {}, (0.1, 0, 0, 0), 2.0, 0,
               True),
    "multiple-shooting": (NOMINAL.replace(destabilizing_amplifier=2.5), {"transcription": "multiple_shooting"}, {},
                          (0.1, 0, 0, 0), 2.0, 0, True),
    "swapped-delay-3": (NOMINAL, {"weight_order": "swapped"}, {"measurement_delay": 3}, (0.1, 0, 0, 0), 2.0, 2, True),
    "no-actuator": (NOMINAL.replace(actuator_tau=None), {}, {}, (0.1, 0, 0, 0), 2.0, 0, True),
    "no-noise": (NOMINAL, {}, {"sensing": None}, (0.1, 0, 0, 0), 1.0, 0, True),
    "continued-after-escape": (NOMINAL.replace(destabilizing_amplifier=2.5), {}, {}, (0.1, 0, 0, 0), 3.0, 0, False),
}


def _pieces(parameters, config, plant_options, z0):
    options = {"sensing": CartPoleSensing(), **plant_options}
    sensing = options.pop("sensing")
    plant = CartPolePlant(parameters, sensing, initial_state=z0, **options)
    return plant, CartPoleNMPC(parameters, NMPCConfig(**config)), CartPoleTask()


class _Solves:
    """The solves of the Python loop (as `mjcsd.studies.cartpole.run._SolveLog` keeps them)."""

    def __init__(self, controller):
        self.controller, self.iterations, self.failed = controller, [], []

    def reset(self):
        self.controller.reset()

    def act(self, observation, reference, t):
        command = self.controller.act(observation, reference, t)
        self.iterations.append(self.controller.last_solve.iterations)
        self.failed.append(not self.controller.last_solve.converged)
        return command


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_the_compiled_loop_gives_run_episodes_record_to_the_bit(case):
    parameters, config, plant_options, z0, duration, seed, stop = CASES[case]
    plant, controller, task = _pieces(parameters, config, plant_options, z0)
    solves = _Solves(controller)
    python = run_episode(plant, solves, task, duration_s=duration, seed=seed, indicator=CARTPOLE_INDICATOR,
                         hold_steps=CONTROL_HOLD_STEPS, metadata={"case": case}, stop_on_failure=stop)
    plant, controller, task = _pieces(parameters, config, plant_options, z0)
    compiled, log = run_compiled_episode(plant, controller, task, duration_s=duration, seed=seed,
                                         hold_steps=CONTROL_HOLD_STEPS, metadata={"case": case},
                                         stop_on_failure=stop)
    if case in ("d=2.5-escapes", "continued-after-escape"):
        assert python.outcome == "escaped"  # the case is the one its name says
    for name in ("outcome", "nominal_outcome", "failure_time_s", "failure_reason", "seed", "duration_s", "metadata"):
        assert getattr(compiled, name) == getattr(python, name), name
    assert list(compiled.log) == list(python.log)
    for name, values in python.log.items():
        assert compiled.log[name].shape == values.shape and compiled.log[name].dtype == values.dtype, name
        assert np.array_equal(compiled.log[name], values), name
    assert np.array_equal(compiled.time, python.time)
    assert np.array_equal(compiled.monitored, python.monitored)
    assert np.array_equal(compiled.ac1, python.ac1, equal_nan=True)
    assert log.iterations == solves.iterations and log.failed == solves.failed
    assert all(t > 0 for t in log.solve_times_s) and len(log.solve_times_s) == len(solves.iterations)


def test_runs_the_kernel_cannot_fly_are_refused():
    plant, controller, task = _pieces(NOMINAL, {}, {}, (0.1, 0, 0, 0))
    with pytest.raises(ValueError, match="seed"):
        run_compiled_episode(plant, controller, task, duration_s=1.0, seed=-1, hold_steps=2)
    with pytest.raises(ValueError, match="duration_s"):
        run_compiled_episode(plant, controller, task, duration_s=float("nan"), seed=0, hold_steps=2)
    with pytest.raises(ValueError, match="hold_steps"):
        run_compiled_episode(plant, controller, task, duration_s=1.0, seed=0, hold_steps=0)
    drifting = CartPolePlant(NOMINAL, drift=ParameterDrift("destabilizing_amplifier", 2.0, start_s=0.0, duration_s=1.0))
    with pytest.raises(ValueError, match="drift"):
        run_compiled_episode(drifting, controller, task, duration_s=1.0, seed=0, hold_steps=2)
    with pytest.raises(ValueError, match="CartPoleNMPC"):
        run_compiled_episode(plant, object(), task, duration_s=1.0, seed=0, hold_steps=2)


@pytest.mark.parametrize("continued", [False, True])
def test_the_cartpole_study_runs_the_compiled_loop_with_the_python_loops_numbers(continued):
    from mjcsd.studies.cartpole.config import Condition, Variant
    from mjcsd.studies.cartpole.run import run_cartpole_episode, run_metrics

    condition = Condition("d=2.5", "destabilize", 2.0, 2.5, True, (0.1, 0.0, 0.0, 0.0))
    variant = Variant(measurement_delay=1)
    numbers = []
    for compiled in (True, False):
        record, solves = run_cartpole_episode(condition, 3, duration_s=3.0, variant=variant,
                                              continue_after_escape=continued, compiled=compiled)
        numbers.append(run_metrics(record, solves, trace=True))
    for run in numbers:
        assert len(run.pop("solve_times_us")) == run["n_solves"]
        run.pop("wall_time_s")
    assert numbers[0] == numbers[1]
    with pytest.raises(ValueError, match="compiled"):
        run_cartpole_episode(condition, 0, duration_s=0.1, compiled="yes")
