"""`run_compiled_episode`: one cart-pole episode under the NMPC through a compiled loop.

The loop of `mjcsd.episode.run_episode` for a `CartPolePlant`, a `CartPoleNMPC` and a
`CartPoleTask`, in one numba kernel: every 100 Hz step it applies the held command, calls
MuJoCo's `mj_step` (RK4, the "filter" actuator integrated with the state), takes the noisy
measurement, checks the numerics and the escape and logs the row; every `CONTROL_HOLD_STEPS`
steps it calls the compiled NMPC (`mjcsd_nmpc_solve`) on the delayed measurement with the
shifted warm start, as `CartPoleNMPC.act` does.  Python prepares what the kernel needs (the
plant's model and data reset as `CartPolePlant.reset` does, every measurement's noise drawn up
front, the solver's argument struct bound to arrays the kernel writes) and turns the kernel's
arrays into the `EpisodeRecord` that `run_episode` gives for the same run, to the bit
(tests/test_cartpole_loop.py): the arithmetic is the same, operation for operation.

The noise: the plant draws 4 standard normals at reset and 4 after every step from
`np.random.default_rng(seed)`; a Generator's normals do not depend on how they are batched, so
drawing them at once gives the same numbers in the same order.  The delay: the controller sees
the measurement `measurement_delay` steps old, the first measurement standing in before there
is one (the plant's deque).  Runs the kernel cannot fly (a parameter drift, an episode
monitor, a controller other than `CartPoleNMPC`) are refused with ValueError; numba missing
raises `CompiledLoopUnavailable` (run `run_episode`).  MuJoCo's `mj_step` and the NMPC's
C function are called by symbol name (`mjcsd.flight._mujoco`), so the kernel is cached on disk.
"""

from __future__ import annotations

import ctypes
import math
import threading
import time as _time

import numpy as np

from mjcsd.control import _nmpc_build
from mjcsd.control.nmpc import CartPoleNMPC
from mjcsd.episode import DIVERGED, EpisodeRecord, _indicator
from mjcsd.flight._jit import NUMBA_AVAILABLE, compiled_loop_unavailable, njit
from mjcsd.maths._jit import source_digest
from mjcsd.systems.cartpole import _NUMERIC_WARNINGS, CARTPOLE_INDICATOR, ESCAPED, CartPolePlant, CartPoleTask

# Outcome codes of the kernel.
RAN = 0  # to the end, or stopped at the escape (see `escaped_row`)
DIVERGED_COMMAND = 1  # the NMPC returned a non-finite command
DIVERGED_PLANT = 2  # NaN/inf in the state or a MuJoCo numerical warning

_INFO_ITERATIONS = _nmpc_build.INFO_FIELDS.index("iterations")
_INFO_CONVERGED = _nmpc_build.INFO_FIELDS.index("converged")
_INFO_SOLVE_TIME = _nmpc_build.INFO_FIELDS.index("solve_time_s")
# numba keys a cached kernel on its own file only: `run_kernel` compiles in the three `_INFO_*`
# indices above, which `_nmpc_build.INFO_FIELDS` decides, so it closes over that file's digest and a
# change there recompiles it (`mjcsd.control.indi_kernel`, "Caching").
_CALLEE_DIGEST = source_digest(_nmpc_build)

_NMPC_LOCK = threading.Lock()
_nmpc_solve = None  # the ExternalFunction, once the library is loaded for LLVM


class CompiledLoopUnavailable(RuntimeError):
    """The compiled cart-pole loop cannot run here (numba missing or a library not bindable)."""


def _bind_nmpc_solve() -> None:
    """Make the process's LLVM linker resolve `mjcsd_nmpc_solve` in the solver library the
    controllers load (`_nmpc_build.load_solver`), for the kernel's external call."""
    global _nmpc_solve
    with _NMPC_LOCK:
        if _nmpc_solve is not None:
            return
        import llvmlite.binding as llvm

        llvm.load_library_permanently(_nmpc_build.load_solver()._name)
        _nmpc_solve = True


if NUMBA_AVAILABLE:
    from numba import types as _types

    _solve_external = _types.ExternalFunction("mjcsd_nmpc_solve", _types.intc(_types.uintp))
