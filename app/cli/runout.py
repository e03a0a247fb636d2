"""``omnituner runout``: wheel run-out against roller count.

``runout_mm`` is the true run-out (what rolling the wheel gives); ``formula_mm`` the
paper's eqs. 1-5 beside it, with a note where the formula does not apply."""

from __future__ import annotations

import argparse
import math

from sim.errors import OmnitunerError

from . import common

#: Roller counts the command accepts (a wheel with 2 rollers is no omni wheel; 200 is
#: far past any real one).
MIN_ROLLERS, MAX_ROLLERS = 3, 200


def _parse_rollers(text: str) -> list[int]:
    """``22`` or ``8-30``: checked against the bounds before any list is built."""
    from sim.errors import ConfigError
    from sim.textnum import parse_int, shown

    body = text.strip(" \t")
    lo_text, sep, hi_text = body.partition("-") if not body.startswith("-") else (body, "", "")
    try:
        a = parse_int(lo_text, "--rollers")
        b = parse_int(hi_text, "--rollers") if sep else a
    except ConfigError:
        raise OmnitunerError(
            f"--rollers must be a count like 22 or a range like 8-30 (got {shown(text)})") from None
    for n in (a, b):
        if not MIN_ROLLERS <= n <= MAX_ROLLERS:
            raise OmnitunerError(f"--rollers must be between {MIN_ROLLERS} and {MAX_ROLLERS} "
                                 f"(got {n})")
    if a > b:
        raise OmnitunerError(f"--rollers range must run upwards, like 8-30 (got {shown(text)})")
    return list(range(a, b + 1))


def cmd_runout(args: argparse.Namespace) -> int:
    from sim import runout as ro

    counts = _parse_rollers(args.rollers)
    if not (math.isfinite(args.radius_mm) and args.radius_mm > 0):
        raise OmnitunerError(f"--radius-mm must be a positive number (got {args.radius_mm:g})")
    kw = dict(half_gap_mm=args.half_gap_mm, profile=args.profile,
              roller_radius_mm=args.roller_radius_mm)
    assumption = ("flat-chord rollers" if args.profile == "chord"
                  else "round rollers of radius r: (R - r)(1 - cos(pi/n))")
    c = args.half_gap_mm

    def applies(n: int) -> bool:
        return args.profile == "chord" and ro.formula_applies(args.radius_mm, n, c)

    def note(n: int) -> str | None:
        if args.profile != "chord":
            return "the formula of eqs. 1-5 is for flat-chord rollers, not round ones"
        return ro.formula_note(args.radius_mm, n, c)

    if len(counts) == 1 and "-" not in args.rollers:
        n = counts[0]
        value = ro.runout_mm(args.radius_mm, n, **kw)
        formula = ro.runout_formula(args.radius_mm, n, c)
        numeric = ro.runout_numeric(args.radius_mm, n, **kw)
        if args.json:
            print(common.dump({"runout_mm": value, "formula_mm": formula,
                               "formula_applies": applies(n), "note": note(n),
                               "numeric_mm": numeric, "rollers": n,
                               "radius_mm": args.radius_mm, "half_gap_mm": c,
                               "profile": args.profile}))
        else:
            print(f"run-out {value:.4f} mm (rolled numerically: {numeric:.4f} mm) for {n} "
                  f"rollers on R = {args.radius_mm:g} mm, c = {c:g} mm, {assumption}")
            print(f"formula of eqs. 1-5: {formula:.4f} mm"
                  + ("" if applies(n) else f"; {note(n)}"))
        return 0
    table = ro.runout_table(args.radius_mm, counts, **kw)
    if not table:
        raise OmnitunerError(f"no roller count in {args.rollers} leaves room for rollers with "
                             f"--half-gap-mm {c:g}")
    if args.json:
        print(common.dump({"radius_mm": args.radius_mm, "half_gap_mm": c,
                           "profile": args.profile,
                           "table": [{"rollers": n, "runout_mm": v,
                                      "formula_mm": ro.runout_formula(args.radius_mm, n, c),
                                      "formula_applies": applies(n), "note": note(n)}
                                     for n, v in table]}))
    else:
        print(f"R = {args.radius_mm:g} mm, c = {c:g} mm, {assumption}")
        print(f"{'rollers':>8}  {'run-out':>10}  {'formula (eqs. 1-5)':>18}")
        for n, v in table:
            mark = "" if applies(n) else " *"
            print(f"{n:>8}  {v:>7.4f} mm  {ro.runout_formula(args.radius_mm, n, c):>15.4f} mm"
                  f"{mark}")
        wide = [n for n, _ in table if not applies(n)]
        if wide and args.profile == "chord":
            print(f"* the formula does not apply: the {2 * c:g} mm gap is wider than a roller, "
                  "so the hub drops into the gap")
        elif wide:
            print(f"* {note(wide[0])}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("runout", help="wheel run-out against roller count (true value, and "
                       "the formula of eqs. 1-5 beside it)")
    p.add_argument("--radius-mm", type=common.number, required=True,
                   help="wheel radius R [mm]")
    p.add_argument("--rollers", required=True, help="roller count, or a range like 8-30")
    p.add_argument("--half-gap-mm", type=common.number, default=2.0,
                   help="c: arc from gap middle to roller end [mm] (default 2)")
    p.add_argument("--profile", choices=("chord", "round"), default="chord",
                   help="roller profile (default chord: the paper's formula)")
    p.add_argument("--roller-radius-mm", type=common.number, default=None,
                   help="round profile: roller radius [mm] (default: touching rollers)")
    common.add_json_arg(p)
    p.set_defaults(func=cmd_runout)
