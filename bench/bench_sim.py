"""Benchmark of the simulation core (issue: simulation core, "Speed").

Times, in one run on this machine, a 3 s closed-loop step response of
``robopersia-2005`` (50 Hz, default substeps) on ``exact`` and ``pymunk``, the same
closed loop integrated by plain ``scipy.integrate.solve_ivp`` (default tolerances, one
call per control period) as the baseline, and the batch throughput for 1,000 gain sets.
Reports medians over repeats, interleaved so that machine noise hits all alike.

    python bench/bench_sim.py [--repeats 15] [--json]
"""

from __future__ import annotations

import json

import numpy as np
from _timing import interleaved_medians, timing_parser

from sim import load_preset, simulate, simulate_batch
from sim.controller import PDController
from sim.dynamics import SolveIvpPlant
from sim.simulate import Camera, _run


def _solve_ivp_response(config) -> None:
    n = config.samples + 1
    _run(SolveIvpPlant(config), PDController(config), Camera(config, n), n)


def main() -> int:
    ap = timing_parser(__doc__, repeats=15)
    ap.add_argument("--batch", type=int, default=1000)
    args = ap.parse_args()

    exact = load_preset("robopersia-2005", ["plant.model=exact", "step.duration=3"])
    pym = load_preset("robopersia-2005", ["plant.model=pymunk", "step.duration=3"])
    rng = np.random.default_rng(0)
    gains = {"position.kp": rng.uniform(10, 150, args.batch),
             "position.kd": rng.uniform(0, 10, args.batch)}
    jobs = {
        "exact": lambda: simulate(exact),
        "pymunk": lambda: simulate(pym),
        "solve_ivp": lambda: _solve_ivp_response(exact),
        "batch": lambda: simulate_batch(exact, gains),
    }
    med = interleaved_medians(jobs, args.repeats)
    out = {
        "exact_ms": med["exact"] * 1e3,
        "pymunk_ms": med["pymunk"] * 1e3,
        "solve_ivp_ms": med["solve_ivp"] * 1e3,
        "exact_speedup": med["solve_ivp"] / med["exact"],
        "pymunk_speedup": med["solve_ivp"] / med["pymunk"],
        "batch_size": args.batch,
        "batch_s": med["batch"],
        "batch_per_s": args.batch / med["batch"],
        "repeats": args.repeats,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"3 s closed-loop step of robopersia-2005, median of {args.repeats}:")
    print(f"  exact      {out['exact_ms']:7.2f} ms   ({out['exact_speedup']:.1f}x solve_ivp)"
          "   target <= 10 ms and >= 3x")
    print(f"  pymunk     {out['pymunk_ms']:7.2f} ms   ({out['pymunk_speedup']:.1f}x solve_ivp)"
          "   target <= 25 ms and >= 3x")
    print(f"  solve_ivp  {out['solve_ivp_ms']:7.2f} ms   (baseline, default tolerances)")
    print(f"  batch      {out['batch_per_s']:7.0f} responses/s ({args.batch} in "
          f"{out['batch_s'] * 1e3:.0f} ms)   target >= 5000/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
