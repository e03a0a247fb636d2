"""``omnituner serve``: the browser dashboard."""

from __future__ import annotations

import argparse

from sim.errors import OmnitunerError

from . import common


def cmd_serve(args: argparse.Namespace) -> int:
    import os

    from app.server import serve

    host = args.host or os.environ.get("OMNITUNER_HOST") or "127.0.0.1"
    port = args.port
    if port is None:
        text = os.environ.get("OMNITUNER_PORT", "8080")
        try:
            port = common.integer(text)
        except argparse.ArgumentTypeError:
            raise OmnitunerError(f"OMNITUNER_PORT must be a port number (got {text!r})") \
                from None
    presets = args.presets or os.environ.get("OMNITUNER_PRESETS") or None
    token = args.token if args.token is not None else os.environ.get("OMNITUNER_TOKEN")
    if args.token_file is not None:
        from sim.files import read_text_file

        if args.token is not None:
            raise OmnitunerError("give --token or --token-file, not both")
        token = read_text_file(args.token_file, 4096, OmnitunerError).strip()
        if not token:
            raise OmnitunerError(f"--token-file {args.token_file}: the file is empty")
    # a port named with --port is that port or an error; the default (8080 or
    # $OMNITUNER_PORT) moves on to the next free port when it is busy
    return serve(host=host, port=port, presets_dir=presets, token=token,
                 allow_origins=tuple(args.allow_origin), exact_port=args.port is not None,
                 certfile=args.certfile, keyfile=args.keyfile)


def register(sub) -> None:
    p = sub.add_parser("serve", help="start the browser dashboard")
    p.add_argument("--host", default=None,
                   help="address to bind (default $OMNITUNER_HOST or 127.0.0.1; 0.0.0.0 to "
                   "serve a network, which requires a token)")
    p.add_argument("--port", type=common.integer, default=None,
                   help="port; if it is busy, an error (default $OMNITUNER_PORT or 8080, "
                   "or the next free port after it)")
    p.add_argument("--presets", default=None, metavar="DIR",
                   help="folder of saved presets (default $OMNITUNER_PRESETS or "
                   "~/.local/share/omnituner/presets)")
    p.add_argument("--token", default=None,
                   help="token every request must present (default $OMNITUNER_TOKEN; "
                   "generated and printed in the URL when serving beyond loopback; "
                   "optional on loopback)")
    p.add_argument("--token-file", default=None, metavar="PATH",
                   help="read the token from this file (it then is not in the process "
                   "list, as --token would be)")
    p.add_argument("--certfile", default=None, metavar="PEM",
                   help="serve HTTPS with this certificate (chain), with --keyfile; the "
                   "cookie is then Secure and __Host-")
    p.add_argument("--keyfile", default=None, metavar="PEM",
                   help="the private key of --certfile")
    p.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                   help="another origin whose pages may use the dashboard, e.g. "
                   "https://lab.example:8443 (repeatable)")
    p.set_defaults(func=cmd_serve)
