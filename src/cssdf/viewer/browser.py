"""Headless Chromium over the DevTools protocol: load a viewer page, wait until its scene is drawn, read
its scene tree, take screenshots (``cssdf view --screenshot``, and the browser tests).

Chromium is Debian's ``chromium`` package (or any Chromium / Chrome on the PATH, or ``CSSDF_CHROMIUM``);
WebGL is software-rendered (SwiftShader), so no GPU or display is needed. The protocol is spoken over
one WebSocket with ``websockets`` (a dependency of viser); no other driver is installed.
"""

from __future__ import annotations

import base64
import itertools
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

from .._io import atomic_write_bytes
from ..errors import MissingDependencyError
from ._deps import require

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
FLAGS = (
    "--headless=new",
    "--no-sandbox",  # root in a container
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",  # software WebGL
    "--disable-background-networking",  # a closed network refuses Chromium's own connections
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
)
# the scene tree holds these names once the viewer's first messages are in, and the renderer has drawn
SCENE_READY = (
    "window.__viserSceneTree !== undefined && window.__viserTestpoints !== undefined && "
    "window.__viserTestpoints.rendererInfo.render.frame > 2"
)
# viser's notice that WebGL is software-rendered (true here by design) covers a corner of the canvas
HIDE_NOTICES = (
    "document.querySelectorAll('.mantine-Notification-root, [class*=Notification]').forEach(e => e.remove()); true"
)


def find_chromium() -> str | None:
    """The Chromium executable: ``CSSDF_CHROMIUM``, else the first of ``CANDIDATES`` on the PATH."""
    given = os.environ.get("CSSDF_CHROMIUM")
    if given:
        return given if Path(given).is_file() else None
    for name in CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    return None


