"""Kinematics: eq. (17), B = P̂ᵀ by power balance, the notes' table, singular layouts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim import ConfigError, RobotConfig, SingularLayoutError
from sim.kinematics import (
    b_matrix,
    b_pinv,
    condition_number,
    drive_directions,
    mapping_matrix,
    p_hat,
    wheel_positions,
)

PAPER = (0.0, 110.0, -110.0)
L = 0.07


def eq17(theta: float) -> np.ndarray:
    """Eq. (17) exactly as printed, 7π/18 = 70°."""
    a = 7 * math.pi / 18
    return np.array([
        [-math.sin(theta), math.cos(theta), L],
        [-math.sin(a - theta), -math.cos(a - theta), L],
        [math.sin(a + theta), -math.cos(a + theta), L],
    ])


@pytest.mark.parametrize("theta", np.linspace(-math.pi, math.pi, 13))
def test_eq17_rows_equal_the_general_formula(theta):
    np.testing.assert_allclose(p_hat(PAPER, L, theta), eq17(theta), atol=1e-15)


def test_drive_direction_is_position_turned_a_quarter():
    P = wheel_positions(PAPER, L)
    D = drive_directions(PAPER)
    np.testing.assert_allclose(D, (P @ np.array([[0, 1], [-1, 0]])) / L, atol=1e-15)  # R(π/2)
    np.testing.assert_allclose(D[1], [-math.sin(11 * math.pi / 18), math.cos(11 * math.pi / 18)])


def contact_points(angles, theta: float, q) -> np.ndarray:
    """The wheels' contact points in the world for pose q = (x, y, θ): geometry only."""
    c, s_ = math.cos(q[2]), math.sin(q[2])
    R = np.array([[c, -s_], [s_, c]])
    return q[:2] + wheel_positions(angles, L) @ R.T


def world_drive_directions(angles, q) -> np.ndarray:
    c, s_ = math.cos(q[2]), math.sin(q[2])
    return drive_directions(angles) @ np.array([[c, -s_], [s_, c]]).T


def net_wrench(angles, q, f) -> np.ndarray:
    """Σ fᵢ dᵢ and Σ (rᵢ × dᵢ) fᵢ summed in the world: the generalized force by geometry."""
    d = world_drive_directions(angles, q)
    r = contact_points(angles, 0.0, q) - q[:2]
    force = (np.asarray(f)[:, None] * d).sum(axis=0)
    torque = float(np.sum(np.asarray(f) * (r[:, 0] * d[:, 1] - r[:, 1] * d[:, 0])))
    return np.array([force[0], force[1], torque])


@settings(max_examples=60, deadline=None)
@given(theta=st.floats(-10, 10), qdot=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       f=st.lists(st.floats(-20, 20), min_size=3, max_size=3))
def test_rim_speeds_and_generalized_force_agree_with_the_geometry(theta, qdot, f):
    """Eq. (17) against finite differences of the contact points, and Q = P̂ᵀ f against the
    forces and torques summed in the world, so the power balance f·v = Q·q̇ is no identity."""
    q, qd = np.array([0.3, -0.2, theta]), np.array(qdot)
    h = 1e-6
    travel = (contact_points(PAPER, 0.0, q + h * qd) - contact_points(PAPER, 0.0, q - h * qd))
    rim = np.einsum("ij,ij->i", travel / (2 * h), world_drive_directions(PAPER, q))
    np.testing.assert_allclose(p_hat(PAPER, L, theta) @ qd, rim, atol=1e-7)
    Q = net_wrench(PAPER, q, f)
    np.testing.assert_allclose(b_matrix(PAPER, L, theta) @ np.array(f), Q, atol=1e-9)
    assert np.dot(f, rim) == pytest.approx(np.dot(Q, qd), abs=1e-6)


def test_power_balance_fails_without_the_transpose():
    rng = np.random.default_rng(1)
    P = p_hat(PAPER, L, 0.3)
    misses = 0
    for _ in range(20):
        f, qdot = rng.normal(size=3), rng.normal(size=3)
        misses += abs(np.dot(f, P @ qdot) - np.dot(P @ f, qdot)) > 1e-6
    assert misses == 20


def test_the_notes_table_of_drive_direction_sums():
    D = drive_directions(PAPER)
    np.testing.assert_allclose(D.T @ D, np.diag([1.766, 1.234]), atol=1e-3)
    np.testing.assert_allclose(D.sum(axis=0), [0.0, 0.316], atol=1e-3)
    D = drive_directions((0, 120, -120))
    np.testing.assert_allclose(D.T @ D, 1.5 * np.eye(2), atol=1e-12)
    np.testing.assert_allclose(D.sum(axis=0), [0.0, 0.0], atol=1e-12)


layouts = st.lists(st.floats(-180, 180), min_size=3, max_size=6)


