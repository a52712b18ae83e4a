"""The compiled INDI kernel (`mjcsd.control.indi_kernel`) against its reference, the Python
`CascadedINDI`: random measurement and reference sequences (filters carrying state, both
allocations and their saturated branches, both specific-force sources, the tilt limit), the
allocations on their own, filter overrides, closed-loop MuJoCo flights with the controller
swapped, bad input, and numba's on-disk cache."""

import dataclasses
import itertools
import json
import math
import os
import subprocess
import sys
import textwrap

import numba
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mjcsd.control import indi_kernel
from mjcsd.control.indi import CascadedINDI, INDIConfig, NonFiniteMeasurement, butterworth_lowpass
from mjcsd.control.indi_kernel import (MEASUREMENT_SIZE, REFERENCE_SIZE, STATUS_BAD_LENGTH,
                                       STATUS_NONFINITE_MEASUREMENT, STATUS_NONFINITE_REFERENCE,
                                       STATUS_OK, CompiledINDI, indi_step, new_indi_state, pack_indi)
from mjcsd.studies.quadrotor.run import build_flight, fly_built
from mjcsd.tasks.quadrotor import FlightConfig
from mjcsd.parameters.quadrotor import (QuadrotorMeasurement, QuadrotorParameters,
                                        RotorLimits)
from mjcsd.trajectories import TrajectorySample

from _package_copy import script_runner

PARAMETERS = QuadrotorParameters()
LIMITS = RotorLimits()
RTOL = 1e-12  # the contract: equal to the Python class to 1e-12 relative (bit-equal here)


def random_inputs(rng, t, saturating):
    """A measurement and reference anywhere in the flight envelope, or (`saturating`) far past it:
    large tilts and rates, rotors near and past their limits, and demands the rotors cannot meet."""
    scale = 6.0 if saturating else 1.0
    if rng.random() < 0.3:
        rotation = Rotation.random(random_state=rng.integers(2**31)).as_matrix()  # any attitude
    else:
        rotation = Rotation.from_rotvec(rng.normal(0.0, 0.3, 3)).as_matrix()
    omega = rng.uniform(0.8 * LIMITS.omega_min, 1.1 * LIMITS.omega_max, 4) if saturating else \
        rng.uniform(900.0, 1300.0, 4)
    measurement = QuadrotorMeasurement(
        time=t, position=rng.normal(0.0, scale, 3), velocity=rng.normal(0.0, scale, 3),
        rotation=rotation, euler=np.zeros(3), body_rates=rng.normal(0.0, 2.0 * scale, 3),
        rotor_speeds=omega)
    reference = TrajectorySample(
        position=rng.normal(0.0, scale, 3), velocity=rng.normal(0.0, scale, 3),
        acceleration=rng.normal(0.0, 3.0 * scale, 3), jerk=rng.normal(0.0, 10.0 * scale, 3),
        yaw=float(rng.uniform(-4.0, 4.0)), yaw_rate=float(rng.normal(0.0, scale)))
    return measurement, reference


def assert_last_equal(compiled, python):
    assert compiled.keys() == python.keys()
    for key, value in python.items():
        np.testing.assert_allclose(compiled[key], value, rtol=RTOL, atol=0, err_msg=key)


CONFIGS = [INDIConfig(allocation=allocation, specific_force_source=source, rate_feedforward=feedforward)
           for allocation, source, feedforward in itertools.product(
               ("yaw-last", "least-squares"), ("velocity", "rotor-model"), (True, False))]


@pytest.mark.parametrize("config", CONFIGS,
                         ids=lambda c: f"{c.allocation}-{c.specific_force_source}-ff{int(c.rate_feedforward)}")
