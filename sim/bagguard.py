"""The sqlite3 storage of a rosbag2 bag, checked before ``rosbags`` opens it, and bag
loading in a bounded process.

A ``.db3`` file is a whole sqlite database: besides the five tables rosbag2 writes
(``schema``, ``metadata``, ``topics``, ``message_definitions``, ``messages``) and their
indexes it could hold a view (a ``WITH RECURSIVE`` one never ends and fills the temp
folder), a trigger, a virtual table or a generated column, and ``rosbags`` would run
them by reading the tables they stand in for. :func:`check_sqlite_bag` opens the file
read-only and immutable (``file:…?mode=ro&immutable=1``, so not even a journal is
written), reads only ``sqlite_master`` (parsing a schema runs none of it) and refuses
anything but those tables and plain indexes on them.

The guard is the first line; the second is that every bag is read by
:func:`load_log` / :func:`load_bag_topics` in a :func:`sim.sandbox.run_bounded` child,
with a time, memory and temp-space limit, killed when the caller says it is cancelled
(a closed tab) or dies. A CSV is read in the caller: its reader is plain Python on at
most :data:`sim.robotlog.MAX_LOG_BYTES` bytes.
"""

from __future__ import annotations

import re
import sqlite3
from collections.abc import Callable
from pathlib import Path

from .errors import LogError
from .sandbox import Limits, run_bounded, scrub_temp_paths

#: The tables rosbag2's sqlite3 storage has (all versions rosbags reads).
BAG_TABLES = frozenset({"schema", "metadata", "topics", "message_definitions", "messages"})
#: Most schema objects a bag's sqlite_master may list (five tables and a few indexes).
MAX_SCHEMA_OBJECTS = 64
#: sqlite's own bookkeeping tables.
_INTERNAL = re.compile(r"^sqlite_(sequence|stat\d)$")
_GENERATED = re.compile(r"\bGENERATED\b|\bAS\s*\(", re.IGNORECASE)
#: The limits of one bag load: a 50 MB bag reads in about a second.
BAG_LIMITS = Limits(seconds=60.0, memory_bytes=3 * 1024**3, temp_bytes=256 * 1024**2)
SQLITE_MAGIC = b"SQLite format 3\x00"


def check_sqlite_bag(path: str | Path, name: str | None = None) -> None:
    """Refuse a ``.db3`` that is not a plain rosbag2 sqlite database (module docstring).

    ``name``: how the file is called in the message (not a server's temp path)."""
    path = Path(path)
    shown = name or path.name
    try:
        with open(path, "rb") as f:
            head = f.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise LogError(f"{shown}: cannot read ({exc.strerror or exc})") from None
    if head != SQLITE_MAGIC:
        raise LogError(f"{shown}: not an sqlite3 database")
    uri = f"{path.resolve().as_uri()}?mode=ro&immutable=1"
    try:
        con = sqlite3.connect(uri, uri=True)
    except sqlite3.Error as exc:
        raise LogError(f"{shown}: cannot open the database ({exc})") from None
    steps = [0]

    def budget() -> int:  # reading sqlite_master of a bag takes a few hundred steps
        steps[0] += 1
        return 1 if steps[0] > 10_000 else 0

    try:
        con.set_progress_handler(budget, 100)
        rows = con.execute("SELECT type, name, tbl_name, sql FROM sqlite_master LIMIT ?",
                           (MAX_SCHEMA_OBJECTS + 1,)).fetchall()
    except sqlite3.Error as exc:
        raise LogError(f"{shown}: cannot read the database's schema ({exc})") from None
    finally:
        con.close()
    if len(rows) > MAX_SCHEMA_OBJECTS:
        raise LogError(f"{shown}: more than {MAX_SCHEMA_OBJECTS} schema objects; a rosbag2 "
                       "database has a few tables and indexes")
    for kind, obj, table, sql in rows:
        _check_object(str(kind), str(obj), str(table), str(sql or ""), shown)


def _check_object(kind: str, obj: str, table: str, sql: str, shown: str) -> None:
    if kind == "table":
        if _INTERNAL.match(obj):
            return
        if obj not in BAG_TABLES:
            raise LogError(f"{shown}: table {obj[:60]!r} is not one of a rosbag2 database")
        if sql.lstrip().upper().startswith("CREATE VIRTUAL"):
            raise LogError(f"{shown}: {obj} is a virtual table; a rosbag2 database has none")
        if _GENERATED.search(sql):
            raise LogError(f"{shown}: table {obj} has a generated column; a rosbag2 "
                           "database has none")
        return
    if kind == "index" and (table in BAG_TABLES):
        return
    raise LogError(f"{shown}: holds a {kind} ({obj[:60]!r}); a rosbag2 database has only "
                   f"the tables {', '.join(sorted(BAG_TABLES))} and their indexes")


def check_storage(path: Path, name: str | None = None) -> None:
    """Check every sqlite3 file of a bag: ``path`` itself (a ``.db3``) or those of the
    rosbag2 folder ``path``."""
    if path.is_dir():
        for db in sorted(path.glob("*.db3"))[:MAX_SCHEMA_OBJECTS]:
            check_sqlite_bag(db, db.name)
    elif path.suffix.lower() == ".db3":
        check_sqlite_bag(path, name)


def _read_log(path: str, rate_hz: float, opts):
    from .robotlog import load_log as read

    return read(path, rate_hz, opts)


def _bag_topics(path: str):
    from .robotlog import bag_topics

    return bag_topics(path)


def _scrubbed(call: Callable[[], object]):
    try:
        return call()
    except LogError as exc:
        text = scrub_temp_paths(str(exc))
        if text == str(exc):
            raise
        raise LogError(text) from None


def load_log(path: str | Path, rate_hz: float, topic: str | None = None,
             voltage_topic: str | None = None, limits: Limits = BAG_LIMITS,
             cancelled: Callable[[], bool] | None = None, context=None, opts=None):
    """:func:`sim.robotlog.load_log`, a bag read in a bounded process (module docstring).

    ``opts`` (a :class:`sim.robotlog.LogOptions`) says how to read it; without it, the
    pose ``topic`` and the ``voltage_topic`` alone."""
    from .robotlog import LogOptions, is_bag
    from .robotlog import load_log as read

    opts = opts or LogOptions(topic=topic, voltage_topic=voltage_topic)
    if not is_bag(path):
        return read(path, rate_hz, opts)
    return _scrubbed(lambda: run_bounded(
        _read_log, str(path), rate_hz, opts, limits=limits, error=LogError,
        what=f"{Path(path).name}: reading the bag", cancelled=cancelled, context=context))


def load_bag_topics(path: str | Path, limits: Limits = BAG_LIMITS,
                    cancelled: Callable[[], bool] | None = None, context=None):
    """:func:`sim.robotlog.bag_topics` in a bounded process."""
    return _scrubbed(lambda: run_bounded(
        _bag_topics, str(path), limits=limits, error=LogError,
        what=f"{Path(path).name}: reading the bag", cancelled=cancelled, context=context))
