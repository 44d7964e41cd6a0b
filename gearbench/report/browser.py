"""Open a report in headless Chromium, check it and render it to PNG (DevTools protocol).

Used by the tests and by ``python -m gearbench.report.browser REPORT.html OUT.png``. It starts
``chromium --headless --remote-debugging-port=0`` with a throw-away profile, drives it over the
DevTools websocket (tornado's client, a dependency of dask.distributed), and reports:

- every ``<img>``: whether it decoded (``complete`` and ``naturalWidth > 0``);
- the number of tables and rows, the headings;
- script exceptions and console errors raised while the page loaded;
- a full-page PNG screenshot.
"""

from __future__ import annotations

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
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CHROMIUM = "/usr/bin/chromium"

_PROBE = """(() => {
  const imgs = Array.from(document.images).map(i => ({alt: i.alt, complete: i.complete,
      width: i.naturalWidth, height: i.naturalHeight}));
  const tables = Array.from(document.querySelectorAll('table')).map(t => t.rows.length);
  const heads = Array.from(document.querySelectorAll('h1, h2')).map(h => h.textContent);
  return JSON.stringify({imgs, tables, heads, scripts: document.scripts.length,
      height: document.documentElement.scrollHeight, width: document.documentElement.scrollWidth,
      title: document.title, text: document.body.innerText.slice(0, 20000)});
})()"""


@dataclass(frozen=True)
class BrowserCheck:
    """What Chromium saw on the page."""

    title: str
    images: list[dict[str, Any]]
    table_rows: list[int]
    headings: list[str]
    n_scripts: int
    errors: list[str] = field(default_factory=list)
    text: str = ""
    png: Path | None = None

    @property
    def broken_images(self) -> list[dict[str, Any]]:
        return [i for i in self.images if not (i["complete"] and i["width"] > 0)]


async def _drive(ws_url: str, url: str, png: Path | None, timeout_s: float) -> BrowserCheck:
    from tornado.httpclient import AsyncHTTPClient
    from tornado.websocket import websocket_connect

    http_base = ws_url.replace("ws://", "http://").split("/devtools/")[0]
    target: dict[str, Any] | None = None
    deadline = time.monotonic() + timeout_s
    while target is None:
        resp = await AsyncHTTPClient().fetch(f"{http_base}/json/list")
        pages = [t for t in json.loads(resp.body) if t.get("type") == "page"]
        if pages:
            target = pages[0]
        elif time.monotonic() > deadline:
            raise TimeoutError("chromium opened no page target")
        else:
            await asyncio.sleep(0.1)
    conn = await websocket_connect(target["webSocketDebuggerUrl"], max_message_size=1 << 28)
    next_id = 0
    errors: list[str] = []
    events: list[dict[str, Any]] = []

    async def call(method: str, **params: Any) -> dict[str, Any]:
        nonlocal next_id
        next_id += 1
        my_id = next_id
        conn.write_message(json.dumps({"id": my_id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            raw = await asyncio.wait_for(conn.read_message(), timeout_s)
            if raw is None:
                raise RuntimeError("DevTools connection closed")
            msg = json.loads(raw)
            if msg.get("id") == my_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return dict(msg.get("result", {}))
            events.append(msg)
        raise TimeoutError(method)

    def collect() -> None:
        for ev in events:
            m = ev.get("method")
            p = ev.get("params", {})
            if m == "Runtime.exceptionThrown":
                d = p.get("exceptionDetails", {})
                errors.append(f"exception: {d.get('text', '')} {d.get('exception', {})}")
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                errors.append(f"console.{p['type']}: {p.get('args')}")
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                errors.append(f"log: {p['entry'].get('text')}")
        events.clear()

    await call("Page.enable")
    await call("Runtime.enable")
    await call("Log.enable")
    await call("Page.navigate", url=url)
    # wait for the load event
    deadline = time.monotonic() + timeout_s
    while not any(e.get("method") == "Page.loadEventFired" for e in events):
        if time.monotonic() > deadline:
            raise TimeoutError("page did not load")
        raw = await asyncio.wait_for(conn.read_message(), timeout_s)
        if raw is None:
            raise RuntimeError("DevTools connection closed")
        events.append(json.loads(raw))
    res = await call("Runtime.evaluate", expression=_PROBE, returnByValue=True)
    info = json.loads(res["result"]["value"])
    if png is not None:
        shot = await call(
            "Page.captureScreenshot",
            format="png",
            captureBeyondViewport=True,
            clip={"x": 0, "y": 0, "width": info["width"], "height": info["height"], "scale": 1},
        )
        png.write_bytes(base64.b64decode(shot["data"]))
    collect()
    conn.close()
    return BrowserCheck(
        title=info["title"],
        images=info["imgs"],
        table_rows=info["tables"],
        headings=info["heads"],
        n_scripts=info["scripts"],
        errors=errors,
        text=info["text"],
        png=png,
    )


def check_in_chromium(
    html_path: str | Path,
    png_path: str | Path | None = None,
    *,
    chromium: str = CHROMIUM,
    timeout_s: float = 60.0,
) -> BrowserCheck:
    """Load ``html_path`` in headless Chromium; return what it saw (and write the PNG)."""
    page = Path(html_path).resolve()
    png = Path(png_path) if png_path is not None else None
    profile = tempfile.mkdtemp(prefix="gearbench-chromium-")
    proc = subprocess.Popen(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--no-default-browser-check",
            "--window-size=1280,900",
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
        deadline = time.monotonic() + timeout_s
        assert proc.stderr is not None
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                if proc.poll() is not None:
                    raise RuntimeError(f"chromium exited with code {proc.returncode}")
                continue
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            if m:
                ws_url = m.group(1)
                break
        if ws_url is None:
            raise TimeoutError("chromium did not announce its DevTools port")
        return asyncio.run(_drive(ws_url, page.as_uri(), png, timeout_s))
    finally:
        # the Debian launcher is a shell script: stop the whole group it started (ours only)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        shutil.rmtree(profile, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) not in (1, 2):
        print("usage: python -m gearbench.report.browser REPORT.html [OUT.png]", file=sys.stderr)
        return 2
    chk = check_in_chromium(args[0], args[1] if len(args) == 2 else None)
    broken = chk.broken_images
    print(
        f"{chk.title}: {len(chk.images)} images ({len(broken)} broken), "
        f"{len(chk.table_rows)} tables, {len(chk.errors)} script errors"
    )
    for e in chk.errors:
        print(f"  {e}")
    return 0 if not broken and not chk.errors and chk.images else 1


if __name__ == "__main__":
    sys.exit(main())
