"""The report's HTML (`mjcsd.report.html`): the renderer's blocks, and a real browser opening a
generated page (headless Chromium through the DevTools protocol): every figure decoded
(naturalWidth > 0), no console error, no uncaught exception, the sort script works.

The browser check drives Chromium over its DevTools websocket (`websocket-client`), so it is
independent of the page's own scripts; it skips, with the reason, where no Chromium is installed
(Debian: ``apt-get install chromium``; `.ci/run` installs it).  A broken page (an undecodable
figure, a throwing script, a console error) is run through the same check and must fail it.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from mjcsd.report import html

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _png(width: int = 160, height: int = 90) -> bytes:
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width / 40, height / 40), dpi=40)
    figure.subplots().plot([0, 1, 2], [1, 0, 1])
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()


MARKDOWN = """# A report

Intro with `code`, **bold** and <script>alert(1)</script> that must stay text.

## Part one

| condition | escaped % | median AC1 |
|---|---|---|
| d=1 | 10 [2, 40] (1/10) | 0.74 |
| d=3 | 98 [90, 100] (49/50) | – |
| d=2 | 2.5 [0, 9] (1/40) | 0.79 |

![Figure one: a line.](figures/one.png)

- a list item
  that continues
- another

## Part two

![Figure two.](figures/two.png)
"""


# ---------------------------------------------------------------------------------------------
# The renderer, without a browser


def test_blocks_render_as_html_and_text_stays_text():
    page = html.render_page(MARKDOWN, title="t", figures={"figures/one.png": _png(), "figures/two.png": _png()})
    assert page.startswith("<!DOCTYPE html>")
    assert '<h1 id="a-report">A report</h1>' in page
    assert '<h2 id="part-one">Part one</h2>' in page
    assert "<code>code</code>" in page and "<strong>bold</strong>" in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page and "<script>alert(1)" not in page
    assert page.count("<tr>") == 4 and page.count("<th ") == 3
    assert "<li>a list item that continues</li>" in page
    assert page.count("<figure>") == 2 and page.count("data:image/png;base64,") == 2
    assert '<a href="#part-two">' in page  # contents list of the second-level headings
    assert "http://" not in page and "https://" not in page  # nothing to fetch


def test_embedded_figure_is_the_png_given():
    png = _png()
    page = html.render_page("![c](f.png)\n", title="t", figures={"f.png": png})
    data = re.search(r'src="data:image/png;base64,([^"]+)"', page).group(1)
    assert base64.b64decode(data) == png


def test_missing_figure_is_refused():
    with pytest.raises(ValueError, match="not given"):
        html.render_page("![c](missing.png)\n", title="t", figures={})


def test_same_input_gives_the_same_bytes():
    figures = {"figures/one.png": _png(), "figures/two.png": _png()}
    assert html.render_page(MARKDOWN, title="t", figures=figures) == html.render_page(MARKDOWN, title="t", figures=figures)


def test_repeated_headings_get_distinct_ids():
    body, contents = html.render_body("## Same\n\n## Same\n")
    assert [ident for ident, _ in contents] == ["same", "same-2"]


# ---------------------------------------------------------------------------------------------
# A real browser


def _browser() -> str | None:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


class DevTools:
    """A headless Chromium and one page's DevTools websocket."""

    def __init__(self, browser: str, profile: Path):
        import websocket

        arguments = [browser, "--headless=new", "--disable-gpu", "--no-first-run", "--no-default-browser-check",
                     "--disable-extensions", "--remote-debugging-port=0", f"--user-data-dir={profile}",
                     "--allow-file-access-from-files", "about:blank"]
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            arguments.insert(1, "--no-sandbox")  # Chromium refuses to run as root with its sandbox
        self.process = subprocess.Popen(arguments, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        port = self._port(profile)
        deadline = time.monotonic() + 30
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as response:
                    targets = json.load(response)
                page = next(t for t in targets if t.get("type") == "page")
                break
            except (OSError, StopIteration, ValueError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.socket = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=30, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict] = []

    def _port(self, profile: Path) -> int:
        # Chromium writes the port it bound to DevToolsActivePort in the profile folder.
        deadline = time.monotonic() + 30
        path = profile / "DevToolsActivePort"
        while time.monotonic() < deadline:
            if path.is_file():
                lines = path.read_text().splitlines()
                if lines and lines[0].strip().isdigit():
                    return int(lines[0])
            if self.process.poll() is not None:
                raise RuntimeError(f"chromium exited: {self.process.stderr.read()[-2000:]}")
            time.sleep(0.1)
        raise TimeoutError("chromium did not open its DevTools port in 30 s")

    def call(self, method: str, **params):
        self.next_id += 1
        ident = self.next_id
        self.socket.send(json.dumps({"id": ident, "method": method, "params": params}))
        while True:
            message = json.loads(self.socket.recv())
            if message.get("id") == ident:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def wait_for(self, method: str, timeout_s: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout_s
        for event in self.events:
            if event.get("method") == method:
                return event
        while time.monotonic() < deadline:
            message = json.loads(self.socket.recv())
            self.events.append(message)
            if message.get("method") == method:
                return message
        raise TimeoutError(f"no {method} in {timeout_s} s")

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"evaluation failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def close(self) -> None:
        try:
            self.socket.close()
        finally:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)


def page_problems(devtools: DevTools, path: Path) -> dict:
    """Open `path` and report: images (complete, naturalWidth), console errors, exceptions."""
    devtools.call("Page.enable")
    devtools.call("Runtime.enable")
    devtools.call("Log.enable")
    devtools.events.clear()
    devtools.call("Page.navigate", url=path.resolve().as_uri())
    devtools.wait_for("Page.loadEventFired")
    images = devtools.evaluate(
        "Promise.all(Array.from(document.images).map(i => i.decode().then(() => [i.naturalWidth, i.naturalHeight],"
        " () => [i.naturalWidth, i.naturalHeight])))")
    devtools.evaluate("new Promise(r => setTimeout(r, 200))")  # let late console messages arrive
    errors = []
    for event in devtools.events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.exceptionThrown":
            errors.append(f"exception: {params['exceptionDetails'].get('text')}")
        elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            errors.append(f"console.{params['type']}: {params.get('args')}")
        elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
            errors.append(f"log: {params['entry'].get('text')}")
    return {"images": images, "errors": errors}


@pytest.fixture(scope="module")
def devtools(tmp_path_factory):
    browser = _browser()
    if browser is None:
        pytest.skip("no Chromium installed (Debian: apt-get install chromium); the browser check needs it")
    pytest.importorskip("websocket", reason="websocket-client (the test extra) drives Chromium's DevTools")
    session = DevTools(browser, tmp_path_factory.mktemp("chromium-profile"))
    yield session
    session.close()


def test_report_opens_in_a_browser_with_every_figure_and_no_error(devtools, tmp_path):
    path = tmp_path / "report.html"
    path.write_text(html.render_page(MARKDOWN, title="t", figures={"figures/one.png": _png(160, 90),
                                                                   "figures/two.png": _png(80, 40)}))
    result = page_problems(devtools, path)
    assert len(result["images"]) == 2
    assert all(width > 0 and height > 0 for width, height in result["images"]), result["images"]
    assert result["errors"] == []
    # The sort script: a click on "escaped %" orders the rows by the number each cell starts with.
    devtools.evaluate("document.querySelectorAll('th')[1].click()")
    order = devtools.evaluate("Array.from(document.querySelectorAll('tbody tr')).map(r => r.cells[0].textContent)")
    assert order == ["d=2", "d=1", "d=3"]
    devtools.evaluate("document.querySelectorAll('th')[1].click()")
    order = devtools.evaluate("Array.from(document.querySelectorAll('tbody tr')).map(r => r.cells[0].textContent)")
    assert order == ["d=3", "d=1", "d=2"]


def test_the_check_catches_a_broken_figure_and_a_script_error(devtools, tmp_path):
    """The same check on a page with an undecodable figure, a console error and an exception."""
    good = base64.b64encode(_png()).decode("ascii")
    path = tmp_path / "broken.html"
    path.write_text(f"""<!DOCTYPE html><html><head><meta charset="utf-8"><link rel="icon" href="data:,"></head><body>
<img src="data:image/png;base64,{good}"><img src="data:image/png;base64,bm90IGEgcG5n">
<script>console.error("bad"); undefinedFunction();</script></body></html>""")
    result = page_problems(devtools, path)
    widths = [width for width, _ in result["images"]]
    assert widths[0] > 0 and widths[1] == 0
    assert any(e.startswith("console.error") for e in result["errors"])
    assert any(e.startswith("exception") for e in result["errors"])


def test_generated_reproduction_report_opens_cleanly(devtools, tmp_path):
    """A report.html written by the reproduction's own code (figures of a real matplotlib size)."""
    from mjcsd.studies.paper.analysis import figure_png
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6, 3), layout="constrained")
    figure.subplots().errorbar([0, 1, 2], [10, 50, 98], yerr=[[5, 10, 8], [20, 10, 2]], fmt="o")
    markdown = "# Report\n\n## Section\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n![A caption.](figures/f.png)\n"
    path = tmp_path / "report.html"
    path.write_text(html.render_page(markdown, title="r", figures={"figures/f.png": figure_png(figure)}))
    result = page_problems(devtools, path)
    assert [width for width, _ in result["images"]] == [660]  # 6 in at the report's 110 dpi
    assert result["errors"] == []