def test_random_sequences_equal_the_python_controller(config):
    """Sequences of calls (the filters carry state from call to call, with a reset midway),
    mixing flight-envelope and saturating inputs; commands and diagnostics agree to 1e-12."""
    rng = np.random.default_rng(9)
    python = CascadedINDI(PARAMETERS, LIMITS, config)
    compiled = CompiledINDI(PARAMETERS, LIMITS, config)
    u_min, u_max = LIMITS.omega_min**2, LIMITS.omega_max**2
    unsaturated_out_of_bounds = tilt_limited = bound_rotors = 0
    steps = 400
    for k in range(steps):
        if k == steps // 2:
            python.reset()
            compiled.reset()
            assert compiled.last == {}
        measurement, reference = random_inputs(rng, k / 250.0, saturating=k % 2 == 1)
        expected = python.act(measurement, reference, measurement.time)
        got = compiled.act(measurement, reference, measurement.time)
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=0)
        assert_last_equal(compiled.last, python.last)
        # Which branches this call took, from the Python class' own diagnostics.
        last = python.last
        exact = np.linalg.inv(np.vstack([np.full(4, PARAMETERS.thrust_coefficient),
                                         PARAMETERS.torque_effectiveness()])) @ \
            np.array([last["thrust"], *last["torque"]])
        unsaturated_out_of_bounds += bool(exact.min() < u_min or exact.max() > u_max)
        tilt = math.degrees(math.acos(min(1.0, last["thrust_axis"][2])))
        tilt_limited += abs(tilt - config.max_tilt_deg) < 1e-6
        bound_rotors += int(np.sum(np.isclose(expected**2, u_min, rtol=1e-12)
                                   | np.isclose(expected**2, u_max, rtol=1e-12)))
    # The saturated branches were exercised, not just the exact G^-1 solution.
    assert unsaturated_out_of_bounds > steps // 4
    assert tilt_limited > steps // 10
    assert bound_rotors > steps // 4


def test_hypot_equals_pythons():
    """The kernel's hypot (the tilt limit's horizontal force) against CPython's math.hypot."""
    rng = np.random.default_rng(1)
    n = 100_000
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-30, 30, n)
    y = rng.normal(size=n) * 10.0 ** rng.uniform(-30, 30, n)
    special = [0.0, -0.0, 1.0, -3.0, 1e-300, 3e-305, 1e300, 1.7e308, math.inf, -math.inf]
    pairs = list(zip(x.tolist(), y.tolist())) + list(itertools.product(special, repeat=2))
    for a, b in pairs:
        assert indi_kernel.hypot(a, b) == math.hypot(a, b), (a, b)
    assert math.isnan(indi_kernel.hypot(math.nan, 1.0)) and indi_kernel.hypot(math.nan, math.inf) == math.inf


def test_tilt_prioritised_error_equals_the_python_function():
    """The attitude error on random attitude pairs, tilt errors up to 180 deg included."""
    from mjcsd.control.indi import tilt_prioritised_error
    rng = np.random.default_rng(2)
    flip = Rotation.from_rotvec([math.pi, 0.0, 0.0]).as_matrix()  # a 180 deg tilt error
    for k in range(3000):
        rotation = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
        desired = (rotation @ flip if k % 100 == 0 else
                   Rotation.random(random_state=rng.integers(2**31)).as_matrix())
        expected = tilt_prioritised_error(rotation, desired)
        got = indi_kernel._tilt_prioritised_error(rotation.ravel(), desired.ravel())
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=1e-15)


@pytest.mark.parametrize("allocation", ["yaw_last", "least_squares"])
def test_allocations_equal_the_python_allocations(allocation):
    """Demands from hover to far past the rotors' limits, through both classes' public methods."""
    rng = np.random.default_rng(3)
    python = CascadedINDI(PARAMETERS, LIMITS)
    compiled = CompiledINDI(PARAMETERS, LIMITS)
    weight = PARAMETERS.mass * PARAMETERS.gravity
    saturated = 0
    for _ in range(2000):
        thrust = weight * rng.uniform(-0.5, 5.0)
        torque = rng.normal(0.0, 1.0, 3) * np.array([0.05, 0.05, 0.01]) * rng.choice([0.1, 1.0, 10.0])
        expected = getattr(python, f"allocate_{allocation}")(thrust, torque)
        got = getattr(compiled, f"allocate_{allocation}")(thrust, torque)
        np.testing.assert_allclose(got, expected, rtol=RTOL, atol=0)
        saturated += bool(np.any(np.isclose(expected, LIMITS.omega_min**2, rtol=1e-12)
                                 | np.isclose(expected, LIMITS.omega_max**2, rtol=1e-12)))
    assert saturated > 500


