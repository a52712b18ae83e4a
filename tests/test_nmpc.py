"""Tests of the cart-pole NMPC (`mjcsd.control.nmpc`) against independent references.

References: IPOPT on the same problem (`tests/nmpc_reference.py`, its own formulation), and a numpy
implementation of the paper's equations written here (mass matrix solved numerically, RK4 at
the 100 Hz simulation rate, optional first-order actuator) that serves as the cost evaluator and
as a MuJoCo-free plant for closed-loop checks.
"""

from __future__ import annotations

import ctypes
import dataclasses
import importlib.resources
import os
import pathlib
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from mjcsd.control import _nmpc_build
from mjcsd.control.nmpc import CartPoleNMPC, NMPCConfig
from mjcsd.parameters.cartpole import CartPoleParameters, CartPoleSensing
from cartpole_reference import paper_derivative
from nmpc_reference import ipopt_solve

NOMINAL = CartPoleParameters()


def rk4(z, force, p, h):
    k1 = paper_derivative(z, force, p)
    k2 = paper_derivative(z + h / 2 * k1, force, p)
    k3 = paper_derivative(z + h / 2 * k2, force, p)
    k4 = paper_derivative(z + h * k3, force, p)
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def predict(z0, inputs, p, config: NMPCConfig):
    """States z_0 .. z_Np under `inputs` (one per controller sample), RK4 substeps."""
    h = config.control_dt / config.integration_substeps
    states = [np.asarray(z0, dtype=float)]
    for u in inputs:
        z = states[-1]
        for _ in range(config.integration_substeps):
            z = rk4(z, u, p, h)
        states.append(z)
    return np.array(states)


def paper_cost(z0, moves, previous_command, p, config: NMPCConfig, reference=(0.0, 0.0, 0.0, 0.0)):
    """J as NMPCConfig documents it, evaluated term by term."""
    q, terminal = config.weights_in_state_order()
    reference = np.asarray(reference, dtype=float)
    horizon, free = config.prediction_horizon, config.control_horizon
    inputs = [moves[min(k, free - 1)] for k in range(horizon)]
    states = predict(z0, inputs, p, config)
    cost = sum(
        (states[k] - reference) @ np.diag(q) @ (states[k] - reference) for k in range(1, horizon)
    )
    cost += (states[horizon] - reference) @ np.diag(terminal) @ (states[horizon] - reference)
    previous = previous_command
    for k, u in enumerate(inputs):
        if config.first_move_penalised or k > 0:
            cost += config.effort_weight * u**2 + config.rate_weight * (u - previous) ** 2
        previous = u
    return cost


def closed_loop(controller, z0, p, seconds, actuator_tau=None, rng=None, sensing=None):
    """A MuJoCo-free plant: paper's equations + optional first-order actuator, RK4 at 100 Hz."""
    h, hold = 0.01, 2
    sigma = (sensing or CartPoleSensing()).as_vector()
    z = np.asarray(z0, dtype=float)
    u_act = 0.0
    controller.reset()
    states, commands = [z], []
    for _ in range(round(seconds / (h * hold))):
        measured = z if rng is None else z + rng.normal(0.0, sigma)
        command = controller.act(measured)
        commands.append(command)
        for _ in range(hold):
            if actuator_tau is None:
                z = rk4(z, command, p, h)
            else:  # RK4 on the augmented state [z, u_act]

                def f(s, command=command):
                    return np.append(
                        paper_derivative(s[:4], s[4], p), (command - s[4]) / actuator_tau
                    )

                s = np.append(z, u_act)
                k1 = f(s)
                k2 = f(s + h / 2 * k1)
                k3 = f(s + h / 2 * k2)
                k4 = f(s + h * k3)
                s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                z, u_act = s[:4], s[4]
        states.append(z)
    return np.array(states), np.array(commands)


STATES = [
    [0.1, 0.0, 0.0, 0.0],  # the paper's z_0 of the d sweep
    [0.0, 0.5, 0.3, -1.0],
    [0.5, -1.0, 0.8, 2.0],  # far from upright (46 deg, swinging)
    [0.0, 0.0, 1.2, 0.0],  # 69 deg
    [-0.3, 0.2, -0.5, 1.0],
]


