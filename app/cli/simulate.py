"""``omnituner simulate``: one step response, closed or open loop."""

from __future__ import annotations

import argparse

from sim.errors import OmnitunerError

from . import common
from .common import fmt


def _parse_voltages(text: str) -> list[float]:
    from sim.errors import ConfigError
    from sim.textnum import parse_float

    parts = [p for p in text.split(",") if p.strip(" \t")]
    try:
        if len(parts) > 16:
            raise ConfigError("too many")
        values = [parse_float(p, "--voltages") for p in parts]
    except ConfigError:
        raise OmnitunerError(f"--voltages must be comma-separated numbers (got {text!r})") from None
    if not values:
        raise OmnitunerError("--voltages needs one value per wheel, e.g. --voltages 6,-6,0")
    return values


def cmd_simulate(args: argparse.Namespace) -> int:
    from sim import simulate

    config = common.config_from(args)
    voltages = None
    if args.open_loop:
        if args.voltages is None:
            raise OmnitunerError("--open-loop needs --voltages U1,U2,... (one per wheel)")
        voltages = _parse_voltages(args.voltages)
    elif args.voltages is not None:
        raise OmnitunerError("--voltages only applies with --open-loop")
    result = simulate(config, voltages)
    loads = floor = None
    if config.plant.traction:
        from sim.traction import floor_acceleration, wheel_loads

        loads, floor = wheel_loads(config), floor_acceleration(config)
    if args.json:
        out = result.to_dict()
        out["model"] = config.plant.model
        if loads is not None:
            out["wheel_loads"] = [float(v) for v in loads.static]
            out["floor_accel"] = {"direction_deg": floor.direction_deg.tolist(),
                                  "accel": floor.accel.tolist()}
        if args.open_loop:  # no controller: no target to measure a response against
            del out["metrics"]
            out["open_loop"] = True
            out["voltages"] = voltages
        print(common.dump(out))
        return 0
    p = result.pose[-1]
    if args.open_loop:
        held = ", ".join(f"{v:g}" for v in voltages)
        print(f"open loop, plant {config.plant.model}: wheel voltages {held} V held for "
              f"{config.step.duration:g} s, no controller")
        print(f"start  {common.pose_text(config.step.start)}")
        print(f"final  {common.pose_text(p)}")
        v = result.velocity[-1]
        print(f"final velocity {v[0]:+.4f} m/s, {v[1]:+.4f} m/s, {v[2]:+.4f} rad/s (world frame)")
        _print_traction(config, result, loads, floor)
        return 0
    print(f"closed loop, plant {config.plant.model}, {config.step.duration:g} s at "
          f"{config.controller.rate_hz:g} Hz, mapping {config.controller.mapping}")
    print(f"start  {common.pose_text(config.step.start)}")
    print(f"target {common.pose_text(config.step.target)}")
    print(f"final  {common.pose_text(p)}")
    _print_traction(config, result, loads, floor)
    for line in metrics_lines(result):
        print(line)
    print(result.verdict_text())
    return 0


def metrics_lines(result) -> list[str]:
    """The per-axis table, each column as wide as its widest cell (a "no step" axis's
    peak and coupling with their units no longer push the row out of line)."""
    head = ("axis", "rise", "settle", "overshoot", "peak", "ss error", "coupling", "status")
    rows = [head]
    for axis, m in result.metrics.items():
        unit = " rad" if axis == "theta" else " m"
        rows.append((axis, fmt(m.rise_time, " s"), fmt(m.settling_time, " s"),
                     fmt(m.overshoot_pct, " %"), fmt(m.peak, unit),
                     fmt(m.steady_state_error, unit), fmt(m.coupling, unit), str(m.status)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return [" ".join([r[0].ljust(widths[0])]
                     + [r[i].rjust(widths[i]) for i in range(1, len(head) - 1)]
                     + [" " + r[-1]]).rstrip() for r in rows]


def _print_traction(config, result, loads, floor) -> None:
    if config.plant.model == "mujoco" and result.traction is not None:
        tr = result.traction
        lifted = [i + 1 for i in range(tr.touching.shape[1]) if not tr.touching[:, i].all()]
        print(f"contact plant mu {config.plant.friction_mu:g}: {result.slip_summary}; "
              f"lift-off: {', '.join(f'wheel {i}' for i in lifted) if lifted else 'none'}")
        return
    if loads is not None:
        print(f"traction mu {config.plant.friction_mu:g}: wheel loads {loads.text()}; "
              f"{floor.text()}")
        print(result.slip_summary)


def register(sub) -> None:
    p = sub.add_parser("simulate", help="run one step response")
    common.add_config_args(p)
    p.add_argument("--open-loop", action="store_true",
                   help="hold --voltages for step.duration, no controller")
    p.add_argument("--voltages", help="open-loop wheel voltages U1,U2,... [V]")
    common.add_json_arg(p)
    p.set_defaults(func=cmd_simulate)
