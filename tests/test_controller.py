"""The digital PD of eqs. (28)-(32): no kick, limiters, wrap, mappings, coupling, camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import simulate
from sim.controller import PDController
from sim.kinematics import b_matrix, drive_directions
from tests.helpers import cfg


def test_derivative_on_measurement_has_no_kick_on_the_first_sample():
    config = cfg("plant.model=exact", "step.target=0.05,0,0", "controller.position.kd=8")
    u_meas = PDController(config).step((0.0, 0.0, 0.0))
    config_e = cfg("plant.model=exact", "step.target=0.05,0,0", "controller.position.kd=8",
                   "controller.derivative=error", "controller.position.limit=48")
    u_err = PDController(config_e).step((0.0, 0.0, 0.0))
    D = drive_directions(config.robot.wheel_angles_deg)
    # measurement: only Kp e = 60 * 0.05 = 3 V along x
    np.testing.assert_allclose(u_meas, D[:, 0] * 3.0, atol=1e-12)
    # error: the first difference sees the whole step, Kd * 0.05 / T = 20 V more
    np.testing.assert_allclose(u_err, np.clip(D[:, 0] * (3.0 + 8 * 0.05 * 50), -12, 12),
                               atol=1e-12)


def test_backward_difference_on_the_measurement():
    config = cfg("plant.model=exact", "controller.position.kp=0", "controller.position.kd=2",
                 "controller.heading.kp=0", "controller.heading.kd=0")
    c = PDController(config)
    c.step((0.0, 0.0, 0.0))
    u = c.step((0.01, 0.0, 0.0))  # moved 1 cm in one 20 ms period: 0.5 m/s
    D = drive_directions(config.robot.wheel_angles_deg)
    np.testing.assert_allclose(u, -2 * 0.5 * D[:, 0], atol=1e-12)


def test_position_limiter_clamps_the_norm_of_F():
    config = cfg("plant.model=exact", "controller.position.kp=1000",
                 "controller.position.limit=5", "step.target=3,4,0", "controller.heading.kp=0")
    u = PDController(config).step((0.0, 0.0, 0.0))
    D = drive_directions(config.robot.wheel_angles_deg)
    np.testing.assert_allclose(u, D @ np.array([3.0, 4.0]), atol=1e-12)  # |F| = 5 V along (3,4)/5


def test_heading_limiter_and_supply_clip():
    config = cfg("plant.model=exact", "controller.heading.kp=100", "controller.heading.limit=3",
                 "step.target=0,0,1", "controller.position.kp=0")
    np.testing.assert_allclose(PDController(config).step((0, 0, 0)), [3.0, 3.0, 3.0])
    config = cfg("plant.model=exact", "controller.heading.kp=100",
                 "controller.heading.limit=48", "step.target=0,0,1", "controller.position.kp=0")
    np.testing.assert_allclose(PDController(config).step((0, 0, 0)), [12.0, 12.0, 12.0])


def test_heading_error_is_wrapped_so_the_robot_turns_the_short_way():
    r = simulate(cfg("plant.model=exact", "step.start=0,0,-3", "step.target=0,0,3"))
    # the short way from -3 to 3 rad is through ±π: 0.283 rad, downwards
    assert r.pose[:, 2].min() == pytest.approx(3 - 2 * math.pi, abs=0.02)
    assert r.pose[-1, 2] == pytest.approx(3 - 2 * math.pi, abs=1e-3)
    assert r.metrics["theta"].status == "ok"
    assert r.metrics["theta"].steady_state_error == pytest.approx(0.0, abs=1e-3)


def test_world_frame_position_loop_is_rotated_into_the_body():
    """At θ = 90° a world-x push is a body -y push."""
    config = cfg("plant.model=exact", "step.start=0,0,1.5707963267948966",
                 "step.target=0.05,0,1.5707963267948966")
    u = PDController(config).step(config.step.start)
    D = drive_directions(config.robot.wheel_angles_deg)
    np.testing.assert_allclose(u, D @ np.array([0.0, -3.0]), atol=1e-9)


def _coupling(mapping: str, target: str, preset: str = "robopersia-2005",
              *more: str) -> tuple[float, float]:
    r = simulate(cfg("plant.model=exact", f"step.target={target}",
                     f"controller.mapping={mapping}", *more, preset=preset))
    cross = [m.coupling for m in r.metrics.values() if m.status == "no step"]
    assert len(cross) == 2
    return cross[0], cross[1]


@pytest.mark.parametrize("mapping", ["projection", "decoupled", "compensated"])
def test_x_steps_do_not_couple_on_the_mirror_symmetric_paper_robot(mapping):
    """0/110/-110 is mirror-symmetric about body x: an x step stays on the x axis."""
    assert max(_coupling(mapping, "0.3,0,0")) < 1e-9


def test_decoupled_mapping_removes_the_coupling_of_the_voltages():
    config = cfg("plant.model=exact", "step.target=0,0.1,0")
    B0 = b_matrix(config.robot.wheel_angles_deg, config.robot.L)
    proj = B0 @ PDController(config).step((0.0, 0.0, 0.0))
    dec = B0 @ PDController(cfg("plant.model=exact", "step.target=0,0.1,0",
                                "controller.mapping=decoupled")).step((0.0, 0.0, 0.0))
    F = 60 * 0.1
    np.testing.assert_allclose(proj, [0.0, 1.234 * F, 0.316 * 0.07 * F], atol=2e-3)
    np.testing.assert_allclose(dec, [0.0, 1.5 * F, 0.0], atol=1e-12)


def test_y_steps_couple_into_theta_through_the_back_emf_unless_compensated():
    """Decoupling the voltages alone leaves the damping torque -0.316 β L v_y. The
    compensation cancels that damping term; the wheels' reflected inertia adds a y-θ
    mass coupling (m_w P̂ᵀP̂ is not diagonal on this robot) that it does not, so the
    back-EMF claim is checked on the robot without wheel inertia, and with it the
    compensation still removes most of the coupling."""
    no_rim = ("robot.wheel_inertia=0", "motor.rotor_inertia=0")
    for more, factor in ((no_rim, 8), ((), 4)):
        x_proj, th_proj = _coupling("projection", "0,0.3,0", "robopersia-2005", *more)
        _, th_dec = _coupling("decoupled", "0,0.3,0", "robopersia-2005", *more)
        x_comp, th_comp = _coupling("compensated", "0,0.3,0", "robopersia-2005", *more)
        assert th_proj > 0.05 and x_proj > 5e-4  # degrees of heading, millimetres of x
        assert th_dec > 0.5 * th_proj
        assert th_comp < th_proj / factor and x_comp < x_proj / factor, (more, th_comp,
                                                                          th_proj)
    # the symmetric robot has no coupling under any mapping
    for mapping in ("projection", "decoupled", "compensated"):
        assert max(_coupling(mapping, "0,0.3,0", "symmetric-120")) < 1e-9


def test_compensated_mapping_makes_the_paper_robot_answer_like_the_symmetric_one():
    def over(target, mapping, preset="robopersia-2005"):
        r = simulate(cfg("plant.model=exact", f"step.target={target}",
                         f"controller.mapping={mapping}", preset=preset))
        return r.metrics["x" if target.startswith("0.2") else "y"].overshoot_pct

    sym = over("0.2,0,0", "projection", "symmetric-120")
    assert abs(over("0.2,0,0", "projection") - over("0,0.2,0", "projection")) > 2.0
    assert over("0.2,0,0", "compensated") == pytest.approx(sym, abs=1.0)
    assert over("0,0.2,0", "compensated") == pytest.approx(sym, abs=1.0)


def test_camera_latency_costs_damping():
    over = [simulate(cfg("plant.model=exact", "step.target=0.1,0,0",
                         f"plant.camera_latency={n}")).metrics["x"].overshoot_pct
            for n in (0, 1, 3)]
    assert over[0] < over[1] < over[2]


def test_camera_noise_is_seeded():
    a = simulate(cfg("plant.model=exact", "plant.camera_noise_pos=0.002", "plant.seed=7"))
    b = simulate(cfg("plant.model=exact", "plant.camera_noise_pos=0.002", "plant.seed=7"))
    c = simulate(cfg("plant.model=exact", "plant.camera_noise_pos=0.002", "plant.seed=8"))
    np.testing.assert_array_equal(a.pose, b.pose)
    assert np.abs(a.pose - c.pose).max() > 1e-5
    # the controller saw the noise, the true pose does not carry it
    assert np.std(a.measured[-50:, 0] - a.pose[-50:, 0]) == pytest.approx(0.002, rel=0.3)
    assert a.stable


def test_voltages_never_exceed_the_supply():
    r = simulate(cfg("plant.model=exact", "controller.position.kp=500",
                     "controller.position.limit=48", "step.target=2,1,3"))
    assert np.abs(r.u).max() <= 12.0 + 1e-12
    assert np.abs(r.u).max() == pytest.approx(12.0)