else:  # pragma: no cover - exercised only without numba
    _solve_external = None

from mjcsd.flight._mujoco import mj_step  # noqa: E402  (numba's binding of MuJoCo, after _jit)


@njit
def _measure(qpos, qvel, indices, sigmas, noise_row, out):
    """z = [x, xdot, theta, thetadot] + sigma * noise, as `CartPolePlant._measure`."""
    out[0] = qpos[indices[0]] + sigmas[0] * noise_row[0]
    out[1] = qvel[indices[1]] + sigmas[1] * noise_row[1]
    out[2] = qpos[indices[2]] + sigmas[2] * noise_row[2]
    out[3] = qvel[indices[3]] + sigmas[3] * noise_row[3]


@njit
def _numerics_ok(qpos, qvel, act, warnings, numeric_warnings) -> bool:
    """`CartPolePlant.numerics_ok`: no numerical warning, and qpos, qvel and act sum finite."""
    for w in numeric_warnings:
        if warnings[w] != 0:
            return False
    return math.isfinite(np.sum(qpos) + np.sum(qvel) + np.sum(act))


@njit
def _shifted_warm_start(first, multiple_shooting, u_init, u_out, nodes_init, nodes_out, have_nodes):
    """The shifted warm start of `CartPoleNMPC.act` from the last solve's `u_out` / `nodes_out`
    (zeros and no nodes at the first solve)."""
    if first:
        u_init[:] = 0.0
        have_nodes[0] = 0
        return
    nc, horizon_rows = u_init.shape[0], nodes_out.shape[0]
    for j in range(nc - 1):
        u_init[j] = u_out[j + 1]
    u_init[nc - 1] = u_out[nc - 1]
    if multiple_shooting:
        for r in range(horizon_rows - 1):
            nodes_init[r, :] = nodes_out[r + 1, :]
        nodes_init[horizon_rows - 1, :] = nodes_out[horizon_rows - 1, :]
    have_nodes[0] = 1


def _build_run_kernel(callee_digest):
    """`run_kernel`, a closure over `callee_digest` (`_CALLEE_DIGEST`)."""

    @njit
    def run_kernel(model_address, data_address, qpos, qvel, act, ctrl, warnings, numeric_warnings, indices,
                   sigmas, noise, measurements, flags, escape_angle, nmpc_address, z0, u_init, nodes_init, u_out,
                   nodes_out, info, u_prev, have_nodes, log_true, log_measured, log_observed, log_u_cmd, log_u_act,
                   log_qpos, solve_log, outcome_info):
        """The episode's steps; returns the number of logged rows.

        indices: slider q, slider v, hinge q, hinge v, actuator, activation address (-1: none).
        flags: steps, hold steps, measurement delay, stop at the escape (1/0), multiple shooting (1/0).
        measurements (steps + 1, 4): filled as the run goes (row 0 at the reset,
        given).  solve_log (solves, 3): iterations, converged, solve time [s] of each solve.
        outcome_info: code and step of a divergence before any escape (RAN, -1: none), row of the
        escape (-1: none), code and step of a divergence after the escape (RAN, -1: none), solves made.
        """
        callee_digest  # part of numba's cache key (`_CALLEE_DIGEST`)
        steps, hold, delay, stop_at_escape, multiple_shooting = flags[0], flags[1], flags[2], flags[3], flags[4]
        actuator, act_adr = indices[4], indices[5]
        command = 0.0
        solves = 0
        rows = 0
        escaped_row = -1
        outcome_info[0] = RAN
        outcome_info[1] = -1
        outcome_info[2] = -1
        outcome_info[3] = RAN
        outcome_info[4] = -1
        for k in range(steps):
            if k % hold == 0:
                observed = measurements[max(0, k - delay)]
                z0[:] = observed
                _shifted_warm_start(solves == 0, multiple_shooting, u_init, u_out, nodes_init, nodes_out, have_nodes)
                u_prev[0] = command
                _solve_external(nmpc_address)
                solve_log[solves, 0] = info[_INFO_ITERATIONS]
                solve_log[solves, 1] = info[_INFO_CONVERGED]
                solve_log[solves, 2] = info[_INFO_SOLVE_TIME]
                solves += 1
                command = u_out[0]
                if not math.isfinite(command):
                    first = 0 if escaped_row < 0 else 3
                    outcome_info[first] = DIVERGED_COMMAND
                    outcome_info[first + 1] = k
                    break
            ctrl[actuator] = command
            mj_step(model_address, data_address)
            _measure(qpos, qvel, indices, sigmas, noise[k], measurements[k + 1])
            if not _numerics_ok(qpos, qvel, act, warnings, numeric_warnings):
                first = 0 if escaped_row < 0 else 3
                outcome_info[first] = DIVERGED_PLANT
                outcome_info[first + 1] = k
                break
            log_true[rows, 0] = qpos[indices[0]]
            log_true[rows, 1] = qvel[indices[1]]
            log_true[rows, 2] = qpos[indices[2]]
            log_true[rows, 3] = qvel[indices[3]]
            log_measured[rows, :] = measurements[k + 1]
            log_observed[rows, :] = measurements[max(0, k + 1 - delay)]
            log_u_cmd[rows] = command
            log_u_act[rows] = act[act_adr] if act_adr >= 0 else ctrl[actuator]
            log_qpos[rows, :] = qpos
            rows += 1
            if escaped_row < 0 and abs(qpos[indices[2]]) >= escape_angle:
                escaped_row = rows - 1
                outcome_info[2] = escaped_row
                if stop_at_escape:
                    break
        outcome_info[5] = solves
        return rows

    return run_kernel


