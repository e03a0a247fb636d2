"""Small raster images drawn with numpy: the Kp-Kd stability map and the polar plot.

uPlot draws functions of x; a heat map and a polar curve are not, so these two are
images (RGB uint8 arrays) that viser shows with ``add_image``. Their axes and legends
are written beside them in markdown.
"""

from __future__ import annotations

import math

import numpy as np

STABLE = np.array([46, 160, 67])
UNSTABLE = np.array([214, 39, 40])


def _disk(img: np.ndarray, cx: float, cy: float, r: float, color, ring: bool = False) -> None:
    h, w, _ = img.shape
    yy, xx = np.mgrid[0:h, 0:w]
    d = np.hypot(xx - cx, yy - cy)
    mask = (np.abs(d - r) < 1.2) if ring else (d <= r)
    img[mask] = color


def _line(img: np.ndarray, x0: float, y0: float, x1: float, y1: float, color,
          width: float = 1.5) -> None:
    n = int(max(abs(x1 - x0), abs(y1 - y0)) * 2) + 2
    h, w, _ = img.shape
    r = max(0, int(math.ceil(width / 2)))
    for t in np.linspace(0.0, 1.0, n):
        x, y = x0 + t * (x1 - x0), y0 + t * (y1 - y0)
        xi, yi = int(round(x)), int(round(y))
        img[max(0, yi - r + 1):min(h, yi + r), max(0, xi - r + 1):min(w, xi + r)] = color


def stability_image(radius: np.ndarray, current: tuple[float, float] | None,
                    kp_max: float, kd_max: float,
                    samples: list[tuple[float, float, bool]] = (), scale: int = 5) -> np.ndarray:
    """Heat map of the spectral radius: green shades stable (darker = better damped),
    red unstable; Kp to the right, Kd upwards; a black cross at the current gains and
    a white (stable) or black (unstable) dot for each nonlinear simulation sample."""
    nkd, nkp = radius.shape
    r = np.clip(radius, 0.0, 2.0)[::-1]  # row 0 at the top = largest Kd
    stable = r < 1.0
    shade = np.clip((r - 0.6) / 0.4, 0.0, 1.0)[..., None]  # 0.6 -> dark, 1.0 -> light
    good = (STABLE * (0.55 + 0.45 * shade) + 255 * 0.35 * shade).clip(0, 255)
    bad_shade = np.clip((r - 1.0) / 0.5, 0.0, 1.0)[..., None]
    bad = UNSTABLE * (1.0 - 0.35 * bad_shade)
    img = np.where(stable[..., None], good, bad).astype(np.uint8)
    img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    H, W, _ = img.shape

    def to_px(kp: float, kd: float) -> tuple[float, float]:
        return kp / kp_max * (W - 1), (1.0 - kd / kd_max) * (H - 1)

    for kp, kd, ok in samples:
        x, y = to_px(kp, kd)
        _disk(img, x, y, 3.5, (255, 255, 255) if ok else (0, 0, 0))
        _disk(img, x, y, 4.0, (0, 0, 0), ring=True)
    if current is not None:
        x, y = to_px(min(current[0], kp_max), min(current[1], kd_max))
        _line(img, x - 7, y, x + 7, y, (0, 0, 0), 2.5)
        _line(img, x, y - 7, x, y + 7, (0, 0, 0), 2.5)
    return img


def polar_image(curves: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]],
                r_max: float, size: int = 300, rings: int = 4) -> np.ndarray:
    """Closed polar curves (direction [deg], radius) on rings of r_max / rings each.

    Direction 0° points right (+x of the world), 90° up (+y), as on the field.
    """
    img = np.full((size, size, 3), 255, dtype=np.uint8)
    c = (size - 1) / 2.0
    R = c - 6
    for k in range(1, rings + 1):
        _disk(img, c, c, R * k / rings, (215, 215, 215), ring=True)
    _line(img, c - R, c, c + R, c, (200, 200, 200), 1)
    _line(img, c, c - R, c, c + R, (200, 200, 200), 1)
    r_max = r_max if r_max > 0 else 1.0
    for deg, rad, color in curves:
        a = np.radians(np.append(deg, deg[0]))
        rr = np.append(rad, rad[0])
        rr = np.where(np.isfinite(rr), rr, 0.0)
        xs = c + R * np.clip(rr / r_max, 0, 1) * np.cos(a)
        ys = c - R * np.clip(rr / r_max, 0, 1) * np.sin(a)
        for i in range(len(xs) - 1):
            _line(img, xs[i], ys[i], xs[i + 1], ys[i + 1], color, 2.0)
        for x, y in zip(xs[:-1], ys[:-1], strict=True):
            _disk(img, x, y, 2.5, color)
    return img
