"""MuJoCo's OpenGL backend for offscreen rendering, chosen in one place, before `mujoco` loads.

MuJoCo reads ``MUJOCO_GL`` once, when `mujoco` is first imported, and PyOpenGL fixes its platform
at the same moment, so a backend cannot be switched inside a process afterwards.  Importing
`mjcsd` imports this module first; on Linux it sets ``MUJOCO_GL=egl`` when the variable is
unset (EGL is headless: Mesa's software rasteriser on a CPU-only machine, the vendor's driver on
a GPU machine), or ``osmesa`` when the EGL libraries cannot be loaded but OSMesa's can.  When the
chosen backend's libraries are missing altogether it sets ``MUJOCO_GL=disable`` instead: a
missing OSMesa makes ``import mujoco`` itself fail deep inside PyOpenGL, and simulation must
never depend on GL.  An explicit ``MUJOCO_GL`` is the user's choice and is never replaced by
another backend (only disabled when its libraries are missing, with the reason kept).

Whether rendering actually works is learnt at the first render (`backend_status`): a GL context
is created in this process; if that fails and ``MUJOCO_GL`` was ours to choose, the other
backend is probed in a fresh Python process, and rendering then runs in such a child process
(see `mjcsd.render`).  When nothing works, `RenderUnavailable` carries one line naming the
Debian packages to install.  Nothing here imports `mujoco` at module import time.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import os
import sys
import warnings

BACKENDS = ("egl", "osmesa")  # tried in this order when MUJOCO_GL is unset
INSTALL_HINT = (
    "install the Debian packages libegl1 libopengl0 libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)")
_DISABLED = ("disable", "disabled", "off", "false", "0")
# The values mujoco 4's gl_context accepts for MUJOCO_GL on this platform (it raises at import
# for any other).
_MUJOCO_VALUES = _DISABLED + ("enable", "enabled", "on", "true", "1", "glfw") + (
    ("glx", "egl", "osmesa") if sys.platform.startswith("linux") else
    ("wgl",) if sys.platform.startswith("win") else ("cgl",) if sys.platform == "darwin" else ())

# Shared libraries each backend needs, as PyOpenGL looks them up (lib<name>.so[.N]).
_LIBRARIES = {"egl": (("EGL",), ("GL", "OpenGL")), "osmesa": (("OSMesa",),)}
_PROBE_TIMEOUT_S = 120.0


class RenderUnavailable(RuntimeError):
    """No OpenGL backend can render here; the message says what to install."""


@dataclasses.dataclass(frozen=True)
class BackendStatus:
    """What rendering will use: `backend` in this process (`in_process`) or in a child process."""

    available: bool
    backend: str | None
    in_process: bool
    reason: str


def _loadable(name: str) -> bool:
    for filename in [f"lib{name}.so"] + [f"lib{name}.so.{n}" for n in range(12, -1, -1)]:
        try:
            ctypes.CDLL(filename, mode=ctypes.RTLD_GLOBAL)
            return True
        except OSError:
            continue
    return False


def missing_libraries(backend: str) -> list[str]:
    """The shared libraries `backend` needs that cannot be loaded here (empty when all load)."""
    return ["lib" + "/lib".join(group) for group in _LIBRARIES.get(backend, ())
            if not any(_loadable(name) for name in group)]


def _choose() -> tuple[str | None, str | None, str]:
    """Set MUJOCO_GL if still possible; return (asked, startup problem, backend in effect)."""
    asked = os.environ.get("MUJOCO_GL")
    if "mujoco" in sys.modules:  # too late to choose: mujoco already read the variable
        return asked, None, (asked or "").strip().lower()
    wanted = (asked or "").strip().lower()
    if wanted and wanted not in _MUJOCO_VALUES:
        # mujoco refuses to import with a value it does not know; simulation must not depend on GL
        os.environ["MUJOCO_GL"] = "disable"
        return asked, (f"MUJOCO_GL={asked!r} is not a backend MuJoCo knows "
                       f"({', '.join(v for v in _MUJOCO_VALUES if v and v not in _DISABLED)})"), "disable"
    if wanted and wanted not in BACKENDS:
        return asked, None, wanted  # glfw, glx, disable, ...: left to the user and to mujoco
    if not wanted and not sys.platform.startswith("linux"):
        return asked, None, ""  # macOS (CGL) and Windows (WGL) render offscreen with mujoco's default
    problems = []
    for backend in [wanted] if wanted else BACKENDS:
        missing = missing_libraries(backend)
        if not missing:
            os.environ["MUJOCO_GL"] = backend
            return asked, None, backend
        problems.append(f"{backend}: cannot load {', '.join(missing)}")
    os.environ["MUJOCO_GL"] = "disable"
    return asked, "; ".join(problems), "disable"


ASKED, _STARTUP_PROBLEM, SELECTED = _choose()
# Mesa's software rasteriser (llvmpipe) spreads each frame over every core by default; on a
# shared machine, and when a sweep renders in several workers, one thread per renderer is the
# better use of the cores and costs no more CPU per frame (benchmarks/bench_render.py).  A
# GPU driver ignores this; set LP_NUM_THREADS to override.
os.environ.setdefault("LP_NUM_THREADS", "0")


def _one_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0] if text else ''}".rstrip(": ")


# The probe makes a context and a MuJoCo render context on it, as `mujoco.Renderer` would.
_PROBE = """
import mujoco
context = mujoco.GLContext(16, 16)
context.make_current()
model = mujoco.MjModel.from_xml_string("<mujoco/>")
mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100).free()
context.free()
"""


def _probe_here() -> str | None:
    """None when a GL context works in this process, else why not (one line)."""
    if _STARTUP_PROBLEM:
        return _STARTUP_PROBLEM
    backend = os.environ.get("MUJOCO_GL", "").strip().lower()
    if backend in _DISABLED:
        return f"MUJOCO_GL={backend!r} disables rendering"
    try:
        import mujoco
    except Exception as error:  # e.g. MUJOCO_GL=invalid makes mujoco refuse to import
        return _one_line(error)
    if not hasattr(mujoco, "GLContext"):
        return f"mujoco has no GL context for MUJOCO_GL={backend!r}"
    try:
        with warnings.catch_warnings():  # glfw warns before failing headless; the reason says it
            warnings.simplefilter("ignore")
            exec(_PROBE, {})
    except Exception as error:
        return _one_line(error)
    return None


def probe_in_subprocess(backend: str) -> str | None:
    """None when `backend` renders in a fresh Python process, else why not (one line)."""
    missing = missing_libraries(backend)
    if missing:
        return f"cannot load {', '.join(missing)}"
    environment = dict(os.environ, MUJOCO_GL=backend)
    environment.pop("PYOPENGL_PLATFORM", None)  # mujoco sets it to match the backend
    import subprocess

    script = _PROBE + "\nprint('ok')\n"
    try:
        done = subprocess.run([sys.executable, "-c", script], env=environment, capture_output=True,
                              text=True, timeout=_PROBE_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as error:
        return _one_line(error)
    if done.returncode == 0 and done.stdout.strip().endswith("ok"):
        return None
    lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
    return lines[-1].strip() if lines else f"probe exited with code {done.returncode}"


def _label(backend: str) -> str:
    if not backend:
        return "MuJoCo's default GL (mujoco was imported before mjcsd, with MUJOCO_GL unset)"
    return {"egl": "EGL", "osmesa": "OSMesa"}.get(backend, f"MUJOCO_GL={backend}")


@functools.cache
def backend_status() -> BackendStatus:
    """Find, once per process, how this process can render (see the module docstring)."""
    current = os.environ.get("MUJOCO_GL", "").strip().lower()
    here = _probe_here()
    if here is None:
        return BackendStatus(True, current, True, f"{_label(current)} in this process")
    problems = [here if current in _DISABLED else f"{_label(current)}: {here}"]
    # An explicit MUJOCO_GL is never replaced by another backend; and when the start-up check
    # already found every backend's libraries missing, probing them again would say it twice.
    if ASKED is None and here != _STARTUP_PROBLEM:
        for backend in BACKENDS:
            if backend == current:
                continue
            why_not = probe_in_subprocess(backend)
            if why_not is None:
                return BackendStatus(True, backend, False,
                                     f"{problems[0]}; rendering in a child process with {_label(backend)}")
            problems.append(f"{_label(backend)}: {why_not}")
    hint = ("unset MUJOCO_GL, or set it to egl or osmesa" if _STARTUP_PROBLEM and here == _STARTUP_PROBLEM
            and _STARTUP_PROBLEM.startswith("MUJOCO_GL=") else INSTALL_HINT)
    return BackendStatus(False, None, False, f"no OpenGL backend can render ({'; '.join(problems)}); {hint}")


def render_available() -> tuple[bool, str]:
    """(True, how) when frames can be rendered here, else (False, one line saying why and what to install)."""
    status = backend_status()
    return status.available, status.reason


def require_rendering() -> BackendStatus:
    """The backend status, or `RenderUnavailable` with the one-line reason."""
    status = backend_status()
    if not status.available:
        raise RenderUnavailable(status.reason)
    return status