# (label, plant parameters, NMPC options, indices into STATES): conditions of the paper's
# sweeps; far states are left out where the two methods, from the same start, settle in
# different local optima (checked separately below).
IPOPT_CASES = [
    ("nominal", NOMINAL, NMPCConfig(), [0, 1, 2, 3, 4]),
    ("nominal-swapped", NOMINAL, NMPCConfig(weight_order="swapped"), [0, 1, 3, 4]),
    ("nominal-literal-sum", NOMINAL, NMPCConfig(first_move_penalised=False), [0, 1, 2, 3, 4]),
    ("d3", NOMINAL.replace(destabilizing_amplifier=3.0), NMPCConfig(), [0, 1, 2, 3, 4]),
    (
        "d3-swapped",
        NOMINAL.replace(destabilizing_amplifier=3.0),
        NMPCConfig(weight_order="swapped"),
        [0, 1, 3],
    ),
    (
        "M0.1-swapped",
        NOMINAL.replace(cart_mass=0.1),
        NMPCConfig(weight_order="swapped"),
        [0, 1, 2, 3],
    ),
    ("M0.2", NOMINAL.replace(cart_mass=0.2), NMPCConfig(), [0, 1, 3, 4]),
    (
        "M0.2-gauss-newton",
        NOMINAL.replace(cart_mass=0.2),
        NMPCConfig(hessian="gauss_newton"),
        [0, 1, 3, 4],
    ),
    (
        "nominal-multiple-shooting",
        NOMINAL,
        NMPCConfig(transcription="multiple_shooting"),
        [0, 1, 2, 3, 4],
    ),
    (
        "d2.5-multiple-shooting",
        NOMINAL.replace(destabilizing_amplifier=2.5),
        NMPCConfig(transcription="multiple_shooting"),
        [0, 1, 4],
    ),
]


@pytest.mark.parametrize(
    "parameters, config, indices",
    [case[1:] for case in IPOPT_CASES],
    ids=[case[0] for case in IPOPT_CASES],
)
def test_moves_match_ipopt(parameters, config, indices):
    controller = CartPoleNMPC(parameters, config)
    for z0 in (STATES[i] for i in indices):
        result = controller.solve(np.array(z0), previous_command=0.3)
        reference = ipopt_solve(parameters, config, z0, previous_command=0.3)
        np.testing.assert_allclose(result.moves, reference, atol=1e-4, rtol=0, err_msg=str(z0))


def test_moves_match_ipopt_with_time_varying_reference_and_light_cart():
    parameters = NOMINAL.replace(cart_mass=0.1)
    controller = CartPoleNMPC(parameters)
    reference = np.zeros((40, 4))
    reference[:, 0] = np.linspace(0.0, 0.5, 40)
    result = controller.solve(np.array([0.0, 0.2, 0.1, 0.0]), -1.0, reference)
    np.testing.assert_allclose(
        result.moves,
        ipopt_solve(parameters, NMPCConfig(), [0.0, 0.2, 0.1, 0.0], -1.0, reference),
        atol=1e-4,
        rtol=0,
    )


def test_far_solution_is_an_ipopt_local_optimum():
    # Far from upright at d = 2.5 the problem has several local optima and, from the same start,
    # the two methods settle in different ones; IPOPT started at ours must stay there.
    parameters = NOMINAL.replace(destabilizing_amplifier=2.5)
    result = CartPoleNMPC(parameters).solve(np.array(STATES[2]), 0.3)
    assert result.converged, result.status
    polished = ipopt_solve(parameters, NMPCConfig(), STATES[2], 0.3, initial_moves=result.moves)
    np.testing.assert_allclose(result.moves, polished, atol=1e-4, rtol=0)


def test_secant_estimate_speeds_up_large_residual_solves():
    # Far from upright the residuals are large and Gauss-Newton converges linearly; the
    # structured secant estimate of the second-order term restores fast convergence to the
    # same stationary point.
    parameters = NOMINAL.replace(cart_mass=0.2)
    for z0 in (STATES[2], STATES[3]):
        iterations = {}
        for hessian in ("gauss_newton", "structured_secant"):
            result = CartPoleNMPC(parameters, NMPCConfig(hessian=hessian)).solve(np.array(z0), 0.3)
            assert result.converged, result.status
            polished = ipopt_solve(parameters, NMPCConfig(), z0, 0.3, initial_moves=result.moves)
            np.testing.assert_allclose(result.moves, polished, atol=1e-4, rtol=0)
            iterations[hessian] = result.iterations
        assert 2 * iterations["structured_secant"] < iterations["gauss_newton"]


