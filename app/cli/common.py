"""What every ``omnituner`` command shares: the one-line-error parser, the config
arguments (``--preset``, ``--presets``, ``--set``), and output formatting."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from typing import Any, NoReturn

EXIT_USAGE = 2


#: Longest error message printed [characters]; a longer one (echoing a huge value, say)
#: keeps its start and end.
MAX_MESSAGE = 400


def one_line(message: str) -> str:
    """``message`` on one line of at most :data:`MAX_MESSAGE` characters."""
    text = " ".join(message.split())
    if len(text) > MAX_MESSAGE:
        text = text[:MAX_MESSAGE - 80] + " ... " + text[-75:]
    return text


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {one_line(message)}\n")


def number(text: str) -> float:
    """argparse ``type`` of a finite number written in plain ASCII decimal."""
    from sim.errors import ConfigError
    from sim.textnum import parse_float

    try:
        return parse_float(text, "the value")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("the value ")) from None


def integer(text: str) -> int:
    """argparse ``type`` of an integer written in plain ASCII digits."""
    from sim.errors import ConfigError
    from sim.textnum import parse_int

    try:
        return parse_int(text, "the value")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("the value ")) from None


def add_presets_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--presets", default=None, metavar="DIR",
                   help="folder of saved presets (default $OMNITUNER_PRESETS or "
                   "~/.local/share/omnituner/presets)")


def add_config_args(p: argparse.ArgumentParser) -> None:
    """``--preset``, ``--presets`` and ``--set``: the config a command runs on."""
    p.add_argument("--preset", default="robopersia-2005",
                   help="preset name (built-in or saved) or preset file "
                   "(default: robopersia-2005)")
    add_presets_arg(p)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one field, e.g. controller.position.kp=60 (repeatable)")


def add_json_arg(p: argparse.ArgumentParser, help: str = "print JSON") -> None:
    p.add_argument("--json", action="store_true", help=help)


def library(args: argparse.Namespace):
    from sim.library import PresetLibrary

    return PresetLibrary(args.presets)


def config_from(args: argparse.Namespace):
    """The config named by ``--preset`` with the ``--set`` overrides applied."""
    from sim.config import apply_overrides

    return apply_overrides(library(args).load(args.preset), args.overrides)


def dump(obj: Any) -> str:
    return json.dumps(obj, allow_nan=False)


def fmt(v: float | None, unit: str = "", digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}{unit}"


def pose_text(p: Sequence[float]) -> str:
    return f"x {p[0]:+.4f} m  y {p[1]:+.4f} m  theta {p[2]:+.4f} rad"