run_kernel = _build_run_kernel(_CALLEE_DIGEST)


class CompiledSolveLog:
    """What `mjcsd.studies.cartpole.run._SolveLog` keeps, from the kernel: per solve the time
    [s] (the C call's own, `NMPCSolve` measures it from Python), iterations, not converged."""

    def __init__(self, solve_log: np.ndarray) -> None:
        self.solve_times_s = solve_log[:, 2].tolist()
        self.iterations = [int(v) for v in solve_log[:, 0]]
        self.failed = [not bool(v) for v in solve_log[:, 1]]
        self.not_converged = int(sum(self.failed))


def _divergence_words(code: int, step: int, dt: float) -> str:
    """`run_episode`'s failure reason of a divergence at `step`."""
    if code == DIVERGED_COMMAND:
        return f"controller returned a non-finite command at t={step * dt:.3f} s"
    return "plant numerics failed (NaN or simulator warning)"


def _scalar_view(arguments, name: str, ctype):
    """A one-element numpy array over field `name` of the ctypes struct `arguments`."""
    field = getattr(type(arguments), name)
    return np.ctypeslib.as_array((ctype * 1).from_address(ctypes.addressof(arguments) + field.offset))


def run_compiled_episode(plant: CartPolePlant, controller: CartPoleNMPC, task: CartPoleTask, *,
                         duration_s: float, seed: int, hold_steps: int, metadata=None,
                         stop_on_failure: bool = True) -> tuple[EpisodeRecord, CompiledSolveLog]:
    """`run_episode(plant, controller, task, duration_s=..., seed=..., indicator=CARTPOLE_INDICATOR,
    hold_steps=..., metadata=..., stop_on_failure=...)` through the compiled loop: the same record
    (its `wall_time_s` apart), and the solve log.  The controller's memory is not touched (the
    kernel keeps the warm start); its solver arguments are used for the run."""
    started = _time.perf_counter()
    reason = compiled_loop_unavailable()
    if reason:
        raise CompiledLoopUnavailable(f"the compiled cart-pole loop is unavailable: {reason}; use run_episode")
    if not isinstance(plant, CartPolePlant) or not isinstance(controller, CartPoleNMPC) \
            or not isinstance(task, CartPoleTask):
        raise ValueError("the compiled cart-pole loop runs a CartPolePlant, a CartPoleNMPC and a CartPoleTask")
    if plant.drift is not None:
        raise ValueError("the compiled cart-pole loop has no parameter drift (use run_episode)")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be positive, got {duration_s!r}")
    if int(hold_steps) != hold_steps or hold_steps < 1:
        raise ValueError(f"hold_steps must be a whole number >= 1, got {hold_steps!r}")
    if int(seed) != seed or int(seed) < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if not isinstance(stop_on_failure, (bool, np.bool_)):
        raise ValueError(f"stop_on_failure must be True or False, got {stop_on_failure!r}")
    steps = int(round(duration_s / plant.control_dt))
    if steps < 1:
        raise ValueError(f"duration_s={duration_s} is shorter than one control step")
    _bind_nmpc_solve()

    rng = np.random.default_rng(int(seed))
    plant.reset(rng)  # the model's reset and the first measurement, as run_episode's
    controller.reset()
    measurements = np.empty((steps + 1, 4))
    measurements[0] = plant._measurements[-1]  # the reset's measurement
    noise = rng.standard_normal(steps * 4).reshape(steps, 4)
    model, data = plant.model, plant.data
    indices = np.array([plant._slider_q, plant._slider_v, plant._hinge_q, plant._hinge_v, plant._actuator,
                        plant._act_adr], dtype=np.int64)
    call = controller._call
    buffers = controller._buffers
    arguments = call.arguments
    solves = (steps + int(hold_steps) - 1) // int(hold_steps)
    config = controller.config
    flags = np.array([steps, int(hold_steps), plant.measurement_delay, 1 if stop_on_failure else 0,
                      1 if config.transcription == "multiple_shooting" else 0], dtype=np.int64)
    logs = {"z_true": np.empty((steps, 4)), "z_measured": np.empty((steps, 4)), "z_observed": np.empty((steps, 4)),
            "u_cmd": np.empty(steps), "u_act": np.empty(steps), "qpos": np.empty((steps, model.nq))}
    solve_log = np.zeros((solves, 3))
    outcome_info = np.zeros(6, dtype=np.int64)
    buffers["ref"][:] = 0.0  # the task's reference: None, the upright
    rows = run_kernel(
        model._address, data._address, data.qpos, data.qvel, data.act, data.ctrl, data.warning.number,
        np.asarray(_NUMERIC_WARNINGS, dtype=np.int64), indices, plant._sigmas, noise, measurements, flags,
        float(task.escape_angle_rad), call.address, buffers["z0"], buffers["u_init"], buffers["nodes_init"],
        buffers["u_out"], buffers["nodes_out"], buffers["info"], _scalar_view(arguments, "u_prev", ctypes.c_double),
        _scalar_view(arguments, "have_nodes", ctypes.c_int), logs["z_true"], logs["z_measured"], logs["z_observed"],
        logs["u_cmd"], logs["u_act"], logs["qpos"], solve_log, outcome_info)
    code, diverged_step, escaped_row, after_code, after_step, made = (int(v) for v in outcome_info)

    dt = plant.control_dt
    outcome, failure_time, reason = task.nominal_outcome, None, None
    extra = {} if stop_on_failure else {"continued_after_failure": True}
    if code != RAN:  # a divergence before any escape (run_episode's wording)
        outcome, failure_time, reason = DIVERGED, (diverged_step + 1) * dt, _divergence_words(code, diverged_step, dt)
    elif escaped_row >= 0:
        outcome, failure_time, reason = ESCAPED, (escaped_row + 1) * dt, ESCAPED  # the task's failure()
        if after_code != RAN:
            extra.update(diverged_after_failure_s=(after_step + 1) * dt,
                         divergence_after_failure=_divergence_words(after_code, after_step, dt))
    log = {name: values[:rows] for name, values in logs.items()}
    signal = log["u_act"].reshape(rows, 1)
    record = EpisodeRecord(
        outcome=outcome, nominal_outcome=task.nominal_outcome, failure_time_s=failure_time, failure_reason=reason,
        time=dt * np.arange(1, rows + 1), log=log if rows else {}, monitored=signal, ac1=_indicator(signal, CARTPOLE_INDICATOR),
        indicator=CARTPOLE_INDICATOR, seed=int(seed), duration_s=float(duration_s),
        wall_time_s=_time.perf_counter() - started, metadata={**dict(metadata or {}), **extra})
    return record, CompiledSolveLog(solve_log[:made])
