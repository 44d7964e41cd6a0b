"""gearbench.browser: the Chromium launcher (stderr drained, process group stopped) and the
DevTools page session (call, events, navigate, evaluate, screenshot).

The launcher tests use a stand-in "browser" (a shell script that behaves like Chromium's
start-up), so they run without Chromium; the session tests need the real one.
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pytest

from gearbench.browser import BrowserError, Chromium, PageSession
from gearbench.report.browser import CHROMIUM


def _fake_browser(tmp_path: Path, body: str) -> str:
    exe = tmp_path / "fake-chromium"
    exe.write_text("#!/bin/sh\n" + body)
    exe.chmod(0o755)
    return str(exe)


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, exited but not yet reaped, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ", 1)[1][0] != "Z"
    except FileNotFoundError:
        return False


def _gone(pid: int, within_s: float = 10.0) -> bool:
    deadline = time.monotonic() + within_s
    while _alive(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def test_stderr_is_drained_after_the_announcement_and_the_group_is_stopped(
    tmp_path: Path,
) -> None:
    done = tmp_path / "wrote-1MiB"
    child = tmp_path / "child.pid"
    exe = _fake_browser(
        tmp_path,
        # announce, then write 1 MiB to stderr: a pipe holds 64 KiB, so without a reader the
        # script blocks and never reaches the marker; a background child must die with us
        "echo 'DevTools listening on ws://127.0.0.1:9/devtools/browser/x' >&2\n"
        "sleep 300 & echo $! > " + str(child) + "\n"
        "head -c 1048576 /dev/zero | tr '\\0' 'x' >&2\n"
        "touch " + str(done) + "\n"
        "wait\n",
    )
    browser = Chromium(executable=exe, timeout_s=10.0).start()
    try:
        assert browser.ws_url == "ws://127.0.0.1:9/devtools/browser/x"
        assert browser.http_url == "http://127.0.0.1:9"
        deadline = time.monotonic() + 20.0
        while not done.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert done.exists(), "Chromium's stderr is not drained after the DevTools line"
        profile = browser._profile
        assert profile is not None and Path(profile).is_dir()
        child_pid = int(child.read_text())
        assert _alive(child_pid)
    finally:
        browser.close()
    assert _gone(child_pid)  # the whole process group was stopped (SIGTERM, then reaped)
    assert not Path(profile).exists()  # the throw-away profile is gone
    browser.close()  # idempotent


def test_a_browser_that_dies_at_start_is_one_clear_error(tmp_path: Path) -> None:
    exe = _fake_browser(tmp_path, "echo 'cannot open display: nope' >&2\nexit 3\n")
    with pytest.raises(BrowserError, match=r"exited with code 3 .*cannot open display: nope"):
        Chromium(executable=exe, timeout_s=10.0).start()


def test_a_browser_that_never_announces_times_out(tmp_path: Path) -> None:
    exe = _fake_browser(tmp_path, "echo starting >&2\nexec sleep 300\n")
    t0 = time.monotonic()
    with pytest.raises(BrowserError, match=r"did not announce its DevTools port within 0.5 s"):
        Chromium(executable=exe, timeout_s=0.5).start()
    assert time.monotonic() - t0 < 15.0  # gave up and stopped it (not a timing claim on speed)


def test_missing_executable_names_it(tmp_path: Path) -> None:
    with pytest.raises(BrowserError, match="no-such-chromium"):
        Chromium(executable=str(tmp_path / "no-such-chromium")).start()


needs_chromium = pytest.mark.skipif(
    not Path(CHROMIUM).exists(),
    reason=f"{CHROMIUM} is absent (Debian package 'chromium'); the session tests need it",
)

_PAGE = """<!DOCTYPE html><html><head><title>probe</title>
<style>body {{ margin: 0; }} #red {{ background: rgb(255, 0, 0); width: 300px; height: 200px; }}
#tall {{ height: {tall}px; background: rgb(0, 0, 255); }}</style></head>
<body><div id="red"></div><div id="tall"></div>
<script>console.error("meant to fail"); window.answer = 6 * 7;</script></body></html>"""


def _pixels(png: Path) -> np.ndarray:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return np.asarray(plt.imread(io.BytesIO(png.read_bytes()), format="png"))


@needs_chromium
def test_session_navigates_evaluates_collects_events_and_screenshots(tmp_path: Path) -> None:
    page_file = tmp_path / "page.html"
    page_file.write_text(_PAGE.format(tall=2000))
    with (
        Chromium(("--window-size=400,300",), executable=CHROMIUM) as browser,
        browser.page(timeout_s=30.0) as page,
    ):
        assert isinstance(page, PageSession)
        page.call("Runtime.enable")
        page.set_viewport(400, 300)
        page.navigate(page_file.as_uri())
        assert page.evaluate("window.answer") == 42
        assert page.evaluate("document.title") == "probe"
        assert page.evaluate("document.documentElement.scrollHeight") == 2200
        # events arrive in order and are kept: the page's console.error is among them
        methods = [e["method"] for e in page.events]
        assert "Page.loadEventFired" in methods
        logged = [
            e["params"]["args"][0]["value"]
            for e in page.events
            if e["method"] == "Runtime.consoleAPICalled" and e["params"]["type"] == "error"
        ]
        assert logged == ["meant to fail"]
        with pytest.raises(BrowserError, match=r"script error: .*nosuch"):
            page.evaluate("nosuch.thing")
        with pytest.raises(BrowserError, match=r"Nonexistent.method"):
            page.call("Nonexistent.method")
        view = _pixels(page.screenshot(tmp_path / "view.png"))
        full = _pixels(page.screenshot(tmp_path / "full.png", full_size=(400, 2200)))
        with pytest.raises(BrowserError, match="ERR_FILE_NOT_FOUND"):
            page.navigate((tmp_path / "missing.html").as_uri())
    # exact sizes in CSS pixels at device scale 1; colours exact (flat fills, PNG is lossless)
    assert view.shape[:2] == (300, 400)
    assert full.shape[:2] == (2200, 400)
    np.testing.assert_array_equal(view[10, 10, :3], [1.0, 0.0, 0.0])  # the red box
    np.testing.assert_array_equal(view[250, 10, :3], [0.0, 0.0, 1.0])  # the tall blue box
    np.testing.assert_array_equal(view[10, 350, :3], [1.0, 1.0, 1.0])  # white body
    np.testing.assert_array_equal(full[2150, 10, :3], [0.0, 0.0, 1.0])  # beyond the viewport


@needs_chromium
def test_idle_keeps_receiving_events(tmp_path: Path) -> None:
    page_file = tmp_path / "tick.html"
    page_file.write_text(
        "<html><body><script>let n = 0; const t = setInterval(() => {"
        " console.log('tick', ++n); if (n === 3) clearInterval(t); }, 50);</script></body></html>"
    )
    with Chromium(executable=CHROMIUM) as browser, browser.page(timeout_s=30.0) as page:
        page.call("Runtime.enable")
        page.navigate(page_file.as_uri())
        page.idle(2.0)  # 3 ticks take 0.15 s; 2 s leaves a wide margin on a loaded machine
        ticks = [
            e["params"]["args"][1]["value"]
            for e in page.events
            if e["method"] == "Runtime.consoleAPICalled"
        ]
    assert ticks == [1, 2, 3]
