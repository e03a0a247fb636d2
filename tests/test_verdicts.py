"""A run's verdict: unstable (growing), not settled in the window, ok (issue 24, item 1).

The case of the issue: a slow decaying wobble of θ within a 3 s window, which the
linearized loop (spectral radius 0.968) and a longer run both call stable.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.config import Config, apply_overrides
from sim.linear import analyze
from sim.metrics import Status, axis_metrics, batch_axis_metrics, worst_status
from sim.robust import Box, make_vary, run_rows, worst_axis
from sim.simulate import simulate, simulate_batch
from sim.tuning import Specs, evaluate, worst_case

#: The issue's command, on the robot it was seen on: the rolling plants then carried no
#: wheel or rotor inertia (with it the θ wobble of this case decays below the floor).
WOBBLE = ["plant.model=exact", "step.target=0.5,0.3,0", "controller.position.kp=17.5",
          "controller.position.kd=1.05", "robot.mass=3.5", "plant.camera_latency=2",
          "robot.wheel_inertia=0", "motor.rotor_inertia=0"]


@pytest.fixture(scope="module")
def wobble() -> Config:
    return apply_overrides(Config(), WOBBLE)


def test_a_slow_decaying_wobble_is_not_settled_not_unstable(wobble):
    assert analyze(wobble).stable and analyze(wobble).spectral_radius == pytest.approx(0.968,
                                                                                        abs=1e-3)
    r = simulate(wobble)
    # the trace alone (no linear verdict) is what called it unstable
    th = axis_metrics(r.t, r.pose[:, 2], 0.0, 0.0, "theta")
    assert th.status == Status.UNSTABLE
    assert r.stable and r.metrics["theta"].status == Status.NOT_SETTLED
    assert r.verdict == Status.NOT_SETTLED
    assert r.verdict_text().startswith("stable, not settled within the 3 s window (theta)")
    long = simulate(apply_overrides(wobble, ["step.duration=6"]))
    assert long.stable and long.verdict == Status.OK


def test_the_batch_and_the_robust_rows_agree_with_the_single_run(wobble):
    b = simulate_batch(wobble, {"position.kp": np.array([17.5, 17.5])})
    assert b.stable.all() and list(b.metrics["theta"]["status"]) == ["did not settle"] * 2
    res = run_rows(apply_overrides(wobble, ["robot.mass=2"]), ["robot.mass"],
                   np.array([[3.5], [3.5]]))
    assert res.stable.all() and list(res.metrics["theta"]["status"]) == ["did not settle"] * 2


def test_a_growing_oscillation_stays_unstable_whatever_the_linear_verdict():
    t = np.arange(151) * 0.02
    y = 1.0 + 0.05 * np.exp(0.3 * t) * np.sin(9 * t)  # grows, never diverges past 100
    for lin in (None, True, False):
        assert axis_metrics(t, y, 0.0, 1.0, linear_stable=lin).status == Status.UNSTABLE
    b = batch_axis_metrics(t, np.stack([y, y]), 0.0, 1.0, linear_stable=np.array([True, False]))
    assert list(b["status"]) == ["unstable", "unstable"]
    # a slow decay (ratio 0.8 a quarter) is unstable by the trace, not settled by the loop
    yd = 1.0 + 0.2 * np.exp(-0.3 * t) * np.sin(9 * t)
    assert axis_metrics(t, yd, 0.0, 1.0).status == Status.UNSTABLE
    assert axis_metrics(t, yd, 0.0, 1.0, linear_stable=True).status == Status.NOT_SETTLED
    b = batch_axis_metrics(t, np.stack([yd, yd]), 0.0, 1.0,
                           linear_stable=np.array([True, False]))
    assert list(b["status"]) == ["did not settle", "unstable"]


def test_an_unstable_loop_is_still_unstable(wobble):
    bad = apply_overrides(wobble, ["controller.position.kp=600", "controller.position.kd=5"])
    assert not analyze(bad).stable
    r = simulate(bad)
    assert not r.stable and r.verdict == Status.UNSTABLE
    assert r.verdict_text().startswith("UNSTABLE (")


def test_one_ranking_for_every_worst_case():
    assert [s.rank for s in (Status.NO_STEP, Status.OK, Status.NOT_SETTLED, Status.NOT_RISEN,
                             Status.UNSTABLE)] == [0, 1, 2, 3, 4]
    assert worst_status(["ok", "did not settle", "no step"]) == Status.NOT_SETTLED
    ok = {"rise_time": 0.4, "settling_time": 1.0, "overshoot_pct": 5.0, "stable": True,
          "status": "ok"}
    slow = dict(ok, settling_time=None, status="did not settle")
    w = worst_case([ok, slow])
    assert w["stable"] and w["status"] == "did not settle"
    # the tuner: not settled is a miss, never infinite (the mark of an unstable trial)
    v = Specs(rise_time=0.5, overshoot_pct=10).violation(w)
    assert 0 < v < math.inf
    assert Specs(rise_time=0.5, overshoot_pct=10).violation(ok) == 0


def test_the_tuner_does_not_reject_the_wobble_as_unstable(wobble):
    box = Box((make_vary("robot.mass", 3.4, 3.6, wobble),))
    from sim.robust import sample_box
    m = evaluate(wobble, "position", [17.5], [1.05], sample_box(wobble, box, 4))[0]
    assert m["stable"] and m["status"] == "ok"  # x and y settle; θ is not the loop's
    rows = run_rows(wobble, ["robot.mass"], np.array([[3.5]]))
    assert worst_axis([rows.axis_metrics(0)["theta"]]).status == Status.NOT_SETTLED
