"""The Motor folder: alpha, beta, supply, and the catalogue section that derives them."""

from __future__ import annotations

from collections.abc import Callable

import viser

from sim.config import (
    MotorConfig,
)

from ._widgets import Inputs

G_CM2 = 1e-7  # [kg m^2] per g cm^2


class MotorPanel:
    def __init__(self, gui: viser.GuiApi, on_change: Callable[[], None],
                 inputs: Inputs) -> None:
        with gui.add_folder("Motor", expand_by_default=False):
            self.alpha = inputs.number(gui, "α [N/V]", "motor.alpha", 1.4543, "N/V", "α")
            self.beta = inputs.number(gui, "β [kg/s]", "motor.beta", 9.094, "kg/s", "β")
            self.u_max = inputs.slider(gui, "Supply [V]", "motor.u_max", 12.0, "V", "Supply")
            with gui.add_folder("From a catalogue", expand_by_default=False):
                self.gear = gui.add_number("Gear ratio G", 14.0, min=1.0, max=1000.0, step=0.1)
                self.kt = gui.add_number("Torque constant [mN·m/A]", 13.4, min=0.1,
                                         max=2000.0, step=0.1)
                self.ra = gui.add_number("Armature resistance [Ω]", 4.3, min=0.01, max=1000.0,
                                         step=0.01)
                self.rotor = gui.add_number("Rotor inertia [g·cm²]", 3.8, min=0.0, max=1000.0,
                                            step=0.1, hint="seen at the rim as G² J / r² "
                                            "(used with traction on)")
                self.apply = gui.add_button("Use these motor values",
                                            hint="α = G k/(R_a r), β = G² k²/(R_a r²), "
                                            "r the wheel radius")
        self.handles = [self.alpha, self.beta, self.u_max]
        inputs.watch(self.handles, on_change)
        for h, name, unit in ((self.gear, "Gear ratio G", ""),
                              (self.kt, "Torque constant", "mN·m/A"),
                              (self.ra, "Armature resistance", "Ω"),
                              (self.rotor, "Rotor inertia", "g·cm²")):
            inputs.ranged(h, name, h.min, h.max, unit)
        inputs.watch([self.gear, self.kt, self.ra, self.rotor], lambda: None)
        self.wheel_radius_mm: Callable[[], float] = lambda: 30.0
        self._rim = (14.0, 3.8e-7)  # (gear ratio, rotor inertia [kg m^2]) in use

    def from_catalogue(self) -> MotorConfig:
        return MotorConfig.from_catalogue(float(self.gear.value), float(self.kt.value) / 1000.0,
                                          float(self.ra.value), self.wheel_radius_mm(),
                                          float(self.u_max.value),
                                          rotor_inertia=float(self.rotor.value) * G_CM2)

    def value(self) -> MotorConfig:
        gear, rotor = self._rim
        return MotorConfig(float(self.alpha.value), float(self.beta.value),
                           float(self.u_max.value), gear_ratio=gear, rotor_inertia=rotor)

    def show(self, m: MotorConfig) -> None:
        self.alpha.value, self.beta.value, self.u_max.value = m.alpha, m.beta, m.u_max
        self._rim = (m.gear_ratio, m.rotor_inertia)
        self.gear.value, self.rotor.value = m.gear_ratio, m.rotor_inertia / G_CM2
