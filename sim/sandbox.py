"""A bounded child process for work on untrusted input (a user's bag, say).

:func:`run_bounded` runs ``fn(*args)`` in a child process with limits the kernel keeps
and the parent checks:

* **time**: the parent kills the child at ``Limits.seconds`` (and ``RLIMIT_CPU`` is set
  a little above, should the parent itself be stuck);
* **memory**: ``RLIMIT_AS`` (address space) of ``Limits.memory_bytes``: an allocation
  past it fails in the child (``MemoryError``), never in the caller;
* **temp space**: the child's ``TMPDIR`` (and ``SQLITE_TMPDIR``) is a private folder the
  parent made; ``RLIMIT_FSIZE`` caps every file the child writes at
  ``Limits.temp_bytes`` and the parent kills the child once the folder holds more than
  that in all; the folder is removed when the job ends, however it ends;
* **lifetime**: the child is killed by the kernel if its parent process dies
  (``PR_SET_PDEATHSIG``), and a watcher thread in the child ends it when the process
  that asked for the job (``os.getpid()`` of the caller, which with a fork server is
  not the child's parent) is gone, however it went (:func:`die_with`);
* **cancellation**: ``cancelled()``, polled every :data:`POLL` seconds, kills it at once
  (a closed tab).

A folder this module made is named ``omnituner-KIND-PID-…`` after the process that
owns it; :func:`private_tempdir` removes the folders of owners that no longer run (a
server killed with ``kill -9`` cannot remove its own).

Every refusal is the caller's own error type with one line.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import re
import resource
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import OmnitunerError

#: How often the parent looks at the child, its time and its temp folder [s].
POLL = 0.05
#: Time a child may take to start (imports) before its own limit starts [s].
START_LIMIT = 60.0
#: Prefix of every temp folder omnituner makes (``omnituner-KIND-PID-random``).
TEMP_PREFIX = "omnituner-"
_OWNED = re.compile(r"^omnituner-[a-z]+-(\d+)-")


@dataclass(frozen=True)
class Limits:
    """What one bounded job may use."""

    seconds: float = 30.0
    """wall-clock time before it is killed [s]"""
    memory_bytes: int = 3 * 1024**3
    """address space of the child [bytes] (``RLIMIT_AS``; includes the interpreter's own
    mappings, about 0.5 to 1 GiB with numpy and scipy loaded)"""
    temp_bytes: int = 256 * 1024**2
    """what the child may write to its temp folder, per file and in all [bytes]"""

    def __post_init__(self) -> None:
        if not (self.seconds > 0 and self.memory_bytes > 0 and self.temp_bytes > 0):
            raise ValueError("Limits must be positive")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive, and not ours to judge
        return True
    return True


def sweep_stale(root: str | Path | None = None) -> int:
    """Remove ``omnituner-KIND-PID-*`` folders of ``root`` (the temp folder) whose owner
    process no longer runs and that belong to this user. Returns how many."""
    root = Path(root or tempfile.gettempdir())
    removed = 0
    with contextlib.suppress(OSError):
        for entry in os.scandir(root):
            m = _OWNED.match(entry.name)
            if not m or not entry.is_dir(follow_symlinks=False):
                continue
            with contextlib.suppress(OSError):
                if entry.stat(follow_symlinks=False).st_uid != os.getuid():
                    continue
                if _alive(int(m.group(1))):
                    continue
                shutil.rmtree(entry.path, ignore_errors=True)
                removed += 1
    return removed


def private_tempdir(kind: str, root: str | Path | None = None) -> Path:
    """A new folder ``omnituner-KIND-PID-*`` (mode 700) owned by this process; stale
    ones of dead owners are removed first."""
    sweep_stale(root)
    return Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{kind}-{os.getpid()}-",
                                 dir=None if root is None else str(root)))


def remove_own_tempdirs(root: str | Path | None = None) -> None:
    """Remove every ``omnituner-*-PID-*`` folder of this process (a forced exit)."""
    root = Path(root or tempfile.gettempdir())
    me = str(os.getpid())
    with contextlib.suppress(OSError):
        for entry in os.scandir(root):
            m = _OWNED.match(entry.name)
            if m and m.group(1) == me:
                shutil.rmtree(entry.path, ignore_errors=True)


def scrub_temp_paths(text: str) -> str:
    """``text`` with every path inside an omnituner temp folder cut to its last part
    (a message shown to a page must not tell it the server's temp paths)."""
    root = re.escape(tempfile.gettempdir().rstrip("/"))
    return re.sub(rf"{root}/{TEMP_PREFIX}[^\s'\",;:()]*",
                  lambda m: m.group(0).rstrip("/").rsplit("/", 1)[-1], text)


def die_with(pid: int) -> None:  # pragma: no cover - runs in a child
    """End this process (SIGKILL) when process ``pid`` ends, however it ends.

    ``PR_SET_PDEATHSIG`` covers the direct parent; a child of a fork server has the
    fork server as its parent, which need not end with the process that asked for the
    child. So a daemon thread also waits on a pidfd of ``pid`` (``os.pidfd_open``;
    where there is none it polls ``os.kill(pid, 0)`` every 0.2 s)."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if pid == os.getpid():
        return

    def watch() -> None:
        import select

        try:
            fd = os.pidfd_open(pid)
        except (AttributeError, OSError):
            fd = None
        if fd is None:
            while _alive(pid) and os.getppid() != 1:
                time.sleep(0.2)
        else:
            select.select([fd], [], [])
        os.kill(os.getpid(), signal.SIGKILL)

    if not _alive(pid):
        os.kill(os.getpid(), signal.SIGKILL)
    threading.Thread(target=watch, name="omnituner-die-with", daemon=True).start()


def _child(conn, owner: int, tmp: str, limits: Limits, fn, args) -> None:  # pragma: no cover
    die_with(owner)
    conn.send(("started", None))  # the time limit counts from here, not from start-up
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the caller stops its children itself
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past RLIMIT_FSIZE: EFBIG
    os.environ["TMPDIR"] = os.environ["SQLITE_TMPDIR"] = tmp
    tempfile.tempdir = tmp
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_AS, (limits.memory_bytes, limits.memory_bytes))
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_FSIZE, (limits.temp_bytes, limits.temp_bytes))
    cpu = int(limits.seconds) + 5
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))
    try:
        result = ("done", fn(*args))
    except MemoryError:
        result = ("memory", None)
    except BaseException as exc:  # sent back and raised in the parent
        result = ("error", exc)
    try:
        conn.send(result)
    except Exception as exc:  # an unpicklable result or exception
        conn.send(("error", OmnitunerError(f"{type(exc).__name__}: {exc}")))


def _folder_bytes(path: str) -> int:
    total = 0
    stack = [path]
    while stack:
        with contextlib.suppress(OSError), os.scandir(stack.pop()) as it:
            for e in it:
                with contextlib.suppress(OSError):
                    if e.is_dir(follow_symlinks=False):
                        stack.append(e.path)
                    else:
                        total += e.stat(follow_symlinks=False).st_blocks * 512
    return total


def _mb(n: int) -> str:
    return f"{n / 1e6:.0f} MB"


def _watch(proc, parent, tmp: Path, limits: Limits, error: type[OmnitunerError], what: str,
           cancelled: Callable[[], bool] | None) -> tuple[str, Any]:
    """The child's answer; ``error`` once a limit is hit or ``cancelled()``."""
    deadline = time.monotonic() + START_LIMIT + limits.seconds
    next_du = 0.0
    while True:
        if parent.poll(POLL):
            try:
                kind, value = parent.recv()
            except (EOFError, OSError):
                proc.join(1)
                raise error(f"{what}: the process ended unexpectedly (exit code "
                            f"{proc.exitcode})") from None
            if kind != "started":
                return kind, value
            deadline = time.monotonic() + limits.seconds
            continue
        now = time.monotonic()
        if cancelled is not None and cancelled():
            raise error(f"{what}: cancelled")
        if now > deadline:
            raise error(f"{what}: stopped after {limits.seconds:g} s (the time limit)")
        if now >= next_du:
            next_du = now + 0.2
            if _folder_bytes(str(tmp)) > limits.temp_bytes:
                raise error(f"{what}: stopped: it wrote more than "
                            f"{_mb(limits.temp_bytes)} of temporary files")
        if not proc.is_alive() and not parent.poll(0):
            raise error(f"{what}: the process ended unexpectedly (exit code "
                        f"{proc.exitcode})")


def run_bounded(fn: Callable[..., Any], *args: Any, limits: Limits = Limits(),
                error: type[OmnitunerError] = OmnitunerError, what: str = "the job",
                cancelled: Callable[[], bool] | None = None, context: Any = None) -> Any:
    """``fn(*args)`` in a bounded child process (module docstring); its result, or its
    exception raised here. ``fn``, ``args`` and the result must pickle.

    Raises ``error`` naming ``what`` when a limit is hit or ``cancelled()`` says so.
    ``context``: the multiprocessing context (default: a fork server)."""
    ctx = context or multiprocessing.get_context("forkserver")
    tmp = private_tempdir("job")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, os.getpid(), str(tmp), limits, fn, args),
                       daemon=True, name="omnituner-bounded")
    try:
        proc.start()
        child.close()
        kind, value = _watch(proc, parent, tmp, limits, error, what, cancelled)
    finally:
        with contextlib.suppress(Exception):
            proc.kill()
        with contextlib.suppress(Exception):
            proc.join(5)
        with contextlib.suppress(OSError):
            parent.close()
        shutil.rmtree(tmp, ignore_errors=True)
    if kind == "memory":
        raise error(f"{what}: needs more than {_mb(limits.memory_bytes)} of memory")
    if kind == "error":
        if isinstance(value, OSError) and value.errno == 27:  # EFBIG: RLIMIT_FSIZE
            raise error(f"{what}: stopped: a temporary file grew past "
                        f"{_mb(limits.temp_bytes)}")
        raise value
    return value
