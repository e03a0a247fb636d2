"""Stability margins of the sampled loop, checked by their definitions.

Gain and phase margins come from the loop's frequency response on a dense grid up to
the Nyquist frequency; the motor-gain and delay margins from the closed loop's poles.
Each is held here to what it claims: scale the loop (or the motor, or the latency) by
the margin and the closed loop must be on the edge of stability.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

from sim.linear import (
    analyze,
    closed_loop_matrix,
    delay_margin_frames,
    loop_frequency_response,
    loop_parts,
    loop_transfer,
    motor_gain_margin,
    position_margins,
)
from tests.helpers import cfg

ISSUE_GAINS = ("controller.position.kp=30", "controller.position.kd=8",
               "controller.heading.kp=3", "controller.heading.kd=0.6")


def _rho(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _x_loop_scaled(config, k: float) -> np.ndarray:
    """The closed loop with the world-x position feedback (only) scaled by k."""
    c = config.controller
    full, open_x = loop_parts(config), loop_parts(config, open_x=True)

    def a(p):
        return (p.A0 + c.position.kp * p.Akp["position"] + c.position.kd * p.Akd["position"]
                + c.heading.kp * p.Akp["heading"] + c.heading.kd * p.Akd["heading"])

    a_open = a(open_x)
    return a_open + k * (a(full) - a_open)


def _hand_loop(config, omega: np.ndarray) -> np.ndarray:
    """L(e^{jωT}) written independently: python-control's own frequency response of
    the same state-space plant in series with the PD as a transfer function."""
    import control

    lt = loop_transfer(config)
    T = lt.period
    plant = control.ss(lt.A, lt.B_in, lt.C, 0, T)
    pd = control.tf([lt.kp + lt.kd / T, -lt.kd / T], [1, 0], T)
    return np.asarray((pd * plant)(np.exp(1j * omega * T))).ravel()


def test_the_issue_example_has_its_true_phase_margin():
    """Kp 30, Kd 8 (heading 3, 0.6), projection: 86.6° at 4.93 rad/s, where |L| = 1
    (87.7° at 5.07 rad/s before the plant carried the wheels' inertia; the
    polynomial-root margin said 28.3° at 0.74 rad/s, where |L| = 6.5)."""
    c = cfg(*ISSUE_GAINS)
    a = analyze(c)
    assert a.stable
    assert a.phase_margin_deg == pytest.approx(86.6, abs=0.05)
    assert a.gain_crossover == pytest.approx(4.93, abs=0.01)
    L = _hand_loop(c, np.array([a.gain_crossover, a.phase_crossover]))
    assert abs(L[0]) == pytest.approx(1.0, abs=1e-6)
    assert 180 + math.degrees(np.angle(L[0])) == pytest.approx(a.phase_margin_deg, abs=1e-4)
    assert L[1].real < 0 and abs(L[1].imag) < 1e-6 * abs(L[1])
    assert a.gain_margin == pytest.approx(1 / abs(L[1]), rel=1e-6)


def test_a_stable_symmetric_loop_has_positive_margins():
    """`analyze --preset symmetric-120 --set controller.position.kd=5` printed a stable
    loop with gain margin -0.004 dB and phase margin -0.03°."""
    a = analyze(cfg("controller.position.kd=5", preset="symmetric-120"))
    assert a.stable
    assert a.gain_margin_db > 6 and a.phase_margin_deg > 30


def _random_gain_sets(n: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        over = (f"controller.position.kp={rng.uniform(5, 300):.4g}",
                f"controller.position.kd={rng.uniform(0, 30):.4g}",
                f"controller.heading.kp={rng.uniform(0.5, 60):.4g}",
                f"controller.heading.kd={rng.uniform(0, 5):.4g}",
                f"controller.mapping={rng.choice(['projection', 'decoupled', 'compensated'])}",
                f"plant.camera_latency={rng.integers(0, 3)}")
        c = cfg(*over)
        if _rho(closed_loop_matrix(c)) < 0.995:
            out.append(c)
    return out


def test_margins_of_random_stable_loops_hold_by_definition():
    """56 random stable gain sets: never a negative phase margin; the x-loop gain
    scaled by 0.97 x the gain margin is stable, by 1.03 x is not; python-control's
    own frequency-domain margins agree (on 14 of them)."""
    import control

    for i, c in enumerate(_random_gain_sets(56)):
        m = position_margins(c)
        assert m.phase_margin_deg > 0, c.controller
        if math.isfinite(m.gain_margin):
            assert m.gain_margin > 1
            assert _rho(_x_loop_scaled(c, 0.97 * m.gain_margin)) < 1, c.controller
            assert _rho(_x_loop_scaled(c, 1.03 * m.gain_margin)) > 1, c.controller
        if i % 4:
            continue  # python-control's check is slow: every fourth set
        lt = loop_transfer(c)
        T = lt.period
        loop = control.tf([lt.kp + lt.kd / T, -lt.kd / T], [1, 0], T) * \
            control.ss(lt.A, lt.B_in, lt.C, 0, T)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gm, pm, *_ = control.stability_margins(loop, method="frd")
        assert m.phase_margin_deg == pytest.approx(pm, abs=0.05), c.controller
        if math.isfinite(m.gain_margin):
            assert m.gain_margin == pytest.approx(gm, rel=1e-3), c.controller


def test_the_frequency_response_is_the_loops():
    c = cfg(*ISSUE_GAINS, "plant.camera_latency=1", "controller.mapping=compensated")
    w = np.geomspace(0.1, math.pi * c.controller.rate_hz, 50)
    np.testing.assert_allclose(loop_frequency_response(c, w), _hand_loop(c, w), rtol=1e-6)


@pytest.mark.parametrize("extra", [(), ("plant.camera_latency=2",),
                                   ("controller.position.kp=150", "controller.position.kd=2"),
                                   ("controller.heading.kp=40",)])
def test_motor_gain_margin_by_definition(extra):
    """alpha x 0.97 margin is stable and x 1.03 margin is not, with the real config's
    motor.alpha changed (projection: the controller does not use alpha)."""
    c = cfg(*extra)
    k = motor_gain_margin(c)
    assert k is not None and 1 < k < 100

    def rho(scale: float) -> float:
        scaled = replace(c, motor=replace(c.motor, alpha=c.motor.alpha * scale))
        return _rho(closed_loop_matrix(scaled))

    assert rho(0.97 * k) < 1 < rho(1.03 * k)
    assert all(rho(s) < 1 for s in np.linspace(1.0, 0.97 * k, 25))  # the first loss


def test_motor_gain_margin_keeps_the_controllers_alpha():
    """With the compensated mapping the controller uses its configured alpha: only the
    plant's motor gain changes."""
    c = cfg("controller.mapping=compensated")
    k = motor_gain_margin(c)
    assert k is not None
    parts = loop_parts(c, alpha_scale=1.03 * k)
    A = (parts.A0 + c.controller.position.kp * parts.Akp["position"]
         + c.controller.position.kd * parts.Akd["position"]
         + c.controller.heading.kp * parts.Akp["heading"]
         + c.controller.heading.kd * parts.Akd["heading"])
    assert _rho(A) > 1


