"""Check script: serve the Rerun web viewer on 127.0.0.1, screenshot it in headless Chromium.

    python -m gearbench.viz.screenshot [REC | --live] -o OUT.png [--wait 30]

``REC`` is an ``.rrd`` file, an MCAP recording (logged first, with its analysis when the
processing stage is available) or nothing (a 10 s synthetic demo run). The web viewer renders
with WebGL2 on SwiftShader (``--use-angle=swiftshader``); Chromium's own ``--screenshot`` fires
before the viewer has loaded, so this drives Chromium over the DevTools protocol (tornado's
websocket client, already installed with dask.distributed), waits ``--wait`` seconds and
captures the page.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from gearbench.errors import UsageError
from gearbench.viz.viewer import ViewerError, WebViewer

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str:
    """Path of a Chromium executable, or ViewerError saying how to install one."""
    for c in CHROMIUM_CANDIDATES:
        found = shutil.which(c)
        if found:
            return found
    raise ViewerError(
        "chromium not found: install it (Debian: apt-get update && apt-get install -y chromium)"
    )


async def _capture(ws_url: str, url: str, png: Path, wait_s: float, size: tuple[int, int]) -> None:
    from tornado.httpclient import AsyncHTTPClient
    from tornado.websocket import websocket_connect

    base = ws_url.replace("ws://", "http://").split("/devtools/")[0]
    deadline = time.monotonic() + 30.0
    while True:
        resp = await AsyncHTTPClient().fetch(f"{base}/json/list")
        pages = [t for t in json.loads(resp.body) if t.get("type") == "page"]
        if pages:
            break
        if time.monotonic() > deadline:
            raise ViewerError("chromium opened no page")
        await asyncio.sleep(0.2)
    conn = await websocket_connect(pages[0]["webSocketDebuggerUrl"], max_message_size=1 << 28)
    counter = 0

    async def call(method: str, **params: object) -> dict[str, object]:
        nonlocal counter
        counter += 1
        my_id = counter
        conn.write_message(json.dumps({"id": my_id, "method": method, "params": params}))
        while True:
            raw = await asyncio.wait_for(conn.read_message(), 60.0)
            if raw is None:
                raise ViewerError("DevTools connection closed")
            msg = json.loads(raw)
            if msg.get("id") == my_id:
                if "error" in msg:
                    raise ViewerError(f"{method}: {msg['error']}")
                return dict(msg.get("result", {}))

    await call(
        "Emulation.setDeviceMetricsOverride",
        width=size[0],
        height=size[1],
        deviceScaleFactor=1,
        mobile=False,
    )
    await call("Page.navigate", url=url)
    await asyncio.sleep(wait_s)
    shot = await call("Page.captureScreenshot", format="png")
    png.write_bytes(base64.b64decode(str(shot["data"])))
    conn.close()


def screenshot_url(
    url: str, png: Path, *, wait_s: float = 30.0, size: tuple[int, int] = (1600, 1000)
) -> Path:
    """Open ``url`` in headless Chromium (SwiftShader WebGL), wait, save a PNG."""
    exe = find_chromium()
    profile = tempfile.mkdtemp(prefix="gearbench-rerun-shot-")
    proc = subprocess.Popen(
        [
            exe,
            "--headless",
            "--no-sandbox",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            f"--window-size={size[0]},{size[1]}",
            f"--user-data-dir={profile}",
            "--remote-debugging-port=0",
            "--remote-debugging-address=127.0.0.1",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        ws_url = None
        deadline = time.monotonic() + 30.0
        assert proc.stderr is not None
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                if proc.poll() is not None:
                    raise ViewerError(f"chromium exited with code {proc.returncode}")
                continue
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            if m:
                ws_url = m.group(1)
                break
        if ws_url is None:
            raise ViewerError("chromium did not announce its DevTools port")
        # keep reading stderr, so a chatty Chromium never blocks on a full pipe
        threading.Thread(target=lambda: [None for _ in proc.stderr or ()], daemon=True).start()
        png.parent.mkdir(parents=True, exist_ok=True)
        asyncio.run(_capture(ws_url, url, png, wait_s, size))
        return png
    finally:
        # The Debian launcher is a shell script: stop the process group we started.
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        if proc.stderr is not None:
            proc.stderr.close()
        shutil.rmtree(profile, ignore_errors=True)


def _demo_rrd(out: Path) -> Path:
    """A 10 s synthetic bench run (healthy, seed 0) logged to ``out``."""
    from gearbench.viz.demo import demo_rrd

    return demo_rrd(out)


def live_screenshot(png: Path, *, wait_s: float, size: tuple[int, int]) -> Path:
    """Screenshot the *live* view: a real-time synthetic run streamed to a served viewer."""
    import threading

    from gearbench.viz.demo import demo_source
    from gearbench.viz.live import LiveView

    src = demo_source(wait_s + 30.0, realtime=True)
    stop = threading.Event()
    view = LiveView(src.stream, src.metadata, serve=True)
    assert view.viewer is not None

    def feed() -> None:
        with src:
            for block in src.blocks():
                if stop.is_set():
                    return
                view.submit(block)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        return screenshot_url(view.viewer.web_url, png, wait_s=wait_s, size=size)
    finally:
        stop.set()
        feeder.join(5)
        stats = view.close()
        print(f"live view: {stats.shown} blocks shown, {stats.dropped} dropped", file=sys.stderr)


def _prepare(rec: Path | None, tmp: Path) -> Path:
    if rec is None:
        return _demo_rrd(tmp / "demo.rrd")
    if not rec.exists():
        raise UsageError(f"REC does not exist: {rec}")
    if rec.suffix == ".rrd":
        return rec
    from gearbench.viz.offline import log_recording

    out = tmp / (rec.stem + ".rrd")
    try:
        log_recording(rec, save=out, compute_analysis=True)
    except ImportError:
        log_recording(rec, save=out, compute_analysis=False)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m gearbench.viz.screenshot",
        description="Serve the Rerun web viewer on 127.0.0.1 and screenshot it headless.",
    )
    parser.add_argument("rec", nargs="?", type=Path, help=".rrd or MCAP recording (default: demo)")
    parser.add_argument("-o", "--output", type=Path, required=True, help="PNG to write")
    parser.add_argument("--wait", type=float, default=30.0, help="seconds to let the viewer load")
    parser.add_argument(
        "--live", action="store_true", help="screenshot the live view of a real-time demo run"
    )
    parser.add_argument("--width", type=int, default=1600)
    parser.add_argument("--height", type=int, default=1000)
    args = parser.parse_args(argv)
    try:
        if args.live:
            if args.rec is not None:
                raise UsageError("--live screenshots a demo run; it takes no REC")
            live_screenshot(args.output, wait_s=args.wait, size=(args.width, args.height))
            print(f"screenshot of the live view saved to {args.output}")
            return 0
        with tempfile.TemporaryDirectory(prefix="gearbench-shot-") as tmp:
            rrd = _prepare(args.rec, Path(tmp))
            with WebViewer(files=(rrd,)) as viewer:
                screenshot_url(
                    viewer.web_url, args.output, wait_s=args.wait, size=(args.width, args.height)
                )
    except (UsageError, ViewerError, OSError) as exc:
        print(f"screenshot: error: {exc}", file=sys.stderr)
        return 2
    print(f"screenshot of {args.rec or 'the demo run'} saved to {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
