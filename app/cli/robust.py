"""``omnituner robust``: the step response over an uncertainty box."""

from __future__ import annotations

import argparse

from sim.errors import OmnitunerError

from . import common


def nominal_label(args: argparse.Namespace, config) -> tuple[str, str | None]:
    """The label of the config's own run, and a line saying why when it is not the
    nominal of the box: with ``--vary-from`` the box is the fit's 95 % intervals, and
    a preset that does not hold the fit's values is the preset, not the fitted robot."""
    from sim.robust import off_fit

    if not getattr(args, "vary_from", None):
        return "nominal", None
    differ = off_fit(common.read_json(args.vary_from, "--vary-from"), config)
    if not differ:
        return "nominal", None
    shown = ", ".join(f"{key} {mine:g} (fit {fit:g})" for key, mine, fit in differ)
    sets = " ".join(f"--set {key}={fit:g}" for key, _, fit in differ)
    return "preset", (f"preset: the settings as given (--preset {args.preset}), not the "
                      f"fit: {shown}; {sets} runs the fitted robot as the nominal")


def cmd_robust(args: argparse.Namespace) -> int:
    from sim.robust import robust

    config = common.batch_config_from(args, "robust")
    if not common.has_box(args):
        raise OmnitunerError("robust needs at least one --vary KEY=LO:HI, "
                             "e.g. --vary motor.u_max=10.8:12.6")
    common.sampled_from(args, config, None)  # every flag checked before workers start
    with common.executor_from(args) as executor:
        result = robust(config, common.sampled_from(args, config, executor))
    if args.json:  # samples, envelope and worst case: no nominal row to label
        doc = result.to_dict()
        doc["plant"] = result.model
        print(common.dump(doc))
        return 0
    label, why = nominal_label(args, config)
    n = len(result.samples)
    unstable = sum(not s.stable for s in result.samples)
    print(f"{n} samples ({result.corners} corners + {n - result.corners} Latin hypercube, "
          f"seed {args.seed}) of the {result.model} model on {executor.name} "
          f"({executor.workers} worker{'s' if executor.workers != 1 else ''})")
    for v in result.box.varies:
        print(f"  {v.key} = {v.value(v.lo):g} .. {v.value(v.hi):g}")
    if why:
        print(why)
    print("\n".join(common.axis_table({label: result.nominal, "worst": result.worst})))
    print("every sample stable" if not unstable else f"{unstable} of {n} samples UNSTABLE")
    return 0


def register(sub) -> None:
    p = sub.add_parser("robust", help="step responses over an uncertainty box (--vary)")
    common.add_config_args(p)
    common.add_box_args(p)
    common.add_json_arg(p)
    p.set_defaults(func=cmd_robust)
