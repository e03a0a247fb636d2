"""``omnituner tune``: the paper's Kp-then-Kd procedure."""

from __future__ import annotations

import argparse

from sim.errors import OmnitunerError

from . import common
from .common import fmt


def cmd_tune(args: argparse.Namespace) -> int:
    from sim.tuning import tune

    config = common.config_from(args)
    specs = common.specs_from(args)
    if args.robust:
        if not common.has_box(args):
            raise OmnitunerError("--robust needs at least one --vary KEY=LO:HI, "
                                 "e.g. --vary motor.u_max=10.8:12.6")
        common.sampled_from(args, config, None)  # every flag checked before workers start
        with common.executor_from(args) as executor:
            result = tune(config, specs, args.loop,
                          sampled=common.sampled_from(args, config, executor))
    else:
        if common.has_box(args) or args.scheduler or args.executor != "local":
            raise OmnitunerError("--vary, --executor and --scheduler need --robust")
        result = tune(config, specs, args.loop)
    if args.json:
        print(common.dump(result.to_dict()))
        return 0
    loops = "both loops" if args.loop == "both" else f"the {args.loop} loop"
    print(f"the paper's procedure on {loops}: rise <= {specs.rise_time:g} s, "
          f"overshoot <= {specs.overshoot_pct:g} %"
          + (f", settling <= {specs.settling_time:g} s" if specs.settling_time else ""))
    for t in result.trials:
        m = t.metrics
        print(f"  {t.loop:8} round {t.round} {t.phase}: Kp {t.kp:8.3f} Kd {t.kd:7.3f}  rise "
              f"{fmt(m['rise_time'], ' s'):>8} overshoot {fmt(m['overshoot_pct'], ' %'):>8}"
              f"  {m['status']}")
    for loop, (kp, kd) in result.gains.items():
        print(f"{loop}: Kp {kp:.4g}, Kd {kd:.4g} ({'met' if result.loop_met[loop] else 'NOT met'})")
    print("; ".join(result.messages))
    if result.robust is not None:
        print("worst case over the box (x, y: the position step; theta: the heading step):")
        print("\n".join(common.axis_table({"worst": result.robust.worst})))
    return 0


def register(sub) -> None:
    p = sub.add_parser("tune", help="the paper's Kp-then-Kd tuning procedure")
    common.add_config_args(p)
    p.add_argument("--loop", choices=("position", "heading", "both"), default="both")
    common.add_spec_args(p)
    p.add_argument("--robust", action="store_true",
                   help="judge each trial by its worst sample over the --vary box")
    common.add_box_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_tune)