def test_multiple_shooting_warm_start_reaches_the_single_shooting_optimum():
    # From shifted nodes that are off the dynamics, the SQP must close the defects and land on
    # a stationary point of the same problem, which IPOPT started there confirms.
    config = NMPCConfig(transcription="multiple_shooting")
    controller = CartPoleNMPC(NOMINAL, config)
    first = controller.solve(np.array([0.1, 0.0, 0.02, 0.0]), 0.0)
    nodes = np.vstack([first.nodes[1:], first.nodes[-1:]]) + 0.01  # shifted and disturbed
    z0 = np.array([0.11, -0.05, 0.0, 0.1])
    result = controller.solve(
        z0, first.moves[0], None, np.append(first.moves[1:], first.moves[-1]), nodes
    )
    assert result.converged and result.defect_max < 1e-8
    np.testing.assert_allclose(result.nodes, result.predicted_states, atol=1e-8)
    np.testing.assert_allclose(
        result.moves, ipopt_solve(NOMINAL, config, z0, first.moves[0]), atol=1e-4, rtol=0
    )


def test_cost_and_prediction_match_an_independent_evaluation():
    config = NMPCConfig()
    z0 = np.array([0.2, -0.3, 0.15, 0.4])
    result = CartPoleNMPC(NOMINAL, config).solve(z0, previous_command=1.5)
    assert result.cost == pytest.approx(
        paper_cost(z0, result.moves, 1.5, NOMINAL, config), rel=1e-10
    )
    np.testing.assert_allclose(
        result.predicted_states, predict(z0, result.predicted_inputs, NOMINAL, config), atol=1e-10
    )


def test_last_move_is_held_to_the_end_of_the_horizon():
    result = CartPoleNMPC().solve(np.array([0.1, 0.0, 0.05, 0.0]))
    assert result.predicted_inputs.shape == (40,)
    np.testing.assert_array_equal(result.predicted_inputs[:10], result.moves)
    np.testing.assert_array_equal(result.predicted_inputs[9:], result.moves[-1])


def test_first_move_effort_is_penalised():
    z0 = np.array([0.1, 0.0, 0.05, 0.0])
    with_first = CartPoleNMPC(config=NMPCConfig())
    literal = CartPoleNMPC(config=NMPCConfig(first_move_penalised=False))
    # The cost counts R u_0^2 and S (u_0 - u_{-1})^2 ...
    moves = np.linspace(1.0, -1.0, 10)
    config = NMPCConfig()
    with_terms = paper_cost(z0, moves, 2.0, NOMINAL, config)
    without = paper_cost(
        z0, moves, 2.0, NOMINAL, dataclasses.replace(config, first_move_penalised=False)
    )
    assert with_terms - without == pytest.approx(0.01 * 1.0**2 + 0.002 * (1.0 - 2.0) ** 2)
    # ... so the solution depends on the previous command only when u_0 is penalised.
    a, b = (with_first.solve(z0, u).moves for u in (0.0, 5.0))
    assert abs(a[0] - b[0]) > 1e-3
    a, b = (literal.solve(z0, u).moves for u in (0.0, 5.0))
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_delta_u_is_measured_against_the_previously_applied_command():
    controller = CartPoleNMPC()
    first = controller.act(np.array([0.1, 0.0, 0.0, 0.0]))
    assert controller.previous_command == first
    guess = controller.shifted_guess()
    second = controller.act(np.array([0.09, -0.02, 0.001, 0.01]))
    expected = CartPoleNMPC().solve(np.array([0.09, -0.02, 0.001, 0.01]), first, None, guess)
    assert second == expected.moves[0]
    other = CartPoleNMPC().solve(np.array([0.09, -0.02, 0.001, 0.01]), 0.0, None, guess)
    assert abs(other.moves[0] - second) > 1e-4


