"""The ``omnituner`` command line.

Every error a user can cause is one line on stderr naming what is wrong, and exit
status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from sim.errors import OmnitunerError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _add_presets_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--presets", default=None, metavar="DIR",
                   help="folder of saved presets (default $OMNITUNER_PRESETS or "
                   "~/.local/share/omnituner/presets)")


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="robopersia-2005",
                   help="preset name (built-in or saved) or preset file "
                   "(default: robopersia-2005)")
    _add_presets_arg(p)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one field, e.g. controller.position.kp=60 (repeatable)")


def _library(args: argparse.Namespace):
    from sim.library import PresetLibrary

    return PresetLibrary(args.presets)


def _config(args: argparse.Namespace):
    from sim.config import apply_overrides

    return apply_overrides(_library(args).load(args.preset), args.overrides)


def _dump(obj: Any) -> str:
    return json.dumps(obj, allow_nan=False)


def _fmt(v: float | None, unit: str = "", digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}{unit}"


# --- kinematics ----------------------------------------------------------------------


def cmd_kinematics(args: argparse.Namespace) -> int:
    from sim import kinematics as k

    config = _config(args)
    r = config.robot
    P = k.p_hat(r.wheel_angles_deg, r.L, args.theta)
    Bp = k.b_pinv(r.wheel_angles_deg, r.L, args.theta)
    cond = k.condition_number(r.wheel_angles_deg)
    if args.json:
        print(_dump({"P": P.tolist(), "B_pinv": Bp.tolist(), "condition_number": cond}))
        return 0
    angles = ", ".join(f"{a:g}" for a in r.wheel_angles_deg)
    print(f"wheels at {angles} deg, L = {r.L:g} m, theta = {args.theta:g} rad")
    print("P(theta), wheel speeds v = P q_dot (eq. 17):")
    for row in P:
        print("  " + "  ".join(f"{v:+.5f}" for v in row))
    print("B+ = pinv(P^T), wheel forces from (Fx, Fy, tau):")
    for row in Bp:
        print("  " + "  ".join(f"{v:+.5f}" for v in row))
    print(f"condition number (unit-free): {cond:.4g}")
    return 0


# --- simulate ------------------------------------------------------------------------


def _parse_voltages(text: str) -> list[float]:
    try:
        values = [float(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise OmnitunerError(f"--voltages must be comma-separated numbers (got {text!r})") from None
    if not values:
        raise OmnitunerError("--voltages needs one value per wheel, e.g. --voltages 6,-6,0")
    return values


def cmd_simulate(args: argparse.Namespace) -> int:
    from sim import simulate

    config = _config(args)
    voltages = None
    if args.open_loop:
        if args.voltages is None:
            raise OmnitunerError("--open-loop needs --voltages U1,U2,... (one per wheel)")
        voltages = _parse_voltages(args.voltages)
    elif args.voltages is not None:
        raise OmnitunerError("--voltages only applies with --open-loop")
    result = simulate(config, voltages)
    if args.json:
        out = result.to_dict()
        out["model"] = config.plant.model
        print(_dump(out))
        return 0
    p = result.pose[-1]
    kind = "open loop" if args.open_loop else "closed loop"
    print(f"{kind}, plant {config.plant.model}, {config.step.duration:g} s at "
          f"{config.controller.rate_hz:g} Hz, mapping {config.controller.mapping}")
    print(f"start  {_pose(config.step.start)}")
    print(f"target {_pose(config.step.target)}")
    print(f"final  {_pose(p)}")
    if not args.open_loop:
        print(f"{'axis':6} {'rise':>8} {'settle':>8} {'overshoot':>10} {'peak':>9} "
              f"{'ss error':>10} {'coupling':>9}  status")
        for axis, m in result.metrics.items():
            unit = "rad" if axis == "theta" else "m"
            print(f"{axis:6} {_fmt(m.rise_time, ' s'):>8} {_fmt(m.settling_time, ' s'):>8} "
                  f"{_fmt(m.overshoot_pct, ' %'):>10} {_fmt(m.peak, ' ' + unit):>9} "
                  f"{_fmt(m.steady_state_error, ' ' + unit):>10} "
                  f"{_fmt(m.coupling, ' ' + unit):>9}  {m.status}")
        print("stable" if result.stable else "UNSTABLE")
    return 0


def _pose(p: Sequence[float]) -> str:
    return f"x {p[0]:+.4f} m  y {p[1]:+.4f} m  theta {p[2]:+.4f} rad"


# --- runout --------------------------------------------------------------------------


def _parse_rollers(text: str) -> list[int]:
    try:
        if "-" in text.strip()[1:]:
            lo, hi = text.split("-", 1)
            a, b = int(lo), int(hi)
            if a > b:
                raise ValueError
            return list(range(a, b + 1))
        return [int(text)]
    except ValueError:
        raise OmnitunerError(
            f"--rollers must be a count like 22 or a range like 8-30 (got {text!r})") from None


def cmd_runout(args: argparse.Namespace) -> int:
    from sim import runout as ro

    counts = _parse_rollers(args.rollers)
    for n in counts:
        if n < 3 or n > 200:
            raise OmnitunerError(f"--rollers must be between 3 and 200 (got {n})")
    if not (math.isfinite(args.radius_mm) and args.radius_mm > 0):
        raise OmnitunerError(f"--radius-mm must be a positive number (got {args.radius_mm:g})")
    kw = dict(half_gap_mm=args.half_gap_mm, profile=args.profile,
              roller_radius_mm=args.roller_radius_mm)
    assumption = ("flat-chord rollers (the paper's formula, eqs. 1-5)" if args.profile == "chord"
                  else "round rollers of radius r: (R - r)(1 - cos(pi/n))")
    if len(counts) == 1 and "-" not in args.rollers:
        n = counts[0]
        value = ro.runout_mm(args.radius_mm, n, **kw)
        numeric = ro.runout_numeric(args.radius_mm, n, **kw)
        if args.json:
            print(_dump({"runout_mm": value, "numeric_mm": numeric, "rollers": n,
                         "radius_mm": args.radius_mm, "half_gap_mm": args.half_gap_mm,
                         "profile": args.profile}))
        else:
            print(f"run-out {value:.4f} mm (rolled numerically: {numeric:.4f} mm) for {n} "
                  f"rollers on R = {args.radius_mm:g} mm, {assumption}")
        return 0
    table = ro.runout_table(args.radius_mm, counts, **kw)
    if not table:
        raise OmnitunerError(f"no roller count in {args.rollers} leaves room for rollers with "
                             f"--half-gap-mm {args.half_gap_mm:g}")
    if args.json:
        print(_dump({"radius_mm": args.radius_mm, "half_gap_mm": args.half_gap_mm,
                     "profile": args.profile,
                     "table": [{"rollers": n, "runout_mm": v} for n, v in table]}))
    else:
        print(f"R = {args.radius_mm:g} mm, c = {args.half_gap_mm:g} mm, {assumption}")
        print(f"{'rollers':>8}  {'run-out':>10}")
        for n, v in table:
            print(f"{n:>8}  {v:>7.4f} mm")
    return 0


# --- preset --------------------------------------------------------------------------


def cmd_preset_list(args: argparse.Namespace) -> int:
    lib = _library(args)
    rows = [{"name": n, "kind": "built-in" if lib.is_builtin(n) else "saved"}
            for n in lib.names()]
    if args.json:
        print(_dump({"presets": rows, "folder": str(lib.folder)}))
        return 0
    for r in rows:
        print(f"{r['name']:32} {r['kind']}")
    print(f"(saved presets live in {lib.folder})")
    return 0


def _document(args: argparse.Namespace, what: str) -> dict[str, Any]:
    from sim.presets import preset_document

    doc = _library(args).read(what)
    return preset_document(doc["config"], doc.get("name", ""), doc.get("note", ""),
                           doc.get("saved_at", ""), doc.get("metrics"))


def cmd_preset_show(args: argparse.Namespace) -> int:
    doc = _document(args, args.name)
    if args.json:
        print(_dump(doc))
        return 0
    c = doc["config"]
    ctrl = c["controller"]
    print(f"{doc['name']}: {doc.get('note', '')}")
    if doc.get("saved_at"):
        print(f"saved {doc['saved_at']}")
    print(f"wheels {c['robot']['wheel_angles_deg']} deg, L {c['robot']['L']} m, "
          f"m {c['robot']['mass']} kg, J {c['robot']['inertia']} kg m^2, "
          f"{c['robot']['rollers']} rollers")
    print(f"position Kp {ctrl['position']['kp']} V/m, Kd {ctrl['position']['kd']} V s/m, "
          f"limit {ctrl['position']['limit']} V")
    print(f"heading  Kp {ctrl['heading']['kp']} V/rad, Kd {ctrl['heading']['kd']} V s/rad, "
          f"limit {ctrl['heading']['limit']} V")
    print(f"{ctrl['rate_hz']} Hz, mapping {ctrl['mapping']}, derivative on "
          f"{ctrl['derivative']}; plant {c['plant']['model']}")
    return 0


def cmd_preset_validate(args: argparse.Namespace) -> int:
    from sim.presets import read_preset

    doc = read_preset(args.file if ("/" in args.file or args.file.endswith(".json"))
                      else f"./{args.file}")
    print(f"{args.file}: a valid {doc['schema']} preset named {doc.get('name', '')!r}")
    return 0


def cmd_preset_export(args: argparse.Namespace) -> int:
    from sim.export import export
    from sim.library import atomic_write

    doc = _library(args).read(args.name)
    name = doc.get("name") or args.name
    try:
        text = export(doc["config"], name, args.format, doc.get("note", ""),
                      doc.get("metrics"), node=args.node)
    except ValueError as exc:
        raise OmnitunerError(str(exc)) from None
    if args.output in (None, "-"):
        sys.stdout.write(text)
        return 0
    from pathlib import Path

    out = Path(args.output)
    try:
        atomic_write(out.parent if str(out.parent) else Path("."), out.name, text)
    except OSError as exc:
        raise OmnitunerError(f"cannot write {out}: {exc.strerror or exc}") from None
    print(f"wrote {out}", file=sys.stderr)
    return 0


# --- tune / analyze ------------------------------------------------------------------


def cmd_tune(args: argparse.Namespace) -> int:
    from sim.tuning import Specs, tune

    config = _config(args)
    specs = Specs(rise_time=args.rise_time, overshoot_pct=args.overshoot,
                  settling_time=args.settling_time)
    result = tune(config, specs, args.loop)
    if args.json:
        print(_dump(result.to_dict()))
        return 0
    print(f"the paper's procedure on the {args.loop} loop(s): rise <= {specs.rise_time:g} s, "
          f"overshoot <= {specs.overshoot_pct:g} %"
          + (f", settling <= {specs.settling_time:g} s" if specs.settling_time else ""))
    for t in result.trials:
        m = t.metrics
        print(f"  {t.loop:8} round {t.round} {t.phase}: Kp {t.kp:8.3f} Kd {t.kd:7.3f}  rise "
              f"{_fmt(m['rise_time'], ' s'):>8} overshoot {_fmt(m['overshoot_pct'], ' %'):>8}"
              f"  {m['status']}")
    for loop, (kp, kd) in result.gains.items():
        print(f"{loop}: Kp {kp:.4g}, Kd {kd:.4g} ({'met' if result.loop_met[loop] else 'NOT met'})")
    print("; ".join(result.messages))
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    from sim.linear import analyze

    config = _config(args)
    a = analyze(config).to_dict()
    if args.json:
        print(_dump(a))
        return 0
    print(f"closed loop sampled at {config.controller.rate_hz:g} Hz, linearized at theta = "
          f"{config.step.target[2]:g} rad: {'STABLE' if a['stable'] else 'UNSTABLE'} "
          f"(spectral radius {a['spectral_radius']:.4f})")
    print(f"{'pole (z)':>24} {'|z|':>7} {'zeta':>7} {'wn [rad/s]':>11}")
    for (re_, im), z, w in zip(a["poles"], a["damping"], a["natural_freq"], strict=True):
        if abs(complex(re_, im)) < 1e-9:
            continue  # the camera delay line's pure delays
        print(f"{re_:+11.5f} {im:+11.5f}j {abs(complex(re_, im)):7.4f} {z:7.3f} {w:11.3f}")
    m = a["margins"]
    print(f"position loop (broken at world-x F): gain margin {_fmt(m['gain_margin_db'], ' dB')}"
          f", phase margin {_fmt(m['phase_margin_deg'], ' deg')} at "
          f"{_fmt(m['gain_crossover_rad_s'], ' rad/s')}")
    return 0


# --- serve ---------------------------------------------------------------------------


def cmd_serve(args: argparse.Namespace) -> int:
    import os

    from app.server import serve

    host = args.host or os.environ.get("OMNITUNER_HOST") or "127.0.0.1"
    port = args.port
    if port is None:
        text = os.environ.get("OMNITUNER_PORT", "8080")
        try:
            port = int(text)
        except ValueError:
            raise OmnitunerError(f"OMNITUNER_PORT must be a port number (got {text!r})") \
                from None
    presets = args.presets or os.environ.get("OMNITUNER_PRESETS") or None
    return serve(host=host, port=port, presets_dir=presets)


# --- entry ---------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="omnituner", description="Tune the PD loops of an asymmetric "
                     "omnidirectional robot (Safavi et al. 2005).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("kinematics", help="P(theta), B+ and the condition number of a layout")
    _add_config_args(p)
    p.add_argument("--theta", type=float, default=0.0, help="heading [rad] (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_kinematics)

    p = sub.add_parser("simulate", help="run one step response")
    _add_config_args(p)
    p.add_argument("--open-loop", action="store_true",
                   help="hold --voltages for step.duration, no controller")
    p.add_argument("--voltages", help="open-loop wheel voltages U1,U2,... [V]")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("runout", help="wheel run-out against roller count (eqs. 1-5)")
    p.add_argument("--radius-mm", type=float, required=True, help="wheel radius R [mm]")
    p.add_argument("--rollers", required=True, help="roller count, or a range like 8-30")
    p.add_argument("--half-gap-mm", type=float, default=2.0,
                   help="c: arc from gap middle to roller end [mm] (default 2)")
    p.add_argument("--profile", choices=("chord", "round"), default="chord",
                   help="roller profile (default chord: the paper's formula)")
    p.add_argument("--roller-radius-mm", type=float, default=None,
                   help="round profile: roller radius [mm] (default: touching rollers)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_runout)

    p = sub.add_parser("tune", help="the paper's Kp-then-Kd tuning procedure")
    _add_config_args(p)
    p.add_argument("--loop", choices=("position", "heading", "both"), default="both")
    p.add_argument("--rise-time", type=float, default=0.5, help="target rise time [s]")
    p.add_argument("--overshoot", type=float, default=10.0, help="overshoot ceiling [%%]")
    p.add_argument("--settling-time", type=float, default=None, help="settling target [s]")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("analyze", help="poles, damping and margins of the linearized loop")
    _add_config_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("preset", help="list, show, validate and export presets")
    psub = p.add_subparsers(dest="preset_command", required=True, parser_class=_Parser)
    q = psub.add_parser("list", help="built-in and saved presets")
    _add_presets_arg(q)
    q.add_argument("--json", action="store_true", help="print JSON")
    q.set_defaults(func=cmd_preset_list)
    q = psub.add_parser("show", help="one preset")
    q.add_argument("name", help="preset name or file")
    _add_presets_arg(q)
    q.add_argument("--json", action="store_true", help="print the preset's JSON")
    q.set_defaults(func=cmd_preset_show)
    q = psub.add_parser("validate", help="check a preset file")
    q.add_argument("file")
    q.set_defaults(func=cmd_preset_validate)
    q = psub.add_parser("export", help="export as JSON, ROS 2 YAML or a C header")
    q.add_argument("name", metavar="NAME_OR_FILE")
    q.add_argument("--format", required=True, choices=("json", "yaml", "c"))
    q.add_argument("-o", "--output", default=None, help="file to write (default stdout)")
    q.add_argument("--node", default="omnituner_controller",
                   help="ROS 2 node name for --format yaml")
    _add_presets_arg(q)
    q.set_defaults(func=cmd_preset_export)

    p = sub.add_parser("serve", help="start the browser dashboard")
    p.add_argument("--host", default=None,
                   help="address to bind (default $OMNITUNER_HOST or 127.0.0.1; 0.0.0.0 to "
                   "serve a network)")
    p.add_argument("--port", type=int, default=None,
                   help="port (default $OMNITUNER_PORT or 8080)")
    p.add_argument("--presets", default=None, metavar="DIR",
                   help="folder of saved presets (default $OMNITUNER_PRESETS or "
                   "~/.local/share/omnituner/presets)")
    p.set_defaults(func=cmd_serve)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except OmnitunerError as exc:
        print(f"omnituner: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
