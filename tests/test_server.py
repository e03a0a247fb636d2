"""The server process: it binds where told, prints its URL, and stops on SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest

from tests.support.browser import Lines, Server


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_serve_stops_cleanly_on_a_signal(sig):
    s = Server()
    assert s.url.startswith("http://127.0.0.1:")
    with urllib.request.urlopen(s.url, timeout=10) as r:
        assert r.status == 200 and b"<html" in r.read(2000).lower()
    s.proc.send_signal(sig)
    code = s.proc.wait(5)  # the deadline: TimeoutExpired fails the test
    assert code == 0
    assert s.lines.wait_for("stopped", 5) is not None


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

    from tests.support.browser import free_port

    port = free_port()
    env = dict(os.environ, OMNITUNER_PORT=str(port), OMNITUNER_PRESETS=str(tmp_path / "p"))
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = Lines(proc.stdout)
        assert lines.wait_for(f"127\\.0\\.0\\.1:{port}", 60) is not None
        folder = lines.wait_for("presets folder (.*)$", 10)
        assert folder is not None and folder.group(1).strip() == str(tmp_path / "p")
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


def _occupied():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    return s


def test_serve_refuses_a_busy_port_given_with_port():
    with _occupied() as s:
        port = s.getsockname()[1]
        out = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--port", str(port)],
                             capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert out.stderr.strip().splitlines() == [
        f"omnituner: error: --port {port} is busy on 127.0.0.1: choose another port, or "
        "leave out --port to take the next free one"]
    assert "omnituner dashboard" not in out.stdout


def test_bind_takes_the_next_port_only_when_not_exact():
    from app.gate import bind
    from sim.errors import OmnitunerError

    with _occupied() as s:
        port = s.getsockname()[1]
        with pytest.raises(OmnitunerError, match=f"--port {port} is busy"):
            bind("127.0.0.1", port, exact=True)
        with bind("127.0.0.1", port) as moved:
            assert moved.getsockname()[1] > port
