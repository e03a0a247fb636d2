"""Fixtures for the browser tests: the real server in a subprocess, Chromium via Playwright.

Chromium is Debian's (``/usr/bin/chromium``) or the one ``OMNITUNER_CHROMIUM`` names; a
machine with Playwright's own browser installed can set ``OMNITUNER_CHROMIUM=playwright``.
Without a browser the tests are skipped, except under CI (``CI=true``), where that fails.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run", "--disable-quic"]
ARTIFACTS = Path(__file__).resolve().parent.parent / "_artifacts"


def chromium_path() -> str | None:
    env = os.environ.get("OMNITUNER_CHROMIUM")
    if env:
        return None if env == "playwright" else env
    for candidate in ("/usr/bin/chromium", shutil.which("chromium") or "",
                      shutil.which("chromium-browser") or ""):
        if candidate and Path(candidate).exists():
            return candidate
    return ""  # none found


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, *args: str) -> None:
        self.port = free_port()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--port", str(self.port), *args],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 60
        self.url = None
        self.output: list[str] = []
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.output.append(line)
            m = re.search(r"omnituner dashboard: (http://\S+)", line)
            if m:
                self.url = m.group(1)
                break
        if self.url is None:
            self.proc.kill()
            raise RuntimeError("server did not start:\n" + "".join(self.output))

    def stop(self) -> int:
        self.proc.terminate()
        try:
            return self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return -9


@pytest.fixture(scope="session")
def presets_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("presets")


#: The browser tests' server requires a token, so every page goes through the gate's
#: token check (``?token=`` once, then its cookie, on the page and on the websocket).
BROWSER_TOKEN = "browser-test-token-0123456789"


@pytest.fixture(scope="session")
def server(presets_dir):
    s = Server("--presets", str(presets_dir), "--token", BROWSER_TOKEN)
    yield s
    s.stop()


@pytest.fixture(scope="session")
def browser():
    path = chromium_path()
    if path == "":
        if os.environ.get("CI"):
            pytest.fail("Chromium not found: install Debian's chromium (apt-get install chromium)")
        pytest.skip("no Chromium: apt-get install chromium, or set OMNITUNER_CHROMIUM")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        kwargs = {"args": CHROMIUM_FLAGS}
        if path:
            kwargs["executable_path"] = path
        b = p.chromium.launch(**kwargs)
        yield b
        b.close()


@pytest.fixture
def page(browser, server):
    context = browser.new_context(viewport={"width": 1600, "height": 1000})
    pg = context.new_page()
    pg.goto(server.url)
    wait_ready(pg)
    yield pg
    context.close()


def wait_ready(pg, timeout: float = 30_000) -> None:
    pg.wait_for_selector('[data-metric="x.overshoot_pct"]', timeout=timeout)
    pg.wait_for_selector("#ot-status", timeout=timeout)


def shot(pg, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    pg.screenshot(path=str(path))
    return path
