"""The control panels: one small class per folder, turning widgets into a config section.

Each panel builds its widgets in ``__init__`` (units in the labels), reports every user
change through ``on_change`` and offers ``value()`` (a validated config section, or a
:class:`~sim.errors.ConfigError` naming the field) and ``show(section)`` (put a
section's values into the widgets, e.g. on reset or when a preset is loaded).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from sim.config import (
    DERIVATIVES,
    MAPPINGS,
    MAX_WHEELS,
    MIN_WHEELS,
    MODELS,
    ControllerConfig,
    MotorConfig,
    PDGains,
    PlantConfig,
    RobotConfig,
    StepConfig,
)

#: Angles the wheel sliders beyond the third start at; any prefix is a usable layout.
EXTRA_WHEEL_ANGLES = (0.0, 110.0, -110.0, 180.0, 55.0, -55.0)


def _hook(handles: list[Any], on_change: Callable[[], None]) -> None:
    for h in handles:
        h.on_update(lambda _event: on_change())


class ControllerPanel:
    def __init__(self, gui, on_change: Callable[[], None]) -> None:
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
        self.handles = [self.kp, self.kd, self.limit, self.kp_h, self.kd_h, self.limit_h,
                        self.rate, self.mapping, self.derivative]
        _hook(self.handles, on_change)

    def value(self) -> ControllerConfig:
        return ControllerConfig(
            position=PDGains(float(self.kp.value), float(self.kd.value), float(self.limit.value)),
            heading=PDGains(float(self.kp_h.value), float(self.kd_h.value),
                            float(self.limit_h.value)),
            rate_hz=float(self.rate.value), mapping=str(self.mapping.value),
            derivative=str(self.derivative.value))

    def show(self, c: ControllerConfig) -> None:
        for h, v in ((self.kp, c.position.kp), (self.kd, c.position.kd),
                     (self.limit, c.position.limit), (self.kp_h, c.heading.kp),
                     (self.kd_h, c.heading.kd), (self.limit_h, c.heading.limit),
                     (self.rate, c.rate_hz)):
            h.value = float(v)
        self.mapping.value = c.mapping
        self.derivative.value = c.derivative


class RobotPanel:
    def __init__(self, gui, on_change: Callable[[], None]) -> None:
        with gui.add_folder("Robot"):
            self.count = gui.add_dropdown("Wheels", tuple(str(n) for n in
                                                         range(MIN_WHEELS, MAX_WHEELS + 1)),
                                          initial_value="3")
            self.angles = [gui.add_slider(f"Wheel {i + 1} angle [°]", min=-180.0, max=180.0,
                                          step=1.0, initial_value=EXTRA_WHEEL_ANGLES[i],
                                          visible=i < 3)
                           for i in range(MAX_WHEELS)]
            self.L = gui.add_number("Wheel distance L [m]", 0.07, min=0.02, max=0.5, step=0.001)
            self.mass = gui.add_number("Mass [kg]", 3.0, min=0.1, max=100.0, step=0.01)
            self.inertia = gui.add_number("Inertia J [kg·m²]", 0.014, min=0.0005, max=10.0,
                                          step=0.0005)
            self.radius = gui.add_slider("Wheel radius [mm]", min=10.0, max=100.0, step=0.5,
                                         initial_value=30.0)
            self.rollers = gui.add_slider("Rollers per wheel", min=6, max=40, step=1,
                                          initial_value=22)
            self.half_gap = gui.add_slider("Half gap c [mm]", min=0.0, max=5.0, step=0.1,
                                           initial_value=2.0)
        self.count.on_update(lambda _e: self._show_count())
        self._body_radius = 0.09
        self.handles = [self.count, *self.angles, self.L, self.mass, self.inertia, self.radius,
                        self.rollers, self.half_gap]
        _hook(self.handles, on_change)

    def _show_count(self) -> None:
        n = int(self.count.value)
        for i, s in enumerate(self.angles):
            s.visible = i < n

    def value(self) -> RobotConfig:
        n = int(self.count.value)
        return RobotConfig(
            wheel_angles_deg=tuple(float(s.value) for s in self.angles[:n]),
            L=float(self.L.value), mass=float(self.mass.value), inertia=float(self.inertia.value),
            wheel_radius_mm=float(self.radius.value), rollers=int(round(self.rollers.value)),
            half_gap_mm=float(self.half_gap.value), body_radius=self._body_radius)

    def show(self, r: RobotConfig) -> None:
        self._body_radius = r.body_radius
        for s, a in zip(self.angles, r.wheel_angles_deg, strict=False):
            s.value = float(max(-180.0, min(180.0, (a + 180.0) % 360.0 - 180.0)))
        self.count.value = str(r.n_wheels)
        self._show_count()
        self.L.value, self.mass.value, self.inertia.value = r.L, r.mass, r.inertia
        self.radius.value = r.wheel_radius_mm
        self.rollers.value = r.rollers
        self.half_gap.value = r.half_gap_mm


class MotorPanel:
    def __init__(self, gui, on_change: Callable[[], None]) -> None:
        with gui.add_folder("Motor", expand_by_default=False):
            self.alpha = gui.add_number("α [N/V]", 1.4543, min=0.01, max=100.0, step=0.0001)
            self.beta = gui.add_number("β [kg/s]", 9.094, min=0.01, max=1000.0, step=0.001)
            self.u_max = gui.add_slider("Supply [V]", min=3.0, max=48.0, step=0.5,
                                        initial_value=12.0)
            with gui.add_folder("From a catalogue", expand_by_default=False):
                self.gear = gui.add_number("Gear ratio G", 14.0, min=1.0, max=1000.0, step=0.1)
                self.kt = gui.add_number("Torque constant [mN·m/A]", 13.4, min=0.1,
                                         max=2000.0, step=0.1)
                self.ra = gui.add_number("Armature resistance [Ω]", 4.3, min=0.01, max=1000.0,
                                         step=0.01)
                self.apply = gui.add_button("Use these motor values",
                                            hint="α = G k/(R_a r), β = G² k²/(R_a r²), "
                                            "r the wheel radius")
        self.handles = [self.alpha, self.beta, self.u_max]
        _hook(self.handles, on_change)
        self.wheel_radius_mm: Callable[[], float] = lambda: 30.0

    def from_catalogue(self) -> MotorConfig:
        return MotorConfig.from_catalogue(float(self.gear.value), float(self.kt.value) / 1000.0,
                                          float(self.ra.value), self.wheel_radius_mm(),
                                          float(self.u_max.value))

    def value(self) -> MotorConfig:
        return MotorConfig(float(self.alpha.value), float(self.beta.value),
                           float(self.u_max.value))

    def show(self, m: MotorConfig) -> None:
        self.alpha.value, self.beta.value, self.u_max.value = m.alpha, m.beta, m.u_max


class PlantPanel:
    def __init__(self, gui, on_change: Callable[[], None]) -> None:
        with gui.add_folder("Plant", expand_by_default=False):
            self.model = gui.add_dropdown("Model", MODELS, initial_value="pymunk",
                                          hint="pymunk: physics engine; exact: first-"
                                          "principles ODE; paper: eq. (23) with the isotropic "
                                          "damping of a symmetric robot")
            self.substeps = gui.add_slider("pymunk substeps", min=5, max=100, step=1,
                                           initial_value=20)
            self.noise = gui.add_slider("Camera noise [mm]", min=0.0, max=10.0, step=0.1,
                                        initial_value=0.0)
            self.noise_h = gui.add_slider("Camera heading noise [°]", min=0.0, max=5.0,
                                          step=0.05, initial_value=0.0)
            self.latency = gui.add_slider("Camera latency [frames]", min=0, max=5, step=1,
                                          initial_value=0)
            self.ripple = gui.add_checkbox("Roller ripple", False,
                                           hint="each wheel rolls on its hub height, which "
                                           "dips between rollers")
            self.seed = gui.add_number("Noise seed", 0, min=0, max=2**31 - 1, step=1)
        self.handles = [self.model, self.substeps, self.noise, self.noise_h, self.latency,
                        self.ripple, self.seed]
        _hook(self.handles, on_change)
        self._walls = (False, 2.0, 1.5)

    def value(self) -> PlantConfig:
        walls, hx, hy = self._walls
        return PlantConfig(model=str(self.model.value), substeps=int(round(self.substeps.value)),
                           camera_noise_pos=float(self.noise.value) / 1000.0,
                           camera_noise_heading=math.radians(float(self.noise_h.value)),
                           camera_latency=int(round(self.latency.value)),
                           roller_ripple=bool(self.ripple.value), seed=int(self.seed.value),
                           walls=walls, field_half_x=hx, field_half_y=hy)

    def show(self, p: PlantConfig) -> None:
        self._walls = (p.walls, p.field_half_x, p.field_half_y)
        self.model.value = p.model
        self.substeps.value = p.substeps
        self.noise.value = p.camera_noise_pos * 1000.0
        self.noise_h.value = math.degrees(p.camera_noise_heading)
        self.latency.value = p.camera_latency
        self.ripple.value = p.roller_ripple
        self.seed.value = p.seed


class StepPanel:
    def __init__(self, gui, on_change: Callable[[], None]) -> None:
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
        _hook(self.handles, on_change)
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
