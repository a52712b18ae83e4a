"""Builds, caches and loads the compiled cart-pole NMPC solver.

Two C files shipped beside this module as package data make one translation unit: the prediction
model `nmpc_model.c` (RK4 steps of the paper's cart-pole equations, eq. cartpole with the
destabilising amplifier d, Section III-A, with their sensitivities, written out by hand and
tested against CasADi's automatic differentiation of `cartpole_dynamics`, the expression the
IPOPT reference solves), then the Gauss-Newton driver `nmpc_driver.c`.  It is compiled once with
the system C compiler into a shared library.  The library
lives in a cache folder outside git (``$MJCSD_CACHE`` or ``~/.cache/mjcsd``), named by a hash of
everything that goes into it (the sources, compiler and flags), so it is rebuilt
automatically when missing or stale; builds go to a temporary file that is moved into place
with `os.replace`, so concurrent processes never see a half-written library.  Without a C
compiler it raises `RuntimeError` (no slow fallback: sweeps would silently take 20x longer).

A solve is one foreign call, `mjcsd_nmpc_solve(const MjcsdNmpcArguments *)`.  The struct's fields
are written once, in the driver's `MJCSD_NMPC_ARGUMENTS` list; `SolveArguments` (a
`ctypes.Structure`) is built from that list as read from the C file, and a loaded library's
own account of the layout (`mjcsd_nmpc_argument_layout`) must match it before it is used.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import importlib.resources
import os
import pathlib
import platform
import re
import shutil
import subprocess
import tempfile
import threading

import casadi
import numpy as np

_SOURCES = importlib.resources.files("mjcsd.control")
MODEL_SOURCE = (_SOURCES / "nmpc_model.c").read_text(encoding="utf-8")
DRIVER_SOURCE = (_SOURCES / "nmpc_driver.c").read_text(encoding="utf-8")

STATE_SIZE = 4  # z = [x, xdot, theta, thetadot]
PARAMETER_NAMES = (
    "cart_mass",
    "pole_mass",
    "pole_length",
    "pole_inertia",
    "pole_damping",
    "cart_friction",
    "gravity",
    "destabilizing_amplifier",
)
INFO_FIELDS = (
    "iterations",
    "converged",
    "cost",
    "start_linear",
    "cost_shifted_start",
    "cost_linear_start",
    "gradient_norm",
    "last_step_norm",
    "status",
    "defect_max",
    "solve_time_s",  # [s] the C call's own wall time (what a compiled loop records)
)
STATUS_MESSAGES = {
    0: "converged",
    1: "maximum number of iterations reached",
    2: "line search failed",
    3: "Gauss-Newton matrix not positive definite",
    4: "non-finite cost",
    5: "out of memory",
    6: "stalled at round-off (converged as far as double precision allows)",
}
# No floating-point contraction: the model's state path must round alike with its sensitivities
# and without them (nmpc_model.c), and alike on every machine.  With contraction off and no
# -ffast-math, vector instructions round each lane as the scalar ones would, so the instruction set
# chosen below changes the speed, not the numbers (tests/test_nmpc.py builds both and compares).
BASE_COMPILE_FLAGS = ("-O3", "-ffp-contract=off", "-fPIC", "-shared")


def _cpu_flags() -> frozenset[str]:
    """The running CPU's feature flags (Linux's /proc/cpuinfo; empty elsewhere)."""
    try:
        text = pathlib.Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return frozenset()
    match = re.search(r"^flags\s*:(.*)$", text, re.MULTILINE)
    return frozenset(match.group(1).split()) if match else frozenset()


@functools.lru_cache(maxsize=1)
def compile_flags() -> tuple[str, ...]:
    """The C compiler's flags: `BASE_COMPILE_FLAGS`, with AVX2 on an x86-64 CPU that has it (the
    model's sensitivity rows are four doubles, one AVX register: an iteration ~20 % faster).  The
    flags are part of the library's name, so a cache shared by machines of different CPUs holds
    one library for each kind and none runs where its instructions are missing."""
    avx2 = platform.machine().lower() in {"x86_64", "amd64"} and "avx2" in _cpu_flags()
    return BASE_COMPILE_FLAGS + (("-mavx2",) if avx2 else ())


STEP_FUNCTION_NAME = "mjcsd_cartpole_rk4"

_load_lock = threading.Lock()
_loaded: dict[str, ctypes.CDLL] = {}


def cartpole_dynamics(state, force, parameters):
    """Right-hand side dz/dt of the paper's cart-pole (Section III-A, eq. cartpole with d).

    (M+m) xdd + m l cos(th) thdd = u - b xd + m l sin(th) thd^2
    m l cos(th) xdd + (I + m l^2) thdd = -c thd + m l g sin(th) d
    The 2x2 mass matrix is inverted in closed form (its determinant is positive: I > 0).
    `state` = [x, xdot, theta, thetadot] (theta = 0 upright), `force` = u [N],
    `parameters` in the order of `PARAMETER_NAMES`.  Works on CasADi symbols.
    """
    _, xdot, theta, thetadot = (state[i] for i in range(STATE_SIZE))
    cart_mass, pole_mass, length, inertia, pole_damping, cart_friction, gravity, amplifier = (
        parameters[i] for i in range(len(PARAMETER_NAMES))
    )
    sin_t, cos_t = casadi.sin(theta), casadi.cos(theta)
    coupling = pole_mass * length * cos_t
    translational = cart_mass + pole_mass
    rotational = inertia + pole_mass * length**2
    rhs_cart = force - cart_friction * xdot + pole_mass * length * sin_t * thetadot**2
    rhs_pole = -pole_damping * thetadot + pole_mass * length * gravity * sin_t * amplifier
    determinant = translational * rotational - coupling**2
    xddot = (rotational * rhs_cart - coupling * rhs_pole) / determinant
    thetaddot = (translational * rhs_pole - coupling * rhs_cart) / determinant
    return casadi.vertcat(xdot, xddot, thetadot, thetaddot)


def _rk4_expressions():
    """The symbols (z, u, parameters, h) and the expression of one RK4 step of the dynamics."""
    state = casadi.SX.sym("z", STATE_SIZE)
    force = casadi.SX.sym("u")
    parameters = casadi.SX.sym("parameters", len(PARAMETER_NAMES))
    step = casadi.SX.sym("h")
    k1 = cartpole_dynamics(state, force, parameters)
    k2 = cartpole_dynamics(state + step / 2 * k1, force, parameters)
    k3 = cartpole_dynamics(state + step / 2 * k2, force, parameters)
    k4 = cartpole_dynamics(state + step * k3, force, parameters)
    next_state = state + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return (state, force, parameters, step), next_state


def rk4_step_function() -> casadi.Function:
    """One classical RK4 step of `cartpole_dynamics` with the force held, and its Jacobians, by
    CasADi's automatic differentiation: the reference that the compiled model (`nmpc_model.c`,
    written out by hand for speed) is tested against.

    (z, u, parameters, h) -> (z_next, d z_next / d z (4x4), d z_next / d u (4x1)), dense.
    """
    inputs, next_state = _rk4_expressions()
    state, force = inputs[0], inputs[1]
    outputs = [
        next_state,
        casadi.densify(casadi.jacobian(next_state, state)),
        casadi.densify(casadi.jacobian(next_state, force)),
    ]
    return casadi.Function(STEP_FUNCTION_NAME, list(inputs), outputs, ["z", "u", "parameters", "h"],
                           ["z_next", "a", "b"])


def solver_source() -> str:
    """The complete C translation unit: the prediction model (`nmpc_model.c`), then the driver."""
    return MODEL_SOURCE + DRIVER_SOURCE


def cache_directory() -> pathlib.Path:
    """Where compiled solvers live: ``$MJCSD_CACHE/nmpc`` or ``~/.cache/mjcsd/nmpc``."""
    root = os.environ.get("MJCSD_CACHE")
    base = pathlib.Path(root) if root else pathlib.Path.home() / ".cache" / "mjcsd"
    return base / "nmpc"


def _compiler() -> str:
    compiler = os.environ.get("CC", "gcc")
    if shutil.which(compiler) is None:
        raise RuntimeError(
            f"the cart-pole NMPC needs a C compiler to build its solver; {compiler!r} was not "
            "found (install gcc or set CC)"
        )
    return compiler


def library_path(source: str | None = None) -> pathlib.Path:
    """Cache path of the library built from `source`; its name is the build's hash."""
    source = solver_source() if source is None else source
    key = "\n".join(
        [source, _compiler(), " ".join(compile_flags()), platform.machine()]
    )
    digest = hashlib.sha256(key.encode()).hexdigest()[:20]
    return cache_directory() / f"cartpole_nmpc_{digest}.so"


