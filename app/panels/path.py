"""The Mode switch (Step or Path) and the Path folder: which built-in path to follow.

In Path mode the session runs :func:`sim.track.track` instead of a step response: the
same controller with its set point moving along the path (circle, square or figure-8,
starting at the step's start), for the step's duration.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sim.config import Config
from sim.track import BUILTIN_PATHS, Path, builtin_path

from ._widgets import hook

MODES = ("Step", "Path")


@dataclass(frozen=True)
class PathSpec:
    """A built-in path: kind, extent [m] and lap time [s]."""

    kind: str
    size: float
    period: float

    def build(self, config: Config) -> Path:
        return builtin_path(self.kind, self.size, self.period, config)


class PathPanel:
    def __init__(self, gui, on_change: Callable[[], None]) -> None:
        self.mode = gui.add_dropdown("Mode: step or path", MODES, initial_value="Step",
                                     hint="Step: the step response; Path: follow a path "
                                     "with the same controller")
        with gui.add_folder("Path") as folder:
            self.kind = gui.add_dropdown("Path shape", BUILTIN_PATHS, initial_value="circle")
            self.size = gui.add_slider("Path size [m]", min=0.2, max=3.0, step=0.05,
                                       initial_value=1.0,
                                       hint="circle: diameter; square: side; figure-8: width")
            self.period = gui.add_slider("Lap time [s]", min=1.0, max=20.0, step=0.5,
                                         initial_value=4.0)
        self.folder = folder
        hook([self.mode, self.kind, self.size, self.period], on_change)

    @property
    def path_mode(self) -> bool:
        return self.mode.value == "Path"

    def value(self) -> PathSpec | None:
        """The path to follow, or None in Step mode."""
        if not self.path_mode:
            return None
        return PathSpec(str(self.kind.value), float(self.size.value), float(self.period.value))
