"""``omnituner tune``: the paper's Kp-then-Kd procedure."""

from __future__ import annotations

import argparse

from sim.errors import OmnitunerError

from . import common
from .common import fmt


def cmd_tune(args: argparse.Namespace) -> int:
    from sim.tuning import tune

    config = common.batch_config_from(args, "tune")
    specs = common.specs_from(args)
    common.check_robust(args, config)
    if args.robust:
        with common.executor_from(args) as executor:
            result = tune(config, specs, args.loop,
                          sampled=common.sampled_from(args, config, executor))
    else:
        if args.scheduler or args.executor != "local":
            raise OmnitunerError("--executor and --scheduler need --robust")
        result = tune(config, specs, args.loop)
    if args.json:
        doc = result.to_dict()
        doc["plant"] = doc["model"]
        note = _fit_trust(args)
        if note:
            doc["fit_trust"] = note
        print(common.dump(doc))
        return 0
    fit_note = _fit_trust(args)
    if fit_note:
        print(fit_note)
    print(f"plant: {result.to_dict()['model']}")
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


def _fit_trust(args: argparse.Namespace) -> str:
    """A warning when ``--preset`` was saved from a fit whose trust was not good."""
    try:
        note = str(common.library(args).read(args.preset).get("note") or "")
    except OmnitunerError:
        return ""
    for verdict in ("poor", "fails"):
        if "Identified by omnituner identify" in note and f"trust {verdict}" in note:
            return (f"warning: preset {args.preset!r} comes from a fit of trust {verdict}: "
                    "the model may not be the robot, so gains tuned on it may not hold there")
    return ""


def register(sub) -> None:
    p = sub.add_parser("tune", help="the paper's Kp-then-Kd tuning procedure")
    common.add_config_args(p)
    p.add_argument("--loop", choices=("position", "heading", "both"), default="both")
    common.add_spec_args(p)
    common.add_robust_args(p, "judge each trial by its worst sample")
    common.add_json_arg(p)
    p.set_defaults(func=cmd_tune)
