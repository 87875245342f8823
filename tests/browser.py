"""A page in headless Chromium, driven over the Chrome DevTools protocol (a websocket), for the
tests of ``cadgrasp view``'s page: navigate, evaluate, click, take a screenshot.

``chromium_page(url)`` skips the test when no Chromium binary or no ``websockets`` is installed
(CI machines may have neither); the browser runs with a fresh profile, no network services of its
own, and is ended when the test is done.
"""
from __future__ import annotations

import base64
import contextlib
import itertools
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
import urllib.request

import pytest

BINARIES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         # WebGL without a GPU: SwiftShader, which Chromium gives pages only when asked.
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--window-size=1280,800"]


class Page:
    """One tab: ``call`` a DevTools method, ``evaluate`` JavaScript, ``click``, ``screenshot``."""

    def __init__(self, socket):
        self.socket = socket
        self.ids = itertools.count(1)

    def call(self, method: str, **params) -> dict:
        message_id = next(self.ids)
        self.socket.send(json.dumps({"id": message_id, "method": method, "params": params}))
        while True:
            reply = json.loads(self.socket.recv(timeout=60))
            if reply.get("id") == message_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def wait_for(self, expression: str, timeout_s: float = 30.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(0.1)
        raise TimeoutError(expression)

    def click(self, x: float, y: float) -> None:
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)

    def screenshot(self, path) -> None:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        with open(path, "wb") as handle:
            handle.write(base64.b64decode(data))


def _binary() -> str | None:
    return next((found for name in BINARIES if (found := shutil.which(name))), None)


def _devtools_port(process: subprocess.Popen, profile: str, timeout_s: float = 30.0) -> int:
    """The port Chromium chose (``--remote-debugging-port=0``), from the file it writes in its profile."""
    deadline = time.monotonic() + timeout_s
    marker = os.path.join(profile, "DevToolsActivePort")
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"chromium exited with {process.returncode}")
        if os.path.exists(marker):
            text = open(marker).read().split()
            if text:
                return int(text[0])
        time.sleep(0.05)
    raise TimeoutError("chromium did not open its DevTools port")


@contextlib.contextmanager
def chromium_page(url: str):
    """A headless Chromium tab showing ``url`` once it has loaded; skips when there is no browser."""
    binary = _binary()
    if binary is None:
        pytest.skip("no chromium binary (apt-get install chromium)")
    sync = pytest.importorskip("websockets.sync.client")
    with tempfile.TemporaryDirectory(prefix="cadgrasp-chromium-") as profile:
        process = subprocess.Popen([binary, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
                                    "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            port = _devtools_port(process, profile)
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as reply:
                targets = json.load(reply)
            target = next(t for t in targets if t.get("type") == "page")
            with sync.connect(target["webSocketDebuggerUrl"], max_size=None) as socket:
                page = Page(socket)
                page.call("Page.enable")
                page.call("Page.navigate", url=url)
                page.wait_for("document.readyState === 'complete'")
                yield page
        finally:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def colour_share(png_path, rgb, tolerance: int = 40) -> float:
    """Share of the screenshot's pixels within ``tolerance`` of ``rgb`` in every channel."""
    import numpy as np
    from PIL import Image

    pixels = np.asarray(Image.open(png_path).convert("RGB")).astype(int)
    return float((np.abs(pixels - np.array(rgb)).max(axis=2) <= tolerance).mean())


def hex_rgb(colour: str) -> tuple[int, int, int]:
    match = re.fullmatch(r"#?([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})", colour.lower())
    return tuple(int(part, 16) for part in match.groups())
