"""System identification: logs of the project's own plants fitted back.

The logs are made by ``simulate`` on the ``exact`` and the ``pymunk`` plants (pymunk
is an independent integrator, not the batch replay the fit uses) with motor
constants and a camera latency the fit is not told, plus camera noise.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sim import simulate, simulate_batch
from sim.errors import ConfigError, LogError
from sim.identify import controller_voltages, identify, parse_fit
from sim.plants import member_config
from sim.robotlog import make_log
from sim.simulate import replay_batch
from tests.helpers import cfg, step_log

#: What the logs are made with and the fit must find.
ALPHA, BETA, LATENCY = 1.2, 11.5, 2  # [N/V], [kg/s], [frames]
NOISE = ("plant.camera_noise_pos=0.001", "plant.camera_noise_heading=0.01")


def hidden(model: str, *more: str):
    return cfg(f"plant.model={model}", f"motor.alpha={ALPHA}", f"motor.beta={BETA}",
               f"plant.camera_latency={LATENCY}", *NOISE, "plant.seed=3", *more)


@pytest.fixture(scope="module", params=["exact", "pymunk"])
def closed_loop(request):
    truth = hidden(request.param)
    r = simulate(truth)
    return truth, r, step_log(r, source=f"{request.param}.csv")


@pytest.fixture(scope="module")
def closed_fit(closed_loop):
    _, _, log = closed_loop
    return identify(log, cfg())  # the preset's catalogue alpha, beta and no latency


# --- the pieces the fit stands on -------------------------------------------------------


def test_replay_batch_members_equal_single_runs():
    """One batch with its own alpha, beta, m, J per member == separate runs."""
    c = cfg("plant.model=exact")
    params = {"motor.alpha": np.array([1.2, 1.6]), "motor.beta": np.array([11.0, 8.0]),
              "robot.mass": np.array([2.5, 3.5]), "robot.inertia": np.array([0.012, 0.02])}
    batch = simulate_batch(c, params=params)
    for i in range(2):
        single = simulate(member_config(c, params, i))
        # the members share the finest RK4 step any needs: equal to well below 1 um
        np.testing.assert_allclose(batch.pose[i], single.pose, rtol=0, atol=1e-6)
        alone = simulate_batch(c, params={k: v[i:i + 1] for k, v in params.items()})
        np.testing.assert_allclose(alone.pose[0], single.pose, rtol=0, atol=1e-12)
        # replaying the voltages of that run reproduces its trajectory
        replay = replay_batch(member_config(c, params, i), single.u)
        np.testing.assert_allclose(replay.pose[0], single.pose, rtol=0, atol=1e-12)


def test_controller_voltages_are_recomputed_from_the_logged_poses(closed_loop):
    truth, r, log = closed_loop
    u = controller_voltages(log, replace(truth, step=replace(truth.step,
                                                             start=tuple(log.pose[0]))))
    np.testing.assert_allclose(u, r.u, atol=1e-12)


# --- fit-back ---------------------------------------------------------------------------


def test_closed_loop_log_is_fitted_back(closed_loop, closed_fit):
    f = closed_fit.fitted
    assert f["motor.alpha"].value == pytest.approx(ALPHA, rel=0.03)
    assert f["motor.beta"].value == pytest.approx(BETA, rel=0.03)
    assert f["plant.camera_latency"].value == LATENCY
    assert closed_fit.identifiable and not closed_fit.warnings
    for key, true in (("motor.alpha", ALPHA), ("motor.beta", BETA)):
        e = f[key]
        assert abs(e.value - true) < 4 * e.std  # the uncertainty is honest, not tiny
        assert e.ci95[0] < e.value < e.ci95[1]
    # the noise estimated from the residuals is the camera's
    assert closed_fit.noise[0] == pytest.approx(0.001, rel=0.15)
    assert closed_fit.noise[1] == pytest.approx(0.01, rel=0.15)
    # rms per axis: from far off to the noise level
    for axis in ("x", "y"):
        assert closed_fit.rms[axis] < 0.0015 < 0.01 < closed_fit.rms_initial[axis]
    # and so does the closed-loop simulation the plots show
    before, after = closed_fit.closed_loop_rms
    for axis in ("x", "y"):
        assert after[axis] < 0.0015 < 0.01 < before[axis]
    assert closed_fit.initial == {"motor.alpha": 1.4543, "motor.beta": 9.094,
                                  "plant.camera_latency": 0}


def test_fitted_model_predicts_another_move(closed_fit):
    """A move not in the log: the fitted model within 5 mm of the hidden plant."""
    step = replace(closed_fit.config.step, target=(-0.4, 0.25, -0.8), duration=2.5)
    fitted = replace(closed_fit.config, step=step,
                     plant=replace(closed_fit.config.plant, model="exact"))
    truth = replace(hidden("exact"), step=step)
    truth = replace(truth, plant=replace(truth.plant, camera_noise_pos=0.0,
                                         camera_noise_heading=0.0))
    a, b = simulate(fitted), simulate(truth)
    assert np.max(np.hypot(*(a.pose[:, :2] - b.pose[:, :2]).T)) < 0.005
    # while the preset's catalogue constants miss it by centimetres
    guess = replace(fitted, motor=cfg().motor, plant=replace(fitted.plant, camera_latency=0))
    c = simulate(guess)
    assert np.max(np.hypot(*(c.pose[:, :2] - b.pose[:, :2]).T)) > 0.02


def test_open_loop_voltage_log_fits_alpha_and_beta_with_the_mass_known():
    truth = hidden("pymunk", "plant.camera_latency=1", "step.duration=2")
    r = simulate(truth, [6.0, -3.0, 2.0])
    log = make_log(r.t, r.measured, r.u, source="open.csv")
    res = identify(log, cfg())
    assert res.open_loop
    assert res.fitted["motor.alpha"].value == pytest.approx(ALPHA, rel=0.03)
    assert res.fitted["motor.beta"].value == pytest.approx(BETA, rel=0.03)
    assert res.fitted["plant.camera_latency"].value == 1
    # the replayed voltages are the logged ones, not a controller's
    np.testing.assert_array_equal(res.voltages, r.u)


def test_alpha_mass_and_inertia_together_are_not_identifiable(closed_loop):
    _, _, log = closed_loop
    res = identify(log, cfg(), "motor.alpha,robot.mass,robot.inertia,plant.camera_latency")
    assert res.identifiable is False
    text = " ".join(res.warnings)
    for combo in ("robot.mass/motor.alpha", "robot.inertia/motor.alpha",
                  "motor.beta/motor.alpha"):
        assert combo in text
    # no numbers that mean nothing ...
    for key in ("motor.alpha", "robot.mass", "robot.inertia"):
        assert res.fitted[key].value is None and res.fitted[key].std is None
    # ... but the ratios the log does fix, right
    m, J = cfg().robot.mass, cfg().robot.inertia
    c = res.combinations
    assert c["robot.mass/motor.alpha"].value == pytest.approx(m / ALPHA, rel=0.03)
    assert c["robot.inertia/motor.alpha"].value == pytest.approx(J / ALPHA, rel=0.03)
    assert c["motor.beta/motor.alpha"].value == pytest.approx(BETA / ALPHA, rel=0.03)
    assert res.fitted["plant.camera_latency"].value == LATENCY


def test_mass_with_the_motor_known_is_fitted():
    """m alone (alpha, beta known) is identifiable: the log fixes m/alpha."""
    truth = cfg("plant.model=exact", "robot.mass=3.6", *NOISE, "plant.seed=5")
    r = simulate(truth)
    res = identify(step_log(r), cfg(), "robot.mass")
    assert res.identifiable
    assert res.fitted["robot.mass"].value == pytest.approx(3.6, rel=0.03)


def test_a_log_without_rotation_hardly_fixes_the_inertia():
    """Without a heading move J is barely excited: the fit says so; with one it is not."""
    rel = {}
    for target in ("0.4,0,0", "0.4,0,1.0"):
        over = ("controller.mapping=decoupled", f"step.target={target}")
        r = simulate(cfg("plant.model=exact", *over, *NOISE))
        res = identify(step_log(r), cfg(*over), "motor.alpha,robot.inertia")
        e = res.fitted["robot.inertia"]
        rel[target] = e.std / e.value
        poorly = any("robot.inertia is poorly determined" in w for w in res.warnings)
        assert poorly == (target == "0.4,0,0")
        assert e.ci95[0] < cfg().robot.inertia < e.ci95[1]
    assert rel["0.4,0,0"] > 0.1 > 0.02 > rel["0.4,0,1.0"]


def test_fit_keys_are_checked():
    assert parse_fit("plant.camera_latency, motor.alpha") == ("motor.alpha",
                                                              "plant.camera_latency")
    with pytest.raises(ConfigError, match="robot.L"):
        parse_fit("robot.L")
    with pytest.raises(ConfigError, match="at least one"):
        parse_fit(" , ")


def test_short_or_mismatched_logs_are_refused():
    r = simulate(cfg("plant.model=exact", "step.duration=0.1"))
    with pytest.raises(LogError, match="at least 10"):
        identify(step_log(r), cfg())
    r = simulate(cfg("plant.model=exact", "step.duration=0.5"), [1.0, 1.0, 1.0])
    with pytest.raises(LogError, match="2 voltage columns but the robot has 3 wheels"):
        identify(make_log(r.t, r.measured, r.u[:, :2]), cfg())


def test_a_log_of_a_robot_at_rest_identifies_nothing():
    """Zero voltages, no motion: every alpha and beta fits equally well."""
    r = simulate(cfg("plant.model=exact", "step.duration=1", *NOISE), [0.0, 0.0, 0.0])
    res = identify(make_log(r.t, r.measured, r.u), cfg(), "motor.alpha,motor.beta")
    assert res.identifiable is False
    assert any("hardly constrains" in w and "motor.alpha" in w for w in res.warnings)


def test_a_preset_with_walls_is_warned_about():
    r = simulate(cfg("plant.model=exact", "step.duration=1", *NOISE))
    res = identify(step_log(r), cfg("plant.model=pymunk", "plant.walls=on"),
                   "motor.alpha")
    assert any("plant.walls" in w for w in res.warnings)


# --- friction: a log whose start slips ---------------------------------------------------

MU = 0.4  # [-] the floor the slipping logs are made on (the preset says 0.6)


def slipping(model: str):
    """A closed-loop 2 s step on a slippery floor: every wheel slips at the start."""
    truth = hidden(model, "plant.traction=on", f"plant.friction_mu={MU}", "step.duration=2")
    r = simulate(truth)
    return r, step_log(r, source=f"slip-{model}.csv")


@pytest.fixture(scope="module", params=["exact", "pymunk"])
def slip_log(request):
    return request.param, *slipping(request.param)


def test_the_slipping_logs_slip_at_the_start(slip_log):
    _, r, _ = slip_log
    assert r.traction is not None
    slip_time = np.asarray(r.traction.slip_time)
    assert np.all(slip_time > 0.1)  # each wheel slips for more than 0.1 s ...
    assert np.all(slip_time < 1.5)  # ... and grips again before the log ends


def test_friction_is_fitted_from_a_log_whose_start_slips(slip_log):
    model, _, log = slip_log
    known = cfg("plant.traction=on", f"motor.alpha={ALPHA}", f"motor.beta={BETA}",
                f"plant.camera_latency={LATENCY}")
    res = identify(log, known, "plant.friction_mu")
    e = res.fitted["plant.friction_mu"]
    assert res.initial["plant.friction_mu"] == 0.6
    assert e.value == pytest.approx(MU, rel=0.03)
    if model == "exact":  # the fit's own plant: the uncertainty is honest, not tiny
        assert abs(e.value - MU) < 4 * e.std
        assert e.ci95[0] < MU < e.ci95[1]
    assert res.identifiable and not res.warnings and res.model == "exact+traction"
    assert res.config.plant.friction_mu == e.value
    for axis in ("x", "y"):
        assert res.rms[axis] < 0.0015 < 0.005 < res.rms_initial[axis]


def test_friction_and_motor_are_fitted_together_from_a_slipping_pymunk_log():
    _, log = slipping("pymunk")
    res = identify(log, cfg("plant.traction=on"),
                   "motor.alpha,motor.beta,plant.friction_mu,plant.camera_latency")
    f = res.fitted
    assert f["plant.friction_mu"].value == pytest.approx(MU, rel=0.03)
    assert f["motor.alpha"].value == pytest.approx(ALPHA, rel=0.03)
    assert f["motor.beta"].value == pytest.approx(BETA, rel=0.03)
    assert f["plant.camera_latency"].value == LATENCY
    # the same log fitted without slip in the model: the motor comes out wrong
    blind = identify(log, cfg(), "motor.alpha,motor.beta,plant.camera_latency")
    assert (abs(blind.fitted["motor.alpha"].value / ALPHA - 1) > 0.03
            or abs(blind.fitted["motor.beta"].value / BETA - 1) > 0.03)
    assert blind.rms["x"] > 2 * res.rms["x"]
    assert any("far above a camera's noise" in w and "plant.traction=on" in w
               for w in blind.warnings)


def test_a_log_that_never_slips_bounds_friction_from_below_only():
    truth = hidden("exact", "plant.traction=on", "step.target=0.05,0.02,0.1",
                   "step.duration=1.5")
    r = simulate(truth)
    assert not np.any(np.asarray(r.traction.slip_time) > 0)
    log = step_log(r)  # no target column: the config gives the target
    known = cfg("plant.traction=on", "step.target=0.05,0.02,0.1", f"motor.alpha={ALPHA}",
                f"motor.beta={BETA}", f"plant.camera_latency={LATENCY}")
    # the whole log: the bound below is the largest force of all of it
    res = identify(log, known, "plant.friction_mu", holdout=0.0)
    assert res.fitted["plant.friction_mu"].value is None
    assert not res.identifiable
    assert any("bounds plant.friction_mu from below only" in w for w in res.warnings)
    assert res.config.plant.friction_mu == 0.6  # the config keeps its own, undetermined
    # the bound is the most the log's forces asked of the floor, max |f_i| / N_i
    assert "μ ≥ about 0.31" in " ".join(res.warnings)


def test_fitting_friction_needs_traction_on():
    r = simulate(cfg("plant.model=exact", "step.duration=1"))
    with pytest.raises(ConfigError, match="plant.friction_mu needs plant.traction=on"):
        identify(step_log(r), cfg(), "plant.friction_mu")


def test_replay_on_the_traction_plant_reproduces_a_slipping_run():
    """Replaying a slipping closed-loop run's voltages (one member per friction
    coefficient) gives each run back, slip times included."""
    c = cfg("plant.model=exact", "plant.traction=on", "step.duration=1.5")
    mus = np.array([0.3, 0.5])
    runs = [simulate(member_config(c, {"plant.friction_mu": mus}, i)) for i in range(2)]
    for i, run in enumerate(runs):
        replay = replay_batch(c, run.u, {"plant.friction_mu": mus})
        assert replay.model == "exact+traction"
        np.testing.assert_allclose(replay.pose[i], run.pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(replay.slip_time[i], run.traction.slip_time, atol=1e-12)
        assert np.max(np.abs(replay.pose[1 - i] - run.pose)) > 1e-3  # the other floor
    with pytest.raises(ConfigError, match="needs plant.traction=on"):
        replay_batch(cfg("plant.model=exact"), runs[0].u, {"plant.friction_mu": mus})


def test_a_friction_fit_that_starts_at_the_range_bound_runs():
    """The central differences at a start on the range's bound stay inside the range
    (the traction plant refused the perturbed member: 'must be between 0.01 and 1000
    (got 0.00999001)')."""
    _, log = slipping("exact")
    known = cfg("plant.traction=on", f"motor.alpha={ALPHA}", f"motor.beta={BETA}",
                f"plant.camera_latency={LATENCY}", "plant.friction_mu=0.01")
    res = identify(log, known, "plant.friction_mu")
    assert res.initial["plant.friction_mu"] == 0.01
    assert res.fitted["plant.friction_mu"].value == pytest.approx(MU, rel=0.03)


def test_a_friction_fit_started_too_high_to_slip_still_finds_the_floor():
    """Started at mu 1.5 the replay never slips (no gradient in mu at all): the fit
    starts from the best of a grid of coefficients instead."""
    _, log = slipping("exact")
    known = cfg("plant.traction=on", "plant.friction_mu=1.5", f"motor.alpha={ALPHA}",
                f"motor.beta={BETA}", f"plant.camera_latency={LATENCY}")
    res = identify(log, known, "plant.friction_mu")
    assert res.initial["plant.friction_mu"] == 1.5
    assert res.fitted["plant.friction_mu"].value == pytest.approx(MU, rel=0.03)
    assert res.identifiable and not res.warnings


def test_a_replay_in_which_the_robot_tips_is_warned_about():
    truth = hidden("exact", "plant.traction=on", f"plant.friction_mu={MU}",
                   "robot.com_height=0.2", "step.duration=1")
    r = simulate(truth)
    assert r.traction.tip_time is not None
    known = cfg("plant.traction=on", "robot.com_height=0.2", f"motor.alpha={ALPHA}",
                f"motor.beta={BETA}", f"plant.camera_latency={LATENCY}")
    res = identify(step_log(r), known, "plant.friction_mu")
    assert any("the robot tips in the fitted replay" in w for w in res.warnings)


def test_fitting_friction_on_the_papers_model_is_refused_with_what_to_set():
    r = simulate(cfg("plant.model=exact", "step.duration=1"))
    with pytest.raises(ConfigError, match="needs plant.model=exact or pymunk with "
                                          "plant.traction=on"):
        identify(step_log(r), cfg("plant.model=paper"), "plant.friction_mu")
