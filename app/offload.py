"""A process for the heavy side computations (the Analysis tab).

Simulations in Python hold the GIL; an analysis computed in a thread of the server
would stall every session's slider updates while it runs. It runs in one separate,
lower-priority process instead, shared by the sessions of a server.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any


def _lower_priority() -> None:  # pragma: no cover - runs in the child
    # Ctrl-C in the terminal reaches the whole process group; the server stops this
    # process itself, so the child ignores SIGINT instead of printing a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError):
        os.nice(10)


class Offloader:
    """Run picklable functions in one spawned worker process, started on first use."""

    def __init__(self) -> None:
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()

    def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        with self._lock:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(
                    max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                    initializer=_lower_priority)
            pool = self._pool
        return pool.submit(fn, *args).result()

    def close(self) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)


def kill_all() -> None:
    """SIGKILL every child process of this process's pools (the server's last act)."""
    import multiprocessing as mp

    for child in mp.active_children():
        with contextlib.suppress(Exception):
            child.kill()