def test_weight_orders_weigh_the_named_states():
    q, p = NMPCConfig().weights_in_state_order()
    np.testing.assert_array_equal(q, [1.0, 20.0, 0.3, 2.0])
    np.testing.assert_array_equal(p, [50.0, 1000.0, 1.0, 100.0])
    q, p = NMPCConfig(weight_order="swapped").weights_in_state_order()
    np.testing.assert_array_equal(q, [1.0, 0.3, 20.0, 2.0])  # theta weighed 20, xdot 0.3
    np.testing.assert_array_equal(p, [50.0, 1.0, 1000.0, 100.0])
    z0 = np.array([0.1, 0.0, 0.05, 0.0])
    paper = CartPoleNMPC(config=NMPCConfig()).solve(z0).moves
    swapped = CartPoleNMPC(config=NMPCConfig(weight_order="swapped")).solve(z0).moves
    assert np.max(np.abs(paper - swapped)) > 0.1


def test_robust_start_is_the_cheaper_of_shifted_and_linear_mpc():
    config = NMPCConfig(initial_guess="robust")
    z0 = np.array([0.1, -0.2, 0.3, 0.5])
    shifted_guess = np.full(10, -20.0)  # a deliberately poor warm start
    result = CartPoleNMPC(NOMINAL, config).solve(z0, 0.0, None, shifted_guess)
    assert result.start == "linear"
    assert result.cost_shifted_start == pytest.approx(
        paper_cost(z0, shifted_guess, 0.0, NOMINAL, config)
    )
    # Independent linear MPC: finite-difference linearisation of the sample map at the upright,
    # then the exact minimiser of the quadratic cost by least squares.
    step = 1e-6
    zero = np.zeros(4)

    def predict_one(z, u):
        return predict(z, [u], NOMINAL, config)[1]

    a = np.column_stack(
        [
            (predict_one(zero + step * e, 0.0) - predict_one(zero - step * e, 0.0)) / (2 * step)
            for e in np.eye(4)
        ]
    )
    b = (predict_one(zero, step) - predict_one(zero, -step)) / (2 * step)
    q, terminal = config.weights_in_state_order()
    rows, offsets = [], []
    selector = np.zeros((40, 10))
    selector[np.arange(40), np.minimum(np.arange(40), 9)] = 1.0
    z_free, z_forced = z0.copy(), np.zeros((4, 10))
    for k in range(40):
        z_free = a @ z_free
        z_forced = a @ z_forced + np.outer(b, selector[k])
        w = np.sqrt(q if k + 1 < 40 else terminal)
        rows.append(w[:, None] * z_forced)
        offsets.append(w * z_free)
    rows.append(np.sqrt(0.01) * selector)
    offsets.append(np.zeros(40))
    difference = np.eye(10) - np.eye(10, k=-1)
    rows.append(np.sqrt(0.002) * difference)
    offsets.append(np.zeros(10))
    linear_moves = np.linalg.lstsq(np.vstack(rows), -np.concatenate(offsets), rcond=None)[0]
    assert result.cost_linear_start == pytest.approx(
        paper_cost(z0, linear_moves, 0.0, NOMINAL, config), rel=1e-6
    )
    assert result.cost_linear_start < result.cost_shifted_start
    # The shifted start is kept when it is the cheaper one.
    converged = result.moves
    again = CartPoleNMPC(NOMINAL, config).solve(z0, 0.0, None, converged)
    assert again.start == "shifted" and again.iterations <= 2


def test_reset_forgets_warm_start_and_previous_command():
    controller = CartPoleNMPC()
    observations = [np.array([0.1, 0.0, 0.0, 0.0]), np.array([0.08, -0.1, 0.01, 0.05])]
    first = [controller.act(z) for z in observations]
    controller.reset()
    assert controller.previous_command == 0.0 and controller.last_solve is None
    np.testing.assert_array_equal(controller.shifted_guess(), np.zeros(10))
    assert [controller.act(z) for z in observations] == first


def test_closed_loop_is_deterministic():
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    _, commands_a = closed_loop(CartPoleNMPC(), [0.1, 0, 0, 0], NOMINAL, 1.0, 0.0333, rng_a)
    _, commands_b = closed_loop(CartPoleNMPC(), [0.1, 0, 0, 0], NOMINAL, 1.0, 0.0333, rng_b)
    np.testing.assert_array_equal(commands_a, commands_b)


