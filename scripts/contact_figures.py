"""The contact plant's figures quoted in docs/physics.md and the report of issue 21.

Prints: the 3 s closed-loop step of the many-roller robot against the rolling plant
with the same rim and rotor inertia (path and final deviation), the hub height's
peak-to-peak against ``runout_numeric`` at 10, 22 and 30 rollers, the slip onset on a
voltage ramp against the traction plant, the drift at rest, and the default robot's
step on the contact plant against exact (heading held off by the detents).

    PYTHONPATH=. python scripts/contact_figures.py
"""

from __future__ import annotations

import math

import numpy as np

from sim.config import Config, apply_overrides
from sim.contact import ContactPlant, hub_profile
from sim.plants import TractionPlant
from sim.runout import runout_numeric
from sim.simulate import simulate

SMOOTH = ["robot.half_gap_mm=0.78", "robot.rollers=60", "plant.friction_mu=5"]


def cfg(*over: str) -> Config:
    return apply_overrides(Config(), list(over))


def first_slip(plant, config: Config, pattern, rate: float = 12.0):
    T = config.controller.period
    for k in range(int(1.2 / T)):
        plant.advance([rate * k * T * p for p in pattern])
    slip = plant.trace().slip
    k = int(np.argmax(slip.any(axis=1)))
    return int(np.argmax(slip[k])) + 1, rate * k * T


def main() -> None:
    c = simulate(cfg(*SMOOTH, "plant.model=mujoco"))
    r = simulate(cfg(*SMOOTH, "plant.model=exact", "plant.traction=on",
                     "plant.friction_mu=1000"))
    d = c.pose - r.pose
    print(f"many-roller step vs rolling plant: path {1e3 * np.hypot(d[:, 0], d[:, 1]).max():.1f}"
          f" mm, {1e3 * np.abs(d[:, 2]).max():.1f} mrad; final "
          f"{1e3 * math.hypot(d[-1, 0], d[-1, 1]):.2f} mm, {1e3 * d[-1, 2]:+.2f} mrad")
    for n in (10, 22, 30):
        conf = cfg(f"robot.rollers={n}", "plant.model=mujoco", "plant.friction_mu=2")
        prof = hub_profile(conf)
        ref = runout_numeric(30.0, n, 2.0)
        print(f"hub height, {n} rollers: {prof.runout_mm * 1e3:.2f} µm peak-to-peak, "
              f"runout_numeric {ref * 1e3:.2f} µm ({(prof.runout_mm - ref) * 1e3:+.2f} µm)")
    pat = [1.0, -0.5, -0.5]
    for label, geometry in (("60 rollers", SMOOTH[:2]), ("22 rollers", [])):
        for mu in (0.3, 0.4):
            base = [*geometry, f"plant.friction_mu={mu}", "controller.rate_hz=200"]
            tc = cfg(*base, "plant.model=exact", "plant.traction=on")
            w0, u0 = first_slip(TractionPlant(tc), tc, pat)
            mc = cfg(*base, "plant.model=mujoco")
            w1, u1 = first_slip(ContactPlant(mc), mc, pat)
            print(f"slip onset, ramp 12 V/s x (1, -0.5, -0.5), {label}, mu {mu:g}: traction "
                  f"wheel {w0} at {u0:.2f} V, contact wheel {w1} at {u1:.2f} V "
                  f"({100 * (u1 / u0 - 1):+.1f} %)")
    rest = cfg("plant.model=mujoco")
    p = ContactPlant(rest)
    for _ in range(rest.samples):
        p.advance([0.0] * 3)
    x, y, _ = p.pose()
    print(f"at rest, u = 0, 3 s: drift {1e6 * math.hypot(x, y):.3f} µm")
    dm = simulate(cfg("plant.model=mujoco"))
    de = simulate(cfg("plant.model=exact"))
    print(f"default robot (22 rollers, mu 0.6): final heading error contact "
          f"{1e3 * (dm.pose[-1, 2] - 1.0):+.1f} mrad, exact {1e3 * (de.pose[-1, 2] - 1.0):+.1f} "
          f"mrad; {dm.slip_summary}")


if __name__ == "__main__":
    main()
