"""Metrics against the second-order closed form, edge cases, and batch against single."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.metrics import (
    axis_metrics,
    batch_axis_metrics,
    second_order_overshoot_pct,
    second_order_step,
)

T = np.linspace(0.0, 6.0, 6001)


def _crossing(t, y, level):
    i = int(np.argmax(y >= level))
    return t[i]


@pytest.mark.parametrize("zeta", [0.2, 0.4, 0.6, 0.8])
@pytest.mark.parametrize("wn", [4.0, 10.0])
def test_metrics_agree_with_the_second_order_closed_form(zeta, wn):
    y = second_order_step(T, zeta, wn)
    m = axis_metrics(T, 0.2 + 0.5 * y, 0.2, 0.7)  # a step from 0.2 to 0.7, not from 0 to 1
    assert m.status == "ok"
    assert m.overshoot_pct == pytest.approx(second_order_overshoot_pct(zeta), abs=0.05)
    assert m.peak == pytest.approx(0.2 + 0.5 * (1 + second_order_overshoot_pct(zeta) / 100),
                                   abs=1e-4)
    wd = wn * math.sqrt(1 - zeta**2)
    # the exact 10-90 % rise from the closed form, found on a finer grid
    fine = np.linspace(0, 6, 600001)
    yf = second_order_step(fine, zeta, wn)
    rise = _crossing(fine, yf, 0.9) - _crossing(fine, yf, 0.1)
    assert m.rise_time == pytest.approx(rise, abs=2e-3)
    # 2 % settling lies within the envelope bound 4/(ζ wn)-ish; check it against the trace
    band = np.abs(yf - 1) >= 0.02
    settle = fine[np.nonzero(band)[0][-1] + 1]
    assert m.settling_time == pytest.approx(settle, abs=2e-3)
    assert m.settling_time < -math.log(0.02 * math.sqrt(1 - zeta**2)) / (zeta * wn) + 1e-9
    # the closed form itself: the first peak at t_p = pi / w_d
    assert fine[np.argmax(yf)] == pytest.approx(math.pi / wd, abs=1e-4)


def test_a_downward_step_is_normalized():
    y = 2.0 - 1.5 * second_order_step(T, 0.5, 6.0)
    m = axis_metrics(T, y, 2.0, 0.5)
    assert m.overshoot_pct == pytest.approx(second_order_overshoot_pct(0.5), abs=0.05)
    assert m.peak == pytest.approx(0.5 - 1.5 * second_order_overshoot_pct(0.5) / 100, abs=1e-4)


def test_a_trace_that_never_reaches_90_percent_did_not_rise():
    y = 0.5 * (1 - np.exp(-T))
    m = axis_metrics(T, y, 0.0, 1.0)
    assert m.status == "did not rise" and m.rise_time is None and m.settling_time is None
    assert m.steady_state_error == pytest.approx(1 - y[-1])


def test_nan_or_runaway_is_unstable_not_an_exception():
    y = np.where(T > 1, np.nan, T)
    assert axis_metrics(T, y, 0.0, 1.0).status == "unstable"
    assert axis_metrics(T, np.exp(T * 2), 0.0, 1.0).status == "unstable"


def test_a_sustained_oscillation_is_unstable_and_a_slow_creep_is_not():
    osc = 1.0 + 0.3 * np.sin(8 * T)
    assert axis_metrics(T, osc, 0.0, 1.0).status == "unstable"
    creep = 1.0 - np.exp(-0.1 * T)
    assert axis_metrics(T, creep, 0.0, 1.0).status == "did not rise"
    slow = 1.0 - np.exp(-0.5 * T)
    assert axis_metrics(T, slow, 0.0, 1.0).status == "did not settle"


def test_an_axis_with_no_step_reports_its_coupling():
    y = 0.01 * np.sin(3 * T) * np.exp(-T)
    m = axis_metrics(T, y, 0.0, 0.0)
    assert m.status == "no step"
    assert m.coupling == pytest.approx(np.abs(y).max())
    assert m.rise_time is None and m.overshoot_pct is None


def test_heading_target_is_taken_the_short_way():
    y = -3.0 + (3.0 - 2 * math.pi + 3.0) * second_order_step(T, 0.7, 8.0)
    m = axis_metrics(T, y, -3.0, 3.0, axis="theta")
    assert m.status == "ok"
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-6)


traces = st.integers(0, 2**31 - 1)


@settings(max_examples=60, deadline=None)
@given(seed=traces)
def test_batch_metrics_equal_single_metrics(seed):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 3, 151)
    rows, starts, targets = [], [], []
    for _ in range(6):
        kind = rng.integers(0, 5)
        y0, r = rng.normal(), rng.normal()
        if kind == 0:
            y = y0 + (r - y0) * second_order_step(t, rng.uniform(0.1, 0.95), rng.uniform(2, 20))
        elif kind == 1:
            r = y0
            y = y0 + 0.01 * rng.normal(size=t.size)
        elif kind == 2:
            y = y0 + (r - y0) * 0.5 * (1 - np.exp(-t))
        elif kind == 3:
            y = r + 0.5 * np.sin(rng.uniform(3, 30) * t)
        else:
            y = y0 + (r - y0) * (1 - np.exp(-rng.uniform(0.2, 5) * t))
        rows.append(y)
        starts.append(y0)
        targets.append(r)
    for axis in ("x", "theta"):
        batch = batch_axis_metrics(t, np.array(rows), np.array(starts), np.array(targets), axis)
        for i, y in enumerate(rows):
            single = axis_metrics(t, y, starts[i], targets[i], axis).to_dict()
            for key, value in single.items():
                got = batch[key][i]
                if key == "status":
                    assert got == value
                elif value is None:
                    assert np.isnan(got), (key, got)
                else:
                    assert got == pytest.approx(value, rel=1e-9, abs=1e-12), key