@pytest.mark.parametrize("actuator_tau", [None, NOMINAL.actuator_tau], ids=["ideal", "lagged"])
def test_closed_loop_stabilises_the_upright(actuator_tau):
    controller = CartPoleNMPC()
    states, _ = closed_loop(controller, [0.1, 0, 0, 0], NOMINAL, 8.0, actuator_tau)
    assert controller.last_solve.converged
    assert np.max(np.abs(states[:, 2])) < 0.01  # the pole stays within 0.6 deg
    # With the paper's weight order x is weighed 1 and xdot 20, so the cart creeps home
    # (time constant about 17 s) but steadily: x falls every second and never overshoots.
    x_each_second = states[::50, 0]
    assert np.all(np.diff(x_each_second) < 0) and np.all(x_each_second > 0)
    np.testing.assert_allclose(states[-1, 1:], 0.0, atol=5e-3)


def test_closed_loop_with_swapped_weights_returns_home():
    states, _ = closed_loop(
        CartPoleNMPC(config=NMPCConfig(weight_order="swapped")),
        [0.1, 0, 0, 0],
        NOMINAL,
        12.0,
        NOMINAL.actuator_tau,
    )
    # Weighing theta 20 and xdot 0.3 brings the cart back in decaying swings (period ~5.5 s).
    envelope = [np.max(np.abs(states[i : i + 150, 0])) for i in (75, 225, 375)]
    assert envelope[0] > envelope[1] > envelope[2]
    assert np.max(np.abs(states[-100:])) < 2e-3


def test_unpenalised_first_move_chatters():
    noise = [np.random.default_rng(3) for _ in range(2)]
    rates = []
    for config, rng in zip((NMPCConfig(), NMPCConfig(first_move_penalised=False)), noise):
        _, commands = closed_loop(
            CartPoleNMPC(config=config), [0.1, 0, 0, 0], NOMINAL, 4.0, NOMINAL.actuator_tau, rng
        )
        rates.append(np.mean(np.abs(np.diff(commands))))
    assert rates[1] > 2 * rates[0]


def test_describe_records_every_option():
    config = NMPCConfig(weight_order="swapped", initial_guess="robust")
    description = CartPoleNMPC(NOMINAL.replace(destabilizing_amplifier=2.0), config).describe()
    for field in dataclasses.fields(NMPCConfig):
        assert field.name in description
    assert description["weight_order"] == "swapped" and description["initial_guess"] == "robust"
    assert description["model_destabilizing_amplifier"] == 2.0
    assert description["state_weights"] == [1.0, 20.0, 0.3, 2.0]


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"weight_order": "xyz"}, "weight_order"),
        ({"initial_guess": "zero"}, "initial_guess"),
        ({"control_horizon": 50}, "control_horizon"),
        ({"prediction_horizon": 0}, "prediction_horizon"),
        ({"state_weights": (1.0, 2.0)}, "state_weights"),
        ({"control_dt": -0.02}, "control_dt"),
        ({"transcription": "collocation"}, "transcription"),
        ({"hessian": "exact"}, "hessian"),
    ],
)
def test_bad_configuration_is_rejected(changes, message):
    with pytest.raises(ValueError, match=message):
        NMPCConfig(**changes)


def test_bad_observation_and_reference_are_rejected():
    controller = CartPoleNMPC()
    with pytest.raises(ValueError, match="state"):
        controller.act(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="reference"):
        controller.act(np.zeros(4), reference=np.zeros(3))


def test_cache_builds_when_missing_rebuilds_when_stale_or_corrupt(tmp_path, monkeypatch):
    monkeypatch.setenv("MJCSD_CACHE", str(tmp_path))
    path = _nmpc_build.library_path()
    assert pathlib.Path(tmp_path) in path.parents and not path.exists()
    _nmpc_build.load_solver()
    assert path.exists()
    # Stale: any change to what goes into the build names a different library, built on demand.
    monkeypatch.setattr(
        _nmpc_build, "DRIVER_SOURCE", _nmpc_build.DRIVER_SOURCE + "\n/* changed */\n"
    )
    stale_path = _nmpc_build.library_path()
    assert stale_path != path and not stale_path.exists()
    _nmpc_build.load_solver()
    assert stale_path.exists()
    # Corrupt (e.g. a crash mid-copy by another tool): detected at load, rebuilt.
    monkeypatch.setattr(_nmpc_build, "DRIVER_SOURCE", _nmpc_build.DRIVER_SOURCE + "/* again */\n")
    corrupt_path = _nmpc_build.library_path()
    corrupt_path.write_bytes(b"not a shared library")
    library = _nmpc_build.load_solver()
    assert corrupt_path.stat().st_size > 1000 and hasattr(library, "mjcsd_nmpc_solve")
    assert not [name for name in os.listdir(tmp_path / "nmpc") if ".tmp" in name]


