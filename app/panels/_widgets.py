"""What the panels share: wiring a list of widgets to one change callback."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def hook(handles: list[Any], on_change: Callable[[], None]) -> None:
    """Call ``on_change`` after any of ``handles`` changes."""
    for h in handles:
        h.on_update(lambda _event: on_change())