def compile_library(source: str, target: pathlib.Path, flags: tuple[str, ...] | None = None) -> None:
    """Compiles `source` into `target` atomically (temporary file, then `os.replace`), with
    `flags` (default `compile_flags()`)."""
    flags = compile_flags() if flags is None else flags
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, c_path = tempfile.mkstemp(suffix=".c", prefix=target.stem + ".", dir=target.parent)
    with os.fdopen(handle, "w") as file:
        file.write(source)
    so_path = c_path[:-2] + ".so.tmp"
    try:
        result = subprocess.run(
            [_compiler(), *flags, "-o", so_path, c_path, "-lm"],
            capture_output=True,
            text=True,
            check=False,
        )
        if result.returncode != 0:
            raise RuntimeError(f"compiling the NMPC solver failed: {result.stderr.strip()}")
        os.replace(so_path, target)
        os.replace(c_path, target.with_suffix(".c"))  # kept beside the library for inspection
    finally:
        for leftover in (c_path, so_path):
            if os.path.exists(leftover):
                os.remove(leftover)


_C_TYPES = {
    "int": ctypes.c_int,
    "double": ctypes.c_double,
    "const double *": ctypes.POINTER(ctypes.c_double),
    "double *": ctypes.POINTER(ctypes.c_double),
}


