"""The server process: it binds where told, prints its URL, and stops on SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import urllib.request

import pytest

from tests.browser.conftest import Server


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_serve_stops_cleanly_on_a_signal(sig):
    s = Server()
    assert s.url.startswith("http://127.0.0.1:")
    with urllib.request.urlopen(s.url, timeout=10) as r:
        assert r.status == 200 and b"<html" in r.read(2000).lower()
    t0 = time.monotonic()
    s.proc.send_signal(sig)
    code = s.proc.wait(10)
    assert code == 0
    assert time.monotonic() - t0 < 5
    assert "stopped" in s.proc.stdout.read()


def test_serve_binds_loopback_by_default():
    out = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--help"],
                         capture_output=True, text=True)
    assert "default 127.0.0.1" in out.stdout


def test_serve_refuses_a_bad_port():
    out = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--port", "70000"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--port" in out.stderr and "Traceback" not in out.stderr
