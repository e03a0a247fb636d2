"""Benchmark of the traction plant (issue 15, "Speed").

Times a 3 s closed-loop step of ``robopersia-2005`` on ``exact`` (50 Hz) without
traction (the baseline) and with ``plant.traction`` on: at mu = 1000 (the wheels never
slip: the cost of the contact model itself), mu = 0.6 (rubber on carpet: the default
step slips on all three wheels for a while) and mu = 0.3 (it slips for most of the
step). Also pymunk with and without traction, for the record. Target: traction on
``exact`` at most 3x the baseline. Medians over interleaved repeats.

    python bench/bench_traction.py [--repeats 15] [--json]
"""

from __future__ import annotations

import json

from _timing import interleaved_medians, timing_parser

from sim import load_preset, simulate

TARGET_RATIO = 3.0


def main() -> int:
    args = timing_parser(__doc__, repeats=15).parse_args()

    def cfg(*extra):
        return load_preset("robopersia-2005", ["step.duration=3", *extra])

    cases = {
        "exact": cfg("plant.model=exact"),
        "exact_mu1000": cfg("plant.model=exact", "plant.traction=on", "plant.friction_mu=1000"),
        "exact_mu0.6": cfg("plant.model=exact", "plant.traction=on", "plant.friction_mu=0.6"),
        "exact_mu0.3": cfg("plant.model=exact", "plant.traction=on", "plant.friction_mu=0.3"),
        "pymunk": cfg("plant.model=pymunk"),
        "pymunk_mu0.6": cfg("plant.model=pymunk", "plant.traction=on", "plant.friction_mu=0.6"),
    }
    slip = {k: (simulate(c).slip_summary or "") for k, c in cases.items()}
    med = interleaved_medians({k: (lambda c=c: simulate(c)) for k, c in cases.items()},
                              args.repeats)
    out = {"repeats": args.repeats, "target_ratio": TARGET_RATIO}
    for k, v in med.items():
        out[f"{k}_ms"] = v * 1e3
        base = med["pymunk" if k.startswith("pymunk") else "exact"]
        out[f"{k}_ratio"] = v / base
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"3 s closed-loop step of robopersia-2005, 50 Hz, median of {args.repeats}:")
    for k in cases:
        target = ("   target <= 3x" if k.startswith("exact_") else "")
        print(f"  {k:14} {out[k + '_ms']:7.2f} ms  {out[k + '_ratio']:4.2f}x{target}"
              f"   {slip[k]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
