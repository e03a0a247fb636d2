"""The preset library: a folder of saved presets beside the built-in ones.

Saving is atomic: the document is written to a temporary file in the same folder,
flushed to disk, then renamed over the old one, so a crash or a kill during a save
leaves the old file or the new one, never a partial one. The writer holds an advisory
lock on its temporary file while it writes, so a temporary left by a killed save (its
lock died with it) is told from one being written, and removed when a library opens
the folder. Saved files get mode 0644 less the umask, like any file the user creates.
Names are sanitized: no path separators, no ``..``, no hidden files; a save never
writes outside the folder; the built-in names are reserved whatever their case.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
import threading
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .config import Config
from .errors import PresetError
from .presets import builtin_dir, builtin_names, parse_preset_text, preset_document, read_preset

try:
    import fcntl
except ImportError:  # pragma: no cover - not on Linux
    fcntl = None  # type: ignore[assignment]

MAX_NAME = 64
#: Mode of a saved preset before the umask: readable by all (a host bind mount, say).
FILE_MODE = 0o644
TEMP_PREFIX, TEMP_SUFFIX = ".tmp-", ".json"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.\-]*$")


def default_library_dir() -> Path:
    """``$OMNITUNER_PRESETS``, else ``$XDG_DATA_HOME/omnituner/presets``
    (``~/.local/share/omnituner/presets``)."""
    env = os.environ.get("OMNITUNER_PRESETS")
    if env:
        return Path(env)
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "omnituner" / "presets"


#: Names Windows reserves for devices, with any extension (``NUL.json`` is ``NUL``).
RESERVED = frozenset({"CON", "PRN", "AUX", "NUL", "CONIN$", "CONOUT$",
                      *(f"COM{i}" for i in range(10)), *(f"LPT{i}" for i in range(10))})


def check_name(name: str) -> str:
    """The name, stripped, if it is a safe preset name; else a PresetError saying why."""
    if not isinstance(name, str):
        raise PresetError("a preset name must be text")
    name = name.strip()
    if not name:
        raise PresetError("a preset needs a name")
    if len(name) > MAX_NAME:
        raise PresetError(f"preset name is {len(name)} characters long; at most {MAX_NAME}")
    if "/" in name or "\\" in name or "\x00" in name:
        raise PresetError(f"preset name {name!r} must not contain / or \\")
    if ".." in name:
        raise PresetError(f"preset name {name!r} must not contain ..")
    if name.startswith("."):
        raise PresetError(f"preset name {name!r} must not start with a dot")
    if not _NAME.match(name):
        raise PresetError(f"preset name {name!r} may hold only letters, digits, space, "
                          "'_', '-' and '.'")
    if name.endswith((".", " ")):
        raise PresetError(f"preset name {name!r} must not end with a dot or a space "
                          "(Windows drops them: two names would be one file)")
    if name.split(".")[0].strip().upper() in RESERVED:
        raise PresetError(f"preset name {name!r} is a device name on Windows "
                          f"({', '.join(sorted(RESERVED)[:6])} …); choose another")
    return name


class PresetLibrary:
    """Saved presets in ``folder`` plus the read-only built-in ones."""

    def __init__(self, folder: str | Path | None = None) -> None:
        self.folder = Path(folder) if folder is not None else default_library_dir()
        self.removed_temporaries = remove_stale_temporaries(self.folder)

    # -- listing -----------------------------------------------------------------------
    def user_names(self) -> list[str]:
        if not self.folder.is_dir():
            return []
        names = []
        for p in sorted(self.folder.glob("*.json")):
            if p.name.startswith("."):
                continue
            try:
                names.append(check_name(p.stem))
            except PresetError:
                continue
        return names

    def names(self) -> list[str]:
        """Built-in names first, then saved ones (none that shadows a built-in)."""
        return builtin_names() + [n for n in self.user_names() if self.builtin(n) is None]

    def builtin(self, name: str) -> str | None:
        """The built-in preset ``name`` is, compared without regard to case, or None."""
        key = name.strip().casefold()
        return next((b for b in builtin_names() if b.casefold() == key), None)

    def is_builtin(self, name: str) -> bool:
        return self.builtin(name) is not None

    def exists(self, name: str) -> bool:
        """Whether a saved preset of this name is in the folder (a save would replace it)."""
        return check_name(name) in self.user_names()

    def path(self, name: str) -> Path:
        name = check_name(name)
        b = self.builtin(name)
        if b is not None:
            return builtin_dir() / f"{b}.json"
        return self.folder / f"{name}.json"

    # -- reading -----------------------------------------------------------------------
    def read(self, name_or_path: str | Path) -> dict[str, Any]:
        """A preset of the library by name, a built-in, or a file by path."""
        text = str(name_or_path)
        if text in self.user_names() and not self.is_builtin(text):
            return read_preset(self.folder / f"{text}.json")
        return read_preset(name_or_path)

    def read_name(self, name: str) -> dict[str, Any]:
        """A preset the library lists, by its listed name; never a path (for the page)."""
        if not isinstance(name, str) or name not in self.names():
            shown = name if isinstance(name, str) and len(name) <= MAX_NAME else "that name"
            raise PresetError(f"no preset named {shown!r} in the library")
        if name in builtin_names():
            return read_preset(builtin_dir() / f"{name}.json")
        return read_preset(self.folder / f"{name}.json")

    def load(self, name_or_path: str | Path) -> Config:
        return self.read(name_or_path)["config"]

    # -- writing -----------------------------------------------------------------------
    def save(self, name: str, config: Config, note: str = "",
             metrics: dict[str, Any] | None = None) -> Path:
        """Write the preset atomically; returns its path."""
        name = check_name(name)
        b = self.builtin(name)
        if b is not None:
            shown = "" if b == name else f" (as {b!r})"
            raise PresetError(f"{name!r} is a built-in preset{shown}; save under another name")
        if not isinstance(note, str) or len(note) > 10_000:
            raise PresetError("a preset note must be text of at most 10,000 characters")
        saved_at = datetime.now(UTC).isoformat(timespec="seconds")
        doc = preset_document(config, name, note, saved_at, metrics)
        text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
        parse_preset_text(text, name)  # never write what cannot be read back
        try:
            return atomic_write(self.folder, f"{name}.json", text)
        except OSError as exc:
            raise PresetError(f"cannot save preset {name!r} in {self.folder}: "
                              f"{exc.strerror or exc}") from None

    def save_text(self, text: str, source: str = "upload") -> tuple[str, Path]:
        """Validate an uploaded preset document and save it under its own name."""
        doc = parse_preset_text(text, source)
        name = check_name(doc.get("name") or "")
        return name, self.save(name, doc["config"], doc.get("note", ""), doc.get("metrics"))


def atomic_write(folder: Path, filename: str, text: str, make_folder: bool = True) -> Path:
    """Write ``folder/filename`` via a temporary file and a rename (same filesystem).

    ``make_folder=False`` refuses a missing folder instead of creating it (and its parents).
    """
    if make_folder:
        folder.mkdir(parents=True, exist_ok=True)
    elif not folder.is_dir():
        raise PresetError(f"{folder}: no such folder")
    target = folder / filename
    if target.resolve().parent != folder.resolve():
        raise PresetError(f"refusing to write {filename!r} outside {folder}")
    fd, tmp = _locked_temporary(folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            os.fchmod(f.fileno(), FILE_MODE & ~_umask())
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
            os.replace(tmp, target)  # still locked: a cleaner never takes it for stale
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    try:  # make the rename itself durable
        dfd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass
    return target


def _locked_temporary(folder: Path) -> tuple[int, str]:
    """A new temporary file in ``folder``, open and exclusively locked."""
    while True:
        fd, tmp = tempfile.mkstemp(prefix=TEMP_PREFIX, suffix=TEMP_SUFFIX, dir=folder)
        if fcntl is None:
            return fd, tmp
        fcntl.flock(fd, fcntl.LOCK_EX)
        if os.fstat(fd).st_nlink > 0:
            return fd, tmp
        os.close(fd)  # a cleaner removed it between mkstemp and flock: take another


def remove_stale_temporaries(folder: Path) -> int:
    """Remove the temporary files of saves that were killed midway; returns how many.

    A temporary whose lock can be taken has no writer any more. Without ``fcntl`` (not
    Linux) nothing is removed, rather than risk removing a file being written.
    """
    if fcntl is None or not folder.is_dir():
        return 0
    removed = 0
    for p in folder.glob(f"{TEMP_PREFIX}*{TEMP_SUFFIX}"):
        try:
            fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue  # a save is writing it
        try:
            p.unlink()
            removed += 1
        except OSError:
            pass
        finally:
            os.close(fd)
    return removed


_umask_lock = threading.Lock()


def _umask() -> int:
    """The process's umask, read without changing it where /proc tells it."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    with _umask_lock:  # pragma: no cover - no /proc
        mask = os.umask(0o022)
        os.umask(mask)
        return mask
