"""Benchmark of the contact plant (issue 21, "Performance").

Times a 3 s closed-loop step of the default robot (the paper's, 22 rollers per wheel,
mu = 0.6) on ``plant.model=mujoco`` against ``exact`` and ``pymunk`` in the same run,
and the contact plant's parts: the MuJoCo steps alone (no Python per step) and the
model's build (MJCF text, compile, settling; cached per config in a process). Target:
a 3 s step in at most 0.5 s. Medians over interleaved repeats.

    python bench/bench_contact.py [--repeats 5] [--json]
"""

from __future__ import annotations

import json

from _timing import interleaved_medians, timing_parser

from sim import simulate
from sim.config import Config, apply_overrides

TARGET_S = 0.5


def main() -> int:
    args = timing_parser(__doc__, repeats=5).parse_args()
    import mujoco

    from sim import contact

    def cfg(*extra: str) -> Config:
        return apply_overrides(Config(), ["step.duration=3", *extra])

    mj = cfg("plant.model=mujoco")
    cases = {"mujoco": mj, "exact": cfg("plant.model=exact"), "pymunk": cfg("plant.model=pymunk")}

    def steps_only() -> None:
        p = contact.ContactPlant(mj)
        mujoco.mj_step(p.model, p.data, nstep=mj.samples * p.substeps)

    def build() -> None:
        contact._cached_xml.cache_clear()
        contact._settled.cache_clear()
        contact.ContactPlant(mj)

    jobs = {k: (lambda c=c: simulate(c)) for k, c in cases.items()}
    jobs["mujoco_steps_only"] = steps_only
    med = interleaved_medians(jobs, args.repeats)
    med["mujoco_build"] = interleaved_medians({"b": build}, args.repeats)["b"]
    steps = mj.samples * contact.contact_steps(mj)
    out = {**{f"{k}_s": v for k, v in med.items()}, "target_s": TARGET_S,
           "mujoco_steps": steps, "timestep_s": contact.SETTINGS.timestep,
           "repeats": args.repeats}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"3 s closed-loop step of the default robot, 50 Hz, median of {args.repeats}:")
    for k, v in med.items():
        note = f"   target <= {TARGET_S:g} s" if k == "mujoco" else ""
        print(f"  {k:18} {v * 1e3:9.1f} ms{note}")
    print(f"  ({steps} MuJoCo steps of {contact.SETTINGS.timestep * 1e3:g} ms: "
          f"{med['mujoco_steps_only'] / steps * 1e6:.0f} µs a step)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
