"""``omnituner serve``: the viser server hosting one :class:`TuningSession` per tab."""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

from sim.errors import OmnitunerError


class Dashboard:
    """Owns the sessions of a running server."""

    def __init__(self, server, presets_dir: Path | None = None) -> None:
        from sim.library import PresetLibrary

        from .offload import Offloader
        from .session import TuningSession

        self.server = server
        self.library = PresetLibrary(presets_dir)
        self.offload = Offloader()
        self.sessions: dict[int, TuningSession] = {}
        self._lock = threading.Lock()

        @server.on_client_connect
        def _(client) -> None:
            session = TuningSession(client, self.library, offload=self.offload)
            with self._lock:
                self.sessions[client.client_id] = session

        @server.on_client_disconnect
        def _(client) -> None:
            with self._lock:
                session = self.sessions.pop(client.client_id, None)
            if session is not None:
                session.close()

    def close(self) -> None:
        with self._lock:
            sessions, self.sessions = list(self.sessions.values()), {}
        for s in sessions:
            s.close()
        self.offload.close()


def serve(host: str = "127.0.0.1", port: int = 8080, presets_dir: str | None = None,
          ready: threading.Event | None = None, stop: threading.Event | None = None) -> int:
    """Run the dashboard until SIGINT or SIGTERM (or ``stop`` is set)."""
    if not 0 < port < 65536:
        raise OmnitunerError(f"--port must be between 1 and 65535 (got {port})")
    import viser

    # python-control takes about 2 s to import; do it now, not in the first tab's session
    threading.Thread(target=lambda: __import__("control"), daemon=True).start()
    try:
        server = viser.ViserServer(host=host, port=port, verbose=False, label="omnituner")
    except OSError as exc:
        raise OmnitunerError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    server.scene.set_up_direction("+z")
    dashboard = Dashboard(server, Path(presets_dir) if presets_dir else None)
    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    actual = server.get_port()
    if actual != port:
        print(f"omnituner: port {port} is busy, using {actual}", file=sys.stderr)
    print(f"omnituner dashboard: http://{shown}:{actual}", flush=True)
    print(f"omnituner: presets folder {dashboard.library.folder}", flush=True)
    if ready is not None:
        ready.set()
    try:
        while not stop.wait(0.5):
            pass
    finally:
        dashboard.close()  # sessions first, so nothing is queued on a stopped server
        server.stop()
    print("omnituner: stopped", flush=True)
    return 0
