"""Heavy side computations of one session, out of the server's process.

Simulations in Python hold the GIL; an analysis, a map or a tuning run computed in a
thread of the server would stall every other session's updates. Each session owns one
:class:`Offloader`; :meth:`Offloader.run` runs a picklable function in a child process
of that session, one child per kind of job (the function's name), so one session's
jobs never wait for another's. Each kind is a :class:`app.jobs.JobRunner`: a job is
killed at once when a newer request of its kind cancels it or the tab closes, and is
stopped at its time limit.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from .jobs import JobRunner, kill_all  # noqa: F401 - kill_all: the server's last act

#: Time limit of a job [s], by the name of the function it runs; others get DEFAULT_LIMIT.
LIMITS = {"analysis_report": 90.0, "tune": 300.0, "tune_job": 300.0, "fit_job": 300.0,
          "map_view": 300.0, "robust": 300.0, "simulate_job": 30.0,
          "track_job": 30.0}
DEFAULT_LIMIT = 120.0


class Offloader:
    """One session's job processes, one per kind of job, started on first use."""

    def __init__(self, name: str = "session") -> None:
        self.name = name
        self._runners: dict[str, JobRunner] = {}
        self._lock = threading.Lock()
        self._closed = False

    def runner(self, kind: str) -> JobRunner:
        with self._lock:
            r = self._runners.get(kind)
            if r is None:
                r = JobRunner(f"{kind} of {self.name}", LIMITS.get(kind, DEFAULT_LIMIT))
                if self._closed:
                    r.close()
                self._runners[kind] = r
            return r

    def run(self, fn: Callable[..., Any], *args: Any,
            progress: Callable[[float, str], None] | None = None,
            ticket: int | None = None) -> Any:
        """``fn(*args)`` in this session's process for ``fn``'s kind (see JobRunner.run)."""
        return self.runner(fn.__name__).run(fn, *args, progress=progress, ticket=ticket)

    def cancel(self, fn: Callable[..., Any], below: int | None = None) -> None:
        """Stop the running job of ``fn``'s kind (only an older one with ``below``)."""
        self.runner(fn.__name__).cancel(below)

    def close(self) -> None:
        """Kill every job process of the session (its tab closed)."""
        with self._lock:
            self._closed = True
            runners = list(self._runners.values())
        for r in runners:
            r.close()


def interrupter(offload: Offloader | None, fn: Callable[..., Any]) -> Callable[[], None] | None:
    """For :class:`app.worker.LatestWins`: cancel the running job of ``fn``'s kind."""
    if offload is None or not isinstance(offload, Offloader):
        return None
    return lambda: offload.cancel(fn)


def run_in(offload: Offloader | None, fn: Callable[..., Any], *args: Any,
           progress: Callable[[float, str], None] | None = None) -> Any:
    """``fn(*args)`` in ``offload``'s process for ``fn``'s kind, or in this thread when
    there is no offload (tests, ``--no-offload``); ``progress`` is passed on to ``fn``."""
    if offload is None:
        return fn(*args) if progress is None else fn(*args, progress=progress)
    return offload.run(fn, *args, progress=progress)


class RestedJob:
    """A panel's ``job(config, *extra())`` rerun once the settings have rested: on its own
    :class:`app.worker.LatestWins` worker (a newer request cancels the running one), in
    the offload process when there is one. Settings that do not build a config run
    nothing. ``show(request, result)`` and ``failed(request, exc)`` get the outcome,
    ``request`` the job's arguments."""

    def __init__(self, job: Callable[..., Any], build_config: Callable[[], Any],
                 show: Callable[[tuple, Any], None],
                 failed: Callable[[tuple, BaseException], None],
                 offload: Offloader | None = None, name: str = "job",
                 extra: Callable[[], tuple] = tuple) -> None:
        from sim.errors import OmnitunerError

        from .worker import AfterRest, LatestWins

        def fire() -> None:
            try:
                config = build_config()
            except OmnitunerError:
                return
            self.worker.submit((config, *extra()))

        self._rest = AfterRest(fire)
        self.worker = LatestWins(lambda request: run_in(offload, job, *request), show, failed,
                                 name=name, interrupt=interrupter(offload, job))

    def schedule(self, delay: float) -> None:
        """Run once the settings have rested ``delay`` seconds."""
        self._rest.schedule(delay)

    def cancel(self) -> None:
        """Drop a scheduled run (not one already computing)."""
        self._rest.cancel()

    def close(self) -> None:
        self._rest.close()
        self.worker.close()
