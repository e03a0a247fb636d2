"""Logs of the real robot: what its camera reported at each control sample, and
optionally the voltages it sent and a moving set point.

* **CSV**: a header row, then one row per control sample. ``t, x, y, theta``
  (s, m, m, rad) are required: the pose the controller saw (already delayed by the
  camera). ``u1 … uN`` (V): the voltages sent, one column per wheel; with them the
  log is replayed open loop. ``target_x, target_y, target_theta``: a moving set
  point. Lines starting with ``#`` are comments; other columns are ignored.
* **ROS 2 bag** (a rosbag2 folder with sqlite3 or MCAP storage, a bare ``.mcap`` or
  ``.db3`` file, or a zip of the folder), read with ``rosbags`` (no ROS install): the
  pose topic is ``geometry_msgs/msg/PoseStamped``, ``geometry_msgs/msg/Pose2D`` or
  ``nav_msgs/msg/Odometry`` (heading = the quaternion's yaw); the voltage topic
  ``std_msgs/msg/Float64MultiArray``. The time of a message is the timestamp the bag
  stored with it (when it was received, i.e. when the controller could use it). Poses
  are interpolated linearly onto the control periods (heading unwrapped first);
  voltages are held (the latest message at or before each sample, half a period of
  jitter allowed).

Nothing in a log is executed: every value is parsed as a number and checked. A log
that cannot be used raises :class:`~sim.errors.LogError` with one line naming why.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import re
import tempfile
import zipfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._backend import frozen
from .errors import ConfigError, LogError
from .files import read_regular_file
from .textnum import parse_float

#: Largest log file (CSV, bag file or zip) accepted [bytes].
MAX_LOG_BYTES = 50_000_000
#: Largest total size of the files unpacked from a zipped bag [bytes].
MAX_UNZIPPED_BYTES = 200_000_000
#: Largest mismatch between the log's mean row spacing and the control period [-].
RATE_TOLERANCE = 0.01
#: Largest deviation of one row spacing from the control period [fraction of T].
JITTER_TOLERANCE = 0.25
#: Largest gap between two pose messages of a bag that is still interpolated [periods].
MAX_GAP_PERIODS = 3.0

REQUIRED = ("t", "x", "y", "theta")
TARGET = ("target_x", "target_y", "target_theta")
POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Pose2D",
              "nav_msgs/msg/Odometry")
VOLTAGE_TYPE = "std_msgs/msg/Float64MultiArray"
_U = re.compile(r"^u(\d+)$")


def _frozen(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else frozen(a)




@dataclass(frozen=True)
class RobotLog:
    """A log on the control periods. Arrays are read-only.

    t: (K+1,) sample times [s], t[0] = 0; pose: (K+1, 3) the camera's (x [m], y [m],
    θ [rad]); voltages: (K+1, N) [V] sent at each sample, or None (closed loop);
    target: (K+1, 3) set point per sample, or None (the config's ``step.target``);
    source: where it came from; messages: bag messages used (None for a CSV);
    note: how it was read.
    """

    t: np.ndarray
    pose: np.ndarray
    voltages: np.ndarray | None = None
    target: np.ndarray | None = None
    source: str = "log"
    messages: int | None = None
    note: str = ""

    def __post_init__(self) -> None:
        n = len(self.t)
        if self.pose.shape != (n, 3):
            raise LogError(f"{self.source}: poses must have shape ({n}, 3)")
        if self.voltages is not None and (self.voltages.ndim != 2 or len(self.voltages) != n):
            raise LogError(f"{self.source}: voltages must have one row per sample")
        if self.target is not None and self.target.shape != (n, 3):
            raise LogError(f"{self.source}: targets must have shape ({n}, 3)")

    @property
    def samples(self) -> int:
        """Number of rows (control samples), K+1."""
        return len(self.t)

    @property
    def open_loop(self) -> bool:
        """True when the log carries the voltages (replayed open loop)."""
        return self.voltages is not None

    def check_rate(self, rate_hz: float) -> None:
        """Refuse rows that are not one control period ``1/rate_hz`` apart."""
        if self.samples < 2:
            raise LogError(f"{self.source}: needs at least two rows (got {self.samples})")
        T = 1.0 / rate_hz
        dt = np.diff(self.t)
        mean = float(self.t[-1] - self.t[0]) / (self.samples - 1)
        if abs(mean / T - 1.0) > RATE_TOLERANCE:
            raise LogError(
                f"{self.source}: rows are {mean:.4g} s apart ({1.0 / mean:.4g} Hz) but "
                f"controller.rate_hz is {rate_hz:g} Hz: log at the control rate or "
                f"--set controller.rate_hz={1.0 / mean:.4g}")
        worst = int(np.argmax(np.abs(dt - T)))
        if abs(dt[worst] - T) > JITTER_TOLERANCE * T:
            raise LogError(
                f"{self.source}: row {worst + 2} is {dt[worst]:.4g} s after the one before; "
                f"rows must be one control period ({T:.4g} s) apart")

    def with_times(self, t: np.ndarray) -> RobotLog:
        """The same log with other sample times (e.g. exactly k T)."""
        return RobotLog(t=frozen(t), pose=self.pose, voltages=self.voltages,
                        target=self.target, source=self.source, messages=self.messages,
                        note=self.note)


def make_log(t, pose, voltages=None, target=None, source: str = "log",
             messages: int | None = None, note: str = "") -> RobotLog:
    """A :class:`RobotLog` from arrays, checked: finite values, increasing time."""
    t = np.asarray(t, dtype=float)
    pose = np.asarray(pose, dtype=float)
    if t.ndim != 1 or len(t) == 0:
        raise LogError(f"{source}: no data rows")
    for name, a in (("t", t), ("pose", pose), ("voltages", voltages), ("target", target)):
        if a is not None and not np.all(np.isfinite(np.asarray(a, dtype=float))):
            raise LogError(f"{source}: {name} holds a value that is not a finite number")
    back = np.nonzero(np.diff(t) <= 0)[0]
    if len(back):
        i = int(back[0])
        raise LogError(f"{source}: time does not increase at row {i + 2} "
                       f"(t = {t[i + 1]:g} s after {t[i]:g} s)")
    return RobotLog(t=frozen(t - t[0]), pose=frozen(pose), voltages=_frozen(
        None if voltages is None else np.asarray(voltages, dtype=float)),
        target=_frozen(None if target is None else np.asarray(target, dtype=float)),
        source=source, messages=messages, note=note)


# --- CSV ------------------------------------------------------------------------------


def parse_csv(text: str, source: str = "log.csv") -> RobotLog:
    """A log from CSV text (see the module docstring for the columns)."""
    rows = [r for r in csv.reader(io.StringIO(text))
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise LogError(f"{source}: empty: a log needs a header row with t, x, y, theta")
    header = [c.strip() for c in rows[0]]
    u_numbers, targets = _csv_columns(header, source)
    cols = list(REQUIRED) + [f"u{i}" for i in u_numbers] + targets
    if len(rows) < 2:
        raise LogError(f"{source}: no data rows after the header")
    data = _csv_numbers(rows[1:], header, cols, source)
    nu = len(u_numbers)
    return make_log(data[:, 0], data[:, 1:4], data[:, 4:4 + nu] if nu else None,
                    data[:, 4 + nu:] if targets else None, source=source)


def _csv_columns(header: list[str], source: str) -> tuple[list[int], list[str]]:
    """The header checked: (numbers of the voltage columns u1..uN, target columns)."""
    seen = set()
    for name in header:
        if name in seen:
            raise LogError(f"{source}: column {name!r} appears twice in the header")
        seen.add(name)
    for name in REQUIRED:
        if name not in seen:
            raise LogError(f"{source}: missing column {name!r} (a log needs "
                           f"{', '.join(REQUIRED)}; the header has {', '.join(header)})")
    u_numbers = sorted(int(m.group(1)) for c in header if (m := _U.match(c)))
    if u_numbers and u_numbers != list(range(1, len(u_numbers) + 1)):
        raise LogError(f"{source}: voltage columns must be u1 … uN without gaps (got "
                       f"{', '.join(f'u{i}' for i in u_numbers)})")
    targets = [c for c in TARGET if c in seen]
    if targets and len(targets) != 3:
        raise LogError(f"{source}: a moving set point needs all of {', '.join(TARGET)} "
                       f"(got {', '.join(targets)})")
    return u_numbers, targets


def _csv_numbers(rows: list[list[str]], header: list[str], cols: list[str],
                 source: str) -> np.ndarray:
    """The columns ``cols`` of the data rows as finite numbers in plain ASCII decimal."""
    index = {name: i for i, name in enumerate(header)}
    data = np.empty((len(rows), len(cols)))
    for r, row in enumerate(rows):
        if len(row) != len(header):
            raise LogError(f"{source}: row {r + 1} has {len(row)} fields; the header has "
                           f"{len(header)}")
        for c, name in enumerate(cols):
            cell = row[index[name]].strip()
            try:
                data[r, c] = parse_float(cell, "cell")
            except ConfigError as exc:
                what = "a finite number" if "finite" in str(exc) else "a number"
                raise LogError(f"{source}: row {r + 1}, column {name}: {cell[:40]!r} is not "
                               f"{what}") from None
    return data


def read_csv(path: str | Path) -> RobotLog:
    path = Path(path)
    return parse_csv(_read_text(path), str(path))


def _read_text(path: Path) -> str:
    """A log file's text, refused at once if it is no regular file or too large."""
    data = read_regular_file(path, MAX_LOG_BYTES, LogError)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise LogError(f"{path}: not a text file (CSV must be UTF-8 text)") from None


def to_csv(log: RobotLog, comments: Iterable[str] = (), decimals: int | None = None) -> str:
    """The log as CSV text, with ``# comment`` lines first; values exact (``repr``) or
    rounded to ``decimals`` places."""
    out = io.StringIO()
    for line in comments:
        out.write(f"# {line}\n")
    header = list(REQUIRED)
    cols = [log.t[:, None], log.pose]
    if log.voltages is not None:
        header += [f"u{i + 1}" for i in range(log.voltages.shape[1])]
        cols.append(log.voltages)
    if log.target is not None:
        header += list(TARGET)
        cols.append(log.target)
    out.write(",".join(header) + "\n")
    for row in np.hstack(cols):
        out.write(",".join(repr(float(v)) if decimals is None else f"{v:.{decimals}f}"
                           for v in row) + "\n")
    return out.getvalue()


# --- ROS 2 bags -----------------------------------------------------------------------


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int


def _yaw(q) -> float:
    """Heading of a quaternion (rotation about z) [rad]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _pose_of(msg, msgtype: str) -> tuple[float, float, float]:
    if msgtype == "geometry_msgs/msg/Pose2D":
        return float(msg.x), float(msg.y), float(msg.theta)
    pose = msg.pose.pose if msgtype == "nav_msgs/msg/Odometry" else msg.pose
    return float(pose.position.x), float(pose.position.y), _yaw(pose.orientation)


def _unpack(zf: zipfile.ZipFile, infos: list[zipfile.ZipInfo], root: Path, path: Path) -> None:
    """Unpack ``infos`` under ``root``: no member outside it, no more than
    :data:`MAX_UNZIPPED_BYTES` in all, whatever the zip's headers claim."""
    total = 0
    for info in infos:
        target = (root / info.filename).resolve()
        if root not in target.parents:
            raise LogError(f"{path}: member {info.filename!r} would unpack outside the "
                           "folder")
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            with zf.open(info) as src, open(target, "wb") as dst:
                data = src.read(MAX_UNZIPPED_BYTES + 1 - total)
                total += len(data)
                if total > MAX_UNZIPPED_BYTES:
                    raise LogError(f"{path}: unpacks to more than "
                                   f"{MAX_UNZIPPED_BYTES // 1_000_000} MB")
                dst.write(data)
        except (zipfile.BadZipFile, OSError, RuntimeError, EOFError) as exc:
            raise LogError(f"{path}: cannot unpack {info.filename!r} ({exc})") from None


@contextlib.contextmanager
def _bag_path(path: Path) -> Iterator[Path]:
    """The rosbag2 folder (or storage file) ``path`` names; a zip is unpacked safely."""
    if not path.exists():
        raise LogError(f"{path}: no such file or folder")
    if path.is_dir() or path.suffix in (".mcap", ".db3"):
        if path.is_file() and path.stat().st_size > MAX_LOG_BYTES:
            raise LogError(f"{path}: larger than the {MAX_LOG_BYTES // 1_000_000} MB a log "
                           "may be")
        yield path
        return
    if path.stat().st_size > MAX_LOG_BYTES:
        raise LogError(f"{path}: larger than the {MAX_LOG_BYTES // 1_000_000} MB a log may be")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise LogError(f"{path}: not a zip of a rosbag2 folder ({exc})") from None
    with zf, tempfile.TemporaryDirectory(prefix="omnituner-bag-") as tmp:
        root = Path(tmp).resolve()
        infos = [i for i in zf.infolist() if not i.is_dir()]
        if sum(i.file_size for i in infos) > MAX_UNZIPPED_BYTES:
            raise LogError(f"{path}: unpacks to more than {MAX_UNZIPPED_BYTES // 1_000_000} MB")
        _unpack(zf, infos, root, path)
        metas = sorted(root.rglob("metadata.yaml"))
        if len(metas) == 1:
            yield metas[0].parent
            return
        if len(metas) > 1:
            raise LogError(f"{path}: holds {len(metas)} rosbag2 folders; zip one")
        files = sorted(p for p in root.rglob("*") if p.suffix in (".mcap", ".db3"))
        if len(files) != 1:
            raise LogError(f"{path}: no rosbag2 folder (metadata.yaml) or single .mcap/.db3 "
                           "file inside")
        yield files[0]


def is_bag(path: str | Path) -> bool:
    """True when ``path`` looks like a ROS 2 bag (folder, .mcap, .db3 or .zip)."""
    p = Path(path)
    return p.is_dir() or p.suffix.lower() in (".mcap", ".db3", ".zip")


def _open_reader(path: Path):
    from rosbags.rosbag2 import Reader

    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises many kinds on a broken bag
        raise LogError(f"{path}: cannot read the bag ({exc.__class__.__name__}: {exc})") from None
    return reader


def bag_topics(path: str | Path) -> list[TopicInfo]:
    """The topics of a bag: name, message type and message count."""
    with _bag_path(Path(path)) as p:
        reader = _open_reader(p)
        try:
            return [TopicInfo(name, info.msgtype or "", int(info.msgcount))
                    for name, info in sorted(reader.topics.items())]
        finally:
            reader.close()


def _choose_topic(topics: dict, topic: str | None, types: tuple[str, ...], flag: str,
                  source: str) -> str:
    listing = ", ".join(f"{n} ({t})" for n, t in sorted(topics.items())) or "none"
    if topic is None:
        fitting = [n for n, t in topics.items() if t in types]
        if len(fitting) == 1:
            return fitting[0]
        raise LogError(f"{source}: choose the pose topic with {flag}; topics: {listing}")
    if topic not in topics:
        raise LogError(f"{source}: no topic {topic!r} in the bag; topics: {listing}")
    if topics[topic] not in types:
        raise LogError(f"{source}: topic {topic} is {topics[topic]}; {flag} needs "
                       f"{' or '.join(types)}")
    return topic


def read_bag(path: str | Path, rate_hz: float, topic: str | None = None,
             voltage_topic: str | None = None) -> RobotLog:
    """A log from a ROS 2 bag, resampled onto control periods of ``1/rate_hz``."""
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    source = str(path)
    store = get_typestore(Stores.LATEST)
    with _bag_path(path) as p:
        reader = _open_reader(p)
        try:
            topics = {n: info.msgtype or "" for n, info in reader.topics.items()}
            pose_topic = _choose_topic(topics, topic, POSE_TYPES, "--topic", source)
            if voltage_topic is not None:
                _choose_topic(topics, voltage_topic, (VOLTAGE_TYPE,), "--voltage-topic", source)
            poses: list[tuple[int, float, float, float]] = []
            volts: list[tuple[int, list[float]]] = []
            wanted = [c for c in reader.connections if c.topic in (pose_topic, voltage_topic)]
            for conn, stamp, raw in reader.messages(connections=wanted):
                try:
                    msg: Any = store.deserialize_cdr(raw, conn.msgtype)
                    if conn.topic == pose_topic:
                        poses.append((int(stamp), *_pose_of(msg, conn.msgtype)))
                    else:
                        volts.append((int(stamp), [float(v) for v in msg.data]))
                except Exception as exc:  # a corrupt message: name the topic, not a traceback
                    raise LogError(f"{source}: a message on {conn.topic} cannot be decoded "
                                   f"({exc.__class__.__name__})") from None
        except LogError:
            raise
        except Exception as exc:
            raise LogError(f"{source}: cannot read the bag ({exc.__class__.__name__}: "
                           f"{exc})") from None
        finally:
            reader.close()
    return _resample(poses, volts, rate_hz, pose_topic, voltage_topic, source)


def _resample(poses, volts, rate_hz: float, pose_topic: str, voltage_topic: str | None,
              source: str) -> RobotLog:
    if len(poses) < 2:
        raise LogError(f"{source}: topic {pose_topic} has {len(poses)} messages; a log needs "
                       "at least two")
    poses.sort(key=lambda r: r[0])
    stamps = np.array([r[0] for r in poses], dtype=np.int64)
    keep = np.concatenate([np.diff(stamps) > 0, [True]])  # a repeated stamp: the last wins
    stamps = stamps[keep]
    values = np.array([r[1:] for r in poses], dtype=float)[keep]
    if not np.all(np.isfinite(values)):
        raise LogError(f"{source}: topic {pose_topic} holds a pose that is not finite")
    T_ns = 1e9 / rate_hz
    gaps = np.diff(stamps)
    worst = int(np.argmax(gaps)) if len(gaps) else 0
    if len(gaps) and gaps[worst] > MAX_GAP_PERIODS * T_ns:
        raise LogError(f"{source}: topic {pose_topic} has no message for {gaps[worst] / 1e9:.3g} s "
                       f"after {(stamps[worst] - stamps[0]) / 1e9:.3g} s; more than "
                       f"{MAX_GAP_PERIODS:g} control periods cannot be interpolated")
    rel = (stamps - stamps[0]).astype(float)
    K = int(math.floor(rel[-1] / T_ns + 1e-9))
    if K < 1:
        raise LogError(f"{source}: topic {pose_topic} spans less than one control period")
    tk = np.array([round(k * T_ns) for k in range(K + 1)], dtype=float)
    heading = np.unwrap(values[:, 2])
    pose = np.column_stack([np.interp(tk, rel, values[:, 0]), np.interp(tk, rel, values[:, 1]),
                            np.interp(tk, rel, heading)])
    used = int(np.count_nonzero(rel <= tk[-1]))
    note = (f"{used} messages on {pose_topic} resampled onto {K + 1} control samples "
            f"at {rate_hz:g} Hz")
    voltages = None
    if voltage_topic is not None:
        voltages, vnote = _hold_voltages(volts, int(stamps[0]), tk, T_ns, voltage_topic, source)
        note += "; " + vnote
    return make_log(tk / 1e9, pose, voltages, source=source, messages=used, note=note)


def _hold_voltages(volts, t0: int, tk: np.ndarray, T_ns: float, topic: str,
                   source: str) -> tuple[np.ndarray, str]:
    if not volts:
        raise LogError(f"{source}: topic {topic} has no messages")
    volts.sort(key=lambda r: r[0])
    widths = {len(v) for _, v in volts}
    if len(widths) != 1 or 0 in widths:
        raise LogError(f"{source}: messages on {topic} must all hold one voltage per wheel "
                       f"(lengths {sorted(widths)})")
    rel = np.array([s - t0 for s, _ in volts], dtype=float)
    data = np.array([v for _, v in volts], dtype=float)
    if not np.all(np.isfinite(data)):
        raise LogError(f"{source}: topic {topic} holds a voltage that is not finite")
    idx = np.searchsorted(rel, tk + 0.5 * T_ns, side="right") - 1
    early = int(np.count_nonzero(idx < 0))
    out = np.where((idx >= 0)[:, None], data[np.maximum(idx, 0)], 0.0)
    used = len(np.unique(idx[idx >= 0]))
    note = f"{used} messages on {topic} held over the periods"
    if early:
        note += f" (0 V before the first, for {early} samples)"
    return out, note


def read_log(path: str | Path, rate_hz: float, topic: str | None = None,
             voltage_topic: str | None = None) -> RobotLog:
    """A CSV file or a ROS 2 bag (folder, .mcap, .db3, .zip), on the control periods."""
    p = Path(path)
    if is_bag(p):
        return read_bag(p, rate_hz, topic, voltage_topic)
    if topic is not None or voltage_topic is not None:
        raise LogError(f"{p}: --topic and --voltage-topic apply to ROS 2 bags, not CSV")
    log = read_csv(p)
    log.check_rate(rate_hz)
    return log


# --- the controller a log was recorded with ---------------------------------------------

#: The CSV comment line that carries the controller a log was recorded with, as
#: ``# omnituner preset: {"controller": {...}}`` (JSON), written by omnituner itself.
PRESET_HEADER = "# omnituner preset:"


def preset_header_line(controller: dict[str, Any]) -> str:
    """The header line for a log recorded with ``controller`` (as
    :func:`sim.identify.controller_of` gives it), without its newline."""
    import json

    body = {k: v for k, v in controller.items() if k != "source"}
    return f"{PRESET_HEADER} {json.dumps({'controller': body}, sort_keys=True)}"


def preset_header(text: str, source: str = "log.csv") -> dict[str, Any] | None:
    """The ``# omnituner preset: {...}`` object of a CSV log's comment lines (the first
    one), or None if it has none; a line that is not a JSON object raises LogError."""
    import json

    for line in text.splitlines():
        stripped = line.strip()
        if not stripped:
            continue
        if not stripped.startswith("#"):
            break  # the comments come first
        if stripped.startswith(PRESET_HEADER):
            try:
                doc = json.loads(stripped[len(PRESET_HEADER):])
            except json.JSONDecodeError as exc:
                raise LogError(f"{source}: the '{PRESET_HEADER}' line is not JSON "
                               f"({exc.msg})") from None
            if not isinstance(doc, dict) or not isinstance(doc.get("controller"), dict):
                raise LogError(f"{source}: the '{PRESET_HEADER}' line must be an object "
                               "with a \"controller\" object")
            return doc
    return None


def read_preset_header(path: str | Path) -> dict[str, Any] | None:
    """:func:`preset_header` of a CSV log file (None for a bag)."""
    path = Path(path)
    if is_bag(path):
        return None
    return preset_header(_read_text(path), path.name)