def test_filter_overrides_reach_their_banks():
    """A Butterworth design handed in as coefficients behaves as the same cutoff set in the config
    (rate bank and force bank each, at another control rate)."""
    rate_hz, force_hz, control_hz = 35.0, 8.0, 500.0
    config = INDIConfig(angular_acceleration_cutoff_hz=rate_hz, specific_force_cutoff_hz=force_hz)
    python = CascadedINDI(PARAMETERS, LIMITS, config, 1.0 / control_hz)

    def coefficients(cutoff):
        b, a = butterworth_lowpass(cutoff, control_hz)
        return (b[0], b[1], b[2], a[1], a[2])

    compiled = CompiledINDI(PARAMETERS, LIMITS, INDIConfig(), 1.0 / control_hz,
                            rate_filter=coefficients(rate_hz), force_filter=coefficients(force_hz))
    assert compiled.describe()["rate_filter"] == pytest.approx(coefficients(rate_hz), rel=0)
    rng = np.random.default_rng(5)
    for k in range(200):
        measurement, reference = random_inputs(rng, k / control_hz, saturating=False)
        np.testing.assert_allclose(compiled.act(measurement, reference, 0.0),
                                   python.act(measurement, reference, 0.0), rtol=RTOL, atol=0)
        assert_last_equal(compiled.last, python.last)


@pytest.mark.parametrize("bad, message", [
    ((0.1, 0.2, 0.1, -0.5), "five"),
    ((0.1, 0.2, float("nan"), -0.5, 0.1), "finite"),
    ("abcde", "five numbers"),
    ((1.0, 0.0, 0.0, 0.0, -1.5), "stable"),
    ((0.3, 0.2, 0.2, -0.5, 0.1), "unit DC gain"),
])
def test_bad_filter_overrides_are_rejected(bad, message):
    with pytest.raises(ValueError, match=message):
        pack_indi(PARAMETERS, LIMITS, INDIConfig(), rate_filter=bad)
    with pytest.raises(ValueError, match="force_filter"):
        CompiledINDI(PARAMETERS, LIMITS, force_filter=bad)


def test_constructor_rejects_what_the_python_class_rejects():
    for args in [(None, LIMITS), (PARAMETERS, None), (PARAMETERS, LIMITS, "config"),
                 (PARAMETERS, LIMITS, INDIConfig(), -1.0), (PARAMETERS, LIMITS, INDIConfig(), math.nan)]:
        with pytest.raises(ValueError):
            CascadedINDI(*args)
        with pytest.raises(ValueError):
            CompiledINDI(*args)


# --- closed loop: MuJoCo flights with the controller swapped -------------------------------------

