"""The Analysis tab's report and the tuning run's ghost traces, computed in sim/."""

from __future__ import annotations

import numpy as np

from sim import simulate
from sim.analysis import analysis_report, small_step
from sim.config import MAPPINGS
from sim.linear import analyze
from sim.tuning import Specs, ghost_trials, tune
from tests.helpers import cfg


def test_the_last_ghost_is_the_tuned_gains_on_the_dashboards_own_step():
    config = cfg("plant.model=exact", "step.duration=1.5")
    result = tune(config, Specs(rise_time=0.5, overshoot_pct=10.0), "position")
    ghosts = ghost_trials(config, result)
    assert 1 <= len(ghosts) <= 8
    kp, kd = result.gains["position"]
    direct = simulate(cfg("plant.model=exact", "step.duration=1.5",
                          f"controller.position.kp={kp!r}", f"controller.position.kd={kd!r}"))
    np.testing.assert_allclose(ghosts[-1].pose, direct.pose, atol=1e-9)
    assert ghosts[-1].label.startswith("position/")


def test_report_sweeps_and_map_agree_with_the_single_analyses():
    config = cfg("plant.model=exact")
    report = analysis_report(config, "position")
    assert report.analysis.stable == analyze(config).stable
    assert set(report.directions) == set(MAPPINGS)
    # the map's sampled gains were checked by the nonlinear simulation on a small step
    s = report.samples[0]
    r = simulate(cfg("plant.model=exact", f"controller.position.kp={s.kp!r}",
                     f"controller.position.kd={s.kd!r}",
                     "step.target={},{},{}".format(*small_step(config, "position").step.target),
                     "step.duration=4"))
    assert r.stable == s.stable
    assert report.kp_sweep.values[-1] == report.kp_max
    assert 0 <= report.agree <= len(report.samples)
