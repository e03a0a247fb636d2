"""Frequency views of the sampled position loop, held to the closed-loop matrix."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.frequency import bode, frequency_views, nyquist, root_locus
from sim.linear import closed_loop_matrix, loop_parts, position_loop
from tests.helpers import cfg


def spectral_radius_with_x_gain(config, g: float) -> float:
    """The closed loop with only the world-x channel of the position PD scaled by g."""
    full, open_x = loop_parts(config), loop_parts(config, open_x=True)
    c = config.controller
    A = open_x.A0 + c.heading.kp * full.Akp["heading"] + c.heading.kd * full.Akd["heading"]
    for gain, key in ((c.position.kp, "Akp"), (c.position.kd, "Akd")):
        y_only = getattr(open_x, key)["position"]
        x_only = getattr(full, key)["position"] - y_only
        A = A + gain * (y_only + g * x_only)
    return float(np.max(np.abs(np.linalg.eigvals(A))))


@pytest.mark.parametrize("overrides", [(), ("plant.camera_latency=1",),
                                       ("controller.position.kd=8",)])
def test_gain_margin_is_where_the_closed_loop_reaches_the_unit_circle(overrides):
    c = cfg(*overrides)
    b = bode(c)
    gm = 10 ** (b.margins.gain_margin_db / 20)
    assert spectral_radius_with_x_gain(c, 1.0) < 1.0
    assert spectral_radius_with_x_gain(c, gm) == pytest.approx(1.0, abs=2e-3)
    assert spectral_radius_with_x_gain(c, 0.97 * gm) < 1.0 < spectral_radius_with_x_gain(
        c, 1.03 * gm)


def test_bode_grid_crossovers_and_phase_margin():
    c = cfg()
    b = bode(c)
    T = c.controller.period
    assert b.omega[-1] == pytest.approx(math.pi / T, rel=1e-9) and b.nyquist == math.pi / T
    assert np.all(np.diff(np.log(b.omega)) > 0)
    # the same loop evaluated directly at z = e^{jωT}
    L = position_loop(c)
    H = np.array([complex(L(np.exp(1j * w * T))) for w in b.omega[::50]])
    np.testing.assert_allclose(b.magnitude_db[::50], 20 * np.log10(np.abs(H)), atol=1e-9)
    m = b.margins
    wgc, wpc = m.gain_crossover, m.phase_crossover
    assert np.interp(math.log(wgc), np.log(b.omega), b.magnitude_db) == pytest.approx(0, abs=0.05)
    phase_at_gc = np.interp(math.log(wgc), np.log(b.omega), b.phase_deg)
    assert m.phase_margin_deg == pytest.approx(180 + phase_at_gc, abs=0.3)
    phase_at_pc = np.interp(math.log(wpc), np.log(b.omega), b.phase_deg)
    assert phase_at_pc % 360 == pytest.approx(180, abs=0.5)
    mag_at_pc = np.interp(math.log(wpc), np.log(b.omega), b.magnitude_db)
    assert m.gain_margin_db == pytest.approx(-mag_at_pc, abs=0.1)
    assert wgc < wpc < b.nyquist
    # the PD's low-frequency loop gain is high and falls through 0 dB once
    assert b.magnitude_db[0] > 20 and np.count_nonzero(np.diff(np.sign(b.magnitude_db))) == 1


def test_a_faster_pd_crosses_over_later():
    slow, fast = bode(cfg()), bode(cfg("controller.position.kp=150", "controller.position.kd=8"))
    assert fast.margins.gain_crossover > 1.5 * slow.margins.gain_crossover


def test_nyquist_is_the_bode_data_in_the_plane():
    c = cfg()
    b, n = bode(c), nyquist(c)
    np.testing.assert_allclose(20 * np.log10(np.hypot(n.real, n.imag)), b.magnitude_db,
                               atol=1e-9)
    # at the phase crossover the curve cuts the negative real axis at -1/gm
    i = int(np.argmin(np.abs(np.log(n.omega / b.margins.phase_crossover))))
    assert n.real[i] == pytest.approx(-10 ** (-b.margins.gain_margin_db / 20), rel=0.05)
    assert abs(n.imag[i]) < 0.01


def test_root_locus_poles_are_the_closed_loop_eigenvalues():
    c = cfg()
    loc = root_locus(c)
    assert loc.kp[0] == 0.0 and loc.kd == c.controller.position.kd
    direct = np.linalg.eigvals(closed_loop_matrix(c))
    np.testing.assert_allclose(np.sort_complex(loc.current), np.sort_complex(direct), atol=1e-9)
    k = 77
    ck = cfg(f"controller.position.kp={loc.kp[k]}")
    np.testing.assert_allclose(np.sort(np.abs(loc.poles[k])),
                               np.sort(np.abs(np.linalg.eigvals(closed_loop_matrix(ck)))),
                               atol=1e-9)
    lo, hi = loc.stable_kp()
    # the upper end of the stable range: the spectral radius reaches 1 there
    edge = np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(
        cfg(f"controller.position.kp={hi}")))))
    assert edge < 1.0
    if hi < loc.kp[-1]:
        step = loc.kp[1] - loc.kp[0]
        beyond = cfg(f"controller.position.kp={hi + step}")
        assert np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(beyond)))) >= 1.0


def test_frequency_views_share_one_response():
    v = frequency_views(cfg())
    assert v.bode.margins == v.nyquist.margins
    assert set(v.bode.to_dict()) >= {"omega", "magnitude_db", "phase_deg", "margins"}
    assert len(v.locus.to_dict()["poles"]) == len(v.locus.kp)
