"""Issue 24, server side: the views say what the loop does, the panels keep what is
typed (a real viser server, no browser)."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest

from sim.config import Config, apply_overrides, with_gains
from sim.frequency import frequency_views, root_locus
from sim.linear import analyze, frequency_margins, loop_transfer, spectral_radius


@pytest.fixture(scope="module")
def gui():
    import viser

    from tests.support.browser import free_port

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield server.gui
    server.stop()


# --- item 3: the root locus's stable range is analyze's -------------------------------


@pytest.mark.parametrize("overrides", [[], ["plant.camera_latency=2"], ["robot.mass=3.5"]])
def test_the_root_locus_range_is_the_one_analyze_finds(overrides):
    from app.views.figures import locus_span

    c = apply_overrides(Config(), overrides)
    loc = root_locus(c)
    lo, hi = loc.stable_kp()
    kd = c.controller.position.kd

    def stable(kp: float) -> bool:
        return analyze(with_gains(c, "position", kp, kd)).stable

    assert stable(hi * (1 - 1e-3)) and not stable(hi * (1 + 1e-3))
    if lo == 0.0:
        assert stable(1.0) and stable(0.01 * float(loc.kp[1]))
        assert locus_span(loc).startswith("stable for 0 < Kp < ")
    else:
        assert stable(lo * (1 + 1e-3)) and not stable(lo * (1 - 1e-3))
    assert f"{hi:.4g}" in locus_span(loc)


# --- item 5: the heading loop's Bode and Nyquist ---------------------------------------


def test_the_heading_loop_transfer_has_its_own_margins():
    c = Config()
    lt = loop_transfer(c, "heading")
    m = frequency_margins(lt, c.controller.period)
    assert math.isfinite(m.gain_margin) and m.gain_margin > 1
    h = c.controller.heading

    def scaled(k: float) -> float:
        return spectral_radius(with_gains(c, "heading", k * h.kp, k * h.kd))

    # the heading loop gain times its gain margin puts the closed loop on the unit circle
    assert scaled(0.98 * m.gain_margin) < 1.0 < scaled(1.02 * m.gain_margin)
    pos = frequency_views(c, "position")
    head = frequency_views(c, "heading")
    assert head.loop == "heading"
    assert not np.allclose(head.bode.magnitude_db, pos.bode.magnitude_db)
    assert head.bode.margins.gain_margin_db == pytest.approx(20 * math.log10(m.gain_margin))


def _wait(cond, timeout: float = 120.0) -> None:
    """Wait for a background job's result (a wait, not a timed assertion)."""
    import time

    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "the job never showed its result"
        time.sleep(0.05)


def test_the_frequency_panel_shows_the_loop_analysed(gui):
    from app.panels.frequency import FrequencyPanel

    chosen = ["heading"]
    panel = FrequencyPanel(gui, Config, contextlib.nullcontext, loop=lambda: chosen[0])
    try:
        panel.schedule(0.0)
        _wait(lambda: "data-loop" in panel.note.content)
        assert 'data-loop="heading"' in panel.note.content
        assert "Heading loop" in panel.note.content
        want = frequency_views(Config(), "heading").bode.magnitude_db
        assert np.allclose(np.asarray(panel.mag_plot.data[1]), want)
        chosen[0] = "position"
        panel.schedule(0.0)
        _wait(lambda: 'data-loop="position"' in panel.note.content)
        want = frequency_views(Config(), "position").bode.magnitude_db
        assert np.allclose(np.asarray(panel.mag_plot.data[1]), want)
    finally:
        panel.close()


# --- item 2: the map ranks with margins and keeps the current gains in sight -----------


@pytest.fixture(scope="module")
def pmap():
    from sim.perfmap import performance_map

    return performance_map(Config(), "position", 8)


def test_map_cells_carry_the_margins_analyze_finds(pmap):
    from sim.linear import delay_margin_frames, motor_gain_margin
    from sim.tuning import loop_config

    base = loop_config(Config(), "position")
    checked = 0
    for i, j in [(1, 1), (3, 2), (6, 5), (7, 7), (5, 3)]:
        if not pmap.stable[i, j] or np.isnan(pmap.delay_margin[i, j]):
            continue
        kp, kd = pmap.cell(i, j)
        c = with_gains(base, "position", kp, kd)
        d, m = delay_margin_frames(c), motor_gain_margin(c)
        want = 2.0 if d is None or d >= 2 else float(d)
        assert pmap.delay_margin[i, j] == want, (kp, kd, d)
        if m is not None and m < 1.5:
            assert pmap.motor_margin[i, j] == 1.5
        elif m is not None and m < 3.0:
            assert pmap.motor_margin[i, j] == 3.0
        else:
            assert np.isinf(pmap.motor_margin[i, j])
        checked += 1
    assert checked >= 3


def test_the_best_cell_is_not_a_fragile_one(pmap):
    from app.panels.perfmap import margin_text
    from app.views.perfmap import best_cells

    assert (pmap.meets & pmap.fragile).any()  # the high-gain corner meets, fragile
    cells = best_cells(pmap)
    i, j = cells[0]
    assert pmap.meets[i, j] and not pmap.fragile[i, j]
    kp, _ = pmap.cell(i, j)
    assert kp < 400  # above Kp ≈ 250 one more frame of latency is unstable
    flags = [bool(pmap.fragile[c]) for c in cells if pmap.meets[c]]
    assert flags == sorted(flags)  # every sturdy meeting cell before any fragile one
    fi, fj = next(c for c in cells if pmap.fragile[c])
    assert "SMALL MARGIN" in margin_text(pmap, fi, fj)
    assert ", margins " in margin_text(pmap, i, j)


def test_the_map_legend_leaves_the_plot_area_free(pmap):
    from dataclasses import replace

    from app.views.perfmap import perfmap_figure

    kp, kd = float(pmap.kp[-2]), float(pmap.kd[-2])  # the upper right, where it used to sit
    fig = perfmap_figure(replace(pmap, current=(kp, kd)))
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    legends = fig.legends + ([ax.get_legend()] if ax.get_legend() else [])
    assert legends
    marker = ax.transData.transform((kp, kd))
    for leg in legends:
        box = leg.get_window_extent(renderer)
        assert not box.contains(*marker)
        assert not box.overlaps(ax.get_window_extent(renderer))
