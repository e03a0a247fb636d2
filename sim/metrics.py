"""Step-response metrics per axis (x, y, θ).

:func:`axis_metrics` uses python-control's ``step_info`` after normalizing the trace
to ``(y - y0) / (r - y0)`` with ``final_output=1`` (``step_info`` itself neither
subtracts the initial value nor accepts a zero final value, and raises on a trace
that never reaches 90 %). :func:`batch_axis_metrics` computes the same numbers for a
whole batch with numpy; the tests hold the two to each other.

Per axis: ``rise_time`` (10-90 %) [s], ``settling_time`` (2 % band) [s],
``overshoot_pct`` [%], ``peak`` (the value of the axis at its largest excursion, in
the axis unit), ``steady_state_error`` (r - y at the end, axis unit). An axis whose
set point does not move reports ``coupling``, its peak deviation from the start, in
place of rise, settling and overshoot. ``status`` is a :class:`Status`: ``ok``,
``no step``, ``did not rise``, ``did not settle`` (not settled in the window) or
``unstable`` (growing or diverged); none of them raises.

A residual oscillation in the last quarter of the run is judged by its envelope: one
that grows (at least the previous quarter's amplitude) is unstable; one that still
decays, only slowly, is unstable by the trace alone but *not settled in the window*
when the sampled closed loop linearized at the target is stable (``linear_stable``,
:func:`sim.simulate.linear_verdict`): a slow decaying wobble is no instability.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from enum import StrEnum

import numpy as np

from ._backend import VECTOR, wrap, wrap_angle

AXES = ("x", "y", "theta")
#: A state farther than this from the target [m or rad] counts as diverged.
DIVERGED = 100.0
#: Zero-step threshold [m or rad].
NO_STEP = 1e-9
RISE = (0.1, 0.9)
SETTLE = 0.02
#: Smallest residual wiggle called an oscillation, per axis: 2 mm on x and y, 2 mrad
#: (0.11°) on θ. The same number, but two quantities.
WIGGLE_FLOOR = {"x": 2e-3, "y": 2e-3, "theta": 2e-3}  # [m], [m], [rad]
#: An error still oscillating in the last quarter of the run with at least this much of
#: the previous quarter's amplitude is not decaying: unstable or a limit cycle.
DECAY_RATIO = 0.7
#: ... and one with at least this much of it is growing (or a limit cycle): unstable
#: whatever the linearized loop says.
GROWTH_RATIO = 1.0


class Status(StrEnum):
    """A run's verdict on one axis, compared as its string. :attr:`rank` orders them
    from best to worst, the one ranking every worst case uses."""

    NO_STEP = "no step"
    OK = "ok"
    NOT_SETTLED = "did not settle"  # not settled in the window (stable, or still decaying)
    NOT_RISEN = "did not rise"
    UNSTABLE = "unstable"  # the error grows or diverged

    @property
    def rank(self) -> int:
        return _RANK[self]


_RANK = {s: i for i, s in enumerate(Status)}


def status_rank(status: str) -> int:
    """:attr:`Status.rank` of a status string (an unknown one ranks as ``ok``)."""
    try:
        return Status(status).rank
    except ValueError:
        return Status.OK.rank


def worst_status(statuses: Iterable[str]) -> Status:
    """The most severe of ``statuses`` (``no step`` when there are none)."""
    return max((Status(s) for s in statuses), key=status_rank, default=Status.NO_STEP)


@dataclass(frozen=True)
class AxisMetrics:
    """Metrics of one axis; a value is None where it does not apply or was not reached."""

    rise_time: float | None
    settling_time: float | None
    overshoot_pct: float | None
    peak: float | None
    steady_state_error: float | None
    coupling: float | None
    status: str

    def to_dict(self) -> dict:
        return asdict(self)


def _none(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def oscillation_tol(step, noise: float = 0.0, axis: str = "x"):
    """Amplitude below which a residual wiggle of ``axis`` is not called instability
    [m or rad, as the axis] (a float, or an array for an array of steps)."""
    return np.maximum(np.maximum(SETTLE * np.abs(step), WIGGLE_FLOOR[axis]), 4.0 * noise)


#: What the last quarter of a run shows (:func:`_oscillation`).
CALM, DECAYING, GROWING = 0, 1, 2


def _oscillation(e: np.ndarray, tol: float) -> int:
    """CALM, or an error still oscillating in the last quarter: DECAYING (slowly: it
    keeps at least DECAY_RATIO of the previous quarter's amplitude) or GROWING."""
    n = len(e)
    if n < 8:
        return CALM
    q = n // 4
    last, before = e[-q:], e[-2 * q:-q]
    amp_last = float(np.max(np.abs(last)))
    if amp_last <= tol:
        return CALM
    crossings = int(np.count_nonzero(np.diff(np.signbit(e[-2 * q:]))))
    amp_before = float(np.max(np.abs(before)))
    if crossings < 2 or amp_last < DECAY_RATIO * amp_before:
        return CALM
    return GROWING if amp_last >= GROWTH_RATIO * amp_before else DECAYING


def effective_target(axis: str, y0: float, r: float) -> float:
    """The set point the controller converges to: the wrapped heading goes the short way."""
    if axis == "theta":
        return y0 + wrap_angle(r - y0)
    return r


def axis_metrics(t: np.ndarray, y: np.ndarray, y0: float, r: float, axis: str = "x",
                 noise: float = 0.0, linear_stable: bool | None = None) -> AxisMetrics:
    """Metrics of one trace ``y`` (samples at times ``t``) stepping from ``y0`` to ``r``;
    ``linear_stable``: the linearized loop's verdict where it applies (None: unknown)."""
    import control  # python-control is only needed here

    r = effective_target(axis, y0, r)
    y = np.asarray(y, dtype=float)
    step = r - y0
    if not np.all(np.isfinite(y)) or np.max(np.abs(y - r)) > DIVERGED:
        return AxisMetrics(None, None, None, None, None, None, Status.UNSTABLE)
    sse = float(r - y[-1])
    osc = _oscillation(y - r, oscillation_tol(step, noise, axis))
    unstable = osc == GROWING or (osc == DECAYING and not linear_stable)
    if abs(step) < NO_STEP:
        dev = y - y0
        i = int(np.argmax(np.abs(dev)))
        return AxisMetrics(None, None, None, float(y[i]), sse, float(abs(dev[i])),
                           Status.UNSTABLE if unstable else
                           Status.NOT_SETTLED if osc == DECAYING else Status.NO_STEP)
    yn = (y - y0) / step
    i = int(np.argmax(np.abs(yn)))
    peak = float(y[i])
    if np.max(yn) < RISE[1]:
        overshoot = max(0.0, float(np.max(yn)) - 1.0) * 100.0
        return AxisMetrics(None, None, overshoot, peak, sse, None,
                           Status.UNSTABLE if unstable else Status.NOT_RISEN)
    info = control.step_info(yn, timepts=t, final_output=1.0,
                             SettlingTimeThreshold=SETTLE, RiseTimeLimits=RISE)
    settling = _none(info["SettlingTime"])
    status = (Status.UNSTABLE if unstable
              else Status.OK if settling is not None else Status.NOT_SETTLED)
    return AxisMetrics(_none(info["RiseTime"]), settling, float(info["Overshoot"]), peak, sse,
                       None, status)


def pose_metrics(t: np.ndarray, pose: np.ndarray, start, target,
                 noise: tuple[float, float] = (0.0, 0.0),
                 linear_stable: bool | None = None) -> dict[str, AxisMetrics]:
    """:func:`axis_metrics` for x, y and θ of a (samples, 3) pose trace."""
    noises = (noise[0], noise[0], noise[1])
    return {a: axis_metrics(t, pose[:, j], start[j], target[j], a, noises[j], linear_stable)
            for j, a in enumerate(AXES)}


# --- batch ---------------------------------------------------------------------------


def _first_index(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the first True per row, and whether there is one."""
    has = np.asarray(mask.any(axis=1))
    return np.argmax(mask, axis=1), has


def batch_axis_metrics(t: np.ndarray, y: np.ndarray, y0, r, axis: str = "x",
                       noise: float = 0.0, linear_stable=None) -> dict[str, np.ndarray]:
    """The numbers of :func:`axis_metrics` for a batch ``y`` of shape (n_batch, samples).

    ``y0`` and ``r`` are scalars or arrays of shape (n_batch,); ``linear_stable`` None
    or a bool array of shape (n_batch,), as :func:`axis_metrics`. Returns arrays of shape
    (n_batch,): NaN where the single version gives None, and ``status`` as an array of
    strings.
    """
    y = np.asarray(y, dtype=float)
    n_batch, n = y.shape
    y0 = np.broadcast_to(np.asarray(y0, dtype=float), (n_batch,))
    r = np.broadcast_to(np.asarray(r, dtype=float), (n_batch,))
    if axis == "theta":
        r = y0 + wrap(VECTOR, r - y0)  # as effective_target, per member
    step = r - y0
    nan = np.full(n_batch, np.nan)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        finite = np.all(np.isfinite(y), axis=1)
        err = y - r[:, None]
        diverged = ~finite | ~(np.max(np.abs(np.where(np.isfinite(err), err, np.inf)), axis=1)
                               <= DIVERGED)
        sse = r - y[:, -1]
        no_step = np.abs(step) < NO_STEP
        safe_step = np.where(no_step, 1.0, step)
        yn = (y - y0[:, None]) / safe_step[:, None]
        peak_i = np.argmax(np.abs(np.where(no_step[:, None], y - y0[:, None], yn)), axis=1)
        rows = np.arange(n_batch)
        peak = y[rows, peak_i]
        coupling = np.where(no_step, np.abs(y[rows, peak_i] - y0), np.nan)
        i_lo, _ = _first_index(yn >= RISE[0])
        i_hi, rose = _first_index(yn >= RISE[1])
        rise = np.where(rose, t[i_hi] - t[i_lo], np.nan)
        outside = np.abs(yn - 1.0) >= SETTLE
        last_out = n - 1 - np.argmax(outside[:, ::-1], axis=1)
        settled_i = np.where(outside.any(axis=1), last_out + 1, 0)
        settling = np.where(settled_i < n, t[np.minimum(settled_i, n - 1)], np.nan)
        overshoot = np.maximum(0.0, np.max(yn, axis=1) - 1.0) * 100.0
        # oscillation test of the last quarter, as in _diverging
        q = n // 4
        tol = oscillation_tol(step, noise, axis)
        if n >= 8:
            amp_last = np.max(np.abs(err[:, -q:]), axis=1)
            amp_before = np.max(np.abs(err[:, -2 * q:-q]), axis=1)
            crossings = np.count_nonzero(np.diff(np.signbit(err[:, -2 * q:]), axis=1), axis=1)
            wobble = (amp_last > tol) & (crossings >= 2) & (amp_last >= DECAY_RATIO * amp_before)
            osc = wobble
            if linear_stable is not None:
                lin = np.broadcast_to(np.asarray(linear_stable, dtype=bool), (n_batch,))
                osc = wobble & (~lin | (amp_last >= GROWTH_RATIO * amp_before))
        else:
            wobble = osc = np.zeros(n_batch, dtype=bool)
    unstable = diverged | osc
    no_step_status = np.where(wobble, Status.NOT_SETTLED.value, Status.NO_STEP.value)
    status = np.where(no_step, no_step_status,
                      np.where(~rose, Status.NOT_RISEN.value,
                               np.where(np.isnan(settling), Status.NOT_SETTLED.value,
                                        Status.OK.value)))
    status = np.where(unstable, Status.UNSTABLE.value, status).astype(object)
    step_rows = ~no_step & ~diverged
    return {
        "rise_time": np.where(step_rows & rose, rise, nan),
        "settling_time": np.where(step_rows & rose, settling, nan),
        "overshoot_pct": np.where(step_rows, overshoot, nan),
        "peak": np.where(diverged, nan, peak),
        "steady_state_error": np.where(diverged, nan, sse),
        "coupling": np.where(diverged, nan, coupling),
        "status": status,
    }


def second_order_step(t: np.ndarray, zeta: float, wn: float) -> np.ndarray:
    """Closed-form unit step of wn² / (s² + 2 ζ wn s + wn²), 0 < ζ < 1."""
    wd = wn * math.sqrt(1.0 - zeta**2)
    phi = math.acos(zeta)
    return 1.0 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / math.sqrt(1.0 - zeta**2)


def second_order_overshoot_pct(zeta: float) -> float:
    """100 exp(-π ζ / sqrt(1 - ζ²))."""
    return 100.0 * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
