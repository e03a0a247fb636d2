"""Presets: a whole configuration stored as versioned JSON (``omnituner.preset/1``).

The built-in presets live in ``static/presets/`` (installed to
``<prefix>/share/omnituner/static/presets``). A preset file is read as data only: its
values are checked field by field against the config's types and ranges; nothing in it
is ever executed.
"""

from __future__ import annotations

import json
import math
import os
import stat
import sys
from pathlib import Path
from typing import Any

from .config import Config, apply_overrides, from_dict, to_dict
from .errors import ConfigError, PresetError

SCHEMA = "omnituner.preset/1"
DEFAULT_PRESET = "robopersia-2005"
#: Largest preset file accepted [bytes].
MAX_PRESET_BYTES = 1_000_000


def static_dir() -> Path:
    """The ``static/`` folder: the source tree's, else the installed copy."""
    here = Path(__file__).resolve().parent.parent / "static"
    if (here / "presets").is_dir():
        return here
    installed = Path(sys.prefix) / "share" / "omnituner" / "static"
    if installed.is_dir():
        return installed
    raise PresetError(f"cannot find omnituner's static folder (looked in {here} and {installed})")


def builtin_dir() -> Path:
    return static_dir() / "presets"


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.json"))


def _reject_constant(token: str) -> Any:
    raise PresetError(f"{token} is not a number a preset may hold")


def parse_preset_text(text: str, source: str = "preset") -> dict[str, Any]:
    """Parse and check a preset document; returns it with ``config`` as a :class:`Config`."""
    if len(text) > MAX_PRESET_BYTES:
        raise PresetError(f"{source}: larger than {MAX_PRESET_BYTES // 1000} kB")
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except PresetError as exc:
        raise PresetError(f"{source}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise PresetError(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno} "
                          f"column {exc.colno})") from None
    except RecursionError:
        raise PresetError(f"{source}: nested too deeply") from None
    except ValueError:  # e.g. an integer of more than 4300 digits
        raise PresetError(f"{source}: holds a number too long to read") from None
    if not isinstance(doc, dict):
        raise PresetError(f"{source}: a preset must be a JSON object")
    if doc.get("schema") != SCHEMA:
        raise PresetError(f"{source}: field schema must be {SCHEMA!r} (got {doc.get('schema')!r})")
    allowed = {"schema", "name", "note", "saved_at", "config", "metrics"}
    for key in doc:
        if key not in allowed:
            raise PresetError(f"{source}: unknown field {key!r}; a preset has "
                              f"{', '.join(sorted(allowed))}")
    for key, longest in (("name", 200), ("note", 10_000), ("saved_at", 64)):
        if key in doc and not isinstance(doc[key], str):
            raise PresetError(f"{source}: field {key} must be a string")
        if key in doc and len(doc[key]) > longest:
            raise PresetError(f"{source}: field {key} is longer than {longest} characters")
    if "metrics" in doc:
        _check_metrics(doc["metrics"], source)
    if "config" not in doc:
        raise PresetError(f"{source}: field config is missing")
    try:
        config = from_dict(doc["config"])
    except ConfigError as exc:
        raise PresetError(f"{source}: config.{exc}" if str(exc).startswith(
            ("robot", "motor", "controller", "plant", "step")) else f"{source}: {exc}") from None
    out = dict(doc)
    out["config"] = config
    return out


def _check_metrics(metrics: Any, source: str) -> None:
    """The metrics a preset achieved: axis -> name -> number, text or null."""
    if not isinstance(metrics, dict):
        raise PresetError(f"{source}: field metrics must be an object")
    for axis, values in metrics.items():
        if not isinstance(values, dict):
            raise PresetError(f"{source}: metrics.{axis} must be an object")
        for name, v in values.items():
            if v is not None and not isinstance(v, (int, float, str)) or isinstance(v, bool):
                raise PresetError(f"{source}: metrics.{axis}.{name} must be a number, text "
                                  "or null")
            if isinstance(v, float) and not math.isfinite(v):
                raise PresetError(f"{source}: metrics.{axis}.{name} must be finite")


def read_text_file(path: str | Path, limit: int = MAX_PRESET_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes, read without blocking.

    A FIFO, a device (``/dev/zero``, ``/dev/urandom``, a terminal behind ``/dev/stdin``),
    a socket or a folder is refused at once, before any byte is read: the file is opened
    with ``O_NONBLOCK`` (so opening a FIFO never waits for a writer) and ``fstat`` of the
    open descriptor must say it is a regular file whose size is within ``limit``. The read
    itself stops at ``limit + 1`` bytes, should the file grow meanwhile.
    """
    path = Path(path)
    try:
        before = os.stat(path)  # refuse special files without even opening them
        if not stat.S_ISREG(before.st_mode):
            raise PresetError(f"{path}: not a regular file ({_kind(before.st_mode)})")
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except PresetError:
        raise
    except FileNotFoundError:
        raise PresetError(f"{path}: no such file") from None
    except OSError as exc:
        raise PresetError(f"{path}: cannot open ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # swapped for something else since the stat
            raise PresetError(f"{path}: not a regular file ({_kind(st.st_mode)})")
        if st.st_size > limit:
            raise PresetError(f"{path}: {st.st_size} bytes, larger than {limit // 1000} kB")
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(fd, min(65536, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise PresetError(f"{path}: larger than {limit // 1000} kB")
        data = b"".join(chunks)
    except PresetError:
        raise
    except OSError as exc:
        raise PresetError(f"{path}: cannot read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise PresetError(f"{path}: not UTF-8 text") from None


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a plain file"


def read_preset(name_or_path: str | Path) -> dict[str, Any]:
    """A built-in preset by name, or a preset file by path."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if not (path.suffix == ".json" or "/" in text_name or os.path.lexists(path)):
        candidate = builtin_dir() / f"{text_name}.json"
        if not candidate.is_file():
            raise PresetError(f"no preset named {text_name!r}; built-in presets are "
                              f"{', '.join(builtin_names())}")
        path = candidate
    return parse_preset_text(read_text_file(path), str(path))


def load_preset(name_or_path: str | Path = DEFAULT_PRESET,
                overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """The config of a built-in preset (by name) or a preset file, with overrides applied."""
    return apply_overrides(read_preset(name_or_path)["config"], overrides)


def preset_document(config: Config, name: str, note: str = "", saved_at: str = "",
                    metrics: dict[str, Any] | None = None) -> dict[str, Any]:
    """The JSON document of a preset."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        return v

    doc: dict[str, Any] = {"schema": SCHEMA, "name": name, "note": note}
    if saved_at:
        doc["saved_at"] = saved_at
    doc["config"] = to_dict(config)
    if metrics is not None:
        doc["metrics"] = clean(metrics)
    return doc
