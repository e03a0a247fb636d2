"""Helpers shared by the tests."""

from __future__ import annotations

from sim import Config, load_preset


def cfg(*overrides: str, preset: str = "robopersia-2005") -> Config:
    """A built-in preset with dotted overrides."""
    return load_preset(preset, list(overrides))
