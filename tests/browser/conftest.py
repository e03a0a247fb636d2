"""Fixtures for the browser tests: the real server in a subprocess, Chromium via Playwright.

Chromium is Debian's (``/usr/bin/chromium``) or the one ``OMNITUNER_CHROMIUM`` names; a
machine with Playwright's own browser installed can set ``OMNITUNER_CHROMIUM=playwright``.
Without a browser the tests are skipped, except under CI (``CI=true``), where that fails.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.support.browser import Server, chromium, chromium_path

__all__ = ["Server", "wait_ready", "shot"]

ARTIFACTS = Path(__file__).resolve().parent.parent / "_artifacts"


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

    with sync_playwright() as p, chromium(p) as b:
        yield b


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