def test_the_model_and_the_driver_are_c_files_shipped_as_package_data():
    sources = importlib.resources.files("mjcsd.control")
    assert (sources / "nmpc_driver.c").read_text(encoding="utf-8") == _nmpc_build.DRIVER_SOURCE
    assert (sources / "nmpc_model.c").read_text(encoding="utf-8") == _nmpc_build.MODEL_SOURCE
    assert "int mjcsd_nmpc_solve(const MjcsdNmpcArguments *args)" in _nmpc_build.DRIVER_SOURCE
    assert _nmpc_build.solver_source() == _nmpc_build.MODEL_SOURCE + _nmpc_build.DRIVER_SOURCE
    table = tomllib.loads((pathlib.Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    patterns = table["tool"]["setuptools"]["package-data"]["mjcsd.control"]
    source_folder = pathlib.Path(_nmpc_build.__file__).parent
    shipped = {path for pattern in patterns for path in source_folder.glob(pattern)}
    assert {source_folder / "nmpc_driver.c", source_folder / "nmpc_model.c"} <= shipped


def test_the_solver_struct_matches_the_compiled_one_and_takes_every_field_by_name():
    # The ctypes Structure is read from the driver's field list; the compiled library's own
    # offsets and size (offsetof/sizeof as the C compiler laid the struct out) agree with it.
    library = _nmpc_build.load_solver()
    assert len(_nmpc_build.ARGUMENT_FIELDS) == 26
    assert library.mjcsd_nmpc_argument_layout().decode() == _nmpc_build._layout()
    assert [name for name, _ in _nmpc_build.SolveArguments._fields_] == [
        name for name, _ in _nmpc_build.ARGUMENT_FIELDS]
    # A call that forgets a field or names one the struct lacks is refused before C runs.
    with pytest.raises(TypeError, match=r"missing \['info'\], unknown \['infos'\]"):
        fields = {name: 0 for name, _ in _nmpc_build.ARGUMENT_FIELDS if name != "info"}
        _nmpc_build.solve(library, **fields, infos=0)


def test_a_library_whose_struct_differs_is_refused(tmp_path, monkeypatch):
    # The C struct changed (np a double) but the Structure was kept: the layouts disagree.
    monkeypatch.setenv("MJCSD_CACHE", str(tmp_path))
    widened = _nmpc_build.DRIVER_SOURCE.replace("X(int, np) ", "X(double, np) ", 1)
    assert widened != _nmpc_build.DRIVER_SOURCE
    monkeypatch.setattr(_nmpc_build, "DRIVER_SOURCE", widened)
    monkeypatch.setattr(_nmpc_build, "_loaded", {})
    with pytest.raises(RuntimeError, match="does not match SolveArguments"):
        _nmpc_build.load_solver()


def test_escape_mechanism_of_the_shifted_single_shooting_start():
    # At d = 2.5 with noise, single shooting from the shifted start converges (as IPOPT does from
    # there) to a distant optimum, a predicted swing-over, and the pole escapes; the robust
    # start and multiple shooting from the same shifted start keep it upright.
    parameters = NOMINAL.replace(destabilizing_amplifier=2.5)
    peaks = {}
    for config in (
        NMPCConfig(),
        NMPCConfig(initial_guess="robust"),
        NMPCConfig(transcription="multiple_shooting"),
    ):
        states, _ = closed_loop(
            CartPoleNMPC(parameters, config),
            [0.1, 0, 0, 0],
            parameters,
            1.5,
            parameters.actuator_tau,
            np.random.default_rng(0),
        )
        peaks[(config.initial_guess, config.transcription)] = np.max(np.abs(states[:, 2]))
    assert peaks[("shifted", "single_shooting")] > np.pi / 2
    assert peaks[("robust", "single_shooting")] < 0.05
    assert peaks[("shifted", "multiple_shooting")] < 0.05


def test_concurrent_processes_build_one_valid_library(tmp_path):
    script = (
        "import numpy as np; from mjcsd.control.nmpc import CartPoleNMPC; "
        "print(CartPoleNMPC().act(np.array([0.1, 0.0, 0.0, 0.0])))"
    )
    environment = {**os.environ, "MJCSD_CACHE": str(tmp_path)}
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", script],
            env=environment,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outputs = [process.communicate(timeout=120) for process in processes]
    assert all(process.returncode == 0 for process in processes), outputs
    commands = [float(out.strip()) for out, _ in outputs]
    assert commands[0] == commands[1] == CartPoleNMPC().act(np.array([0.1, 0.0, 0.0, 0.0]))
    assert [p.suffix for p in (tmp_path / "nmpc").iterdir()].count(".so") == 1


def _model_sample(library):
    """The compiled prediction model (nmpc_model.c): one controller sample of `substeps` RK4 steps,
    (z_next, A, B) with the Jacobians or z_next alone."""
    function = library.mjcsd_nmpc_model_sample
    pointer = ctypes.POINTER(ctypes.c_double)
    function.restype = None
    function.argtypes = [pointer, pointer, ctypes.c_double, ctypes.c_double, ctypes.c_int, pointer, pointer, pointer]

    def call(z, u, parameters, dt, substeps, jacobians=True):
        parameters, z = np.ascontiguousarray(parameters, dtype=float), np.ascontiguousarray(z, dtype=float)
        z_next, a, b = np.full(4, np.nan), np.full((4, 4), np.nan), np.full(4, np.nan)
        function(parameters.ctypes.data_as(pointer), z.ctypes.data_as(pointer), u, dt, substeps,
                 z_next.ctypes.data_as(pointer), a.ctypes.data_as(pointer) if jacobians else None,
                 b.ctypes.data_as(pointer) if jacobians else None)
        return (z_next, a, b) if jacobians else z_next
    return call


def _casadi_sample(step, z, u, parameters, dt, substeps):
    """The same sample by CasADi's automatic differentiation of `cartpole_dynamics` (`step`:
    `_nmpc_build.rk4_step_function()`): its RK4 step's Jacobians composed over the substeps by the
    chain rule."""
    z, a, b = np.asarray(z, dtype=float), np.eye(4), np.zeros(4)
    for _ in range(substeps):
        z_next, a_step, b_step = (np.asarray(value, dtype=float) for value in step(z, u, parameters, dt / substeps))
        a, b, z = a_step @ a, a_step @ b + b_step.ravel(), z_next.ravel()
    return z, a, b


def _random_samples(rng, count):
    """Model inputs over the states a solve meets: the pole near the upright and swinging over, slow
    and spinning (|thetadot| above 6 rad/s takes libm's sin and cos in every stage)."""
    for _ in range(count):
        z = rng.normal(0.0, [1.0, 3.0, 1.5, 10.0])
        yield z, float(rng.normal(0.0, 20.0)), float(rng.choice([0.02, 0.01, 0.04])), int(rng.choice([1, 2, 3]))


def test_the_compiled_model_and_its_jacobians_are_casadis_automatic_differentiation():
    # nmpc_model.c writes the RK4 steps and their sensitivities out by hand (one reciprocal a stage,
    # the stage angles' sine and cosine by angle addition): against CasADi's derivatives of the
    # paper's equations, and the state against the tests' own RK4 of the paper's equations.
    model = _model_sample(_nmpc_build.load_solver())
    step = _nmpc_build.rk4_step_function()
    parameters = [getattr(NOMINAL, name) for name in _nmpc_build.PARAMETER_NAMES]
    light = NOMINAL.replace(cart_mass=0.1, destabilizing_amplifier=3.0)
    rng = np.random.default_rng(5)
    for z, u, dt, substeps in _random_samples(rng, 1500):
        for p, values in ((NOMINAL, parameters), (light, [getattr(light, n) for n in _nmpc_build.PARAMETER_NAMES])):
            z_next, a, b = model(z, u, values, dt, substeps)
            reference = _casadi_sample(step, z, u, values, dt, substeps)
            for got, expected in zip((z_next, a, b), reference):
                np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * (1.0 + np.abs(expected).max()))
            paper = np.asarray(z, dtype=float)
            for _ in range(substeps):
                paper = rk4(paper, u, p, dt / substeps)
            np.testing.assert_allclose(z_next, paper, rtol=1e-12, atol=1e-12)
            assert a[0, 0] == 1.0 and not a[1:, 0].any()  # the cart position enters no right-hand side


def test_the_stage_angles_sine_and_cosine_are_as_accurate_as_the_terms_they_sum():
    # Three of an RK4 step's four stages take sin and cos of theta + delta by angle addition and
    # Taylor series of delta (|delta| <= 1/16).  Against the long-double sine of the exact sum: within
    # 3 units in the last place of the larger term (|sin theta| or |delta|), and never worse than
    # libm's sine of the rounded stage angle theta + delta (what the step would take otherwise).
    function = _nmpc_build.load_solver().mjcsd_nmpc_sin_cos_shifted
    rng = np.random.default_rng(7)
    theta = np.concatenate([rng.uniform(-0.3, 0.3, 50_000), rng.uniform(-40.0, 40.0, 50_000)])
    delta = rng.uniform(-0.08, 0.08, theta.size)
    s, c, done = np.zeros_like(theta), np.zeros_like(theta), np.zeros(theta.size, dtype=np.intc)
    pointer = ctypes.POINTER(ctypes.c_double)
    function(ctypes.c_int(theta.size), theta.ctypes.data_as(pointer), delta.ctypes.data_as(pointer),
             s.ctypes.data_as(pointer), c.ctypes.data_as(pointer), done.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
    assert np.array_equal(done == 1, np.abs(delta) <= 0.0625)
    shifted = done == 1
    exact_angle = theta.astype(np.longdouble) + delta.astype(np.longdouble)
    for got, f in ((s, np.sin), (c, np.cos)):
        exact = f(exact_angle).astype(float)
        error = np.abs(got - exact)[shifted]
        term = np.maximum(np.abs(f(theta)), np.abs(delta))[shifted]
        assert (error / np.spacing(term)).max() <= 3.0
        assert error.max() <= np.abs(f(theta + delta) - exact)[shifted].max()


def test_the_models_state_is_the_same_to_the_bit_with_its_jacobians_and_without():
    # The line search's cost evaluations skip the Jacobians; the iterations are those of the points
    # with them only if both give the same z_next, bit for bit (and contraction is off in the build).
    model = _model_sample(_nmpc_build.load_solver())
    parameters = [getattr(NOMINAL, name) for name in _nmpc_build.PARAMETER_NAMES]
    assert "-ffp-contract=off" in _nmpc_build.compile_flags()
    for z, u, dt, substeps in _random_samples(np.random.default_rng(6), 3000):
        assert np.array_equal(model(z, u, parameters, dt, substeps, jacobians=False),
                              model(z, u, parameters, dt, substeps)[0])


def _recorded_problems(count):
    """`count` solver inputs met in closed loop (nominal and falling-pole conditions)."""
    problems = []
    for parameters, z0 in ((NOMINAL, [0.1, 0.0, 0.05, 0.0]), (NOMINAL.replace(destabilizing_amplifier=3.0), [0.1, 0.0, 0.0, 0.0])):
        controller = CartPoleNMPC(parameters)
        z = np.array(z0)
        for _ in range(count // 2):
            problems.append((controller, z.copy(), controller.previous_command, controller.shifted_guess()))
            u = controller.act(z)
            for _ in range(2):
                z = rk4(z, u, parameters, 0.01)
    return problems


@pytest.mark.skipif("-mavx2" not in _nmpc_build.compile_flags(), reason="this CPU has no AVX2: only one build")
def test_the_avx2_build_gives_the_same_solves_to_the_bit(tmp_path):
    # AVX2 is chosen for speed only: with contraction off, vector lanes round as scalars do, so the
    # library built without it must give every solve's outputs bit for bit.
    source = _nmpc_build.solver_source()
    plain = tmp_path / "plain.so"
    _nmpc_build.compile_library(source, plain, tuple(f for f in _nmpc_build.compile_flags() if f != "-mavx2"))
    libraries = (_nmpc_build.load_solver(), _nmpc_build._bind(ctypes.CDLL(str(plain))))
    for controller, z, previous, guess in _recorded_problems(60):
        outputs = []
        for library in libraries:
            controller._call._function = library.mjcsd_nmpc_solve
            result = controller.solve(z, previous, None, guess)
            outputs.append((result.moves.tobytes(), result.predicted_states.tobytes(), result.iterations, result.cost))
        controller._call._function = libraries[0].mjcsd_nmpc_solve
        assert outputs[0] == outputs[1]
