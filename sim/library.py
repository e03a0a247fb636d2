"""The preset library: a folder of saved presets beside the built-in ones.

Saving is atomic: the document is written to a temporary file in the same folder,
flushed to disk, then renamed over the old one, so a crash or a kill during a save
leaves the old file or the new one, never a partial one. Names are sanitized: no path
separators, no ``..``, no hidden files; a save never writes outside the folder.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .config import Config
from .errors import PresetError
from .presets import builtin_dir, builtin_names, parse_preset_text, preset_document, read_preset

MAX_NAME = 64
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.\-]*$")


def default_library_dir() -> Path:
    """``$OMNITUNER_PRESETS``, else ``$XDG_DATA_HOME/omnituner/presets``
    (``~/.local/share/omnituner/presets``)."""
    env = os.environ.get("OMNITUNER_PRESETS")
    if env:
        return Path(env)
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "omnituner" / "presets"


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
    return name


class PresetLibrary:
    """Saved presets in ``folder`` plus the read-only built-in ones."""

    def __init__(self, folder: str | Path | None = None) -> None:
        self.folder = Path(folder) if folder is not None else default_library_dir()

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
        """Built-in names first, then saved ones."""
        return builtin_names() + [n for n in self.user_names() if n not in builtin_names()]

    def is_builtin(self, name: str) -> bool:
        return name in builtin_names()

    def path(self, name: str) -> Path:
        name = check_name(name)
        if self.is_builtin(name):
            return builtin_dir() / f"{name}.json"
        return self.folder / f"{name}.json"

    # -- reading -----------------------------------------------------------------------
    def read(self, name_or_path: str | Path) -> dict[str, Any]:
        """A preset of the library by name, a built-in, or a file by path."""
        text = str(name_or_path)
        if text in self.user_names() and not self.is_builtin(text):
            return read_preset(self.folder / f"{text}.json")
        return read_preset(name_or_path)

    def load(self, name_or_path: str | Path) -> Config:
        return self.read(name_or_path)["config"]

    # -- writing -----------------------------------------------------------------------
    def save(self, name: str, config: Config, note: str = "",
             metrics: dict[str, Any] | None = None) -> Path:
        """Write the preset atomically; returns its path."""
        name = check_name(name)
        if self.is_builtin(name):
            raise PresetError(f"{name!r} is a built-in preset; save under another name")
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


def atomic_write(folder: Path, filename: str, text: str) -> Path:
    """Write ``folder/filename`` via a temporary file and a rename (same filesystem)."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / filename
    if target.resolve().parent != folder.resolve():
        raise PresetError(f"refusing to write {filename!r} outside {folder}")
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".json", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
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
