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


@settings(max_examples=60, deadline=None)
@given(theta=st.floats(-10, 10), qdot=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       f=st.lists(st.floats(-20, 20), min_size=3, max_size=3))
def test_power_balance_needs_the_transpose(theta, qdot, f):
    """f·v = Q·q̇ with Q = P̂ᵀ f: the wheel forces' power equals the body's."""
    P = p_hat(PAPER, L, theta)
    v = P @ np.array(qdot)
    Q = b_matrix(PAPER, L, theta) @ np.array(f)
    assert np.dot(f, v) == pytest.approx(np.dot(Q, qdot), abs=1e-9)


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


@settings(max_examples=80, deadline=None)
@given(angles=layouts, theta=st.floats(-4, 4),
       qdot=st.lists(st.floats(-2, 2), min_size=3, max_size=3))
def test_inverse_after_forward_kinematics_returns_the_input(angles, theta, qdot):
    if condition_number(angles) > 50:
        return
    P = p_hat(angles, L, theta)
    v = P @ np.array(qdot)
    np.testing.assert_allclose(np.linalg.pinv(P) @ v, qdot, atol=1e-9)
    # B⁺ is a right inverse of B: the wheel forces it gives produce the asked force
    wrench = np.array([1.0, -2.0, 0.3])
    np.testing.assert_allclose(b_matrix(angles, L, theta) @ b_pinv(angles, L, theta) @ wrench,
                               wrench, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(angles=layouts)
def test_decoupled_mapping_acts_like_projection_on_a_symmetric_robot(angles):
    if condition_number(angles) > 50:
        return
    n = len(angles)
    M_map = mapping_matrix(angles, L, "decoupled")
    np.testing.assert_allclose(b_matrix(angles, L) @ M_map, np.diag([n / 2, n / 2, n * L]),
                               atol=1e-9)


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
