"""Plants: what the controller drives. One interface, U held between control samples.

* ``exact``: the first-principles model of the physics notes,
  ``diag(m, m, J) q̈ = P̂(θ)^T (α U - β P̂(θ) q̇)``.
* ``paper``: eq. (23) with the transpose restored,
  ``diag(m, m, J) q̈ = α P̂(θ)^T U - (3β/2) diag(1, 1, 2L²) q̇``: the symmetric robot's
  isotropic damping, which the paper applies to its asymmetric robot. It equals
  ``exact`` only for a symmetric layout.
* ``pymunk``: a pymunk body pushed by the wheel forces (Chipmunk integrates it).

``exact`` and ``paper`` are written in the body frame, where both are
``ν̇ = A ν + G U + (ω v_y, -ω v_x, 0)`` with constant A and G (ν = body velocity,
the last term the rotating frame's), and integrated with classic RK4. They run on
floats or, for batches, on numpy arrays (see :mod:`sim._backend`).

Roller ripple: wheel i rolls on an effective radius h_i(φ_i), the hub height of
:func:`sim.runout.hub_height` at its own rotation angle φ_i, so its motor constants
become ``α R/h_i`` and ``β (R/h_i)²`` (α, β are quoted for the nominal R).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._backend import SCALAR, Backend
from .config import Config
from .kinematics import drive_directions
from .runout import hub_height

#: Largest h·|rate| per RK4 step: keeps the step error far below a micrometre.
RK4_STEP_BOUND = 0.2
#: Largest h·(roller passing rate) per RK4 step with roller ripple on: the ripple is
#: a fraction of a percent of the force, so a coarser bound resolves it well.
RIPPLE_STEP_BOUND = 0.5


def damping_matrix(config: Config, model: str | None = None) -> np.ndarray:
    """A in ν̇ = A ν + G U + rotating-frame term, shape (3, 3) [1/s, m/s², ...]."""
    r = config.robot
    model = model or config.plant.model
    d = drive_directions(r.wheel_angles_deg)
    p0 = np.column_stack([d, np.full(len(d), r.L)])  # P̂(0)
    minv = np.diag([1 / r.mass, 1 / r.mass, 1 / r.inertia])
    beta = config.motor.beta
    if model == "paper":
        return -1.5 * beta * minv @ np.diag([1.0, 1.0, 2.0 * r.L**2])
    return -beta * minv @ p0.T @ p0


def input_matrix(config: Config) -> np.ndarray:
    """G in ν̇ = A ν + G U, shape (3, N): α M⁻¹ P̂(0)^T (the same for both models)."""
    r = config.robot
    d = drive_directions(r.wheel_angles_deg)
    p0 = np.column_stack([d, np.full(len(d), r.L)])
    minv = np.diag([1 / r.mass, 1 / r.mass, 1 / r.inertia])
    return config.motor.alpha * minv @ p0.T


def rk4_steps(config: Config) -> int:
    """RK4 steps per control period: enough that h times every rate stays small."""
    A = damping_matrix(config, "exact" if config.plant.model == "pymunk" else None)
    fastest = float(np.max(np.abs(np.linalg.eigvals(A))))
    spin = config.motor.top_speed / config.robot.L  # [rad/s] top rotation rate
    steps = math.ceil(config.controller.period * max(fastest, spin) / RK4_STEP_BOUND)
    if config.plant.roller_ripple:  # rollers pass at n v / R [rad/s] of ripple phase
        r = config.robot
        rate = r.rollers * config.motor.top_speed / (r.wheel_radius_mm / 1000.0)
        steps = max(steps, math.ceil(config.controller.period * rate / RIPPLE_STEP_BOUND))
    return max(1, steps)


class ModelPlant:
    """The ``exact`` or ``paper`` model, integrated with RK4, on floats or arrays."""

    def __init__(self, config: Config, backend: Backend = SCALAR, start: Any = None,
                 model: str | None = None, steps: int | None = None) -> None:
        self.b = backend
        self.model = model or ("exact" if config.plant.model == "pymunk" else config.plant.model)
        r = config.robot
        self.A = [[float(v) for v in row] for row in damping_matrix(config, self.model)]
        self.G = [[float(v) for v in row] for row in input_matrix(config)]
        self.n = r.n_wheels
        self.dx = [float(v) for v in drive_directions(r.wheel_angles_deg)[:, 0]]
        self.dy = [float(v) for v in drive_directions(r.wheel_angles_deg)[:, 1]]
        self.L = r.L
        self.minv = (1.0 / r.mass, 1.0 / r.inertia)
        self.alpha, self.beta = config.motor.alpha, config.motor.beta
        self.ripple = config.plant.roller_ripple
        self.wheel = (r.wheel_radius_mm, r.rollers, r.half_gap_mm)
        self.steps = rk4_steps(config) if steps is None else int(steps)  # RK4 steps per period
        self.h = config.controller.period / self.steps
        x0, y0, t0 = config.step.start if start is None else start
        zero = 0.0 * x0
        self.s = [x0, y0, t0, zero, zero, zero] + ([zero] * self.n if self.ripple else [])

    # -- state -----------------------------------------------------------------------
    def pose(self) -> tuple[Any, Any, Any]:
        return self.s[0], self.s[1], self.s[2]

    def velocity(self) -> tuple[Any, Any, Any]:
        """World-frame (ẋ, ẏ, θ̇)."""
        c, s = self.b.cos(self.s[2]), self.b.sin(self.s[2])
        vx, vy = self.s[3], self.s[4]
        return c * vx - s * vy, s * vx + c * vy, self.s[5]

    def wheel_angles(self) -> list[Any]:
        """Rotation φ_i of each wheel [rad] (tracked only with roller ripple)."""
        return self.s[6:]

    # -- dynamics --------------------------------------------------------------------
    def _deriv(self, s: list[Any], g: tuple[Any, Any, Any], U: list[Any]) -> list[Any]:
        b = self.b
        th, vx, vy, w = s[2], s[3], s[4], s[5]
        c, sn = b.cos(th), b.sin(th)
        if self.ripple:
            R, n, gap = self.wheel
            fx = fy = ft = 0.0
            dphi = []
            for i in range(self.n):
                v = self.dx[i] * vx + self.dy[i] * vy + self.L * w
                h = hub_height(s[6 + i], R, n, gap, cos=b.cos)  # [mm]
                k = R / h
                f = k * (self.alpha * U[i] - self.beta * k * v)
                fx = fx + self.dx[i] * f
                fy = fy + self.dy[i] * f
                ft = ft + f
                dphi.append(v * 1000.0 / h)
            m_inv, j_inv = self.minv
            ax, ay, aw = fx * m_inv, fy * m_inv, ft * self.L * j_inv
        else:
            A = self.A
            ax = A[0][0] * vx + A[0][1] * vy + A[0][2] * w + g[0]
            ay = A[1][0] * vx + A[1][1] * vy + A[1][2] * w + g[1]
            aw = A[2][0] * vx + A[2][1] * vy + A[2][2] * w + g[2]
            dphi = []
        return [c * vx - sn * vy, sn * vx + c * vy, w, ax + w * vy, ay - w * vx, aw] + dphi

    def advance(self, U: list[Any]) -> None:
        """Hold the wheel voltages U for one control period."""
        G = self.G
        g = tuple(sum(G[r][i] * U[i] for i in range(self.n)) for r in range(3))
        h, s, f = self.h, self.s, self._deriv
        for _ in range(self.steps):
            k1 = f(s, g, U)
            k2 = f([a + 0.5 * h * d for a, d in zip(s, k1, strict=True)], g, U)
            k3 = f([a + 0.5 * h * d for a, d in zip(s, k2, strict=True)], g, U)
            k4 = f([a + h * d for a, d in zip(s, k3, strict=True)], g, U)
            s = [a + (h / 6.0) * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
                 for a, d1, d2, d3, d4 in zip(s, k1, k2, k3, k4, strict=True)]
        self.s = s


class PymunkPlant:
    """A pymunk body driven by the wheel forces f_i = α U_i - β v_i at the wheel points.

    The rollers are ideal: no force across a wheel. The per-wheel forces are summed
    into one force at the centre of mass and one torque (``P_oi x D_i = L``), which
    is the same as applying each at its wheel point and far cheaper in Python; the
    Python force computation, not Chipmunk, is what a step costs.
    """

    def __init__(self, config: Config, fast: bool = True) -> None:
        import pymunk  # the exact model must not pay pymunk's import

        r = config.robot
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.damping = 1.0  # no velocity damping: the motors are the only drag
        self.body = pymunk.Body(r.mass, r.inertia)
        x0, y0, t0 = config.step.start
        self.body.position = (x0, y0)
        self.body.angle = t0
        self.space.add(self.body)
        if config.plant.walls:
            chassis = pymunk.Circle(self.body, r.body_radius)
            chassis.elasticity, chassis.friction = 0.3, 0.6
            hx, hy = config.plant.field_half_x, config.plant.field_half_y
            corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
            walls = [pymunk.Segment(self.space.static_body, corners[i], corners[(i + 1) % 4], 0.01)
                     for i in range(4)]
            for w in walls:
                w.elasticity, w.friction = 0.3, 0.6
            self.space.add(chassis, *walls)
        d = drive_directions(r.wheel_angles_deg)
        self.dx = [float(v) for v in d[:, 0]]
        self.dy = [float(v) for v in d[:, 1]]
        self.n, self.L = r.n_wheels, r.L
        self.alpha, self.beta = config.motor.alpha, config.motor.beta
        self.ripple = config.plant.roller_ripple
        self.wheel = (r.wheel_radius_mm, r.rollers, r.half_gap_mm)
        self.phi = [0.0] * self.n
        p0 = np.column_stack([d, np.full(self.n, r.L)])  # P̂(0): rows [D_i, L]
        # K ν = -β P0^T P0 ν: (F_bx, F_by, tau) of the back-EMF; G U = α P0^T U
        self.K = [[float(v) for v in row] for row in -self.beta * p0.T @ p0]
        self.G = [[float(v) for v in row] for row in self.alpha * p0.T]
        self.substeps = config.plant.substeps
        self.dt = config.controller.period / self.substeps
        self._lib = _chipmunk_lib(self.body, self.space) if fast else None
        if self._lib is not None:  # Chipmunk's C functions on the raw handles
            lib = self._lib
            self._io = (self.body._body, self.space._space, lib.cpBodyGetVelocity,
                        lib.cpBodyGetAngularVelocity, lib.cpBodyGetAngle, lib.cpBodySetForce,
                        lib.cpBodySetTorque, lib.cpSpaceStep)
        else:  # the same calls through pymunk's public properties
            B = pymunk.Body
            self._io = (self.body, self.space, B.velocity.fget, B.angular_velocity.fget,
                        B.angle.fget, B.force.fset, B.torque.fset, pymunk.Space.step)

    def pose(self) -> tuple[float, float, float]:
        p = self.body.position
        return p.x, p.y, self.body.angle

    def velocity(self) -> tuple[float, float, float]:
        v = self.body.velocity
        return v.x, v.y, self.body.angular_velocity

    def wheel_angles(self) -> list[float]:
        return list(self.phi)

    def advance(self, U: list[float]) -> None:
        if self.ripple:
            self._advance_ripple(U)
            return
        # Without ripple the summed wheel force is affine in the body velocity:
        # (F_bx, F_by, tau) = α P0^T U - β P0^T P0 ν, so no per-wheel loop is needed.
        cos, sin = math.cos, math.sin
        (k00, k01, k02), (k10, k11, k12), (k20, k21, k22) = self.K
        g0, g1, g2 = (sum(row[i] * U[i] for i in range(self.n)) for row in self.G)
        b, sp, get_v, get_w, get_a, set_f, set_t, step = self._io
        dt = self.dt
        for _ in range(self.substeps):
            v = get_v(b)
            vx, vy = v.x, v.y
            w = get_w(b)
            th = get_a(b)
            c, s = cos(th), sin(th)
            vbx, vby = c * vx + s * vy, -s * vx + c * vy
            fx = g0 + k00 * vbx + k01 * vby + k02 * w
            fy = g1 + k10 * vbx + k11 * vby + k12 * w
            set_f(b, (c * fx - s * fy, s * fx + c * fy))
            set_t(b, g2 + k20 * vbx + k21 * vby + k22 * w)
            step(sp, dt)

    def _advance_ripple(self, U: list[float]) -> None:
        b, sp, get_v, get_w, get_a, set_f, set_t, step = self._io
        dt = self.dt
        dx, dy, L, n = self.dx, self.dy, self.L, self.n
        aU = [self.alpha * u for u in U]
        beta, cos, sin = self.beta, math.cos, math.sin
        R, rollers, gap = self.wheel
        phi = self.phi
        for _ in range(self.substeps):
            v = get_v(b)
            vx, vy = v.x, v.y
            w = get_w(b)
            th = get_a(b)
            c, s = cos(th), sin(th)
            vbx, vby = c * vx + s * vy, -s * vx + c * vy
            fx = fy = ft = 0.0
            for i in range(n):
                v = dx[i] * vbx + dy[i] * vby + L * w
                h = hub_height(phi[i], R, rollers, gap, cos=cos)
                k = R / h
                f = k * (aU[i] - beta * k * v)
                phi[i] += v * 1000.0 / h * dt
                fx += dx[i] * f
                fy += dy[i] * f
                ft += f
            set_f(b, (c * fx - s * fy, s * fx + c * fy))
            set_t(b, L * ft)
            step(sp, dt)


def _chipmunk_lib(body, space):
    """Chipmunk's C functions behind pymunk's properties, or None if this pymunk differs.

    pymunk's Python wrappers (Vec2d construction, property checks, Space.step's
    bookkeeping for callbacks we do not use) cost about 2 µs of the 3 µs a step takes;
    calling the same C functions directly makes a response about twice as fast. The
    tests hold the two paths to the same result; any other pymunk falls back.
    """
    try:
        from pymunk._chipmunk import lib

        names = ("cpBodyGetVelocity", "cpBodyGetAngularVelocity", "cpBodyGetAngle",
                 "cpBodySetForce", "cpBodySetTorque", "cpSpaceStep")
        if not all(hasattr(lib, n) for n in names):
            return None
        body._body, space._space  # noqa: B018 - the handles the C functions need
        return lib
    except (ImportError, AttributeError):
        return None


def make_plant(config: Config):
    """The plant ``config.plant.model`` names, at ``config.step.start``, at rest."""
    if config.plant.model == "pymunk":
        return PymunkPlant(config)
    return ModelPlant(config)
