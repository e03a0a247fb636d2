"""Helpers shared by the tests."""

from __future__ import annotations

from sim import Config, load_preset


def cfg(*overrides: str, preset: str = "robopersia-2005") -> Config:
    """A built-in preset with dotted overrides."""
    return load_preset(preset, list(overrides))


def step_log(result, **kw):
    """The camera's log of a simulated step, with its set point (a closed-loop log
    without one is refused: there would be nothing to fit against)."""
    import numpy as np

    from sim.robotlog import make_log

    target = np.tile(np.asarray(result.config.step.target, dtype=float), (len(result.t), 1))
    return make_log(result.t, result.measured, target=target, **kw)
