"""What a robot log holds, before any fit (``omnituner inspect``).

Everything is computed on the log's control grid, segment by segment (never across a
gap). Smoothing and derivatives are a local cubic fit (Savitzky-Golay) over
:data:`SMOOTH_S`; the camera's noise is the residual of that fit, scaled by
``1/sqrt(1 - h₀)`` (h₀ the fit's own weight on the centre sample: the residual of a
least-squares fit of white noise has variance σ² (1 - h₀)), the rms of the residuals
within 4 robust σ (median absolute residual / 0.6745), so that a sharp turn does not
count as noise. Speed and acceleration come from a wider cubic (:data:`DERIV_S`), only
where its window lies whole inside a segment. Peak speed
and acceleration are per axis of the body frame (ẋ_b = cos θ ẋ + sin θ ẏ,
ẏ_b = -sin θ ẋ + cos θ ẏ), set against the floor's limit μ g of the configured robot.
Excitation per axis is the rms body-frame speed over the speed the noise alone would
show (a signal-to-noise ratio, dimensionless).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.signal import savgol_coeffs, savgol_filter

from .config import Config
from .robotlog import RobotLog, missing_input

#: Span of the local cubic fit for the noise [s] ...
SMOOTH_S = 0.18
#: ... and for speed and acceleration (wider: a second derivative amplifies noise;
#: a peak briefer than this is underestimated) [s].
DERIV_S = 0.4
#: Excitation (rms speed over the noise's) below which an axis counts as not excited [-].
MIN_EXCITATION = 5.0
G = 9.81  # [m/s^2]
AXES = ("x", "y", "theta")


def _window(T: float, n: int, span: float = SMOOTH_S) -> int:
    w = max(5, int(round(span / T)) | 1)
    return min(w, n if n % 2 else n - 1) if n >= 5 else 0


def _noise(r: np.ndarray, h0: float) -> float:
    """σ of white noise from the residuals ``r`` of the local fit: rms of those within
    4 robust σ (median absolute residual / 0.6745; a sharp turn is no noise), over
    sqrt(1 - h₀)."""
    a = np.abs(np.ravel(r))
    robust = float(np.median(a)) / 0.6745
    inside = a[a <= 4.0 * robust] if robust > 0 else a
    return float(np.sqrt(np.mean(inside ** 2)) / math.sqrt(1.0 - h0))


def _body(v: np.ndarray, theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]])


def inspect_log(log: RobotLog, config: Config) -> dict[str, Any]:
    """The summary of ``log`` (the JSON of ``omnituner inspect``, module docstring)."""
    T = config.controller.period
    resid: list[np.ndarray] = []
    vel: list[np.ndarray] = []
    acc: list[np.ndarray] = []
    w = 0
    for a, b in log.parts():
        w = _window(T, b - a)
        if not w:
            continue
        z = np.asarray(log.pose[a:b], dtype=float)
        if w == _window(T, 10**6):  # a segment shorter than the window gives no noise
            # the centre samples only: at an edge the fit's weight on a sample is larger
            resid.append((z - savgol_filter(z, w, 3, axis=0))[w // 2:b - a - w // 2])
        wd = _window(T, 10**6, DERIV_S)
        if b - a < wd:
            continue
        # only where the whole window fits: a fit at a segment's edge extrapolates
        inner = slice(wd // 2, b - a - wd // 2)
        smooth = savgol_filter(z, wd, 3, axis=0)[inner]
        v = savgol_filter(z, wd, 3, deriv=1, delta=T, axis=0)[inner]
        ac = savgol_filter(z, wd, 3, deriv=2, delta=T, axis=0)[inner]
        vel.append(_body(v, smooth[:, 2]))
        acc.append(_body(ac, smooth[:, 2]))
    noise: dict[str, float | None] = {"pos_m": None, "heading_rad": None}
    peak_speed: dict[str, float | None] = dict.fromkeys(AXES)
    peak_accel: dict[str, float | None] = dict.fromkeys(AXES)
    excitation: dict[str, float | None] = dict.fromkeys(AXES)
    if resid and vel:
        w_ = _window(T, 10**6)
        h0 = float(savgol_coeffs(w_, 3)[w_ // 2])
        r = np.concatenate(resid)
        pos = _noise(r[:, :2], h0)
        head = _noise(r[:, 2], h0)
        noise = {"pos_m": pos, "heading_rad": head}
        V, A = np.concatenate(vel), np.concatenate(acc)
        wd_ = _window(T, 10**6, DERIV_S)
        c1 = savgol_coeffs(wd_, 3, deriv=1, delta=T)
        floor = math.sqrt(float(np.sum(c1 ** 2)))  # speed std per unit of pose noise
        for j, ax in enumerate(AXES):
            peak_speed[ax] = float(np.max(np.abs(V[:, j])))
            peak_accel[ax] = float(np.max(np.abs(A[:, j])))
            sigma = (head if ax == "theta" else pos) * floor
            excitation[ax] = float(np.sqrt(np.mean(V[:, j] ** 2)) / max(sigma, 1e-12))
    d = log.spacing
    out: dict[str, Any] = {
        "topics": [{"name": t.name, "type": t.msgtype, "count": t.count} for t in log.topics],
        "duration_s": float(log.t[-1]),
        "rate_hz": (1.0 / d[0]) if d and d[0] > 0 else None,
        "spacing_s": {"median": d[0] if d else None, "max": d[1] if d else None},
        "gaps": [{"t": g[0], "length_s": g[1]} for g in log.gaps],
        "stamps": dict(zip(("backwards", "repeated", "zero"), log.stamps, strict=True)),
        "noise": noise,
        "peak_speed": peak_speed,
        "peak_accel": peak_accel,
        "excitation": excitation,
        "supports": _supports(log, config, peak_accel, excitation),
        "floor_limit_mps2": config.plant.friction_mu * G,
        "segments": [[log.offset + a * T, log.offset + (b - 1) * T] for a, b in log.parts()],
        "commands": log.open_loop, "set_points": log.target is not None,
        "warnings": list(log.warnings),
    }
    return out


def _supports(log: RobotLog, config: Config, peak_accel: dict, excitation: dict
              ) -> dict[str, bool | str]:
    """Which fits the log supports: True, or why not."""
    base: bool | str = True
    if not log.open_loop and log.target is None:
        base = missing_input(log.source).split(": ", 1)[1]
    elif excitation["x"] is None:
        base = "the log is too short to say"
    elif max(excitation["x"], excitation["y"]) < MIN_EXCITATION:
        base = "the robot hardly moves (position barely above the camera's noise)"
    out: dict[str, bool | str] = {"motor.alpha,motor.beta": base, "plant.camera_latency": base}
    if base is True and (excitation["theta"] or 0.0) < MIN_EXCITATION:
        out["robot.inertia"] = "the heading is hardly excited: turn the robot in the log"
    else:
        out["robot.inertia"] = base
    limit = config.plant.friction_mu * G
    peak = max((peak_accel["x"] or 0.0), (peak_accel["y"] or 0.0))
    if base is not True:
        out["plant.friction_mu"] = base
    elif peak < 0.8 * limit:
        out["plant.friction_mu"] = (f"peak acceleration {peak:.3g} m/s^2 stays below the "
                                    f"floor's limit mu g = {limit:.3g} m/s^2: no wheel slips, "
                                    "so only a lower bound")
    else:
        out["plant.friction_mu"] = True
    return out
