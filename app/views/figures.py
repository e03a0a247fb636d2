"""Plane plots drawn with matplotlib into RGB images: Nyquist, root locus, x-y path.

uPlot draws functions of x; a Nyquist curve, a root locus and a path in the plane are
not, so these are images (uint8 RGB arrays) with real axis ticks and labels, drawn with
matplotlib's object API on the Agg canvas (no pyplot, no global state: safe in worker
threads and in the offload process). The Bode plot is a function of ω and is uPlot
(:func:`app.views.plots.bode_plots`).
"""

from __future__ import annotations

import numpy as np

from sim.frequency import Nyquist, RootLocus

DPI = 100
NYQUIST_WINDOW = (-3.0, 1.5, -2.5, 2.5)  # Re min, Re max, Im min, Im max around -1


def _figure(width_px: int, height_px: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_px / DPI, height_px / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _rgb(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def _unit_circle(ax, **kw) -> None:
    a = np.linspace(0.0, 2.0 * np.pi, 361)
    ax.plot(np.cos(a), np.sin(a), **kw)


def nyquist_image(nq: Nyquist, width: int = 640, height: int = 480,
                  loop: str = "position") -> np.ndarray:
    """L(e^{jωT}) for ω up to Nyquist (solid) and its mirror (dashed), around -1."""
    fig = _figure(width, height)
    ax = fig.add_subplot()
    x0, x1, y0, y1 = NYQUIST_WINDOW
    ax.plot(nq.real, nq.imag, color="#1f77b4", lw=1.8, label="ω > 0")
    ax.plot(nq.real, -nq.imag, color="#1f77b4", lw=1.0, ls="--", label="ω < 0")
    _unit_circle(ax, color="#999999", lw=0.8, ls=":")
    ax.plot([-1], [0], marker="x", color="#d62728", ms=10, mew=2, ls="", label="-1")
    m = nq.margins
    w = nq.omega
    if m.gain_crossover is not None:
        i = int(np.argmin(np.abs(np.log(w / m.gain_crossover))))
        ax.plot(nq.real[i], nq.imag[i], "o", color="#2ca02c", ms=7,
                label=f"|L| = 1 at {m.gain_crossover:.3g} rad/s (PM {m.phase_margin_deg:.3g}°)")
    if m.phase_crossover is not None and m.gain_margin_db is not None:
        i = int(np.argmin(np.abs(np.log(w / m.phase_crossover))))
        ax.plot(nq.real[i], nq.imag[i], "s", color="#ff7f0e", ms=7,
                label=f"arg L = -180° at {m.phase_crossover:.3g} rad/s "
                      f"(GM {m.gain_margin_db:.3g} dB)")
    ax.axhline(0.0, color="#cccccc", lw=0.8)
    ax.axvline(0.0, color="#cccccc", lw=0.8)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"Re $L(e^{j\omega T})$")
    ax.set_ylabel(r"Im $L(e^{j\omega T})$")
    ax.set_title(f"Nyquist: {loop} loop broken at the controller output", fontsize=10)
    ax.legend(loc="lower left", fontsize=7.5)
    fig.tight_layout()
    return _rgb(fig)


def locus_image(loc: RootLocus, width: int = 640, height: int = 560) -> np.ndarray:
    """Closed-loop poles in the z-plane as Kp runs (colour), the current gains marked."""
    fig = _figure(width, height)
    ax = fig.add_subplot()
    _unit_circle(ax, color="#555555", lw=1.0)
    kp = np.repeat(loc.kp, loc.poles.shape[1])
    p = loc.poles.ravel()
    sc = ax.scatter(p.real, p.imag, c=kp, s=4, cmap="viridis")
    ax.plot(loc.current.real, loc.current.imag, "x", color="#d62728", ms=9, mew=2,
            label=f"current Kp = {loc.current_kp:g}")
    fig.colorbar(sc, ax=ax, label=f"{loc.loop} Kp", shrink=0.85)
    ax.axhline(0.0, color="#cccccc", lw=0.8)
    ax.axvline(0.0, color="#cccccc", lw=0.8)
    ax.set_xlim(-1.15, 1.15)
    ax.set_ylim(-1.15, 1.15)
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    span = locus_span(loc)
    ax.set_title(f"Root locus in {loc.loop} Kp (Kd = {loc.kd:g}): {span}", fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    return _rgb(fig)


def locus_span(loc: RootLocus) -> str:
    """``stable for 0 < Kp < 982`` (the edges as ``analyze`` judges them)."""
    stable = loc.stable_kp()
    if stable is None:
        return "no Kp is stable"
    lo, hi = stable
    top = "" if hi >= float(loc.kp[-1]) else f" < {hi:.4g}"
    top = top or f" ≤ {hi:.4g} (the locus's end)"
    if lo == 0.0:
        return f"stable for 0 < Kp{top}"
    return f"stable for {lo:.4g} < Kp{top}"


def xy_image(reference: np.ndarray, pose: np.ndarray, width: int = 640,
             height: int = 520) -> np.ndarray:
    """The path (dashed) and the robot's trace in the field plane, equal axes."""
    fig = _figure(width, height)
    ax = fig.add_subplot()
    ax.plot(reference[:, 0], reference[:, 1], color="#444444", lw=1.2, ls="--", label="path")
    ax.plot(pose[:, 0], pose[:, 1], color="#1f77b4", lw=1.8, label="robot")
    ax.plot(pose[0, 0], pose[0, 1], "o", color="#2ca02c", ms=6, label="start")
    ax.plot(pose[-1, 0], pose[-1, 1], "s", color="#1f77b4", ms=6, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, color="#eeeeee")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Path and the robot's trace", fontsize=10)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _rgb(fig)
