"""A raw websocket client of the dashboard, as a script or an attacker would write one."""

from __future__ import annotations

import msgspec
import viser
from viser import _messages as m
from websockets.sync.client import connect

PROTOCOL = f"viser-v{viser.__version__}"


def encode(message) -> bytes:
    """A message as the page sends it: one msgpack map with its ``type``."""
    return msgspec.msgpack.encode(message.as_serializable_dict())


def camera() -> bytes:
    return encode(m.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.3, -0.5, 0.5), fov=1.0, near=0.01, far=100.0,
        image_height=600, image_width=800, look_at=(0.0, 0.0, 0.0),
        up_direction=(0.0, 0.0, 1.0)))


def open_ws(url: str, origin: str | None = None, headers: dict | None = None, **kw):
    """A websocket to ``url`` (http:// or ws://) offering viser's subprotocol."""
    ws_url = url.replace("http://", "ws://", 1)
    extra = dict(headers or {})
    return connect(ws_url, subprotocols=[PROTOCOL], origin=origin, additional_headers=extra,
                   compression=None, open_timeout=20, max_size=None, **kw)


def decode(raw: bytes) -> list[dict]:
    """The messages of one server->client frame (hybrid format: length, msgpack, buffers)."""
    n = int.from_bytes(raw[:8], "little")
    out = msgspec.msgpack.decode(raw[8:8 + n])
    return out if isinstance(out, list) else [out]
