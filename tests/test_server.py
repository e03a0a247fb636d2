"""The server process: it binds where told, prints its URL, and stops on SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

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


def _listening(port: int) -> set[str]:
    """Local addresses listening on ``port``, from /proc/net/tcp{,6}."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if state == "0A" and int(p, 16) == port:  # LISTEN
                if len(addr) == 8:
                    found.add(".".join(str(int(addr[i:i + 2], 16)) for i in (6, 4, 2, 0)))
                else:
                    found.add(addr)
    return found


def test_serve_binds_loopback_unless_told():
    s = Server()
    try:
        assert _listening(s.port) == {"127.0.0.1"}
    finally:
        s.stop()
    s = Server("--host", "0.0.0.0")
    try:
        assert _listening(s.port) == {"0.0.0.0"}
    finally:
        s.stop()


def test_serve_reads_host_port_and_presets_from_the_environment(tmp_path):
    import os

    from tests.browser.conftest import free_port

    port = free_port()
    env = dict(os.environ, OMNITUNER_PORT=str(port), OMNITUNER_PRESETS=str(tmp_path / "p"))
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = [proc.stdout.readline() for _ in range(2)]
        while not any("presets folder" in x for x in lines):
            lines.append(proc.stdout.readline())
        assert any(f"127.0.0.1:{port}" in x for x in lines)
        assert any(str(tmp_path / "p") in x for x in lines)
    finally:
        proc.terminate()
        proc.wait(10)
    env["OMNITUNER_PORT"] = "eighty"
    out = subprocess.run([sys.executable, "-m", "app.cli", "serve"], env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "OMNITUNER_PORT must be a port number" in out.stderr


def test_serve_refuses_a_bad_port():
    out = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--port", "70000"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--port" in out.stderr and "Traceback" not in out.stderr
