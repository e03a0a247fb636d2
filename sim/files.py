"""Reading a user's file without ever blocking or reading too much.

A FIFO, a device (``/dev/zero``, ``/dev/urandom``, a terminal behind ``/dev/stdin``), a
socket or a folder is refused at once, before any byte is read: the file is opened
with ``O_NONBLOCK`` (so opening a FIFO never waits for a writer) and ``fstat`` of the
open descriptor must say it is a regular file whose size is within the limit. The read
itself stops at ``limit + 1`` bytes, should the file grow meanwhile. Every refusal is
the caller's own error type (a preset's, a log's) with a one-line message.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import OmnitunerError

READ_CHUNK = 65536  # [bytes]


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a plain file"


def _size_text(limit: int) -> str:
    return f"{limit / 1e6:g} MB" if limit >= 1_000_000 else f"{limit // 1000} kB"


def _open_regular(path: Path, error: type[OmnitunerError]) -> int:
    try:
        before = os.stat(path)  # refuse special files without even opening them
        if not stat.S_ISREG(before.st_mode):
            raise error(f"{path}: not a regular file ({_kind(before.st_mode)})")
        return os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OmnitunerError:
        raise
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as exc:
        raise error(f"{path}: cannot open ({exc.strerror or exc})") from None


def _read_at_most(fd: int, path: Path, limit: int, error: type[OmnitunerError]) -> bytes:
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):  # swapped for something else since the stat
        raise error(f"{path}: not a regular file ({_kind(st.st_mode)})")
    if st.st_size > limit:
        raise error(f"{path}: {st.st_size} bytes, larger than {_size_text(limit)}")
    chunks, total = [], 0
    while total <= limit:
        chunk = os.read(fd, min(READ_CHUNK, limit + 1 - total))
        if not chunk:
            break
        chunks.append(chunk)
        total += len(chunk)
    if total > limit:
        raise error(f"{path}: larger than {_size_text(limit)}")
    return b"".join(chunks)


def read_regular_file(path: str | Path, limit: int,
                      error: type[OmnitunerError] = OmnitunerError) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (module docstring)."""
    path = Path(path)
    fd = _open_regular(path, error)
    try:
        return _read_at_most(fd, path, limit, error)
    except OmnitunerError:
        raise
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def read_text_file(path: str | Path, limit: int,
                   error: type[OmnitunerError] = OmnitunerError,
                   encoding: str = "utf-8") -> str:
    """The text of a regular file of at most ``limit`` bytes, in ``encoding``."""
    data = read_regular_file(path, limit, error)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError:
        raise error(f"{path}: not UTF-8 text") from None
