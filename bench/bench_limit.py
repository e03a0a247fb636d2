"""Benchmark of issue 12 (the physical limit, path tracking, frequency views), "Speed".

Times ``limit`` for the default step of robopersia-2005, ``track`` of a 7 s figure-8 on
``exact`` and the three frequency views (Bode, Nyquist, root locus) together, medians
over interleaved repeats. Baselines in the same run: a 7 s step response on ``exact``
(what a tracking run should cost) and ``analyze`` (poles and margins of the same loop).

    python bench/bench_limit.py [--repeats 7] [--json]
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from _timing import interleaved_medians, json_line, timing_parser  # noqa: E402

from sim import load_preset, simulate  # noqa: E402
from sim.frequency import frequency_views  # noqa: E402
from sim.limit import minimum_time  # noqa: E402
from sim.linear import analyze  # noqa: E402
from sim.track import builtin_path, track  # noqa: E402

TARGETS = {"limit": 2.0, "track_7s": 0.050, "frequency_views": 0.200}  # [s]


def main() -> int:
    args = timing_parser(__doc__).parse_args()
    config = load_preset("robopersia-2005")
    exact7 = load_preset("robopersia-2005", ["plant.model=exact", "step.duration=7"])
    path = builtin_path("figure8", 1.0, 3.5, exact7)
    step7 = replace(exact7, step=replace(exact7.step, duration=7.0))
    jobs = {
        "limit": lambda: minimum_time(config),
        "track_7s": lambda: track(exact7, path),
        "step_7s_baseline": lambda: simulate(step7),
        "frequency_views": lambda: frequency_views(config),
        "analyze_baseline": lambda: analyze(config),
    }
    med = interleaved_medians(jobs, args.repeats)
    t_min = minimum_time(config).t_min
    if args.json:
        print(json_line(med, args.repeats, t_min_s=t_min))
        return 0
    print(f"median of {args.repeats}:")
    print(f"  limit, default step (t_min {t_min:.2f} s)   {med['limit']:8.3f} s"
          f"               target <= {TARGETS['limit']:g} s")
    print(f"  track, 7 s figure-8 on exact         {med['track_7s'] * 1e3:8.1f} ms "
          f"({med['track_7s'] / med['step_7s_baseline']:.2f}x a 7 s step)"
          f"  target <= {TARGETS['track_7s'] * 1e3:g} ms")
    print(f"  Bode + Nyquist + root locus          {med['frequency_views'] * 1e3:8.1f} ms "
          f"({med['frequency_views'] / med['analyze_baseline']:.2f}x analyze)"
          f"   target <= {TARGETS['frequency_views'] * 1e3:g} ms")
    print(f"  baselines: 7 s step on exact {med['step_7s_baseline'] * 1e3:.1f} ms, "
          f"analyze {med['analyze_baseline'] * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
