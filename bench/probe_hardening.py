"""Figures of issue 26's hardening, for this tree and optionally an older one (--tree).

Every server binds 127.0.0.1; every loop is bounded. For each tree it measures:

* the server's VmRSS growth over N requests for ``"/" * k + "index.html"`` and N for
  unknown ``/img-k.png`` (item 2);
* how many wrong-token requests are answered in 3 s with 8 connections at once (item 14);
* seconds from SIGTERM to exit while a thread of the server holds the GIL (a
  catastrophic regex), capped at 15 s (item 10).

    python bench/probe_hardening.py [--tree OLD_CHECKOUT] [--requests 150] [--json]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
TOKEN = "probe-token-0123456789"
STUCK = r"""
import os, re, sys, threading, time
go = sys.argv[1]
def stuck():
    while not os.path.exists(go):
        time.sleep(0.05)
    re.match(r"(a+)+$", "a" * 60 + "b")
threading.Thread(target=stuck, daemon=True).start()
from app.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(tree: Path, go: Path, *args: str) -> tuple[subprocess.Popen, int]:
    port = _port()
    proc = subprocess.Popen([sys.executable, "-c", STUCK, str(go), "serve", "--port",
                             str(port), "--presets", tempfile.mkdtemp(), *args],
                            cwd=tree, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env={**os.environ, "PYTHONPATH": str(tree)})
    for _ in range(200):
        line = proc.stdout.readline() if proc.stdout else ""
        if "omnituner dashboard:" in line or not line:
            break
    return proc, port


def _rss(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def _code(url: str, headers: dict | None = None) -> int:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}),
                                    timeout=30) as r:
            r.read()
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def probe(tree: Path, requests: int) -> dict:
    out: dict = {"tree": str(tree)}
    with tempfile.TemporaryDirectory() as tmp:
        go = Path(tmp) / "go"
        proc, port = _start(tree, go, "--token", TOKEN)
        base = f"http://127.0.0.1:{port}"
        auth = {"Authorization": f"token {TOKEN}"}
        try:
            _code(base + "/", auth)
            before = _rss(proc.pid)
            for k in range(1, requests + 1):
                _code(base + "/" * k + "index.html", auth)
                _code(f"{base}/img-{k}.png", auth)
            out["gate_rss_growth_mb"] = round((_rss(proc.pid) - before) / 1024, 1)
            stop = time.monotonic() + 3.0

            def guess(i: int) -> int:
                n = 0
                while time.monotonic() < stop:
                    _code(f"{base}/?token=wrong-{i}-{n:08d}")
                    n += 1
                return n

            with concurrent.futures.ThreadPoolExecutor(8) as pool:
                out["wrong_tokens_per_s"] = round(sum(pool.map(guess, range(8))) / 3.0, 1)
            go.touch()
            time.sleep(1.0)
            t0 = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(15)
                out["sigterm_stuck_s"] = round(time.monotonic() - t0, 2)
            except subprocess.TimeoutExpired:
                out["sigterm_stuck_s"] = "over 15 (killed)"
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", default=None, help="an older checkout to compare with")
    ap.add_argument("--requests", type=int, default=150)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    trees = [HERE] + ([Path(args.tree).resolve()] if args.tree else [])
    results = [probe(t, args.requests) for t in trees]
    if args.json:
        print(json.dumps(results))
        return
    for r in results:
        print(r)


if __name__ == "__main__":
    main()