def argument_fields(source: str) -> tuple[tuple[str, str], ...]:
    """The (name, C type) of each `MjcsdNmpcArguments` field, in order, from the driver's source
    (its `MJCSD_NMPC_ARGUMENTS` list: one ``X(type, name)`` per field)."""
    match = re.search(r"^#define MJCSD_NMPC_ARGUMENTS\(X\)((?:.*\\\n)*.*)$", source, re.MULTILINE)
    if match is None:
        raise RuntimeError("the NMPC driver source has no MJCSD_NMPC_ARGUMENTS list")
    body = re.sub(r"/\*.*?\*/", " ", match.group(1))
    fields = tuple((name, " ".join(kind.split()))
                   for kind, name in re.findall(r"X\(\s*([^,()]+?)\s*,\s*(\w+)\s*\)", body))
    unknown = sorted({kind for _, kind in fields} - set(_C_TYPES))
    if not fields or unknown:
        raise RuntimeError(f"the NMPC driver's argument list is empty or has unknown types {unknown}")
    return fields


ARGUMENT_FIELDS = argument_fields(DRIVER_SOURCE)
_ARRAY_FIELDS = frozenset(name for name, kind in ARGUMENT_FIELDS if kind.endswith("*"))


class SolveArguments(ctypes.Structure):
    """The C struct `MjcsdNmpcArguments` (fields and order from the driver's source)."""

    _fields_ = [(name, _C_TYPES[kind]) for name, kind in ARGUMENT_FIELDS]


def _layout() -> str:
    """`SolveArguments`' layout in the format of the C `mjcsd_nmpc_argument_layout`."""
    lines = [f"{name} {getattr(SolveArguments, name).offset}" for name, _ in ARGUMENT_FIELDS]
    return "\n".join([*lines, f"size {ctypes.sizeof(SolveArguments)}", ""])


