"""``omnituner robust``: the step response over an uncertainty box."""

from __future__ import annotations

import argparse

from sim.errors import OmnitunerError

from . import common


def cmd_robust(args: argparse.Namespace) -> int:
    from sim.robust import robust

    config = common.config_from(args)
    if not common.has_box(args):
        raise OmnitunerError("robust needs at least one --vary KEY=LO:HI, "
                             "e.g. --vary motor.u_max=10.8:12.6")
    common.sampled_from(args, config, None)  # every flag checked before workers start
    with common.executor_from(args) as executor:
        result = robust(config, common.sampled_from(args, config, executor))
    if args.json:
        print(common.dump(result.to_dict()))
        return 0
    n = len(result.samples)
    unstable = sum(not s.stable for s in result.samples)
    print(f"{n} samples ({result.corners} corners + {n - result.corners} Latin hypercube, "
          f"seed {args.seed}) of the {result.model} model on {executor.name} "
          f"({executor.workers} worker{'s' if executor.workers != 1 else ''})")
    for v in result.box.varies:
        print(f"  {v.key} = {v.value(v.lo):g} .. {v.value(v.hi):g}")
    print("\n".join(common.axis_table({"nominal": result.nominal, "worst": result.worst})))
    print("every sample stable" if not unstable else f"{unstable} of {n} samples UNSTABLE")
    return 0


def register(sub) -> None:
    p = sub.add_parser("robust", help="step responses over an uncertainty box (--vary)")
    common.add_config_args(p)
    common.add_box_args(p)
    common.add_json_arg(p)
    p.set_defaults(func=cmd_robust)
