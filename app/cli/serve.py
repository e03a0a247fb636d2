"""``omnituner serve``: the browser dashboard."""

from __future__ import annotations

import argparse

from sim.errors import OmnitunerError


def cmd_serve(args: argparse.Namespace) -> int:
    import os

    from app.server import serve

    host = args.host or os.environ.get("OMNITUNER_HOST") or "127.0.0.1"
    port = args.port
    if port is None:
        text = os.environ.get("OMNITUNER_PORT", "8080")
        try:
            port = int(text)
        except ValueError:
            raise OmnitunerError(f"OMNITUNER_PORT must be a port number (got {text!r})") \
                from None
    presets = args.presets or os.environ.get("OMNITUNER_PRESETS") or None
    return serve(host=host, port=port, presets_dir=presets)


def register(sub) -> None:
    p = sub.add_parser("serve", help="start the browser dashboard")
    p.add_argument("--host", default=None,
                   help="address to bind (default $OMNITUNER_HOST or 127.0.0.1; 0.0.0.0 to "
                   "serve a network)")
    p.add_argument("--port", type=int, default=None,
                   help="port (default $OMNITUNER_PORT or 8080)")
    p.add_argument("--presets", default=None, metavar="DIR",
                   help="folder of saved presets (default $OMNITUNER_PRESETS or "
                   "~/.local/share/omnituner/presets)")
    p.set_defaults(func=cmd_serve)
