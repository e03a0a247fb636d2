"""Run-out (eqs. 1-5): the paper's figures, the rolling computation, the round profile."""

from __future__ import annotations

import math

import pytest

from sim import ConfigError
from sim.runout import (
    formula_applies,
    formula_note,
    runout_formula,
    runout_mm,
    runout_numeric,
    runout_table,
    touching_roller_radius,
)


def test_the_paper_figures_at_r_30mm():
    assert runout_formula(30, 12) == pytest.approx(0.569, abs=5e-4)
    assert runout_formula(30, 22) == pytest.approx(0.087, abs=5e-4)


def test_no_single_radius_meets_both_claims_of_the_paper():
    """≈1 mm at 12 rollers needs R ≈ 43 mm, which gives 0.20 mm at 22 (physics notes)."""
    assert runout_formula(43, 12) == pytest.approx(1.0, abs=0.03)
    assert runout_formula(43, 22) == pytest.approx(0.20, abs=0.01)
    for R in (30, 31):
        assert 0.08 <= runout_formula(R, 22) <= 0.1
    both = [R / 10 for R in range(150, 800)
            if 0.08 <= runout_formula(R / 10, 22) <= 0.1
            and 0.9 <= runout_formula(R / 10, 12) <= 1.1]
    assert both == []


@pytest.mark.parametrize("R", [20.0, 30.0, 43.0, 60.0])
@pytest.mark.parametrize("n", [6, 12, 22, 30])
@pytest.mark.parametrize("c", [0.0, 1.0, 2.0])
def test_rolling_flat_chords_reproduces_the_formula(R, n, c):
    w = math.pi / n - c / R  # half the angle a roller spans
    if w <= 0:
        pytest.skip("no roller left")
    numeric = runout_numeric(R, n, c, "chord")
    assert runout_mm(R, n, c) == pytest.approx(numeric, rel=1e-6)  # the true value
    assert formula_applies(R, n, c) == (w >= c / R)
    if w >= c / R:
        assert numeric == pytest.approx(runout_formula(R, n, c), rel=1e-6)
        assert formula_note(R, n, c) is None
    else:
        # a gap wider than a roller: the hub drops deeper into the gap than the chord sags,
        # R (1 - cos(c/R)), which the paper's formula does not see
        assert numeric == pytest.approx(R * (1 - math.cos(c / R)), rel=1e-6)
        assert numeric > runout_formula(R, n, c)
        assert "does not apply" in formula_note(R, n, c)


def test_the_issue_case_30_rollers():
    """R 30 mm, c 2 mm, 30 rollers: the true run-out is 0.0666 mm, the formula 0.0217."""
    assert runout_mm(30, 30, 2) == pytest.approx(0.0666, abs=5e-5)
    assert runout_formula(30, 30, 2) == pytest.approx(0.0217, abs=5e-5)
    assert [n for n in range(6, 48) if not formula_applies(30, n, 2)] == list(range(24, 48))


@pytest.mark.parametrize("n", [8, 12, 22])
def test_round_rollers_follow_their_closed_form(n):
    r = touching_roller_radius(30, n)
    closed = (30 - r) * (1 - math.cos(math.pi / n))
    assert runout_numeric(30, n, profile="round") == pytest.approx(closed, rel=1e-6)
    assert runout_mm(30, n, profile="round", roller_radius_mm=5.0) == pytest.approx(
        25 * (1 - math.cos(math.pi / n)))


def test_table_falls_with_more_rollers_until_the_gap_is_wider_than_a_roller():
    table = runout_table(30, range(8, 31))
    assert [n for n, _ in table] == list(range(8, 31))
    values = [v for n, v in table if n <= 24]
    assert all(a > b for a, b in zip(values, values[1:], strict=False))
    # from 24 rollers on the hub drops into the 4 mm gap: R (1 - cos(c/R)) whatever n
    assert all(v == pytest.approx(30 * (1 - math.cos(2 / 30))) for n, v in table if n >= 24)


@pytest.mark.parametrize("args, match", [
    ((0, 12), "wheel radius"), ((30, 2), "roller count"), ((30, 12, -1), "half gap"),
    ((30, 12, 8.0), "leaves no roller"), ((float("nan"), 12), "wheel radius"),
])
def test_bad_input_is_named(args, match):
    with pytest.raises(ConfigError, match=match):
        runout_formula(*args)
