"""The physical limit: a replayed certificate, the standstill bound, the PD's settling
time, and one-line messages for steps that cannot be timed."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from app.cli import main
from sim.limit import DegenerateStepError, UnreachableError, minimum_time
from sim.plants import ModelPlant
from sim.simulate import simulate
from tests.helpers import cfg


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def default_limit():
    return minimum_time(cfg())


def replay_on_the_plant(config, u):
    """The voltages held period by period on the project's exact plant, from the start."""
    plant = ModelPlant(cfg("plant.model=exact", *_step(config)))
    for row in u:
        plant.advance([float(v) for v in row])
    return np.array(plant.pose()), np.array(plant.velocity())


def _step(config):
    s, t = config.step.start, config.step.target
    return [f"step.start={s[0]},{s[1]},{s[2]}", f"step.target={t[0]},{t[1]},{t[2]}"]


def test_cli_json_is_the_contract_and_replays_to_the_target_at_rest(capsys):
    code, out, err = run(capsys, "limit", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"t_min", "t", "u", "pose", "pd"}
    assert set(doc["pd"]) == {"settle_time", "ratio"}
    c = cfg()
    u = np.array(doc["u"])
    rows = doc["t_min"] / c.controller.period
    assert u.shape == (round(rows), 3) and rows == pytest.approx(round(rows), abs=1e-9)
    assert np.all(np.abs(u) <= c.motor.u_max)
    pose, vel = replay_on_the_plant(c, u)
    assert math.dist(pose[:2], c.step.target[:2]) <= 5e-3
    assert abs(pose[2] - c.step.target[2]) <= 0.02
    assert math.hypot(vel[0], vel[1]) <= 0.05
    assert abs(vel[2]) * c.robot.L <= 0.05
    assert len(doc["t"]) == len(doc["pose"]) == len(u) + 1
    np.testing.assert_allclose(doc["pose"][-1], pose, atol=1e-12)  # the replay it reports
    assert doc["pd"]["ratio"] == pytest.approx(doc["pd"]["settle_time"] / doc["t_min"])


def test_the_certificate_holds_on_an_independent_integrator(default_limit):
    """solve_ivp on the reference equations (sim.dynamics) lands at the target too."""
    from sim.dynamics import SolveIvpPlant

    c = cfg("plant.model=exact")
    plant = SolveIvpPlant(c, rtol=1e-9, atol=1e-12)
    for row in default_limit.u:
        plant.advance(row)
    assert math.dist(plant.pose()[:2], c.step.target[:2]) <= 5e-3
    assert math.hypot(*plant.velocity()[:2]) <= 0.05


def test_t_min_is_above_the_standstill_bound(default_limit):
    c = cfg()
    a = np.radians(c.robot.wheel_angles_deg)
    D = np.column_stack([-np.sin(a), np.cos(a)])
    force = max(np.hypot(*(c.motor.alpha * c.motor.u_max * np.array(s) @ D))
                for s in itertools.product((-1, 1), repeat=3))
    a_max = force / c.robot.mass
    d = math.dist(c.step.start[:2], c.step.target[:2])
    bound = 2 * math.sqrt(d / a_max)
    assert default_limit.lower_bound == pytest.approx(bound)
    assert bound < default_limit.t_min < 2 * bound  # the motors' back-EMF costs, not more


def test_t_min_is_below_the_pd_settling_time_for_default_gains(default_limit):
    result = simulate(cfg("plant.model=exact"))
    settle = max(m.settling_time for m in result.metrics.values())
    assert default_limit.pd_settle_time == pytest.approx(settle)
    assert default_limit.t_min < settle
    assert default_limit.summary() == (
        f"the PD settles in {settle:.2f} s; the robot could be there in "
        f"{default_limit.t_min:.2f} s ({settle / default_limit.t_min:.1f}x)")


def test_one_period_less_cannot_reach_the_target(default_limit, monkeypatch):
    """A long solve from three different starts misses the target with one period less."""
    import sim.limit as lim

    monkeypatch.setattr(lim, "STALL_EVALS", 60)
    monkeypatch.setattr(lim, "NEAR_STALL_EVALS", 60)
    problem = lim._Problem(cfg())
    n = default_limit.periods - 1
    starts = [np.zeros((n, 3)), lim._resample(np.asarray(default_limit.u), n),
              np.random.default_rng(0).uniform(-12, 12, (n, 3))]
    for u0 in starts:
        worst, _ = lim._solve_periods(problem, n, u0)
        assert worst > 4 * lim.SOLVE_FRACTION  # residual / tolerance, far from feasible


def test_the_optimum_is_bang_bang_like_and_slower_with_less_supply(default_limit):
    """The voltages of the certificate are saturated most of the time (bang-bang-like);
    a lower supply makes the same move slower."""
    u = default_limit.u
    assert np.mean(np.max(np.abs(u), axis=1) > 0.95 * 12.0) > 0.6
    slower = minimum_time(cfg("motor.u_max=6"))
    assert slower.t_min > default_limit.t_min


def test_a_pure_turn_has_no_distance_bound_but_a_time():
    r = minimum_time(cfg("step.target=0,0,1.5"))
    assert r.lower_bound == 0.0 and 0.0 < r.t_min < r.pd_settle_time
    pose, _ = replay_on_the_plant(cfg("step.target=0,0,1.5"), r.u)
    assert abs(pose[2] - 1.5) <= 0.02 and math.hypot(*pose[:2]) <= 5e-3


@pytest.mark.parametrize("overrides, error, message", [
    (["step.target=0,0,0"], DegenerateStepError, "step.start equals step.target"),
    (["step.target=0.1,0.1,6.283185307179586", "step.start=0.1,0.1,0"], DegenerateStepError,
     "step.start equals step.target"),
    (["step.duration=0.3"], UnreachableError, "not reachable at rest within step.duration"),
    (["step.target=3,0,0", "step.duration=0.8"], UnreachableError, "raise step.duration"),
])
def test_unreachable_or_degenerate_steps_are_one_line_exit_2(capsys, overrides, error,
                                                              message):
    with pytest.raises(error, match=message):
        minimum_time(cfg(*overrides))
    argv = ["limit"]
    for o in overrides:
        argv += ["--set", o]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and err.count("\n") == 1 and message in err
