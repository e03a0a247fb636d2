"""Numbers typed as text (``--set`` values, CLI flags): plain ASCII decimal only.

Python's own ``int`` and ``float`` are lenient in ways a user never means: ``1_0`` is
ten, Arabic-Indic or full-width digits are digits, any Unicode space (a pasted
non-breaking space) is stripped, ``nan`` and ``inf`` are numbers, and a 5000-digit
integer raises a ``ValueError`` of its own. Here a number is ASCII digits with an
optional sign, point and exponent, surrounded at most by ASCII spaces and tabs, and
never longer than :data:`MAX_NUMBER_CHARS`.
"""

from __future__ import annotations

import math
import re

from .errors import ConfigError

#: Longest number text accepted [characters]; far beyond any sensible setting.
MAX_NUMBER_CHARS = 64
_INT = re.compile(r"[+-]?[0-9]+", re.ASCII)
_FLOAT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
_SPACE = " \t"
_NON_FINITE = {"nan", "inf", "infinity"}


def shown(text: str, longest: int = 40) -> str:
    """``text`` quoted for a one-line message, cut to ``longest`` characters."""
    return repr(text if len(text) <= longest else text[:longest] + "...")


def got(value: object, longest: int = 40) -> str:
    """``repr(value)`` for a one-line message, cut to about ``longest`` characters."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
    text = repr(value)
    return text if len(text) <= longest else text[:longest] + "..."


def parse_int(text: str, name: str) -> int:
    """``text`` as an integer, or a ConfigError naming ``name``."""
    body = text.strip(_SPACE)
    if len(body) > MAX_NUMBER_CHARS or not _INT.fullmatch(body):
        raise ConfigError(f"{name} must be an integer (got {shown(text)})")
    return int(body)


def parse_float(text: str, name: str) -> float:
    """``text`` as a finite number, or a ConfigError naming ``name``."""
    body = text.strip(_SPACE)
    if body.lower().lstrip("+-") in _NON_FINITE:
        raise ConfigError(f"{name} must be a finite number (got {shown(text)})")
    if len(body) > MAX_NUMBER_CHARS or not _FLOAT.fullmatch(body):
        raise ConfigError(f"{name} must be a number (got {shown(text)})")
    value = float(body)
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number (got {shown(text)})")
    return value