class HeadlessChromium:
    """One headless Chromium with one page of ``width x height`` CSS pixels. ``open(url)``,
    ``wait_for(js)``, ``evaluate(js)``, ``screenshot(path)``; ``close`` (or ``with``) ends the browser
    and removes its profile."""

    def __init__(self, width: int = 1200, height: int = 800, executable: str | None = None, timeout: float = 60.0):
        exe = executable or find_chromium()
        if exe is None:
            raise MissingDependencyError(
                "no Chromium found: install Debian's chromium (apt-get install chromium) or set CSSDF_CHROMIUM"
            )
        self._sync = require("websockets.sync.client")
        self.timeout = timeout
        self._profile = tempfile.mkdtemp(prefix="cssdf-chromium-")
        self._ws = self._proc = None
        try:
            self._proc = self._start(exe, width, height)
        except OSError as exc:
            shutil.rmtree(self._profile, ignore_errors=True)
            raise MissingDependencyError(f"Chromium at {exe} could not be started: {exc}") from exc
        self._ids = itertools.count(1)
        try:
            self._attach(width, height)
        except BaseException:
            self.close()
            raise

    def _start(self, exe: str, width: int, height: int) -> subprocess.Popen:
        return subprocess.Popen(
            [
                exe,
                *FLAGS,
                f"--user-data-dir={self._profile}",
                f"--window-size={width},{height}",
                "--remote-debugging-port=0",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )

    def _attach(self, width: int, height: int) -> None:
        self._ws = self._sync.connect(self._browser_endpoint(), max_size=None, open_timeout=self.timeout)
        target = self._send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self._session = self._send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        self._send("Page.enable", session=True)
        self._send("Runtime.enable", session=True)
        self._send(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
            session=True,
        )

    def _browser_endpoint(self) -> str:
        """Chromium writes its DevTools port and path to the profile once it listens."""
        port_file = Path(self._profile) / "DevToolsActivePort"
        t0 = time.monotonic()
        while time.monotonic() - t0 < self.timeout:
            if self._proc.poll() is not None:
                raise RuntimeError(f"Chromium exited at start (status {self._proc.returncode})")
            if port_file.is_file():
                lines = port_file.read_text().split()
                if len(lines) >= 2:
                    return f"ws://127.0.0.1:{lines[0]}{lines[1]}"
            time.sleep(0.05)
        raise TimeoutError(f"Chromium did not open its DevTools port within {self.timeout:.0f} s")

    def _send(self, method: str, params: dict | None = None, session: bool = False) -> dict:
        msg_id = next(self._ids)
        msg = {"id": msg_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = self._session
        self._ws.send(json.dumps(msg))
        t0 = time.monotonic()
        while True:
            left = self.timeout - (time.monotonic() - t0)
            if left <= 0:
                raise TimeoutError(f"Chromium did not answer {method} within {self.timeout:.0f} s")
            reply = json.loads(self._ws.recv(timeout=left))
            if reply.get("id") == msg_id:
                if "error" in reply:
                    raise RuntimeError(f"Chromium refused {method}: {reply['error'].get('message')}")
                return reply.get("result", {})

    def open(self, url: str) -> None:
        """Load ``url`` in the page."""
        self._send("Page.navigate", {"url": url}, session=True)

    def evaluate(self, expression: str):
        """The value of a JavaScript ``expression`` in the page (promises awaited; JSON-able values)."""
        r = self._send(
            "Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True}, session=True
        )
        if "exceptionDetails" in r:
            raise RuntimeError(f"the page raised on {expression!r}: {r['exceptionDetails'].get('text')}")
        return r.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float | None = None, poll: float = 0.25) -> None:
        """Until ``expression`` is true in the page (``TimeoutError`` after ``timeout`` s)."""
        limit = self.timeout if timeout is None else timeout
        t0 = time.monotonic()
        while not self.evaluate(f"(() => {{ try {{ return !!({expression}); }} catch (e) {{ return false; }} }})()"):
            if time.monotonic() - t0 > limit:
                raise TimeoutError(f"the page did not reach {expression!r} within {limit:.0f} s")
            time.sleep(poll)

    def scene_names(self) -> list[str]:
        """The viewer's scene-tree node names as the page holds them."""
        return sorted(self.evaluate("Object.keys(window.__viserSceneTree.getState())") or [])

    def wait_for_scene(self, names: tuple = (), timeout: float | None = None, settle: float = 1.0) -> None:
        """Until the viewer has drawn, and every name of ``names`` is in its scene tree; then ``settle`` s
        for software rendering to catch up, and viser's notices removed."""
        need = " && ".join(f"Object.keys(window.__viserSceneTree.getState()).includes({json.dumps(n)})" for n in names)
        self.wait_for(SCENE_READY + (f" && {need}" if need else ""), timeout)
        time.sleep(settle)
        self.evaluate(HIDE_NOTICES)
        time.sleep(0.3)

    def toggle_playback(self) -> None:
        """Pause (or resume) a recording's playback: its Space key."""
        self.evaluate("window.dispatchEvent(new KeyboardEvent('keydown', {code: 'Space'})); true")

    def screenshot(self, path: str | Path | None = None) -> bytes:
        """The page as PNG bytes (also written to ``path``, atomically, when given)."""
        png = base64.b64decode(self._send("Page.captureScreenshot", {"format": "png"}, session=True)["data"])
        if path is not None:
            atomic_write_bytes(Path(path), png)
        return png

    def close(self) -> None:
        """End the browser and remove its profile (idempotent)."""
        proc, self._proc = getattr(self, "_proc", None), None
        if proc is None:
            if getattr(self, "_profile", None):
                shutil.rmtree(self._profile, ignore_errors=True)
            return
        try:
            if self._ws is not None:
                try:
                    self._ws.send(json.dumps({"id": next(self._ids), "method": "Browser.close"}))
                except Exception:  # the browser may already be gone
                    pass
                self._ws.close()
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        finally:
            try:
                os.killpg(proc.pid, signal.SIGKILL)  # its renderer and GPU processes, if any are left
            except (ProcessLookupError, PermissionError):
                pass
            shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> "HeadlessChromium":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
