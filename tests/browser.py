"""A real headless browser for the report tests: Chromium driven over its DevTools protocol.

`find_chromium()` gives the browser's path, or None where none is installed (the tests skip).
The DevTools connection is a websocket made with tornado (installed with dask's distributed).
`Page(path)` opens a local HTML file in a fresh headless Chromium and collects every script
error (uncaught exceptions and console errors); `evaluate` runs JavaScript in the page and
`mouse_move` sends a real pointer event, as a person's mouse would.
"""
from __future__ import annotations

import asyncio
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "chrome")


def find_chromium() -> str | None:
    return next((path for path in map(shutil.which, CANDIDATES) if path), None)


class Page:
    def __init__(self, path: Path, width: int = 1280, height: int = 2000, timeout: float = 60.0):
        self.errors: list[str] = []
        self.timeout = timeout
        self._profile = tempfile.TemporaryDirectory(prefix="heartlander-chromium-")
        self._process = subprocess.Popen(
            [find_chromium(), "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--remote-debugging-port=0", f"--user-data-dir={self._profile.name}",
             f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        self._loop = asyncio.new_event_loop()
        self._id = 0
        try:
            self._loop.run_until_complete(self._open(Path(path).resolve().as_uri()))
        except BaseException:
            self.close()
            raise

    def _port(self) -> int:
        marker = Path(self._profile.name) / "DevToolsActivePort"
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if marker.exists() and marker.read_text().strip():
                return int(marker.read_text().split()[0])
            if self._process.poll() is not None:
                raise RuntimeError(f"chromium exited with {self._process.returncode}")
            time.sleep(0.1)
        raise TimeoutError("chromium did not open its DevTools port")

    async def _open(self, url: str) -> None:
        from tornado.httpclient import AsyncHTTPClient
        from tornado.websocket import websocket_connect
        port = self._port()
        targets = json.loads((await AsyncHTTPClient().fetch(f"http://127.0.0.1:{port}/json/list")).body)
        page = next(t for t in targets if t["type"] == "page")
        self._socket = await websocket_connect(page["webSocketDebuggerUrl"], max_message_size=64 * 2**20)
        for method in ("Runtime.enable", "Log.enable", "Page.enable"):
            await self._call(method)
        await self._call("Page.navigate", {"url": url})
        await self._wait_for("Page.loadEventFired")

    async def _call(self, method: str, params: dict | None = None) -> dict:
        self._id += 1
        ident = self._id
        await self._socket.write_message(json.dumps({"id": ident, "method": method, "params": params or {}}))
        while True:
            message = await self._next()
            if message.get("id") == ident:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})

    async def _wait_for(self, event: str) -> dict:
        while True:
            message = await self._next()
            if message.get("method") == event:
                return message.get("params", {})

    async def _next(self) -> dict:
        text = await asyncio.wait_for(self._socket.read_message(), self.timeout)
        if text is None:
            raise RuntimeError("chromium closed the DevTools connection")
        message = json.loads(text)
        method, params = message.get("method"), message.get("params", {})
        if method == "Runtime.exceptionThrown":
            details = params["exceptionDetails"]
            self.errors.append(details.get("exception", {}).get("description") or details.get("text", ""))
        elif method == "Runtime.consoleAPICalled" and params.get("type") == "error":
            self.errors.append(" ".join(str(a.get("value", a.get("description", ""))) for a in params["args"]))
        elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
            self.errors.append(params["entry"].get("text", ""))
        return message

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (a promise awaited)."""
        result = self._loop.run_until_complete(self._call(
            "Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": True}))
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def mouse_move(self, x: float, y: float) -> None:
        self._loop.run_until_complete(self._call("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x, "y": y}))

    def drag(self, start: tuple[float, float], end: tuple[float, float], steps: int = 8) -> None:
        """Press the left button at `start`, move to `end` in `steps`, release: a zoom box."""
        async def drag():
            await self._call("Input.dispatchMouseEvent", {"type": "mousePressed", "x": start[0], "y": start[1],
                                                          "button": "left", "buttons": 1, "clickCount": 1})
            for k in range(1, steps + 1):
                x = start[0] + (end[0] - start[0]) * k / steps
                y = start[1] + (end[1] - start[1]) * k / steps
                await self._call("Input.dispatchMouseEvent", {"type": "mouseMoved", "x": x, "y": y,
                                                              "button": "left", "buttons": 1})
            await self._call("Input.dispatchMouseEvent", {"type": "mouseReleased", "x": end[0], "y": end[1],
                                                          "button": "left", "buttons": 0, "clickCount": 1})
        self._loop.run_until_complete(drag())

    def emulate_print(self) -> None:
        """Lay the page out as for print (CSS media `print`)."""
        self._loop.run_until_complete(self._call("Emulation.setEmulatedMedia", {"media": "print"}))

    def screenshot(self, path: Path) -> Path:
        import base64
        data = self._loop.run_until_complete(self._call("Page.captureScreenshot", {"format": "png"}))["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)

    def close(self) -> None:
        # Chromium's helper processes (renderer, crash handler) outlive the main one and keep
        # writing into the profile: end the whole process group before the profile goes.
        self._signal_group(signal.SIGTERM)
        try:
            self._process.wait(10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait(10)
        self._signal_group(signal.SIGKILL)
        self._loop.close()
        for _ in range(20):
            try:
                self._profile.cleanup()
                return
            except OSError:  # a helper still finishing its last write
                time.sleep(0.1)
        shutil.rmtree(self._profile.name, ignore_errors=True)

    def _signal_group(self, sig: int) -> None:
        try:
            os.killpg(self._process.pid, sig)
        except ProcessLookupError:
            pass

    def __enter__(self) -> Page:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
