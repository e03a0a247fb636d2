"""A long computation in its own process, reporting progress (the Robot data fit).

A fit holds the GIL for a second or more; in a thread of the server it would stall
every session's sliders. :class:`ProgressJob` runs it in a spawned, lower-priority
child process instead. The child calls ``fn(*args, progress=report)``; each report
and the result come back over a pipe, read by one thread of the server that hands
them to the callbacks. Starting a job while one runs cancels the running one (the
newest request wins); :meth:`close` ends it with the session.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import traceback
from collections.abc import Callable
from typing import Any

_CTX = multiprocessing.get_context("spawn")


def _child(conn, fn: Callable[..., Any], args: tuple) -> None:  # pragma: no cover - child
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the server stops its children itself
    with contextlib.suppress(OSError):
        os.nice(10)
    from sim.errors import OmnitunerError

    def report(fraction: float, text: str) -> None:
        conn.send(("progress", float(fraction), str(text)))

    try:
        result = fn(*args, progress=report)
    except OmnitunerError as exc:
        conn.send(("error", str(exc)))
    except Exception as exc:
        conn.send(("error", f"{exc.__class__.__name__}: {exc}"))
    else:
        conn.send(("done", result))
    finally:
        conn.close()


class ProgressJob:
    """At most one child process at a time; callbacks run on a reader thread."""

    def __init__(self, on_progress: Callable[[float, str], None],
                 on_done: Callable[[Any], None], on_error: Callable[[str], None],
                 name: str = "job") -> None:
        self._on_progress, self._on_done, self._on_error = on_progress, on_done, on_error
        self._name = name
        self._lock = threading.Lock()
        self._proc = None
        self._generation = 0
        self._closed = False

    @property
    def running(self) -> bool:
        with self._lock:
            return self._proc is not None and self._proc.is_alive()

    def start(self, fn: Callable[..., Any], *args: Any) -> None:
        """Run ``fn(*args, progress=...)`` in a new child, cancelling the running one."""
        with self._lock:
            if self._closed:
                return
            self._stop_locked()
            self._generation += 1
            gen = self._generation
            recv, send = _CTX.Pipe(duplex=False)
            proc = _CTX.Process(target=_child, args=(send, fn, args), daemon=True,
                                name=self._name)
            proc.start()
            send.close()  # the child holds the only writer: EOF when it ends
            self._proc = proc
        threading.Thread(target=self._read, args=(recv, proc, gen), daemon=True,
                         name=f"{self._name}-reader").start()

    def cancel(self) -> None:
        with self._lock:
            self._generation += 1
            self._stop_locked()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._generation += 1
            self._stop_locked()

    def _stop_locked(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and proc.is_alive():
            proc.terminate()
            proc.join(2.0)
            if proc.is_alive():  # pragma: no cover - a child that ignores SIGTERM
                proc.kill()

    def _current(self, gen: int) -> bool:
        with self._lock:
            return gen == self._generation and not self._closed

    def _read(self, conn, proc, gen: int) -> None:
        finished = False
        try:
            while True:
                try:
                    msg = conn.recv()
                except (EOFError, OSError):
                    break
                if not self._current(gen):
                    continue  # a cancelled job: drain quietly
                try:
                    if msg[0] == "progress":
                        self._on_progress(msg[1], msg[2])
                    elif msg[0] == "done":
                        finished = True
                        self._on_done(msg[1])
                    else:
                        finished = True
                        self._on_error(msg[1])
                except Exception:  # pragma: no cover - a closed client, say
                    traceback.print_exc()
        finally:
            conn.close()
            proc.join(5.0)
            if not finished and self._current(gen):
                self._on_error(f"the {self._name} process ended unexpectedly "
                               f"(exit code {proc.exitcode})")
            with self._lock:
                if self._proc is proc:
                    self._proc = None