@pytest.mark.parametrize("config", [
    FlightConfig(trajectory="hover", duration_s=2.0),
    FlightConfig(trajectory="lemniscate", duration_s=3.0),
    FlightConfig(trajectory="lemniscate", duration_s=2.0, allocation="least-squares",
                 loss_of_effectiveness=0.5),
], ids=["hover", "lemniscate", "lemniscate-least-squares-loe50"])
def test_flights_with_the_compiled_controller_equal_the_python_flights(config):
    seed = 4
    python_record = fly_built(build_flight(config), seed)
    flight = build_flight(config)
    python_controller = flight.controller
    flight.controller = CompiledINDI(python_controller.parameters, python_controller.rotor_limits,
                                     python_controller.config, python_controller.control_dt)
    compiled_record = fly_built(flight, seed)
    assert compiled_record.outcome == python_record.outcome
    assert compiled_record.failure_time_s == python_record.failure_time_s
    assert compiled_record.time.shape == python_record.time.shape
    np.testing.assert_allclose(compiled_record.log["position_ned"], python_record.log["position_ned"],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(compiled_record.log["rotor_commands"],
                               python_record.log["rotor_commands"], rtol=1e-9, atol=0)
    np.testing.assert_allclose(compiled_record.ac1, python_record.ac1, rtol=0, atol=1e-9)


# --- bad input ------------------------------------------------------------------------------------

def hover_inputs():
    measurement = QuadrotorMeasurement(
        time=0.5, position=np.array([0.0, 0.0, -1.0]), velocity=np.zeros(3), rotation=np.eye(3),
        euler=np.zeros(3), body_rates=np.zeros(3), rotor_speeds=np.full(4, PARAMETERS.hover_rotor_speed()))
    reference = TrajectorySample(position=np.array([0.0, 0.0, -1.0]), velocity=np.zeros(3),
                                 acceleration=np.zeros(3), jerk=np.zeros(3))
    return measurement, reference


@pytest.mark.parametrize("field", ["position", "velocity", "rotation", "body_rates", "rotor_speeds"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_measurement(field, value):
    measurement, reference = hover_inputs()
    getattr(measurement, field).flat[0] = value
    controller = CompiledINDI(PARAMETERS, LIMITS)
    before = controller.state.copy()
    with pytest.raises(NonFiniteMeasurement, match="t=0.5"):
        controller.act(measurement, reference, 0.5)
    np.testing.assert_array_equal(controller.state, before)  # nothing remembered of the bad call
    # The kernel itself: status 1, the command left as it was; the measurement wins over a bad reference.
    packed_measurement = np.zeros(MEASUREMENT_SIZE)
    packed_measurement[indi_kernel.M_ROTATION:indi_kernel.M_ROTATION + 9] = np.eye(3).ravel()
    packed_measurement[indi_kernel.M_ROTOR_SPEEDS:indi_kernel.M_ROTOR_SPEEDS + 4] = 1000.0
    packed_measurement[{"position": indi_kernel.M_POSITION, "velocity": indi_kernel.M_VELOCITY,
                        "rotation": indi_kernel.M_ROTATION, "body_rates": indi_kernel.M_BODY_RATES,
                        "rotor_speeds": indi_kernel.M_ROTOR_SPEEDS}[field]] = value
    command = np.full(4, 7.0)
    reference_vector = np.full(REFERENCE_SIZE, math.nan)
    assert indi_step(controller.params, controller.state, packed_measurement, reference_vector,
                     command) == STATUS_NONFINITE_MEASUREMENT
    np.testing.assert_array_equal(command, 7.0)


@pytest.mark.parametrize("field", ["position", "velocity", "acceleration", "jerk", "yaw", "yaw_rate"])
def test_non_finite_reference(field):
    measurement, reference = hover_inputs()
    if field in ("yaw", "yaw_rate"):
        reference = dataclasses.replace(reference, **{field: math.nan})
    else:
        getattr(reference, field)[1] = -math.inf
    controller = CompiledINDI(PARAMETERS, LIMITS)
    with pytest.raises(ValueError, match="reference holds NaN or inf") as raised:
        controller.act(measurement, reference, 0.0)
    assert not isinstance(raised.value, NonFiniteMeasurement)
    assert indi_step(controller.params, controller.state, np.ones(MEASUREMENT_SIZE),
                     np.full(REFERENCE_SIZE, math.nan), np.empty(4)) == STATUS_NONFINITE_REFERENCE


@pytest.mark.parametrize("name, value", [
    ("measurement.position", np.zeros(2)),
    ("measurement.rotation", np.eye(3).ravel()),
    ("measurement.rotor_speeds", np.ones((4, 1))),
    ("reference.velocity", np.zeros(4)),
    ("reference.jerk", 0.0),
])
def test_wrong_shapes_name_the_input(name, value):
    measurement, reference = hover_inputs()
    which, field = name.split(".")
    if which == "measurement":
        measurement = dataclasses.replace(measurement, **{field: value})
    else:
        reference = dataclasses.replace(reference, **{field: value})
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        CompiledINDI(PARAMETERS, LIMITS).act(measurement, reference, 0.0)
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):  # the same as the Python class
        CascadedINDI(PARAMETERS, LIMITS).act(measurement, reference, 0.0)


def test_kernel_rejects_wrong_lengths_and_new_state_checks_params():
    params = pack_indi(PARAMETERS, LIMITS)
    state = new_indi_state(params)
    good = (params, state, np.ones(MEASUREMENT_SIZE), np.zeros(REFERENCE_SIZE), np.empty(4))
    for position in range(5):
        arrays = list(good)
        arrays[position] = np.ones(arrays[position].size + 1)
        assert indi_step(*arrays) == STATUS_BAD_LENGTH
    with pytest.raises(ValueError, match="params must have shape"):
        new_indi_state(params[:-1])


def test_first_call_and_reset():
    """After reset the state is a fresh one (filters settle on the next call), as the Python class."""
    measurement, reference = hover_inputs()
    compiled = CompiledINDI(PARAMETERS, LIMITS)
    python = CascadedINDI(PARAMETERS, LIMITS)
    np.testing.assert_array_equal(compiled.state, new_indi_state(compiled.params))
    first = compiled.act(measurement, reference, 0.0)
    np.testing.assert_array_equal(first, python.act(measurement, reference, 0.0))
    # A steady craft at hover with settled filters asks for the hover thrust on every rotor.
    np.testing.assert_allclose(first, PARAMETERS.hover_rotor_speed(), rtol=1e-12)
    compiled.reset()
    np.testing.assert_array_equal(compiled.state, new_indi_state(compiled.params))
    describe = compiled.describe()
    assert json.loads(json.dumps(describe))["controller"] == "cascaded-indi"
    assert {k: v for k, v in describe.items() if k != "implementation"} == python.describe()


# --- numba's cache ------------------------------------------------------------------------------

def test_second_process_loads_the_kernel_from_the_cache():
    script = textwrap.dedent("""
        import json
        import numpy as np
        from mjcsd.control.indi_kernel import (MEASUREMENT_SIZE, REFERENCE_SIZE, indi_step,
                                               new_indi_state, pack_indi)
        from mjcsd.parameters.quadrotor import QuadrotorParameters, RotorLimits
        params = pack_indi(QuadrotorParameters(), RotorLimits())
        measurement = np.ones(MEASUREMENT_SIZE)
        status = indi_step(params, new_indi_state(params), measurement, np.zeros(REFERENCE_SIZE),
                           np.empty(4))
        stats = indi_step.stats
        print(json.dumps({"status": status, "hits": sum(stats.cache_hits.values()),
                          "misses": sum(stats.cache_misses.values())}))
    """)
    env = dict(os.environ)
    runs = [json.loads(subprocess.run([sys.executable, "-c", script], env=env, check=True,
                                      capture_output=True, text=True).stdout)
            for _ in range(2)]
    assert runs[1] == {"status": STATUS_OK, "hits": 1, "misses": 0}, runs


def test_a_change_in_a_file_the_kernel_compiles_in_reaches_every_cached_kernel(tmp_path):
    """numba keys a cached kernel on its own file only ("Caching"): on a copy of the package, with
    the cache warm, Shepperd's method in `mjcsd.maths.rotations` is changed (w <= 0 instead of w >= 0,
    which flips the sign of the yaw error); in the next process the compiled tilt error and the
    compiled cascade give the changed Python reference's numbers, not the cached old ones (the
    mechanism `test_every_cached_kernel_closes_over_the_digest_of_the_files_it_compiles_in` checks
    kernel by kernel)."""
    import shutil
    from pathlib import Path

    package = Path(__file__).resolve().parent.parent / "mjcsd"
    shutil.copytree(package, tmp_path / "mjcsd", ignore=shutil.ignore_patterns("__pycache__"))
    script = textwrap.dedent("""
        import json
        import numpy as np
        from scipy.spatial.transform import Rotation
        from mjcsd.control import indi, indi_kernel
        from mjcsd.parameters.quadrotor import QuadrotorMeasurement, QuadrotorParameters, RotorLimits
        from mjcsd.trajectories import TrajectorySample
        rotation = Rotation.from_euler("ZYX", [0.4, 0.1, -0.2]).as_matrix()
        desired = Rotation.from_euler("ZYX", [-0.3, 0.05, 0.1]).as_matrix()
        measurement = QuadrotorMeasurement(time=0.0, position=np.zeros(3), velocity=np.zeros(3),
                                           rotation=rotation, euler=np.zeros(3), body_rates=np.zeros(3),
                                           rotor_speeds=np.full(4, 1100.0))
        reference = TrajectorySample(position=np.zeros(3), velocity=np.zeros(3), acceleration=np.zeros(3),
                                     jerk=np.zeros(3), yaw=-0.3, yaw_rate=0.0)
        controllers = [cls(QuadrotorParameters(), RotorLimits())
                       for cls in (indi.CascadedINDI, indi_kernel.CompiledINDI)]
        stats = indi_kernel.indi_step.stats
        print(json.dumps({
            "tilt": [list(indi.tilt_prioritised_error(rotation, desired)),
                     list(indi_kernel._tilt_prioritised_error(rotation.ravel(), desired.ravel()))],
            "command": [c.act(measurement, reference, 0.0).tolist() for c in controllers],
            "hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values())}))
    """)
    run = script_runner(tmp_path, script)

    first = run()
    assert run() == {**first, "hits": 1, "misses": 0}  # from the cache
    shepperd = tmp_path / "mjcsd" / "maths" / "rotations.py"
    text = shepperd.read_text()
    assert text.count("    if w < 0.0:\n") == 1
    shepperd.write_text(text.replace("    if w < 0.0:\n", "    if w > 0.0:\n"))
    changed = run()
    assert changed["misses"] == 1
    for old, new in ((first["tilt"], changed["tilt"]), (first["command"], changed["command"])):
        np.testing.assert_allclose(new[1], new[0], rtol=RTOL, atol=1e-15)  # compiled = the changed reference
        assert not np.allclose(new[0], old[0], rtol=1e-6)  # ... which the change did change
    assert changed["tilt"][0][2] == pytest.approx(-first["tilt"][0][2])
    # ... and a change to a kernel two calls down (the biquads of `indi_numerics`, which `indi_step`
    # calls; the Python reference keeps its own) changes the compiled commands.
    numerics = tmp_path / "mjcsd" / "control" / "indi_numerics.py"
    text = numerics.read_text()
    assert text.count("        y[i] = out\n") == 1
    numerics.write_text(text.replace("        y[i] = out\n", "        y[i] = 2.0 * out\n"))
    doubled = run()
    assert doubled["misses"] == 1 and doubled["command"][0] == changed["command"][0]
    assert not np.allclose(doubled["command"][1], changed["command"][1], rtol=1e-6)


def _foreign_modules(module):
    """The mjcsd modules whose names (kernels, intrinsics, constants) the numba kernels defined in
    `module` use: those its top-level ``from mjcsd... import`` statements name, and those of the
    kernels compiled from another module's function (`indi_cascade._quaternion_of_rotation`)."""
    import ast
    from pathlib import Path

    imported = {}
    for node in ast.parse(Path(module.__file__).read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.module.startswith("mjcsd"):
            for alias in node.names:
                imported[alias.asname or alias.name] = node.module
    used = set()
    for value in vars(module).values():
        if isinstance(value, numba.core.dispatcher.Dispatcher) and value.py_func.__module__ == module.__name__:
            for name in value.py_func.__code__.co_names:
                if name in imported:
                    used.add(sys.modules[imported[name]])
                elif isinstance(vars(module).get(name), numba.core.dispatcher.Dispatcher):
                    used.add(sys.modules[vars(module)[name].py_func.__module__])
    return used - {module}


def test_every_cached_kernel_closes_over_the_digest_of_the_files_it_compiles_in():
    """numba keys a cached kernel on its own file only ("Caching"): every kernel of the INDI kernel's
    modules that uses another file's names is a closure over the digest of every file it compiles
    in, callees' callees included (`_CALLEE_MODULES`); `indi_numerics` uses only its own."""
    from mjcsd.control import indi_allocation, indi_cascade, indi_numerics, indi_packing
    from mjcsd.maths._jit import source_digest

    assert _foreign_modules(indi_numerics) == set() and _foreign_modules(indi_packing) == set()
    for module in (indi_allocation, indi_cascade):
        required = set()
        for foreign in _foreign_modules(module):
            required |= {foreign, *getattr(foreign, "_CALLEE_MODULES", ())}
        assert required <= set(module._CALLEE_MODULES), module.__name__
        assert module._CALLEE_DIGEST == source_digest(*module._CALLEE_MODULES)
        cached = [value for value in vars(module).values()
                  if isinstance(value, numba.core.dispatcher.Dispatcher)
                  and value.py_func.__module__ == module.__name__ and type(value._cache).__name__ != "NullCache"]
        assert cached, module.__name__
        for kernel in cached:
            code = kernel.py_func.__code__
            assert code.co_freevars == ("callee_digest",), kernel.py_func.__qualname__
            assert kernel.py_func.__closure__[0].cell_contents == module._CALLEE_DIGEST
    assert set(indi_kernel.KERNEL_MODULES) == {indi_cascade, *indi_cascade._CALLEE_MODULES}


def test_source_digest_is_the_hash_of_every_file_the_kernel_compiles_in():
    import hashlib
    from pathlib import Path

    from mjcsd.maths import rotations
    from mjcsd.control import indi_allocation, indi_cascade, indi_numerics, indi_packing
    assert indi_kernel.KERNEL_MODULES == (indi_packing, indi_numerics, indi_allocation, indi_cascade, rotations)
    assert indi_kernel.KERNEL_SOURCE_DIGEST == hashlib.sha256(
        b"".join(Path(module.__file__).read_bytes() for module in indi_kernel.KERNEL_MODULES)).hexdigest()


def test_without_numba_the_import_error_says_so_and_the_python_controller_works():
    script = textwrap.dedent("""
        import sys
        sys.modules["numba"] = None  # as if numba were not installed
        from mjcsd.control.indi import CascadedINDI
        from mjcsd.parameters.quadrotor import QuadrotorParameters, RotorLimits
        CascadedINDI(QuadrotorParameters(), RotorLimits())
        try:
            import mjcsd.control.indi_kernel
        except ImportError as error:
            print(error)
    """)
    result = subprocess.run([sys.executable, "-c", script], check=True, capture_output=True, text=True)
    assert "needs numba" in result.stdout and "CascadedINDI works without it" in result.stdout
