"""Benchmark of the tuning tools (issue: the paper's tuning procedure, "Speed").

Times the automatic procedure for both loops, a 60 x 60 Kp-Kd stability map and a
24-direction sweep on robopersia-2005, medians over interleaved repeats.

    python bench/bench_tuning.py [--repeats 7] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from _timing import interleaved_medians, json_line, timing_parser  # noqa: E402

from sim import load_preset  # noqa: E402
from sim.linear import stability_map  # noqa: E402
from sim.tuning import Specs, direction_sweep, tune  # noqa: E402


def main() -> int:
    args = timing_parser(__doc__).parse_args()
    config = load_preset("robopersia-2005")
    specs = Specs(rise_time=0.4, overshoot_pct=10.0)
    jobs = {
        "tune_both": lambda: tune(config, specs, "both"),
        "map_60x60": lambda: stability_map(config, "position", n=60),
        "sweep_24": lambda: direction_sweep(config, 24),
    }
    med = interleaved_medians(jobs, args.repeats)
    trials = len(tune(config, specs, "both").trials)
    if args.json:
        print(json_line(med, args.repeats, tune_trials=trials))
        return 0
    print(f"median of {args.repeats}:")
    print(f"  automatic procedure, both loops  {med['tune_both']:6.3f} s  ({trials} trials)"
          "   target <= 2 s")
    print(f"  60 x 60 stability map            {med['map_60x60']:6.3f} s"
          "                  target <= 1 s")
    print(f"  24-direction sweep               {med['sweep_24']:6.3f} s"
          "                  target <= 0.5 s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
