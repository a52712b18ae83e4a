"""Fixtures shared by the test modules."""

import signal

import pytest

# MuJoCo reads MUJOCO_GL once, when it is first imported, and several test modules import mujoco
# before mjcsd: importing mjcsd here, before any test module, lets it choose the headless backend
# (`mjcsd._gl`: EGL, else OSMesa) as it does for a user's script.  Without it, `python -m pytest`
# with MUJOCO_GL unset (the README's command) got MuJoCo's default GLFW, and the first renderer
# without a display aborted the whole run.
import mjcsd  # noqa: E402,F401

# The tests that press Ctrl-C on a command send SIGINT to a child process, which must take it as
# a user's shell would deliver it.  A shell without job control that starts pytest in the
# background (``pytest &`` in a script, some CI runners, nohup) sets SIGINT to "ignore", and an
# ignored signal stays ignored across fork and exec: every child would then finish its work and
# exit 0.  Python's own handler here means each child starts with the default disposition.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def gl_available():
    """Skip the test, with the backend's own reason, where no OpenGL backend renders."""
    from mjcsd import render

    available, reason = render.render_available()
    if not available:
        pytest.skip(reason)


@pytest.fixture
def renders_folder(tmp_path, monkeypatch, gl_available):
    """The folder videos land in during the test: `render.renders_dir` redirected under tmp_path."""
    from mjcsd import render

    folder = tmp_path / "renders"
    monkeypatch.setattr(render, "renders_dir", lambda: folder)
    return folder
