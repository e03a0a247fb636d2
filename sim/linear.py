"""The closed loop linearized at the target and sampled like the real controller.

At rest at the target (q = q*, q̇ = 0, U = 0) the θ-dependence of P̂ multiplies zero
velocities and zero voltages, so the plant is linear with P̂(θ*):

    x = (q - q*, q̇),  ẋ = [[0, I], [0, -M⁻¹ D]] x + [[0], [α M⁻¹ P̂(θ*)^T]] U

with D = β P̂^T P̂ (exact, pymunk) or (N/2) β diag(1, 1, 2L²) (paper). It is discretized
at the control period with a zero-order hold (python-control's ``sample_system``).
The controller is the digital PD of :mod:`sim.controller` without its limiters:
``U_k = -G_p z_k - G_d (z_k - z_{k-1}) / T`` (+ the compensation term), z_k the
camera's pose of ``latency`` samples ago. The closed loop is one matrix, affine in
the gains: ``A_cl = A_0 + kp A_kp + kd A_kd`` for each loop, which makes a stability
map of thousands of gain pairs one batched eigenvalue call.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from dataclasses import dataclass

import numpy as np

from .config import Config
from .kinematics import damping_compensation, mapping_matrix, p_hat, symmetric_damping


def _continuous(config: Config, theta: float) -> tuple[np.ndarray, np.ndarray]:
    r, m = config.robot, config.motor
    P = p_hat(r.wheel_angles_deg, r.L, theta)
    Minv = np.diag([1 / r.mass, 1 / r.mass, 1 / r.inertia])
    if config.plant.model == "paper":
        D = m.beta * symmetric_damping(r.n_wheels, r.L)
    else:
        D = m.beta * P.T @ P
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [np.zeros((3, 3)), -Minv @ D]])
    B = np.vstack([np.zeros((3, P.shape[0])), m.alpha * Minv @ P.T])
    return A, B


def discrete_plant(config: Config, theta: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd): the plant at heading θ (default: the target's) with a zero-order hold."""
    import control

    theta = config.step.target[2] if theta is None else theta
    A, B = _continuous(config, theta)
    sysd = control.sample_system(control.ss(A, B, np.eye(6), 0), config.controller.period,
                                 "zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


@dataclass(frozen=True)
class LoopParts:
    """A_cl = A0 + kp * Akp[loop] + kd * Akd[loop]; states: x (6), pose delay line."""

    A0: np.ndarray
    Akp: dict[str, np.ndarray]
    Akd: dict[str, np.ndarray]
    period: float


def loop_parts(config: Config, theta: float | None = None,
               open_x: bool = False) -> LoopParts:
    """The closed-loop matrix split by gain. ``open_x`` leaves the world-x position
    feedback out (for the loop transfer of :func:`position_margins`)."""
    theta = config.step.target[2] if theta is None else theta
    Ad, Bd = discrete_plant(config, theta)
    r, c, mot = config.robot, config.controller, config.motor
    T = c.period
    lat = config.plant.camera_latency
    n_delay = 3 * (lat + 1)  # p_{k-1} ... p_{k-1-lat}
    n = 6 + n_delay
    W = mapping_matrix(r.wheel_angles_deg, r.L, c.mapping)
    ct, st = math.cos(theta), math.sin(theta)
    Rt = np.array([[ct, st, 0.0], [-st, ct, 0.0], [0.0, 0.0, 1.0]])  # world -> body

    # selectors: z_k and z_{k-1} as functions of the augmented state
    def pose_sel(delay: int) -> np.ndarray:
        S = np.zeros((3, n))
        if delay == 0:
            S[:, 0:3] = np.eye(3)
        else:
            S[:, 6 + 3 * (delay - 1):6 + 3 * delay] = np.eye(3)
        return S

    Zk, Zk1 = pose_sel(lat), pose_sel(lat + 1)
    # the plant and the delay line without control
    A0 = np.zeros((n, n))
    A0[:6, :6] = Ad
    A0[6:9, 0:3] = np.eye(3)  # p_{k} becomes p_{(k+1)-1}
    for i in range(1, lat + 1):
        A0[6 + 3 * i:9 + 3 * i, 6 + 3 * (i - 1):9 + 3 * (i - 1)] = np.eye(3)
    if c.mapping == "compensated":
        C = damping_compensation(r.wheel_angles_deg, r.L, mot.beta / mot.alpha)
        A0[:6, :] += Bd @ C @ Rt @ (Zk - Zk1) / T

    def gain_matrix(index: tuple[int, ...]) -> np.ndarray:
        E = np.zeros((3, 3))
        for i in index:
            E[i, i] = 1.0
        return E

    pos_axes = (1,) if open_x else (0, 1)
    Akp, Akd = {}, {}
    for loop, axes in (("position", pos_axes), ("heading", (2,))):
        E = gain_matrix(axes)
        Gp = W @ Rt @ E  # U per unit kp of this loop, from -z (deviation)
        M = np.zeros((n, n))
        M[:6, :] = -Bd @ Gp @ Zk
        Akp[loop] = M
        Md = np.zeros((n, n))
        Md[:6, :] = -Bd @ Gp @ (Zk - Zk1) / T
        Akd[loop] = Md
    return LoopParts(A0, Akp, Akd, T)


def closed_loop_matrix(config: Config, theta: float | None = None) -> np.ndarray:
    parts = loop_parts(config, theta)
    c = config.controller
    return (parts.A0 + c.position.kp * parts.Akp["position"] + c.position.kd *
            parts.Akd["position"] + c.heading.kp * parts.Akp["heading"] + c.heading.kd *
            parts.Akd["heading"])


@dataclass(frozen=True)
class Analysis:
    """Poles of the sampled closed loop and the position loop's margins."""

    poles: np.ndarray  # complex, z-plane
    spectral_radius: float
    stable: bool
    damping: np.ndarray  # ζ of each pole (via s = ln z / T); 1 for real positive poles
    natural_freq: np.ndarray  # [rad/s]
    gain_margin: float | None  # [-] (not dB); None if infinite
    gain_margin_db: float | None
    phase_margin_deg: float | None
    gain_crossover: float | None  # [rad/s] where |L| = 1
    phase_crossover: float | None  # [rad/s] where arg L = -180°

    def to_dict(self) -> dict:
        def num(v):
            return None if v is None or not math.isfinite(v) else float(v)

        return {
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "spectral_radius": float(self.spectral_radius),
            "stable": bool(self.stable),
            "damping": [float(z) for z in self.damping],
            "natural_freq": [float(w) for w in self.natural_freq],
            "margins": {"gain_margin": num(self.gain_margin),
                        "gain_margin_db": num(self.gain_margin_db),
                        "phase_margin_deg": num(self.phase_margin_deg),
                        "gain_crossover_rad_s": num(self.gain_crossover),
                        "phase_crossover_rad_s": num(self.phase_crossover)},
        }


def pole_damping(poles: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.log(poles.astype(complex)) / period
        wn = np.abs(s)
        zeta = np.where(wn > 0, -s.real / np.where(wn > 0, wn, 1.0), 1.0)
    zeta = np.where(np.isfinite(zeta), zeta, 1.0)
    wn = np.where(np.isfinite(wn), wn, 0.0)
    return zeta, wn


def position_margins(config: Config) -> tuple[float, float, float, float]:
    """(gm, pm [deg], w_gc, w_pc) of the world-x position loop, the others closed.

    The loop is broken at the world-x component of F: L(z) = K(z) P_x(z), K the PD
    (kp + kd (1 - z⁻¹)/T), P_x from F_x to the camera's x with every other loop closed.
    """
    import control

    c = config.controller
    parts = loop_parts(config, open_x=True)
    A = (parts.A0 + c.position.kp * parts.Akp["position"] + c.position.kd *
         parts.Akd["position"] + c.heading.kp * parts.Akp["heading"] + c.heading.kd *
         parts.Akd["heading"])
    n = A.shape[0]
    theta = config.step.target[2]
    Ad, Bd = discrete_plant(config, theta)
    r = config.robot
    W = mapping_matrix(r.wheel_angles_deg, r.L, c.mapping)
    ct, st = math.cos(theta), math.sin(theta)
    w_body = W @ np.array([ct, -st, 0.0])  # U per volt of world-x F
    B = np.zeros((n, 1))
    B[:6, 0] = Bd @ w_body
    lat = config.plant.camera_latency
    C = np.zeros((1, n))
    C[0, 0 if lat == 0 else 6 + 3 * (lat - 1)] = 1.0  # the camera's x: z_k
    T = c.period
    plant = control.ss(A, B, C, 0, T)
    pd = control.tf([c.position.kp + c.position.kd / T, -c.position.kd / T], [1, 0], T)
    loop = pd * control.ss2tf(plant)
    with warnings.catch_warnings():  # control warns when it falls back to its FRD method
        warnings.simplefilter("ignore")
        gm, pm, wpc, wgc = control.margin(loop)
    return float(gm), float(pm), float(wgc), float(wpc)


def analyze(config: Config) -> Analysis:
    A = closed_loop_matrix(config)
    poles = np.linalg.eigvals(A)
    # the delay line's pure delays sit at z = 0; they carry no dynamics worth listing
    poles = poles[np.argsort(-np.abs(poles))]
    rho = float(np.max(np.abs(poles)))
    zeta, wn = pole_damping(poles, config.controller.period)
    gm = pm = wgc = wpc = math.nan
    if config.controller.position.kp > 0:
        with contextlib.suppress(ValueError, np.linalg.LinAlgError):  # a degenerate loop
            gm, pm, wgc, wpc = position_margins(config)

    def fin(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None

    return Analysis(poles=poles, spectral_radius=rho, stable=rho < 1.0, damping=zeta,
                    natural_freq=wn, gain_margin=fin(gm),
                    gain_margin_db=fin(20 * math.log10(gm)) if math.isfinite(gm) and gm > 0
                    else None,
                    phase_margin_deg=fin(pm), gain_crossover=fin(wgc),
                    phase_crossover=fin(wpc))


@dataclass(frozen=True)
class StabilityMap:
    """Spectral radius over a grid of (kp, kd) for one loop, the other gains fixed."""

    loop: str
    kp: np.ndarray  # (nkp,)
    kd: np.ndarray  # (nkd,)
    radius: np.ndarray  # (nkd, nkp)

    @property
    def stable(self) -> np.ndarray:
        return self.radius < 1.0


#: Default map ranges (kp_max, kd_max) per loop: the dashboard's slider ranges.
MAP_RANGE = {"position": (300.0, 30.0), "heading": (60.0, 5.0)}


def stability_map(config: Config, loop: str = "position", kp_max: float | None = None,
                  kd_max: float | None = None, n: int = 60) -> StabilityMap:
    """The sampled closed loop's spectral radius on an n x n grid of (kp, kd)."""
    if loop not in ("position", "heading"):
        raise ValueError("loop must be position or heading")
    c = config.controller
    kp_max = kp_max or MAP_RANGE[loop][0]
    kd_max = kd_max or MAP_RANGE[loop][1]
    parts = loop_parts(config)
    other = "heading" if loop == "position" else "position"
    og = getattr(c, other)
    base = parts.A0 + og.kp * parts.Akp[other] + og.kd * parts.Akd[other]
    kp = np.linspace(0.0, kp_max, n)
    kd = np.linspace(0.0, kd_max, n)
    A = (base[None, None] + kp[None, :, None, None] * parts.Akp[loop][None, None]
         + kd[:, None, None, None] * parts.Akd[loop][None, None])
    radius = np.max(np.abs(np.linalg.eigvals(A)), axis=-1)
    return StabilityMap(loop, kp, kd, radius)


def linear_step(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """The linear model's response to the config's step: (t, pose (K+1, 3)).

    Deviation coordinates start at start - target with the previous measurement at
    the start (derivative on the measurement, as the nonlinear run); no limiters.
    """
    A = closed_loop_matrix(config)
    n = A.shape[0]
    x = np.zeros(n)
    d0 = np.subtract(config.step.start, config.step.target)
    d0[2] = math.atan2(math.sin(d0[2]), math.cos(d0[2]))
    x[0:3] = d0
    for i in range((n - 6) // 3):
        x[6 + 3 * i:9 + 3 * i] = d0
    steps = config.samples + 1
    out = np.empty((steps, 3))
    for k in range(steps):
        out[k] = x[0:3]
        x = A @ x
    t = np.arange(steps) * config.controller.period
    return t, out + np.asarray(config.step.target)
