"""Fixtures shared by the test modules."""

import pytest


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