@pytest.mark.parametrize("angles", [(0, 120, -120), (45, 135, -135, -45),
                                    (0, 60, 120, 180, 240, 300)])
@pytest.mark.parametrize("theta", [0.0, 0.7, -2.5])
def test_b_pinv_is_the_hand_derived_inverse_on_symmetric_robots(angles, theta):
    """With Σ dᵢdᵢᵀ = N/2 I and Σ dᵢ = 0, P̂ᵀP̂ = diag(N/2, N/2, N L²), so
    B⁺ = P̂ diag(2/N, 2/N, 1/(N L²)): fᵢ = (2/N) dᵢ·F + τ/(N L), written out by hand here."""
    n = len(angles)
    a = np.radians(angles)
    c, s_ = math.cos(theta), math.sin(theta)
    F, tau = np.array([1.3, -0.4]), 0.05
    F_body = np.array([c * F[0] + s_ * F[1], -s_ * F[0] + c * F[1]])
    by_hand = (2 / n) * (-np.sin(a) * F_body[0] + np.cos(a) * F_body[1]) + tau / (n * L)
    np.testing.assert_allclose(b_pinv(angles, L, theta) @ np.array([*F, tau]), by_hand,
                               atol=1e-12)


@settings(max_examples=80, deadline=None)
@given(angles=layouts, theta=st.floats(-4, 4),
       wrench=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_b_pinv_gives_the_least_force_that_makes_the_wrench(angles, theta, wrench):
    """B⁺ w is the minimum-norm f with B f = w: the solution of the KKT system
    [I Bᵀ; B 0] [f; λ] = [0; w], solved directly (no pseudo-inverse), on any usable layout."""
    if condition_number(angles) > 50:
        return
    B = b_matrix(angles, L, theta)
    n = B.shape[1]
    kkt = np.block([[np.eye(n), B.T], [B, np.zeros((3, 3))]])
    f = np.linalg.solve(kkt, np.concatenate([np.zeros(n), wrench]))[:n]
    np.testing.assert_allclose(b_pinv(angles, L, theta) @ np.array(wrench), f, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(angles=layouts, theta=st.floats(-4, 4))
def test_decoupled_mapping_acts_like_projection_on_a_symmetric_robot(angles, theta):
    """The wheel commands of the decoupled mapping, summed as forces and torques in the
    world (not through B), push along the commanded body direction only: the net wrench
    is diag(N/2, N/2, N L) [F_body; W] turned into the world, as a symmetric robot's
    projection gives."""
    if condition_number(angles) > 50:
        return
    n = len(angles)
    cmd = np.array([0.8, -0.5, 0.3])   # F_body x, y and W_theta
    U = mapping_matrix(angles, L, "decoupled") @ cmd
    q = np.array([0.0, 0.0, theta])
    c, s_ = math.cos(theta), math.sin(theta)
    want_body = np.array([n / 2 * cmd[0], n / 2 * cmd[1]])
    want = np.array([c * want_body[0] - s_ * want_body[1], s_ * want_body[0] + c * want_body[1],
                     n * L * cmd[2]])
    np.testing.assert_allclose(net_wrench(angles, q, U), want, atol=1e-9)


def test_projection_is_already_decoupled_only_when_symmetric():
    for angles, coupled in (((0, 120, -120), False), ((45, 135, -135, -45), False),
                            (PAPER, True)):
        n = len(angles)
        BW = b_matrix(angles, L) @ mapping_matrix(angles, L, "projection")
        off = np.abs(BW - np.diag(np.diag(BW))).max()
        assert (off > 0.1 * L) == coupled
        if not coupled:
            np.testing.assert_allclose(np.diag(BW), [n / 2, n / 2, n * L], atol=1e-12)


def test_condition_numbers():
    assert condition_number((0, 120, -120)) == pytest.approx(math.sqrt(2))
    assert condition_number(PAPER) == pytest.approx(1.6096, abs=1e-4)
    assert condition_number((10, 10, 10)) == math.inf


@pytest.mark.parametrize("angles", [(0, 0, 0), (30, 30, 30, 30), (0, 180, 0), (0, 1, 2)])
def test_singular_or_near_singular_layouts_are_refused(angles):
    with pytest.raises(SingularLayoutError, match="robot.wheel_angles_deg"):
        from sim import Config

        Config(robot=RobotConfig(wheel_angles_deg=tuple(float(a) for a in angles)))


def test_wheel_count_is_bounded():
    with pytest.raises(ConfigError, match="3 to 6 wheels"):
        RobotConfig(wheel_angles_deg=(0.0, 180.0))
    with pytest.raises(ConfigError, match="3 to 6 wheels"):
        RobotConfig(wheel_angles_deg=tuple(float(a) for a in range(0, 360, 50)))
