"""The front door: Origin, Host and token checks on HTTP and websockets; bad --host values.

Each test starts the real ``omnituner serve`` in a subprocess and talks to it as a
browser on another origin, a script without the token, or a client that found viser's
own port would.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus

from tests.rawclient import camera, open_ws
from tests.support.browser import Server

TOKEN = "test-token-0123456789"


@pytest.fixture(scope="module")
def open_server(tmp_path_factory):
    s = Server("--presets", str(tmp_path_factory.mktemp("p")))
    yield s
    s.stop()


@pytest.fixture(scope="module")
def token_server(tmp_path_factory):
    s = Server("--presets", str(tmp_path_factory.mktemp("p")), "--token", TOKEN)
    yield s
    s.stop()


def status(url: str, headers: dict | None = None) -> tuple[int, dict, bytes]:
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=20) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


class _NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *a, **k):
        return None


def no_redirect(url: str, headers: dict | None = None) -> tuple[int, dict, bytes]:
    """(status, headers, body) of ``url`` itself, a redirect not followed."""
    opener = urllib.request.build_opener(_NoRedirect)
    try:
        with opener.open(urllib.request.Request(url, headers=headers or {}), timeout=20) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def base(s: Server) -> str:
    return f"http://127.0.0.1:{s.port}"


def ws_refused(url: str, **kw) -> int:
    with pytest.raises(InvalidStatus) as e:
        open_ws(url, **kw).close()
    return e.value.response.status_code


def test_a_websocket_from_a_foreign_origin_is_refused(open_server):
    assert ws_refused(base(open_server), origin="http://evil.example") == 403
    assert ws_refused(base(open_server), origin="null") == 403
    # the page's own origin opens, and viser starts talking
    with open_ws(base(open_server), origin=base(open_server)) as ws:
        ws.send(camera())
        assert len(ws.recv(timeout=20)) > 0


def test_http_from_a_foreign_origin_or_host_is_refused(open_server):
    code, _, body = status(base(open_server) + "/", {"Origin": "http://evil.example"})
    assert code == 403 and b"origin" in body
    # DNS rebinding: the attacker's name resolves to 127.0.0.1, the Host header keeps it
    code, _, body = status(base(open_server) + "/", {"Host": f"evil.example:{open_server.port}"})
    assert code == 403 and b"host" in body
    code, headers, body = status(base(open_server) + "/", {"Host": f"localhost:{open_server.port}"})
    assert code == 200 and b"<html" in body[:2000].lower()
    assert headers.get("X-Frame-Options") == "SAMEORIGIN"


def test_an_allowed_origin_opens(tmp_path):
    s = Server("--presets", str(tmp_path), "--allow-origin", "https://lab.example:8443/")
    try:
        with open_ws(base(s), origin="https://lab.example:8443") as ws:
            ws.send(camera())
            assert len(ws.recv(timeout=20)) > 0
        assert ws_refused(base(s), origin="https://lab.example:8444") == 403
    finally:
        s.stop()


def test_without_the_token_http_and_websocket_get_403(token_server):
    assert token_server.url.endswith(f"/?token={TOKEN}")
    assert status(base(token_server) + "/")[0] == 403
    assert status(base(token_server) + "/?token=wrong-token-000")[0] == 403
    assert ws_refused(base(token_server), origin=base(token_server)) == 403
    assert ws_refused(base(token_server) + "/?token=nope", origin=base(token_server)) == 403
    code, _, body = status(base(token_server) + "/healthz")  # for health checks: no token
    assert code == 200 and body == b"ok\n"


def test_with_the_token_the_page_and_websocket_open(token_server):
    code, headers, _ = no_redirect(token_server.url)
    assert code == 303 and headers["Location"] == "/"  # the token leaves the address bar
    cookie = headers["Set-Cookie"].split(";")[0]
    name, value = cookie.split("=", 1)
    assert name == f"omnituner-session-{token_server.port}"
    assert TOKEN not in value  # a derived credential, not the token (issue 26 item 4)
    assert "HttpOnly" in headers["Set-Cookie"] and "SameSite=Strict" in headers["Set-Cookie"]
    # the cookie alone is enough afterwards, for the page and for its websocket
    assert status(base(token_server) + "/", {"Cookie": cookie})[0] == 200
    with open_ws(base(token_server), origin=base(token_server),
                 headers={"Cookie": cookie}) as ws:
        ws.send(camera())
        assert len(ws.recv(timeout=20)) > 0
    with open_ws(base(token_server), headers={"Authorization": f"token {TOKEN}"}) as ws:
        ws.send(camera())
        assert len(ws.recv(timeout=20)) > 0


def test_beyond_loopback_a_token_is_generated_and_required(tmp_path):
    s = Server("--presets", str(tmp_path), "--host", "0.0.0.0")
    try:
        m = re.search(r"\?token=([0-9a-f]{48})$", s.url)
        assert m, s.url
        assert status(base(s) + "/")[0] == 403
        assert no_redirect(base(s) + f"/?token={m.group(1)}")[0] == 303
        assert status(base(s) + "/", {"Authorization": f"token {m.group(1)}"})[0] == 200
        assert ws_refused(base(s)) == 403
    finally:
        s.stop()
    out = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--host", "0.0.0.0",
                          "--token", ""], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "a token is required" in out.stderr
    assert out.stderr.count("\n") == 1


def _listening_ports(pid: int) -> set[int]:
    """TCP ports process ``pid`` listens on (its socket inodes matched in /proc/net/tcp)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        cols = line.split()
        if cols[3] == "0A" and cols[9] in inodes:
            ports.add(int(cols[1].split(":")[1], 16))
    return ports


def test_a_client_of_viser_own_port_gets_no_session(open_server):
    inner = _listening_ports(open_server.proc.pid) - {open_server.port}
    assert len(inner) == 1, inner
    ws = open_ws(f"http://127.0.0.1:{inner.pop()}")
    ws.send(camera())
    deadline = time.monotonic() + 30
    with pytest.raises(ConnectionClosed) as e:  # closed by the server, not by the deadline
        while time.monotonic() < deadline:
            ws.recv(timeout=deadline - time.monotonic())
    assert e.value.rcvd is not None and e.value.rcvd.code == 1008


@pytest.mark.parametrize("host, match", [("999.1.1.1", "not an IPv4 address"),
                                         ("8.8.8.8", "cannot listen on 8.8.8.8"),
                                         ("no-such-host.invalid", "cannot resolve")])
def test_serve_refuses_a_host_it_cannot_bind_at_once(host, match):
    out = subprocess.run([sys.executable, "-m", "app.cli", "serve", "--host", host,
                          "--port", "18999"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert match in out.stderr and out.stderr.count("\n") == 1
