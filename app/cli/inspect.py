"""``omnituner inspect``: what a robot log holds, before any fit."""

from __future__ import annotations

import argparse

from . import common
from .logargs import add_log_args, log_options


def _axes(d: dict, scale: float = 1.0, unit: str = "") -> str:
    return "  ".join(f"{a} {'-' if v is None else f'{v * scale:.3g}'}" for a, v in d.items()) \
        + (f" {unit}" if unit else "")


def cmd_inspect(args: argparse.Namespace) -> int:
    from sim.loginspect import inspect_log
    from sim.robotlog import load_log

    config = common.config_from(args)
    log = load_log(args.log, config.controller.rate_hz, log_options(args))
    info = inspect_log(log, config)
    if args.json:
        print(common.dump(info))
        return 0
    print(f"{log.source}: {info['duration_s']:.3g} s, {info['rate_hz']:.4g} Hz (spacing median "
          f"{info['spacing_s']['median'] * 1000:.3g} ms, worst "
          f"{info['spacing_s']['max'] * 1000:.3g} ms)")
    for t in info["topics"]:
        print(f"  topic {t['name']} ({t['type']}, {t['count']} messages)")
    if log.note:
        print(f"  {log.note}")
    for g in info["gaps"]:
        print(f"  gap at {g['t']:.3f} s: {g['length_s']:.3g} s without a pose")
    st = info["stamps"]
    print(f"  stamps: {st['backwards']} backwards, {st['repeated']} repeated, "
          f"{st['zero']} zero")
    n = info["noise"]
    if n["pos_m"] is not None:
        print(f"  camera noise: {n['pos_m'] * 1000:.3g} mm, {n['heading_rad']:.3g} rad")
        print(f"  peak speed (body): {_axes(info['peak_speed'])} (m/s, rad/s)")
        print(f"  peak acceleration (body): {_axes(info['peak_accel'])} (m/s^2, rad/s^2); "
              f"floor's limit mu g = {info['floor_limit_mps2']:.3g} m/s^2")
        print(f"  excitation (rms speed / noise): {_axes(info['excitation'])}")
    for fit, ok in info["supports"].items():
        print(f"  fit {fit}: {'yes' if ok is True else 'no: ' + ok}")
    for w in info["warnings"]:
        print(f"warning: {w}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("inspect", help="what a robot log holds, before any fit",
                       description="Describe a robot log (CSV or bag): topics, duration, "
                       "rate and jitter, gaps, misbehaving stamps, camera noise, peak speed "
                       "and acceleration per body axis, excitation, and which fits it "
                       "supports.")
    add_log_args(p)
    common.add_config_args(p)
    common.add_json_arg(p)
    p.set_defaults(func=cmd_inspect)
