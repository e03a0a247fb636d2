"""Run-out of an omni wheel: how far the hub bounces as the wheel turns (eqs. 1-5).

The paper's formula, ``run-out = R (1 - cos(pi/n - c/R))`` with R the wheel radius
[mm], n the roller count and c [mm] the arc from the middle of a roller gap to the end
of a roller (half the gap, c = 2 in the paper), is the *flat-chord* case: each roller
acts as a chord of the rim spanning ``2 w`` with ``w = pi/n - c/R``.

:func:`hub_height` rolls the wheel numerically: the hub sits at the lowest reach of
any roller below it. For chords this gives ``R cos(|psi| - w)`` (psi the angle of the
downward direction from the nearest roller's middle), whose peak-to-peak is exactly
the formula; for round rollers of radius r it gives ``(R - r) cos psi + r`` and a
run-out of ``(R - r)(1 - cos(pi/n))``. No single R reproduces both of the paper's
claims (about 1 mm at 12 rollers and 0.08-0.1 mm at 22); R = 30 mm gives the
22-roller figure.

The formula holds only while a roller is at least as wide as a gap (w >= c/R, i.e.
n <= pi R / (2c): 23 rollers for R = 30 mm, c = 2 mm). With a wider gap the hub drops
into the gap deeper than a chord sags, and the true run-out is R (1 - cos(c/R)):
:func:`runout_mm` is the true value in both cases, :func:`runout_formula` the paper's.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ConfigError

PROFILES = ("chord", "round")


def _check(radius_mm: float, rollers: int, half_gap_mm: float) -> None:
    if not (isinstance(radius_mm, (int, float)) and math.isfinite(radius_mm) and radius_mm > 0):
        raise ConfigError(f"wheel radius must be a positive number of mm (got {radius_mm!r})")
    if isinstance(rollers, bool) or not isinstance(rollers, (int, np.integer)) or rollers < 3:
        raise ConfigError(f"roller count must be an integer of at least 3 (got {rollers!r})")
    if not (isinstance(half_gap_mm, (int, float)) and math.isfinite(half_gap_mm)
            and half_gap_mm >= 0):
        raise ConfigError(f"half gap must be a non-negative number of mm (got {half_gap_mm!r})")
    if math.pi / rollers - half_gap_mm / radius_mm <= 0:
        raise ConfigError(
            f"half gap {half_gap_mm:g} mm leaves no roller on a {radius_mm:g} mm wheel with "
            f"{rollers} rollers (must be below {math.pi * radius_mm / rollers:.3g} mm)"
        )


def runout_formula(radius_mm: float, rollers: int, half_gap_mm: float = 2.0) -> float:
    """Eqs. (1)-(5): maximum run-out R (1 - cos(pi/n - c/R)) [mm], flat-chord rollers."""
    _check(radius_mm, rollers, half_gap_mm)
    return radius_mm * (1.0 - math.cos(math.pi / rollers - half_gap_mm / radius_mm))


def formula_applies(radius_mm: float, rollers: int, half_gap_mm: float = 2.0) -> bool:
    """Whether eqs. (1)-(5) give the true run-out of flat-chord rollers: a roller is at
    least as wide as a gap (w = pi/n - c/R >= c/R)."""
    _check(radius_mm, rollers, half_gap_mm)
    return math.pi / rollers - half_gap_mm / radius_mm >= half_gap_mm / radius_mm


#: Beyond this many rollers the floor is not reported (no wheel has them) [-].
MAX_FLOOR_ROLLERS = 1e9


def runout_floor(radius_mm: float, half_gap_mm: float = 2.0) -> tuple[int, float] | None:
    """(n, run-out [mm]) where flat-chord rollers stop helping: from n rollers on a gap
    is wider than a roller, the hub rests in the gaps and the run-out stays at
    ``R (1 - cos(c/R))`` however many rollers are added. None without gaps (c = 0)."""
    if half_gap_mm <= 0:
        return None
    ratio = math.pi * radius_mm / (2.0 * half_gap_mm)
    if not math.isfinite(ratio) or ratio > MAX_FLOOR_ROLLERS:  # a gap of 5e-324 mm, say
        return None  # no wheel has that many rollers: there is no floor to reach
    n = math.floor(ratio) + 1  # pi/n < 2c/R
    return n, radius_mm * (1.0 - math.cos(half_gap_mm / radius_mm))


def formula_note(radius_mm: float, rollers: int, half_gap_mm: float = 2.0) -> str | None:
    """Why the formula does not apply (None where it does), in one line."""
    if formula_applies(radius_mm, rollers, half_gap_mm):
        return None
    roller = 2.0 * (math.pi * radius_mm / rollers - half_gap_mm)  # [mm] arc of one roller
    return (f"the formula of eqs. 1-5 does not apply at {rollers} rollers: the "
            f"{2 * half_gap_mm:g} mm gap is wider than a roller ({roller:.2f} mm), so the hub "
            "drops into the gap")


def touching_roller_radius(radius_mm: float, rollers: int) -> float:
    """Radius [mm] of n round rollers that touch their neighbours and reach R."""
    s = math.sin(math.pi / rollers)
    return radius_mm * s / (1.0 + s)


def hub_height(phi, radius_mm: float, rollers: int, half_gap_mm: float = 2.0,
               profile: str = "chord", roller_radius_mm: float | None = None, cos=np.cos):
    """Height of the hub above flat ground [mm] with the wheel turned by ``phi`` [rad].

    ``phi = 0`` puts the middle of a roller straight down. ``cos`` lets the plants
    call this with ``math.cos`` on floats or ``np.cos`` on arrays.
    """
    period = 2.0 * math.pi / rollers
    psi = abs((phi + 0.5 * period) % period - 0.5 * period)
    if profile == "chord":
        w = math.pi / rollers - half_gap_mm / radius_mm
        return radius_mm * cos(psi - w)
    if profile == "round":
        r = touching_roller_radius(radius_mm, rollers) if roller_radius_mm is None \
            else roller_radius_mm
        return (radius_mm - r) * cos(psi) + r
    raise ConfigError(f"profile must be one of {', '.join(PROFILES)} (got {profile!r})")


def runout_numeric(radius_mm: float, rollers: int, half_gap_mm: float = 2.0,
                   profile: str = "chord", roller_radius_mm: float | None = None,
                   samples: int = 20001) -> float:
    """Peak-to-peak hub height over one roller period [mm], by rolling the wheel."""
    _check(radius_mm, rollers, half_gap_mm)
    if profile not in PROFILES:
        raise ConfigError(f"profile must be one of {', '.join(PROFILES)} (got {profile!r})")
    if roller_radius_mm is not None and not (
        math.isfinite(roller_radius_mm) and 0 < roller_radius_mm < radius_mm
    ):
        raise ConfigError(
            f"roller radius must be between 0 and the wheel radius {radius_mm:g} mm "
            f"(got {roller_radius_mm!r})"
        )
    # Support of each roller profile in the downward direction, maximized over the
    # rollers: the roller that reaches lowest carries the wheel.
    phi = np.linspace(0.0, 2.0 * math.pi / rollers, samples)
    h = hub_height(phi, radius_mm, rollers, half_gap_mm, profile, roller_radius_mm)
    return float(h.max() - h.min())


def runout_mm(radius_mm: float, rollers: int, half_gap_mm: float = 2.0,
              profile: str = "chord", roller_radius_mm: float | None = None) -> float:
    """The true run-out [mm] in closed form (what :func:`runout_numeric` rolls out).

    Chords: ``R (1 - cos(max(w, c/R)))``, the paper's formula while a roller is at least
    as wide as a gap, the hub dropping into the gap beyond. Round rollers of radius r:
    ``(R - r)(1 - cos(pi/n))``.
    """
    if profile == "chord":
        _check(radius_mm, rollers, half_gap_mm)
        w = math.pi / rollers - half_gap_mm / radius_mm
        return radius_mm * (1.0 - math.cos(max(w, half_gap_mm / radius_mm)))
    if profile == "round":
        _check(radius_mm, rollers, half_gap_mm)
        r = touching_roller_radius(radius_mm, rollers) if roller_radius_mm is None \
            else roller_radius_mm
        if not (math.isfinite(r) and 0 < r < radius_mm):
            raise ConfigError(
                f"roller radius must be between 0 and the wheel radius {radius_mm:g} mm "
                f"(got {r!r})"
            )
        return (radius_mm - r) * (1.0 - math.cos(math.pi / rollers))
    raise ConfigError(f"profile must be one of {', '.join(PROFILES)} (got {profile!r})")


def runout_table(radius_mm: float, rollers: range | list[int], half_gap_mm: float = 2.0,
                 profile: str = "chord", roller_radius_mm: float | None = None
                 ) -> list[tuple[int, float]]:
    """(n, run-out [mm]) for each roller count n; counts that leave no roller are skipped."""
    rows = []
    for n in rollers:
        if math.pi / n - half_gap_mm / radius_mm <= 0:
            continue
        rows.append((int(n), runout_mm(radius_mm, int(n), half_gap_mm, profile,
                                       roller_radius_mm)))
    return rows