def _bind(library: ctypes.CDLL) -> ctypes.CDLL:
    layout = library.mjcsd_nmpc_argument_layout
    layout.restype = ctypes.c_char_p
    layout.argtypes = []
    compiled = layout().decode()
    if compiled != _layout():
        raise RuntimeError("the compiled NMPC solver's argument struct does not match SolveArguments:\n"
                           f"library:\n{compiled}python:\n{_layout()}")
    solve = library.mjcsd_nmpc_solve
    solve.restype = ctypes.c_int
    solve.argtypes = [ctypes.POINTER(SolveArguments)]
    return library


def _array_pointer(name: str, array: np.ndarray):
    if not (isinstance(array, np.ndarray) and array.dtype == np.float64
            and array.flags["C_CONTIGUOUS"]):
        raise TypeError(f"NMPC solver argument {name} must be a C-contiguous float64 array")
    return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def solve(library: ctypes.CDLL, **arguments) -> int:
    """One call of `mjcsd_nmpc_solve` with the struct's fields by name (arrays: C-contiguous
    float64 numpy arrays, written in place for the outputs); returns the status code."""
    names = {name for name, _ in ARGUMENT_FIELDS}
    if set(arguments) != names:
        missing, extra = sorted(names - set(arguments)), sorted(set(arguments) - names)
        raise TypeError(f"NMPC solver arguments: missing {missing}, unknown {extra}")
    # The pointers keep their arrays alive (numpy's data_as holds a reference) for the call.
    values = {name: _array_pointer(name, value) if name in _ARRAY_FIELDS else value
              for name, value in arguments.items()}
    return library.mjcsd_nmpc_solve(ctypes.byref(SolveArguments(**values)))


class PreparedSolve:
    """One controller's `SolveArguments`, its array fields pointed once at numpy arrays it keeps.

    `arrays[name]` are the C-contiguous float64 arrays given (inputs are written in place before a
    call, outputs read after it); the scalar fields are set as attributes of `arguments`;
    calling it is one foreign call of `mjcsd_nmpc_solve` with no argument conversion (the keyword
    `solve` converts ~26 fields a call: most of the time Python added to a solve).
    """

    def __init__(self, library: ctypes.CDLL, **arguments) -> None:
        names = {name for name, _ in ARGUMENT_FIELDS}
        if set(arguments) != names:
            missing, extra = sorted(names - set(arguments)), sorted(set(arguments) - names)
            raise TypeError(f"NMPC solver arguments: missing {missing}, unknown {extra}")
        self.arrays = {name: arguments[name] for name in _ARRAY_FIELDS}
        values = {name: _array_pointer(name, value) if name in _ARRAY_FIELDS else value
                  for name, value in arguments.items()}
        self.arguments = SolveArguments(**values)
        self._reference = ctypes.byref(self.arguments)
        self._function = library.mjcsd_nmpc_solve
        self.library = library

    def __call__(self) -> int:
        return self._function(self._reference)

    @property
    def address(self) -> int:
        """The struct's address (for compiled callers of `mjcsd_nmpc_solve`)."""
        return ctypes.addressof(self.arguments)


def load_solver(rebuild: bool = False) -> ctypes.CDLL:
    """The compiled solver library, built first if missing, stale or unloadable."""
    source = solver_source()
    path = library_path(source)
    with _load_lock:
        if not rebuild and str(path) in _loaded:
            return _loaded[str(path)]
        if rebuild or not path.exists():
            compile_library(source, path)
        try:
            library = ctypes.CDLL(str(path))
            library.mjcsd_nmpc_solve  # noqa: B018 - a truncated file loads but lacks the symbol
        except (OSError, AttributeError):
            compile_library(source, path)
            library = ctypes.CDLL(str(path))
        _loaded[str(path)] = _bind(library)
        return _loaded[str(path)]
