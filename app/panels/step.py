"""The Step folder: start, target and duration of the step response."""

from __future__ import annotations

import math
from collections.abc import Callable

import viser

from sim.config import (
    StepConfig,
)

from ._widgets import hook


class StepPanel:
    def __init__(self, gui: viser.GuiApi, on_change: Callable[[], None]) -> None:
        with gui.add_folder("Step"):
            self.x = gui.add_slider("Target x [m]", min=-2.0, max=2.0, step=0.01,
                                    initial_value=0.5)
            self.y = gui.add_slider("Target y [m]", min=-2.0, max=2.0, step=0.01,
                                    initial_value=0.3)
            self.theta = gui.add_slider("Target θ [°]", min=-180.0, max=180.0, step=1.0,
                                        initial_value=57.0)
            self.duration = gui.add_slider("Duration [s]", min=0.5, max=10.0, step=0.1,
                                           initial_value=3.0)
            row = gui.add_button_group("Actions", ("Replay", "Reset to preset"))
        self.actions = row
        self.handles = [self.x, self.y, self.theta, self.duration]
        hook(self.handles, on_change)
        self._start = (0.0, 0.0, 0.0)
        self._theta_exact: float | None = None  # radians of a preset, kept exactly

    def value(self) -> StepConfig:
        theta = math.radians(float(self.theta.value))
        if self._theta_exact is not None and abs(math.degrees(self._theta_exact) -
                                                 float(self.theta.value)) < 0.5:
            theta = self._theta_exact
        return StepConfig(start=self._start,
                          target=(float(self.x.value), float(self.y.value), theta),
                          duration=float(self.duration.value))

    def show(self, s: StepConfig) -> None:
        self._start = s.start
        self._theta_exact = s.target[2]
        self.x.value = float(max(-2.0, min(2.0, s.target[0])))
        self.y.value = float(max(-2.0, min(2.0, s.target[1])))
        deg = math.degrees(s.target[2])
        self.theta.value = float(max(-180.0, min(180.0, round(deg))))
        self.duration.value = float(max(0.5, min(10.0, s.duration)))

    def set_target(self, x: float, y: float, theta: float) -> None:
        """From the 3D gizmo."""
        self._theta_exact = theta
        self.x.value = round(max(-2.0, min(2.0, x)), 2)
        self.y.value = round(max(-2.0, min(2.0, y)), 2)
        self.theta.value = float(round(math.degrees(theta)))
