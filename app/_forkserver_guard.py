"""Imported first by the job fork server (``app.jobs.PRELOAD``): it ends the fork server
when the server that started it ends, however it ends.

The fork server leaves by itself only once its preloads are imported and it reads the
end of its pipe; a server killed with ``kill -9`` while the fork server still imports
scipy on a busy machine would leave it (and multiprocessing's resource tracker, which
waits for it) running for many seconds. A daemon thread waits on a pidfd of the
parent (the server: the fork server is its direct child) and kills this process when
it ends. No ``PR_SET_PDEATHSIG`` here: that fires when the server *thread* that
started the fork server exits, which is no reason to end the jobs. (Job processes
themselves watch the server with :func:`sim.sandbox.die_with`; this module must stay
free of ``sim`` imports so that it runs before the slow preloads.)
"""

from __future__ import annotations

import os
import select
import signal
import threading


def _watch(pid: int) -> None:  # pragma: no cover - runs in the fork server
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        return
    select.select([fd], [], [])
    os.kill(os.getpid(), signal.SIGKILL)


if os.getppid() != 1:
    threading.Thread(target=_watch, args=(os.getppid(),), name="omnituner-lifeline",
                     daemon=True).start()
