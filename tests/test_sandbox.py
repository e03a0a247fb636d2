"""Issue 26 item 1 (and 12): a hostile sqlite bag is refused, and every bag is read in a
bounded child process (time, memory, temp space, cancellation), whose temp folder never
outlives it."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import tempfile
import threading
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim import sandbox
from sim.bagguard import check_sqlite_bag, load_bag_topics, load_log
from sim.errors import LogError, OmnitunerError
from sim.robotlog import read_log
from sim.sandbox import Limits, run_bounded
from tests.bags import write_bag

ROOT = Path(__file__).resolve().parents[1]
RATE = 50.0
SHORT = Limits(seconds=3.0, memory_bytes=1536 * 1024**2, temp_bytes=8 * 1024**2)
RECURSIVE_VIEW = (
    "CREATE VIEW message_definitions AS WITH RECURSIVE r(id, topic_type, encoding, "
    "encoded_message_definition, type_description_hash) AS (SELECT 1, 'a', 'b', 'c', 'd' "
    "UNION ALL SELECT id + 1, topic_type, encoding, encoded_message_definition, "
    "type_description_hash FROM r) SELECT * FROM r ORDER BY id")


def _bag(tmp: Path, name: str = "bag") -> Path:
    n = 40
    return write_bag(tmp / name, "sqlite3", [int(1e9 + i * 2e7) for i in range(n)],
                     [(0.001 * i, 0.0, 0.0) for i in range(n)])


def _db3(folder: Path) -> Path:
    return next(folder.glob("*.db3"))


def _hostile(tmp: Path, *statements: str, drop: str | None = "message_definitions") -> Path:
    db = _db3(_bag(tmp))
    con = sqlite3.connect(db)
    if drop:
        con.execute(f"DROP TABLE {drop}")
    for s in statements:
        con.execute(s)
    con.commit()
    con.close()
    return db


def _own_dirs() -> list[str]:
    return [e.name for e in os.scandir(tempfile.gettempdir())
            if e.name.startswith(f"omnituner-job-{os.getpid()}-")]


# -- functions the bounded child runs (importable by name) ------------------------------
def _spin() -> None:
    while True:
        pass


def _eat_memory() -> int:
    return len(bytearray(8 * 1024**3))


def _fill_temp() -> None:
    with tempfile.NamedTemporaryFile(delete=False) as f:
        while True:
            f.write(b"x" * 65536)


def _many_temp_files() -> None:
    for i in range(10_000):
        with open(Path(tempfile.gettempdir()) / f"f{i}", "wb") as f:
            f.write(b"x" * 1024 * 1024)


def _answer(x: int) -> int:
    return 2 * x


def _refuse() -> None:
    raise LogError("a reason")


# -- the schema guard ---------------------------------------------------------------
def test_recursive_view_bag_is_refused_not_run(tmp_path):
    db = _hostile(tmp_path, RECURSIVE_VIEW)
    with pytest.raises(LogError, match="view.*message_definitions"):
        read_log(db, RATE)  # before the guard this never returned, at 100 % CPU
    with pytest.raises(LogError, match="view"):
        load_log(db, RATE, limits=SHORT)


@pytest.mark.parametrize("statement, drop, what", [
    ("CREATE TRIGGER t AFTER INSERT ON topics BEGIN SELECT 1; END", None, "trigger"),
    ("CREATE TABLE extra(a)", None, "table 'extra'"),
    ("CREATE VIEW v AS SELECT 1", None, "view"),
    ("CREATE TABLE message_definitions(id INTEGER, topic_type TEXT, encoding TEXT, "
     "encoded_message_definition TEXT, type_description_hash TEXT GENERATED ALWAYS AS "
     "(zeroblob(1000000000)))", "message_definitions", "generated column"),
])
def test_schema_objects_a_bag_never_has_are_refused(tmp_path, statement, drop, what):
    db = _hostile(tmp_path, statement, drop=drop)
    with pytest.raises(LogError, match=what):
        check_sqlite_bag(db)


def test_plain_bag_passes_the_guard_and_loads(tmp_path):
    folder = _bag(tmp_path)
    check_sqlite_bag(_db3(folder))
    direct = read_log(folder, RATE)
    bounded = load_log(folder, RATE, limits=SHORT)
    assert bounded.samples == direct.samples == 40
    assert (bounded.pose == direct.pose).all()
    assert [t.name for t in load_bag_topics(folder, limits=SHORT)] == \
        ["/robot/pose", "/status"]


def test_not_sqlite_is_refused(tmp_path):
    fake = tmp_path / "x.db3"
    fake.write_bytes(b"not a database at all")
    with pytest.raises(LogError, match="not an sqlite3 database"):
        read_log(fake, RATE)


def test_zipped_hostile_bag_error_shows_no_temp_path(tmp_path):
    db = _hostile(tmp_path, RECURSIVE_VIEW)
    z = tmp_path / "up.zip"
    with zipfile.ZipFile(z, "w") as zf:
        for f in db.parent.iterdir():
            zf.write(f, f"bag/{f.name}")
    with pytest.raises(LogError) as info:
        load_log(z, RATE, limits=SHORT)
    assert "view" in str(info.value)
    assert tempfile.gettempdir() + "/omnituner-" not in str(info.value)
    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(broken, "w") as zf:
        zf.writestr("bag/metadata.yaml", "rosbag2_bagfile_information: {version: 9, "
                    "relative_file_paths: [gone.db3], storage_identifier: sqlite3}")
    with pytest.raises(LogError) as info:
        load_log(broken, RATE, limits=SHORT)
    assert tempfile.gettempdir() + "/omnituner-" not in str(info.value)


def test_identify_refuses_the_hostile_bag_in_one_line(tmp_path):
    db = _hostile(tmp_path, RECURSIVE_VIEW)
    proc = subprocess.run([sys.executable, "-m", "app.cli", "identify", str(db)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "view" in proc.stderr
    assert "Traceback" not in proc.stderr


# -- the bounded process -------------------------------------------------------------
def test_result_and_own_errors_come_back():
    assert run_bounded(_answer, 21, limits=SHORT) == 42
    with pytest.raises(LogError, match="a reason"):
        run_bounded(_refuse, limits=SHORT, error=LogError)


def test_time_limit_kills_a_spinning_job():
    with pytest.raises(LogError, match="time limit"):
        run_bounded(_spin, limits=Limits(seconds=1.0), error=LogError, what="spin")
    assert _own_dirs() == []


def test_memory_limit_is_the_childs():
    with pytest.raises(LogError, match="memory"):
        run_bounded(_eat_memory, limits=SHORT, error=LogError)


@pytest.mark.parametrize("fn", [_fill_temp, _many_temp_files])
def test_temp_space_is_bounded_and_removed(fn):
    with pytest.raises(LogError, match="temporary file"):
        run_bounded(fn, limits=SHORT, error=LogError)
    assert _own_dirs() == []


def test_cancel_kills_the_job_at_once():
    gone = threading.Event()
    threading.Timer(0.5, gone.set).start()
    with pytest.raises(OmnitunerError, match="cancelled"):
        run_bounded(_spin, limits=Limits(seconds=60.0), cancelled=gone.is_set)
    assert _own_dirs() == []


def test_stale_temp_folders_of_dead_owners_are_swept(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f"omnituner-log-{dead}-abc"
    (stale / "inner").mkdir(parents=True)
    (stale / "inner" / "upload.zip").write_bytes(b"x")
    alive = tmp_path / f"omnituner-bag-{os.getpid()}-def"
    alive.mkdir()
    other = tmp_path / "omnituner-notes"
    other.mkdir()
    made = sandbox.private_tempdir("log", tmp_path)
    assert not stale.exists() and alive.exists() and other.exists() and made.exists()
    assert made.name.startswith(f"omnituner-log-{os.getpid()}-")


def test_scrub_keeps_only_the_last_part():
    root = tempfile.gettempdir()
    text = f"cannot open {root}/omnituner-job-1-x/omnituner-bag-y/bag/bag_0.db3: broken"
    assert sandbox.scrub_temp_paths(text) == "cannot open bag_0.db3: broken"


# -- the class: any file is accepted or refused, in bounded time and memory -------------
@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, 40_000), flip=st.lists(st.tuples(st.integers(0, 40_000),
                                                           st.integers(0, 255)), max_size=6),
       as_zip=st.booleans())
def test_any_damaged_bag_is_read_or_refused_within_limits(tmp_path_factory, cut, flip, as_zip):
    tmp = tmp_path_factory.mktemp("bag")
    data = bytearray(_db3(_bag(tmp)).read_bytes())
    for pos, value in flip:
        if pos < len(data):
            data[pos] = value
    data = data[:cut] if cut else data
    target = tmp / "damaged.db3"
    target.write_bytes(bytes(data))
    if as_zip:
        z = tmp / "damaged.zip"
        with zipfile.ZipFile(z, "w") as zf:
            zf.write(target, "damaged.db3")
        target = z
    try:  # returns at all: a hang would be killed at SHORT.seconds and refused
        log = load_log(target, RATE, limits=SHORT)
    except LogError as exc:
        assert "\n" not in str(exc)
    else:
        assert log.samples >= 2
    assert _own_dirs() == []