def test_motor_gain_margin_is_none_when_the_loop_survives_100x():
    c = cfg("controller.position.kp=2", "controller.position.kd=0.1",
            "controller.heading.kp=0.5", "controller.heading.kd=0.01")
    assert motor_gain_margin(c) is None
    top = 100.0 / c.motor.alpha  # motor.alpha's own range ends at 100 N/V
    for s in np.geomspace(1, top, 40):
        scaled = replace(c, motor=replace(c.motor, alpha=c.motor.alpha * s))
        assert _rho(closed_loop_matrix(scaled)) < 1
    for s in np.geomspace(top, 100, 10):
        assert _rho(closed_loop_matrix(c, alpha_scale=s)) < 1


@pytest.mark.parametrize("extra", [(), ("plant.camera_latency=1",),
                                   ("controller.position.kp=150",)])
def test_delay_margin_by_definition(extra):
    """latency + margin is stable, latency + margin + 1 is not (the real config's
    plant.camera_latency changed)."""
    c = cfg(*extra)
    d = delay_margin_frames(c)
    assert d is not None and d >= 0
    lat = c.plant.camera_latency

    def rho(frames: int) -> float:
        return _rho(closed_loop_matrix(replace(c, plant=replace(c.plant,
                                                                camera_latency=frames))))

    assert all(rho(f) < 1 for f in range(lat, lat + d + 1))
    assert rho(lat + d + 1) > 1


def test_unstable_loops_have_no_motor_or_delay_margin():
    c = cfg("controller.position.kp=900", "controller.position.kd=0")
    assert _rho(closed_loop_matrix(c)) > 1
    assert motor_gain_margin(c) is None and delay_margin_frames(c) is None


def test_analyze_cli_reports_the_new_margins(capsys):
    from app.cli import main

    assert main(["analyze", "--json", *sum((["--set", o] for o in ISSUE_GAINS), [])]) == 0
    m = json.loads(capsys.readouterr().out)["margins"]
    c = cfg(*ISSUE_GAINS)
    assert m["phase_margin_deg"] == pytest.approx(86.6, abs=0.05)
    assert m["motor_gain_margin"] == pytest.approx(motor_gain_margin(c), rel=1e-9)
    assert m["delay_margin_frames"] == delay_margin_frames(c)
    assert main(["analyze", *sum((["--set", o] for o in ISSUE_GAINS), [])]) == 0
    out = capsys.readouterr().out
    assert f"motor gain margin {m['motor_gain_margin']:.3g}x" in out
    assert f"delay margin {m['delay_margin_frames']} frames" in out
