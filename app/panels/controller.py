"""The Controller folder: the two PD loops, rate, mapping, derivative, feed-forward."""

from __future__ import annotations

from collections.abc import Callable

import viser

from sim.config import (
    DERIVATIVES,
    MAPPINGS,
    ControllerConfig,
    PDGains,
)

from ._widgets import hook


class ControllerPanel:
    def __init__(self, gui: viser.GuiApi, on_change: Callable[[], None]) -> None:
        with gui.add_folder("Controller"):
            self.kp = gui.add_slider("Position Kp [V/m]", min=0.0, max=300.0, step=0.01,
                                     initial_value=60.0)
            self.kd = gui.add_slider("Position Kd [V·s/m]", min=0.0, max=30.0, step=0.001,
                                     initial_value=4.0)
            self.limit = gui.add_slider("Position limit [V]", min=0.5, max=24.0, step=0.1,
                                        initial_value=10.0)
            self.kp_h = gui.add_slider("Heading Kp [V/rad]", min=0.0, max=60.0, step=0.01,
                                       initial_value=6.0)
            self.kd_h = gui.add_slider("Heading Kd [V·s/rad]", min=0.0, max=5.0, step=0.001,
                                       initial_value=0.3)
            self.limit_h = gui.add_slider("Heading limit [V]", min=0.5, max=24.0, step=0.1,
                                          initial_value=4.0)
            self.rate = gui.add_slider("Control rate [Hz]", min=5.0, max=200.0, step=1.0,
                                       initial_value=50.0)
            self.mapping = gui.add_dropdown("Mapping", MAPPINGS, initial_value="projection",
                                            hint="projection: the paper's W-blocks (eq. 32); "
                                            "decoupled: B⁺[(N/2)F; N L W_θ]; compensated: "
                                            "decoupled plus cancelling the asymmetric "
                                            "back-EMF damping")
            self.derivative = gui.add_dropdown("Derivative on", DERIVATIVES,
                                               initial_value="measurement",
                                               hint="measurement: no kick on a set-point "
                                               "step (the paper's advice)")
            self.feedforward = gui.add_checkbox("Velocity feed-forward", initial_value=False,
                                                hint="Path mode: add (β/α) P̂(θ) ṙ, the "
                                                "voltages that hold the path's velocity "
                                                "against the back-EMF (no effect on a step)")
        self.handles = [self.kp, self.kd, self.limit, self.kp_h, self.kd_h, self.limit_h,
                        self.rate, self.mapping, self.derivative, self.feedforward]
        hook(self.handles, on_change)

    def value(self) -> ControllerConfig:
        return ControllerConfig(
            position=PDGains(float(self.kp.value), float(self.kd.value), float(self.limit.value)),
            heading=PDGains(float(self.kp_h.value), float(self.kd_h.value),
                            float(self.limit_h.value)),
            rate_hz=float(self.rate.value), mapping=str(self.mapping.value),
            derivative=str(self.derivative.value), feedforward=bool(self.feedforward.value))

    def show(self, c: ControllerConfig) -> None:
        for h, v in ((self.kp, c.position.kp), (self.kd, c.position.kd),
                     (self.limit, c.position.limit), (self.kp_h, c.heading.kp),
                     (self.kd_h, c.heading.kd), (self.limit_h, c.heading.limit),
                     (self.rate, c.rate_hz)):
            h.value = float(v)
        self.mapping.value = c.mapping
        self.derivative.value = c.derivative
        self.feedforward.value = bool(c.feedforward)

    def kd_handle(self, loop: str):
        """The Kd slider of ``loop`` ("position" or "heading")."""
        return self.kd if loop == "position" else self.kd_h

    def lock_kd(self, loop: str, locked: bool) -> None:
        """Grey out (or free) the Kd slider of ``loop`` (the guided mode's Kp step)."""
        self.kd_handle(loop).disabled = locked
